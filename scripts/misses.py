#!/usr/bin/env python3
"""Why a method misses: each wrong answer of `gcnloc eval --answers FILE`, sorted by kind.

    .venv/bin/python scripts/misses.py answers.csv [--gcnloc target/release/gcnloc]
        [--method student] [--black 15] [--still 1]

For every (map, query, method, teacher) in the file (or only the methods named), each wrong
answer is put in the first kind that fits it, looking at the images themselves:

- query frame black: the sequence's first query frame is black (its mean grey level below
  --black, of 255): a camera's run-in, a tunnel;
- map place black: most of the true place's map images are black;
- same view as the answer (standing still): the true place's map images and the answered
  place's lie in one stretch where the vehicle stood still (consecutive map frames differ by
  less than --still grey levels on average), so the map shows one view for both places and
  no image can tell them apart;
- next place: the answer is the true place's neighbour along the route;
- query-only place: the map has no such place (the truth is empty);
- other.

Per route fold too when the eval had --folds. The place classes and image files come from
`gcnloc dataset folds` of the map and the query (the eval's dataset specs, in the file), so
the eval's place ids must be the datasets' own: they are when the query visits every place
of the map (two Nordland seasons do); where they are not, the script says so and stops.
Needs numpy and pillow (the suite's .venv has both).
"""

import argparse
import collections
import csv
import os
import subprocess
import sys

import numpy as np
from PIL import Image

KINDS = [
    "query frame black",
    "map place black",
    "same view as the answer (standing still)",
    "next place",
    "query-only place",
    "other",
]


def fail(message):
    print(f"misses.py: {message}", file=sys.stderr)
    sys.exit(2)


def default_gcnloc():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for build in ("release", "debug"):
        path = os.path.join(root, "target", build, "gcnloc")
        if os.access(path, os.X_OK):
            return path
    return "gcnloc"


class Dataset:
    """A dataset's frames as `gcnloc dataset folds` lists them: file and place class by
    frame index, each frame's mean grey level, and its stretch of standing still."""

    def __init__(self, gcnloc, spec, black, still):
        out = subprocess.run(
            [gcnloc, "dataset", "folds", spec, "--folds", "2"],
            capture_output=True,
            text=True,
        )
        if out.returncode != 0:
            fail(f"{gcnloc} dataset folds {spec}: {out.stderr.strip()}")
        rows = list(csv.DictReader(out.stdout.splitlines()))
        if not rows or "file" not in rows[0]:
            fail(f"{gcnloc} dataset folds {spec}: no frames")
        self.files = {int(r["index"]): r["file"] for r in rows}
        self.place = {int(r["index"]): int(r["class"]) for r in rows if r["class"] != ""}
        self.images = {}
        for i, path in self.files.items():
            try:
                # At most OpenSeqSLAM's 64×32 thumbnail: enough to tell black and still.
                grey = Image.open(path).convert("L")
                if grey.width > 64:
                    grey = grey.resize((64, 32), Image.BILINEAR)
                self.images[i] = np.asarray(grey, dtype=np.float32)
            except OSError as e:
                fail(f"{path}: {e}")
        self.grey = {i: float(im.mean()) for i, im in self.images.items()}
        self.black = black
        # Stretches of standing still: a frame continues its predecessor's stretch when the
        # two differ by less than `still` grey levels on average.
        self.stretch, s, last = {}, 0, None
        for i in sorted(self.images):
            im = self.images[i]
            if last is None or im.shape != last.shape or float(np.abs(im - last).mean()) >= still:
                s += 1
            self.stretch[i], last = s, im
        self.members = collections.defaultdict(list)
        for i, c in self.place.items():
            self.members[c].append(i)

    def place_black(self, c):
        greys = [self.grey[i] for i in self.members.get(c, [])]
        return bool(greys) and float(np.median(greys)) < self.black

    def same_view(self, a, b):
        stretches = {self.stretch[i] for i in self.members.get(a, [])}
        return any(self.stretch[i] in stretches for i in self.members.get(b, []))


