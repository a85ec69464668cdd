#!/usr/bin/env python3
"""Trains the learned teacher for gcnloc's `onnx:` path: a small CNN that maps a 64x32 frame
to a descriptor (1,024 values: 32 channels on a 8x4 grid), trained with a contrastive loss on season pairs (two traversals of
the same route, frame-aligned: the same file name is the same place), exported to ONNX for
`gcnloc build-map --teacher onnx:<file>,size=64x32,l2` (docs/teachers.md, "The learned
teacher").

Run by hand, not in CI (PyTorch is large); its packages are pinned in
scripts/train-teacher-requirements.txt:

    python3 -m venv /tmp/torch-venv
    /tmp/torch-venv/bin/pip install -r scripts/train-teacher-requirements.txt
    /tmp/torch-venv/bin/python scripts/train_teacher.py \\
        --seasons ../shared/data/nordland/summer,../shared/data/nordland/winter \\
        --out models/nordland-cnn.onnx
    # one model per route fold, each without the frames of its fold (for `gcnloc eval
    # --folds 4 --teachers 'onnx:models/nordland-cnn-fold{fold}.onnx,size=64x32,l2'`):
    for k in 0 1 2 3; do /tmp/torch-venv/bin/python scripts/train_teacher.py \\
        --seasons ../shared/data/nordland/summer,../shared/data/nordland/winter \\
        --folds 4 --hold-out $k --out models/nordland-cnn-fold$k.onnx; done

With --hold-out K the frames of route fold K are left out of training, in every season:
which frames those are is asked of `gcnloc dataset folds` (the same cut as `gcnloc eval
--folds`), with each season as the map and as the query of every other. Beside the model it
writes <out>.json: what it was trained on and how, the loss per epoch, the SHA-256 of the
model file, the versions of the packages, and a reference: the descriptor of a bundled
frame (data/nordland/summer/images-01000.png) as the `onnx` package's reference evaluator
computes it from the exported file, which tests/teacher.rs compares with what gcnloc's
`onnx:` teacher (OpenCV's dnn) gives. `--reference-only` (re)writes only that.

Training: every step takes a batch of places; each place's frames of two different seasons
are two views, randomly shifted (up to 3 px), with random brightness, contrast and noise;
the loss is InfoNCE both ways (temperature 0.07) where the other places of the batch are
the negatives, except those within --neighbours frames along the route (nearly the same
view). Constant frames (the black run-in, tunnels: standard deviation below 2 grey levels,
or mean below 10) are left out of training: every such frame looks like every other.
"""

import argparse
import csv
import hashlib
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

try:
    import numpy as np
    from PIL import Image
    import torch
    import torch.nn as nn
    import torch.nn.functional as F
except ImportError as e:
    sys.exit(f"train_teacher: {e}: install its packages first, "
             "pip install -r scripts/train-teacher-requirements.txt (in a venv of its own)")

WIDTH, HEIGHT = 64, 32
DIM = 256


def parse_args():
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--seasons", default="",
                   help="comma-separated folders of frames in the Nordland layout (images-NNNNN.png; the same file name = the same place), at least two")
    p.add_argument("--out", required=True, type=Path, help="the ONNX model to write")
    p.add_argument("--folds", type=int, default=0, help="route folds (as gcnloc eval --folds)")
    p.add_argument("--hold-out", type=int, default=None, help="the fold left out of training")
    p.add_argument("--gcnloc", default=None,
                   help="the gcnloc binary that lists the folds (default: target/release/gcnloc, then gcnloc on PATH)")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--batch", type=int, default=128, help="places per step")
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--temperature", type=float, default=0.07)
    p.add_argument("--neighbours", type=int, default=10,
                   help="places within this many frames along the route are not negatives")
    p.add_argument("--weight-decay", type=float, default=1e-3)
    p.add_argument("--head", choices=["linear", "none"], default="none",
                   help="a linear layer to 256 values, or the 8x4x32 convolution features themselves")
    p.add_argument("--augment", choices=sorted(AUGMENT), default="standard",
                   help="how hard each view is changed: standard (shifts up to 3 px, contrast "
                        "0.6-1.4, brightness ±0.15, noise 0.02; the shipped models) or strong "
                        "(6 px, 0.4-1.6, ±0.3, 0.04)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    p.add_argument("--reference-only", action="store_true",
                   help="only (re)write the reference descriptor in <out>.json of an existing model")
    a = p.parse_args()
    if (a.folds > 0) != (a.hold_out is not None):
        p.error("--folds and --hold-out go together")
    if a.hold_out is not None and not 0 <= a.hold_out < a.folds:
        p.error(f"--hold-out {a.hold_out}: a fold from 0 to {a.folds - 1}")
    a.seasons = [Path(s) for s in a.seasons.split(",") if s]
    if len(a.seasons) < 2 and not a.reference_only:
        p.error("--seasons needs at least two folders")
    return a


