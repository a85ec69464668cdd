"""An outside teacher in Python: grey 32 × 16 thumbnails, ranked against the map's frames.

Run by `gcnloc run` as a pipeline entry with `command` (docs/clients.md):

    [[service]]
    name = "py-teacher"
    command = ["../.venv/bin/python", "../clients/python/examples/thumbnail_teacher.py",
               "--map", "../maps/summer.gcnloc"]
    inputs = ["frame/rgb"]
    outputs = ["rank/rgb"]

It learns the map from `gcnloc map info --json` (every map frame's file and class, the class
count and the map id), describes each map frame, then publishes for every RGB frame of its
share (frame id mod N) the reciprocal ranks of the place classes by their nearest map frame
on `rank/rgb` (feature 4, `producer_id` = the map id), with the frame's id, stamp and class:
what gcnloc-graph and gcnloc-gcn take from gcnloc's own teacher.

With `--map-vectors OUT` it writes instead, and exits, its vectors of the map's own frames
(each frame ranked with itself left out of the map), the file `gcnloc train --paper
--map-vectors OUT` trains a student for this teacher on.
"""

import ctypes
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
from PIL import Image

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import gcnloc_client as gc  # noqa: E402

SIZE = (32, 16)


def option(rest, name, default=None):
    if name in rest:
        return rest[rest.index(name) + 1]
    if default is None:
        sys.exit(f"thumbnail_teacher.py: {name} is required")
    return default


def thumbnail(grey):
    """A grey image (2-D uint8 array) as its L2-normalised 32 × 16 thumbnail."""
    small = np.asarray(Image.fromarray(grey).resize(SIZE, Image.BOX), dtype=np.float32)
    v = small.ravel() - small.mean()
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def reciprocal_ranks(distances):
    """1 / (rank + 1) per class, nearest first, ties by class id (as gcnloc's ranking)."""
    order = np.argsort(distances, kind="stable")
    ranks = np.empty(len(distances), dtype=np.float32)
    ranks[order] = np.arange(len(distances), dtype=np.float32)
    return 1.0 / (ranks + 1.0)


def class_vector(map_desc, frame_class, classes, query, leave_out=None):
    """The reciprocal ranks of the classes by their nearest map frame to `query`."""
    d = np.linalg.norm(map_desc - query, axis=1).astype(np.float32)
    if leave_out is not None:
        d[leave_out] = np.inf
    per_class = np.full(classes, np.inf, dtype=np.float32)
    np.minimum.at(per_class, frame_class, d)
    return reciprocal_ranks(per_class)


def main():
    args = gc.Args(sys.argv[1:])
    bundle = option(args.rest, "--map")
    gcnloc = option(args.rest, "--gcnloc", "gcnloc")
    name = option(args.rest, "--name", "py-teacher")
    try:
        out = subprocess.run([gcnloc, "map", "info", bundle, "--json"],
                             check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError) as e:
        err = getattr(e, "stderr", b"") or b""
        print(f"thumbnail_teacher.py: {bundle}: {e} {err.decode().strip()}", file=sys.stderr)
        sys.exit(gc.EXIT_BAD_INPUT)
    info = json.loads(out.stdout)
    classes, map_id = info["classes"], int(info["map_id"], 16)
    frame_class = np.array([f["class"] for f in info["frames"]])
    map_desc = np.stack([thumbnail(np.asarray(Image.open(f["path"]).convert("L")))
                         for f in info["frames"]])
    print(f"thumbnail_teacher.py: map {info['map_id']}, {len(map_desc)} frames, "
          f"{classes} classes", file=sys.stderr)
    if "--map-vectors" in args.rest:
        out_path = option(args.rest, "--map-vectors")
        vectors = [class_vector(map_desc, frame_class, classes, q, leave_out=j).tolist()
                   for j, q in enumerate(map_desc)]
        with open(out_path, "w") as f:
            json.dump({"map_id": info["map_id"], "feature": "rr",
                       "attributes": {"rgb": vectors}}, f)
        print(f"thumbnail_teacher.py: wrote {out_path}", file=sys.stderr)
        return

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    pipe = gc.Pipeline(args.namespace, name, args.instance, gc.protocol(gcnloc))
    frames = pipe.subscribe("frame/rgb")
    ranks = pipe.publish("rank/rgb", 4 * classes)
    pipe.report(gc.READY)
    last_report, last_id = time.monotonic(), 0xFFFFFFFFFFFFFFFF
    while not stop:
        got = frames.receive(0.1)
        if got is not None:
            h, pixels = got
            if args.takes(h.frame_id):
                if h.pixel_format != gc.RGB8 or len(pixels) != h.width * h.height * 3:
                    print(f"thumbnail_teacher.py: skipping frame {h.frame_id}: not RGB8 of "
                          f"its size", file=sys.stderr)
                    pipe.counts["skipped"] += 1
                else:
                    rgb = np.frombuffer(pixels, dtype=np.uint8).reshape(h.height, h.width, 3)
                    grey = np.asarray(Image.fromarray(rgb).convert("L"))
                    v = class_vector(map_desc, frame_class, classes,
                                     thumbnail(grey)).astype("<f4")
                    out_h = gc.FrameHeader.from_buffer_copy(h)
                    out_h.width, out_h.height = classes, 1
                    out_h.pixel_format, out_h.attribute = gc.F32, gc.ATTRIBUTES["rgb"]
                    out_h.producer_id, out_h.feature = map_id, gc.RECIPROCAL_RANK
                    out_h.id_stride = args.instances
                    ranks.send(out_h, v.tobytes())
                    pipe.counts["processed"] += 1
                    last_id = h.frame_id
        if time.monotonic() - last_report >= 1.0:
            pipe.report(gc.READY, last_id)
            last_report = time.monotonic()
    pipe.report(gc.STOPPING, last_id)


if __name__ == "__main__":
    main()