def kind(row, map_, query):
    first = int(row["first_frame"])
    if first in query.grey and query.grey[first] < query.black:
        return KINDS[0]
    if row["truth"] == "":
        return KINDS[4]
    truth = int(row["truth"])
    if map_.place_black(truth):
        return KINDS[1]
    if row["answer"] != "":
        answer = int(row["answer"])
        if map_.same_view(truth, answer):
            return KINDS[2]
        if abs(answer - truth) == 1:
            return KINDS[3]
    return KINDS[5]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("answers", help="the CSV of `gcnloc eval --answers`")
    ap.add_argument("--gcnloc", default=default_gcnloc(), help="the gcnloc binary")
    ap.add_argument("--method", action="append", help="only this method (repeatable)")
    ap.add_argument("--black", type=float, default=15.0, help="mean grey level below which a frame is black")
    ap.add_argument("--still", type=float, default=1.0, help="mean grey difference below which the vehicle stood still")
    a = ap.parse_args()
    try:
        with open(a.answers, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        fail(f"{a.answers}: {e}")
    need = {"map", "query", "method", "teacher", "sequence", "first_frame", "fold", "truth", "answer", "right"}
    if not rows or not need <= set(rows[0]):
        fail(f"{a.answers}: not a `gcnloc eval --answers` file (it needs the columns {sorted(need)})")
    datasets = {}

    def dataset(spec):
        if spec not in datasets:
            datasets[spec] = Dataset(a.gcnloc, spec, a.black, a.still)
        return datasets[spec]

    groups = collections.OrderedDict()
    for r in rows:
        if a.method and r["method"] not in a.method:
            continue
        groups.setdefault((r["map"], r["query"], r["method"], r["teacher"]), []).append(r)
    if not groups:
        fail(f"{a.answers}: no answers of {a.method}")
    for (map_spec, query_spec, method, teacher), answers in groups.items():
        map_, query = dataset(map_spec), dataset(query_spec)
        if len(map_.members) != len(query.members):
            fail(
                f"{map_spec} has {len(map_.members)} places and {query_spec} {len(query.members)}: "
                "the eval renumbered the places it scores, which this script does not follow"
            )
        for r in answers:
            first = int(r["first_frame"])
            if r["truth"] != "" and query.place.get(first) != int(r["truth"]):
                fail(
                    f"{a.answers}: sequence {r['sequence']} ({method}, {map_spec} → {query_spec}): "
                    f"its truth is place {r['truth']}, its first frame {first} is in the query's "
                    f"place {query.place.get(first)}: this eval renumbered the places (the query "
                    "does not visit every place of the map), which this script does not follow"
                )
        wrong = [r for r in answers if r["right"] != "1"]
        folds = sorted({r["fold"] for r in answers if r["fold"] != ""}, key=int)
        print(f"{method} ({teacher}), map {map_spec} → query {query_spec}: "
              f"{len(answers) - len(wrong)} of {len(answers)} right, {len(wrong)} wrong")
        counts = collections.Counter(kind(r, map_, query) for r in wrong)
        by_fold = {
            k: collections.Counter(kind(r, map_, query) for r in wrong if r["fold"] == k) for k in folds
        }
        header = f"  {'kind':<42} {'all':>5}" + "".join(f" {'fold ' + str(int(k) + 1):>7}" for k in folds)
        print(header)
        for k in KINDS:
            if counts[k]:
                print(f"  {k:<42} {counts[k]:>5}" + "".join(f" {by_fold[f][k]:>7}" for f in folds))
        if folds:
            n = [sum(r["fold"] == f for r in answers) for f in folds]
            right = [sum(r["fold"] == f and r["right"] == "1" for r in answers) for f in folds]
            print(f"  {'right, of the fold':<42} {'':>5}" + "".join(f" {f'{r}/{m}':>7}" for r, m in zip(right, n)))


if __name__ == "__main__":
    main()