def fail(message):
    print(f"train_teacher: {message}", file=sys.stderr)
    sys.exit(1)


def load_season(folder):
    """{file name: grey image as float32 HxW in 0..255} of the PNG/JPEG frames of `folder`."""
    if not folder.is_dir():
        fail(f"{folder}: not a folder")
    frames = {}
    for f in sorted(folder.iterdir()):
        if f.suffix.lower() not in (".png", ".jpg", ".jpeg"):
            continue
        try:
            im = Image.open(f).convert("L")
        except OSError as e:
            fail(f"{f}: {e}")
        if im.size != (WIDTH, HEIGHT):
            im = im.resize((WIDTH, HEIGHT), Image.BILINEAR)
        frames[f.name] = np.asarray(im, dtype=np.float32)
    if not frames:
        fail(f"{folder}: no PNG or JPEG frames")
    return frames


def gcnloc_binary(given):
    if given:
        return given
    local = Path(__file__).resolve().parent.parent / "target" / "release" / "gcnloc"
    return str(local) if local.exists() else "gcnloc"


def held_out_names(a):
    """The file names in fold `a.hold_out` of any season, as map or as query of another."""
    exe = gcnloc_binary(a.gcnloc)
    names = set()
    for m in a.seasons:
        for q in a.seasons:
            cmd = [exe, "dataset", "folds", f"nordland:{q}", "--folds", str(a.folds)]
            if q != m:
                cmd += ["--map", f"nordland:{m}"]
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                fail(f"{' '.join(cmd)}: exit {r.returncode}: {r.stderr.strip()}")
            for row in csv.DictReader(io.StringIO(r.stdout)):
                if int(row["fold"]) == a.hold_out:
                    names.add(Path(row["file"]).name)
    return names


