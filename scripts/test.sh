#!/usr/bin/env bash
# Sets up the system packages, builds every binary and runs all tests: unit tests, doc
# tests and the multi-process tests in tests/ (which start the real service binaries), then
# the Python client's tests (pytest).
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
# The multi-process tests run the service binaries from target/debug: build them first.
cargo build --workspace --locked
# The libraries build without their command-line feature (no clap types in their API): a
# library user's build. (The offline engine is held to it by tests/architecture.rs: checking
# it here would generate OpenCV's bindings a second time.)
cargo check -p gcnloc-truth -p gcnloc-contract -p gcnloc-transport -p gcnloc-launcher \
    --no-default-features --locked
# The suite's own namespaces all start with `t` (tests/support.rs `unique_namespace`, and
# `t_…` in unit tests), so their files are `gcnloc_t…`: a pipeline running beside the tests
# under another namespace (the default `gcnloc`, say) is not the suite's to clean up.
suite_files() { ls /dev/shm | grep '^gcnloc_t' | sort || true; }
shm_before=$(suite_files)
cargo test --workspace --locked
# The Python client's own tests (clients/python/tests), in the setup's venv, against the
# binaries just built.
GCNLOC_ROOT="$PWD" GCNLOC_BIN_DIR="$PWD/target/debug" \
    .venv/bin/python -m pytest -q -p no:cacheprovider clients/python/tests
# The suite itself must leave nothing in /dev/shm: every pipeline's last process removes its
# files, iceoryx2's management file included.
shm_after=$(suite_files)
left=$(comm -13 <(echo "$shm_before") <(echo "$shm_after") | grep . || true)
if [ -n "$left" ]; then
    echo "scripts/test.sh: the tests left these files in /dev/shm:" >&2
    echo "$left" >&2
    exit 1
fi
