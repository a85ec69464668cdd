"""An outside teacher from a descriptor function: `Teacher(bundle, describe).run()`.

It learns the map from `gcnloc map info --json` (classes, map id, frames, and what the map's
student reads), has `gcnloc map images` write the map's frames and attribute images as the
live pipeline makes them, describes every one with `describe(image, attribute)` (any 1-D
vector; nearest by Euclidean distance), and then, for every frame of its share of each
attribute topic `frame/<attribute>`, publishes what gcnloc's own teacher would:

- `rank/<attribute>`: the reciprocal ranks of the place classes by their nearest map image
  (feature 4, the paper's student reads these);
- `images/<attribute>`: the K nearest map images' positions, nearest first (feature 5), when
  the map's student reads image lists (the default student, K = its `images_per_node`).

`outputs()` names the topics, for the pipeline file's `outputs`; `inputs()` the frame topics
it reads."""

import json
import os
import signal
import subprocess
import sys

import numpy as np

from . import decode
from .pipeline import Args, Pipeline
from .protocol import (
    ATTRIBUTES, EXIT_BAD_INPUT, F32, NEAREST_IMAGES, READY, RECIPROCAL_RANK, FrameHeader,
    protocol,
)


class TeacherError(Exception):
    """A map the teacher cannot serve (the message names the file and what is wrong)."""


def _run(cmd):
    try:
        out = subprocess.run(cmd, check=True, capture_output=True)
    except FileNotFoundError:
        raise TeacherError(f"{cmd[0]!r} not found: give the gcnloc binary's path") from None
    except subprocess.CalledProcessError as e:
        raise TeacherError(f"{' '.join(map(str, cmd))}: {e.stderr.decode().strip()}") from None
    return json.loads(out.stdout)


def map_info(bundle, gcnloc="gcnloc"):
    """What `gcnloc map info BUNDLE --json` prints."""
    return _run([gcnloc, "map", "info", str(bundle), "--json"])


def student_reads(info):
    """(attributes, images per node) the map's student reads: its graph's attributes and K
    when its nodes are image lists (0 when they are class vectors); without a student, every
    attribute of the bundle and 0."""
    student = info.get("student")
    if not student:
        return [a["attribute"] for a in info["attributes"]], 0
    graph = student["graph"]
    k = student["images_per_node"] if graph.get("feature") == "NearestImages" else 0
    return list(graph["attributes"]), k


def reciprocal_ranks(distances):
    """1 / (rank + 1) per class, nearest first; equal distances by class id, the lower first;
    NaN last (as gcnloc's ranking, docs/protocol.md)."""
    order = np.argsort(distances, kind="stable")
    ranks = np.empty(len(distances), dtype=np.float32)
    ranks[order] = np.arange(len(distances), dtype=np.float32)
    return 1.0 / (ranks + 1.0)


def _read_png(path):
    from PIL import Image
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB" if im.mode not in ("L", "I;16") else "L"))


