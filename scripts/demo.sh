#!/usr/bin/env bash
# Sets up, builds (release) and runs the demo: the backbone pipeline of
# pipelines/backbone.toml on the bundled Nordland frames (source → Canny), with live
# progress and a final table. Extra arguments go to `gcnloc run`.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
cargo build --release --workspace --locked
exec target/release/gcnloc run pipelines/backbone.toml "$@"
