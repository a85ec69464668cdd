#!/usr/bin/env bash
# Sets up the system packages, builds every binary and runs all tests: unit tests, doc
# tests and the multi-process tests in tests/ (which start the real service binaries).
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
# The multi-process tests run the service binaries from target/debug: build them first.
cargo build --workspace --locked
cargo test --workspace --locked
