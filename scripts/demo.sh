#!/usr/bin/env bash
# The localization demo, on a fresh clone:
#   1. installs the system packages (scripts/setup.sh) and builds in release mode;
#   2. builds the map of the bundled Nordland *summer* frames with the teacher (HOG on RGB,
#      Canny and segmentation images) — gcnloc build-map;
#   3. trains the student GCN on the map's own scene graphs and scores it offline on the
#      *winter* frames beside the teacher (single view and its vote) — gcnloc train;
#   4. runs the whole multi-process pipeline (source, canny, segment ×2, teacher, graph,
#      gcn) on the winter frames — gcnloc run pipelines/localize.toml — with live progress,
#      and ends with the live accuracy table (teacher per attribute, student).
# Extra arguments go to `gcnloc run`. Takes a few minutes on a 2-core machine.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n== %s\n' "$*"; }

step "1/4 system packages and release build"
scripts/setup.sh
cargo build --release --workspace --locked
bin=target/release

mkdir -p maps
step "2/4 map of the summer frames (teacher: hog; attributes rgb, canny, segment)"
"$bin/gcnloc" build-map nordland:data/nordland/summer --out maps/summer.gcnloc

step "3/4 training the student on the summer map, scored offline on the winter frames"
"$bin/gcnloc" train nordland:data/nordland/summer --map maps/summer.gcnloc \
    --query nordland:data/nordland/winter | tee maps/offline-scores.txt

step "4/4 the live pipeline on the winter frames (pipelines/localize.toml)"
"$bin/gcnloc" run pipelines/localize.toml --summary-json maps/live-summary.json "$@"

step "done"
echo "offline scores (student vs teacher):  maps/offline-scores.txt"
echo "live run summary (every topic, top-1): maps/live-summary.json"
echo "In the live table, rank/<attr> top-1 is the teacher on single frames of that attribute;"
echo "localization top-1 is the student on the W = 10-frame view sequences."