class Net(nn.Module):
    """64x32 RGB (values 0..1, as the onnx: teacher feeds it) → a descriptor (L2-normalised
    by the teacher's `l2`): grey, the image to mean 0 and standard deviation 1, three
    conv-BN-ReLU-pool stages (32, 64, 128 channels) and one more convolution at 8x4, a 1x1
    convolution to 32 channels that keeps the 8x4 layout (1,024 values), and with
    `head="linear"` a linear layer to 256."""

    def __init__(self, head="linear"):
        super().__init__()

        def conv(i, o):
            return [nn.Conv2d(i, o, 3, padding=1, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True)]

        self.grey = nn.Conv2d(3, 1, 1, bias=False)
        with torch.no_grad():
            self.grey.weight.fill_(1.0 / 3.0)
        self.grey.weight.requires_grad_(False)
        self.norm = nn.InstanceNorm2d(1, eps=1e-3)
        self.features = nn.Sequential(
            *conv(1, 32), nn.MaxPool2d(2), *conv(32, 64), nn.MaxPool2d(2),
            *conv(64, 128), nn.MaxPool2d(2), *conv(128, 128),
            nn.Conv2d(128, 32, 1), nn.ReLU(inplace=True))
        flat = 32 * (HEIGHT // 8) * (WIDTH // 8)
        self.head = nn.Linear(flat, DIM) if head == "linear" else nn.Identity()

    def forward(self, x):
        x = self.norm(self.grey(x))
        x = self.features(x)
        return self.head(torch.flatten(x, 1))


# How hard `augment` changes a view: the largest shift (px), the contrast and brightness
# ranges, the noise's standard deviation. `standard` trained the shipped models.
AUGMENT = {
    "standard": {"shift": 3, "contrast": (0.6, 1.4), "bright": 0.15, "noise": 0.02},
    "strong": {"shift": 6, "contrast": (0.4, 1.6), "bright": 0.3, "noise": 0.04},
}


def augment(batch, rng, how=AUGMENT["standard"]):
    """Random shift (up to `shift` px, edges replicated), brightness, contrast and noise of a
    batch of grey images N x 32 x 64 (0..255) → N x 3 x 32 x 64 in 0..1."""
    n = batch.shape[0]
    m = how["shift"]
    x = torch.from_numpy(batch).unsqueeze(1) / 255.0
    x = F.pad(x, (m, m, m, m), mode="replicate")
    dx = rng.integers(0, 2 * m + 1, n)
    dy = rng.integers(0, 2 * m + 1, n)
    rows = torch.from_numpy(dy)[:, None] + torch.arange(HEIGHT)[None, :]  # N x H
    cols = torch.from_numpy(dx)[:, None] + torch.arange(WIDTH)[None, :]  # N x W
    x = x[torch.arange(n)[:, None, None], 0, rows[:, :, None], cols[:, None, :]].unsqueeze(1)
    contrast = torch.from_numpy(rng.uniform(*how["contrast"], (n, 1, 1, 1)).astype(np.float32))
    b = how["bright"]
    bright = torch.from_numpy(rng.uniform(-b, b, (n, 1, 1, 1)).astype(np.float32))
    noise = torch.from_numpy(rng.normal(0, how["noise"], x.shape).astype(np.float32))
    x = ((x - 0.5) * contrast + 0.5 + bright + noise).clamp(0, 1)
    return x.expand(-1, 3, -1, -1).contiguous()


def nearest_neighbour_report(net, seasons, names, held, tolerance):
    """How often a frame's nearest frame of another season (every frame of it, as a map) is
    within `tolerance` frames of its place, for the held-out frames and the trained-on ones
    (constant frames included): a look at the model, not gcnloc's scores."""
    with torch.no_grad():
        d = []
        for s in seasons:
            x = torch.from_numpy(np.stack([s[n] for n in names])).unsqueeze(1) / 255.0
            d.append(F.normalize(net(x.expand(-1, 3, -1, -1)), dim=1))
    idx = torch.arange(len(names))
    out_mask = torch.tensor([n in held for n in names])
    hits = []
    for i, q in enumerate(d):
        for j, m in enumerate(d):
            if i != j:
                nn_ = (q @ m.T).argmax(1)
                hits.append((nn_ - idx).abs() <= tolerance)
    hit = torch.stack(hits).float()
    report = {"trained_on": round(hit[:, ~out_mask].mean().item(), 3)}
    if out_mask.any():
        report["held_out"] = round(hit[:, out_mask].mean().item(), 3)
    return report


REFERENCE_FRAME = Path(__file__).resolve().parent.parent / "data/nordland/summer/images-01000.png"


def reference(model):
    """The descriptor of REFERENCE_FRAME (RGB / 255, as the onnx: teacher feeds it) by the
    `onnx` package's reference evaluator, an implementation of ONNX apart from OpenCV's."""
    from onnx.reference import ReferenceEvaluator
    x = np.asarray(Image.open(REFERENCE_FRAME).convert("RGB"), dtype=np.float32) / 255.0
    x = x.transpose(2, 0, 1)[None].copy()
    y = ReferenceEvaluator(str(model)).run(None, {"image": x})[0].reshape(-1)
    return {"frame": str(REFERENCE_FRAME.relative_to(REFERENCE_FRAME.parents[3])),
            "descriptor": [float(v) for v in y]}


def main():
    a = parse_args()
    if a.reference_only:
        meta = Path(str(a.out) + ".json")
        try:
            provenance = json.loads(meta.read_text())
        except (OSError, ValueError) as e:
            fail(f"{meta}: {e}")
        if provenance.get("sha256") != hashlib.sha256(a.out.read_bytes()).hexdigest():
            fail(f"{a.out}: its SHA-256 is not the one {meta} names")
        provenance["reference"] = reference(a.out)
        meta.write_text(json.dumps(provenance, indent=2) + "\n")
        print(f"train_teacher: wrote the reference into {meta}", file=sys.stderr)
        return
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    rng = np.random.default_rng(a.seed)
    seasons = [load_season(s) for s in a.seasons]
    names = sorted(set.intersection(*[set(s) for s in seasons]))
    if not names:
        fail("the seasons share no file names")
    held = held_out_names(a) if a.hold_out is not None else set()
    constant = {n for n in names if any(s[n].std() < 2 or s[n].mean() < 10 for s in seasons)}
    train = [n for n in names if n not in held and n not in constant]
    position = {n: i for i, n in enumerate(names)}
    print(f"train_teacher: {len(names)} places in {len(seasons)} seasons; {len(held)} held out "
          f"(fold {a.hold_out} of {a.folds}), {len(constant)} constant left out, {len(train)} to train on",
          file=sys.stderr)
    if len(train) < 2 * a.batch:
        fail(f"only {len(train)} places to train on (at least {2 * a.batch} for batches of {a.batch})")
    images = np.stack([np.stack([s[n] for s in seasons]) for n in train])  # P x S x H x W
    where = torch.tensor([position[n] for n in train])

    net = Net(a.head)
    steps_per_epoch = len(train) // a.batch
    opt = torch.optim.AdamW([p for p in net.parameters() if p.requires_grad], lr=a.lr, weight_decay=a.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=a.epochs * steps_per_epoch)
    losses = []
    t0 = time.time()
    for epoch in range(a.epochs):
        net.train()
        order = rng.permutation(len(train))
        total = 0.0
        for s in range(steps_per_epoch):
            idx = order[s * a.batch:(s + 1) * a.batch]
            pair = np.array([rng.choice(len(seasons), 2, replace=False) for _ in idx])
            v1 = augment(images[idx, pair[:, 0]], rng, AUGMENT[a.augment])
            v2 = augment(images[idx, pair[:, 1]], rng, AUGMENT[a.augment])
            z = F.normalize(net(torch.cat([v1, v2])), dim=1)
            z1, z2 = z[: len(idx)], z[len(idx):]
            logits = z1 @ z2.T / a.temperature
            p = where[idx]
            near = (p[:, None] - p[None, :]).abs() <= a.neighbours
            near.fill_diagonal_(False)
            logits = logits.masked_fill(near, float("-inf"))
            target = torch.arange(len(idx))
            loss = (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target)) / 2
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item()
        losses.append(total / steps_per_epoch)
        print(f"train_teacher: epoch {epoch + 1}/{a.epochs} loss {losses[-1]:.4f} "
              f"({time.time() - t0:.0f} s)", file=sys.stderr)

    net.eval()
    report = nearest_neighbour_report(net, seasons, names, held, a.neighbours)
    print(f"train_teacher: nearest map frame within {a.neighbours} frames, across seasons: "
          f"{report}", file=sys.stderr)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(1, 3, HEIGHT, WIDTH)
    torch.onnx.export(net, dummy, str(a.out), input_names=["image"], output_names=["descriptor"],
                      opset_version=11, do_constant_folding=True)
    sha = hashlib.sha256(a.out.read_bytes()).hexdigest()
    provenance = {
        "model": a.out.name,
        "sha256": sha,
        "bytes": a.out.stat().st_size,
        "teacher_spec": f"onnx:{a.out},size={WIDTH}x{HEIGHT},l2",
        "input": f"[1, 3, {HEIGHT}, {WIDTH}] RGB, values / 255",
        "output": f"[1, {DIM if a.head == 'linear' else 1024}] (L2-normalise: the spec's l2)",
        "seasons": [str(s) for s in a.seasons],
        "places": len(names),
        "trained_on": len(train),
        "held_out": {"folds": a.folds, "fold": a.hold_out, "places": len(held)},
        "constant_left_out": len(constant),
        "settings": {k: getattr(a, k) for k in ("epochs", "batch", "lr", "weight_decay", "temperature",
                                                 "neighbours", "head", "seed", "augment")},
        "loss_per_epoch": [round(x, 4) for x in losses],
        "train_seconds": round(time.time() - t0, 1),
        "nearest_neighbour": report,
        "versions": {"python": sys.version.split()[0], "torch": torch.__version__, "numpy": np.__version__},
        "script": "scripts/train_teacher.py",
        "reference": reference(a.out),
    }
    Path(str(a.out) + ".json").write_text(json.dumps(provenance, indent=2) + "\n")
    print(f"train_teacher: wrote {a.out} ({provenance['bytes']} bytes, sha256 {sha})", file=sys.stderr)


if __name__ == "__main__":
    main()
