#!/usr/bin/env bash
# The localization demo, on a fresh clone:
#   1. installs the system packages (scripts/setup.sh) and builds in release mode;
#   2. builds the map of the bundled Nordland *summer* frames with two teachers, HOG and the
#      learned CNN (models/nordland-cnn.onnx), on RGB, Canny and segmentation images —
#      gcnloc build-map;
#   3. trains the default student on the map, reading each teacher's nearest map images of
#      RGB (the choice of route folds, docs/results.md) — gcnloc train;
#   4. runs the multi-process pipeline of the default student (source, one teacher process
#      ranking each frame with both teachers, graph, gcn) on the winter frames — gcnloc run
#      pipelines/localize.toml — with live progress and the live accuracy table (HOG's top-1
#      on single frames, the student's);
#   5. evaluates every method on the same winter sequences offline — gcnloc eval: the
#      teacher HOG (single view and its vote), SeqSLAM (thumbnails, and over the teacher's
#      distances) and students on SVSL and MVIL graphs, then the live run's student, ending
#      with the accuracy tables and the plots it wrote (maps/plots). The shipped CNN was
#      trained on season pairs of Nordland's frames, these included: its numbers here are
#      in-sample (docs/results.md has them by route folds, each fold's own model).
# Extra arguments go to `gcnloc run`. Takes a few minutes on a 2-core machine.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n== %s\n' "$*"; }

step "1/5 system packages and release build"
# The crates download while apt installs the system packages (both mostly wait on the
# network); a failed download is tried again, and reported, by the build.
cargo fetch --locked --target "$(rustc -vV | sed -n 's/^host: //p')" >/dev/null 2>&1 &
fetch=$!
scripts/setup.sh --system
wait "$fetch" || true
# Only what the demo runs: the gcnloc command and the services of pipelines/localize.toml
# (not the bridge, whose Zenoh is a third of a full build, nor the depth service, whose stereo
# matching needs three more OpenCV modules), and gcnloc without its default features `zstd`
# (reading old zstd recordings; the demo records nothing) and `bench` (the benchmarks; the
# demo runs none): 4 min instead of 8 on 2 cores (docs/performance.md).
# `cargo build --release --workspace` builds everything.
cargo build --release --locked -p gcnloc -p gcnloc-source -p gcnloc-teacher -p gcnloc-graph \
    -p gcnloc-gcn --no-default-features
bin=target/release

mkdir -p maps
cnn=onnx:models/nordland-cnn.onnx,size=64x32,l2
step "2/5 map of the summer frames (teachers: hog and the CNN; attributes rgb, canny, segment)"
"$bin/gcnloc" build-map nordland:data/nordland/summer --teacher hog --teacher "$cnn" \
    --out maps/summer.gcnloc

step "3/5 training the student on the summer map (each teacher's RGB lists)"
"$bin/gcnloc" train nordland:data/nordland/summer --map maps/summer.gcnloc --student-attributes rgb

step "4/5 the live pipeline on the winter frames (pipelines/localize.toml)"
# Exit code 3: the replay finished but not exactly (the last line says why); go on.
rc=0
"$bin/gcnloc" run pipelines/localize.toml --summary-json maps/live-summary.json "$@" || rc=$?
if [ "$rc" -eq 3 ]; then
    echo "(the live run was degraded: see its last line; the demo goes on)"
elif [ "$rc" -ne 0 ]; then
    exit "$rc"
fi
echo "(rank/rgb top-1: the first teacher, HOG, on single frames;"
echo " localization top-1: the student on the W = 10-frame view sequences)"

step "5/5 every method on the same winter sequences (student vs teacher vs SeqSLAM)"
"$bin/gcnloc" eval --dataset nordland:data/nordland/summer --query nordland:data/nordland/winter \
    --no-depth --no-ablations --json maps/eval.json --plots maps/plots | tee maps/eval.txt
echo "(the live run's student: HOG's and the CNN's RGB lists read together, in-sample for the CNN)"
"$bin/gcnloc" eval --dataset nordland:data/nordland/summer --query nordland:data/nordland/winter \
    --no-depth --no-ablations --teachers "hog&$cnn" --student-attributes rgb \
    --json maps/eval-two-teachers.json | tee -a maps/eval.txt

step "done"
echo "accuracy tables:  maps/eval.txt (JSON: maps/eval.json, maps/eval-two-teachers.json)"
echo "plots:            $(ls maps/plots/*.png | tr '\n' ' ')"
echo "live run summary: maps/live-summary.json"
