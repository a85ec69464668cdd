"""An outside teacher in Python: grey 32 × 16 thumbnails, nearest by Euclidean distance.

gcnloc_client.Teacher does the rest: it reads the map (gcnloc map info), describes the map's
images of every attribute its student reads (gcnloc map images), and publishes for each
frame what that student needs: rank/<attribute>, and images/<attribute> for the default
student. Run by gcnloc run as a pipeline entry (docs/clients.md). With --map-vectors OUT it
writes instead the map vectors the paper's student trains on (gcnloc train --paper
--map-vectors OUT) and exits.
"""

import sys

import numpy as np
from PIL import Image

import gcnloc_client as gc


def thumbnail(image, attribute):
    """An image (H x W x 3 or H x W, uint8) as its zero-mean, unit-length grey thumbnail."""
    grey = Image.fromarray(image).convert("L").resize((32, 16), Image.BOX)
    v = np.asarray(grey, dtype=np.float32).ravel()
    v -= v.mean()
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def main():
    args = gc.Args(sys.argv[1:])
    options = dict(zip(args.rest[::2], args.rest[1::2]))
    if "--map" not in options:
        sys.exit("thumbnail_teacher.py: --map BUNDLE is required")
    try:
        teacher = gc.Teacher(options["--map"], thumbnail,
                             gcnloc=options.get("--gcnloc", "gcnloc"))
    except gc.TeacherError as e:
        print(f"thumbnail_teacher.py: {e}", file=sys.stderr)
        sys.exit(gc.EXIT_BAD_INPUT)
    if "--map-vectors" in options:
        teacher.write_map_vectors(options["--map-vectors"])
        return
    teacher.run(sys.argv[1:], name=options.get("--name", "py-teacher"))


if __name__ == "__main__":
    main()