class Teacher:
    """An outside teacher of map `bundle` with `describe(image, attribute) -> vector`.

    `image` is what the pipeline publishes on `frame/<attribute>`: an (H, W, 3) uint8 array
    for rgb and segment (Cityscapes colours), (H, W) for canny and depth. `attributes`
    defaults to what the map's student reads. `images_dir` keeps the map's images between
    runs (default: a folder beside the bundle, `<bundle>.images/`)."""

    def __init__(self, bundle, describe, gcnloc="gcnloc", attributes=None, images=None,
                 images_dir=None, log=sys.stderr):
        self.bundle, self.describe, self.gcnloc, self.log = str(bundle), describe, gcnloc, log
        self.info = map_info(bundle, gcnloc)
        reads, k = student_reads(self.info)
        self.attributes = list(attributes or reads)
        self.k = k if images is None else images
        self.classes = self.info["classes"]
        self.map_id = int(self.info["map_id"], 16)
        self.frame_class = np.array([f["class"] for f in self.info["frames"]], dtype=np.int64)
        unknown = [a for a in self.attributes if a not in ATTRIBUTES]
        if unknown:
            raise TeacherError(f"unknown attributes {unknown} (rgb, canny, depth, segment)")
        self.images_dir = images_dir or f"{self.bundle}.images"
        self.map = {a: self._describe_map(a, paths) for a, paths in self._map_images().items()}

    def inputs(self):
        return [f"frame/{a}" for a in self.attributes]

    def outputs(self):
        out = [f"rank/{a}" for a in self.attributes]
        if self.k:
            out += [f"images/{a}" for a in self.attributes]
        return out

    def _say(self, text):
        if self.log is not None:
            print(f"gcnloc_client.Teacher: {text}", file=self.log, flush=True)

    def _map_images(self):
        """The map's images of each attribute, written once by `gcnloc map images`."""
        n = len(self.info["frames"])
        marker = os.path.join(self.images_dir, f"{self.info['map_id']}.json")
        if os.path.exists(marker):
            with open(marker) as f:
                written = json.load(f)["attributes"]
            if all(a in written and len(written[a]) == n for a in self.attributes):
                return {a: written[a] for a in self.attributes}
        self._say(f"writing the map's {','.join(self.attributes)} images into {self.images_dir}")
        written = _run([self.gcnloc, "map", "images", self.bundle, "--out", self.images_dir,
                        "--attributes", ",".join(self.attributes)])
        with open(marker, "w") as f:
            json.dump(written, f)
        return {a: written["attributes"][a] for a in self.attributes}

    def _describe_map(self, attribute, paths):
        vectors = [np.asarray(self.describe(_read_png(p), attribute), dtype=np.float32).ravel()
                   for p in paths]
        if len({len(v) for v in vectors}) != 1:
            raise TeacherError(f"describe() gave {attribute} vectors of different lengths")
        self._say(f"described {len(vectors)} map {attribute} images ({len(vectors[0])} values)")
        return np.stack(vectors)

    def distances(self, attribute, image, leave_out=None):
        """The distance from `image`'s descriptor to every map image of `attribute`."""
        q = np.asarray(self.describe(image, attribute), dtype=np.float32).ravel()
        d = np.linalg.norm(self.map[attribute] - q, axis=1).astype(np.float32)
        if leave_out is not None:
            d[leave_out] = np.inf
        return d

    def class_vector(self, d):
        """The reciprocal ranks of the classes by their nearest map image."""
        per_class = np.full(self.classes, np.inf, dtype=np.float32)
        np.minimum.at(per_class, self.frame_class, d)
        return reciprocal_ranks(per_class)

    def nearest_images(self, d):
        """The K nearest map images' positions, nearest first, −1 padding (f32)."""
        out = np.full(self.k, -1.0, dtype=np.float32)
        order = np.argsort(d, kind="stable")[: self.k]
        out[: len(order)] = order
        return out

    def write_map_vectors(self, path):
        """The file `gcnloc train --paper --map-vectors` trains the paper's student on: each
        map image's class vector, ranked with itself left out of the map."""
        vectors = {}
        for a in self.attributes:
            m = self.map[a]
            vectors[a] = []
            for j in range(len(m)):
                d = np.linalg.norm(m - m[j], axis=1).astype(np.float32)
                d[j] = np.inf
                vectors[a].append(self.class_vector(d).tolist())
        with open(path, "w") as f:
            json.dump({"map_id": self.info["map_id"], "feature": "rr", "attributes": vectors}, f)

    def _header(self, h, attribute, width, feature, instances):
        out = FrameHeader.from_buffer_copy(h)
        out.width, out.height, out.pixel_format = width, 1, F32
        out.attribute, out.producer_id, out.feature = ATTRIBUTES[attribute], self.map_id, feature
        out.id_stride = instances
        return out

    def run(self, argv=None, name="py-teacher", protocol_json=None):
        """Serves the pipeline of the launcher's `--namespace/--instance/--instances` (from
        `argv`, default `sys.argv[1:]`) until SIGTERM or SIGINT."""
        args = Args(sys.argv[1:] if argv is None else argv)
        stop = []
        signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
        signal.signal(signal.SIGINT, lambda *_: stop.append(1))
        p = protocol_json or protocol(self.gcnloc)
        with Pipeline(args.namespace, name, args.instance, p) as pipe:
            inputs = {a: pipe.subscribe(f"frame/{a}") for a in self.attributes}
            ranks = {a: pipe.publish(f"rank/{a}", 4 * self.classes) for a in self.attributes}
            images = ({a: pipe.publish(f"images/{a}", 4 * self.k) for a in self.attributes}
                      if self.k else {})
            pipe.report(READY)
            self._say(f"serving {', '.join(self.outputs())} for map {self.info['map_id']}")
            while not stop:
                idle = True
                for a, frames in inputs.items():
                    got = frames.take(0.0)
                    if got is None:
                        continue
                    idle = False
                    with got:
                        h = got.header
                        if not args.takes(h.frame_id):
                            continue
                        try:
                            image = decode.frame(h, got.payload)
                            d = self.distances(a, image)
                        except (decode.PayloadError, ValueError) as e:
                            self._say(f"skipping {a} frame {h.frame_id}: {e}")
                            pipe.counts["skipped"] += 1
                            continue
                        ranks[a].send(self._header(h, a, self.classes, RECIPROCAL_RANK,
                                                   args.instances), self.class_vector(d))
                        if self.k:
                            images[a].send(self._header(h, a, self.k, NEAREST_IMAGES,
                                                        args.instances), self.nearest_images(d))
                        pipe.counts["processed"] += 1
                        pipe.last_frame_id = h.frame_id
                if idle:
                    # Nothing waiting: sleep on the first topic's wake-up event a little (the
                    # other topics' frames follow the RGB frame they are made from).
                    next(iter(inputs.values())).wait(0.005)
                pipe.tick()
        return 0


def main_exit(e):
    """Prints a TeacherError and exits with the bad-input code (not restarted)."""
    print(f"gcnloc_client.Teacher: {e}", file=sys.stderr)
    sys.exit(EXIT_BAD_INPUT)
