"""A Cyclone DDS subscriber (the `cyclonedds` package) of `sensor_msgs/msg/Image` on a ROS 2
topic, on this host as Jazzy's LOCALHOST discovery range configures Cyclone DDS: takes
images until N came or none came for --quiet seconds, and writes JSON — each image's stamp,
size, encoding, frame_id and which of --frames' PNGs (decoded by Pillow) its pixels are.

    ros2_listen_images.py TOPIC N --frames DIR --domain D --ready R --out images.json
"""

import argparse
import hashlib
import json
import time
from pathlib import Path

from ros2_peer import Dds, ros_idl_types


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("topic")
    ap.add_argument("n", type=int)
    ap.add_argument("--frames", type=Path, required=True)
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--quiet", type=float, default=20.0)
    ap.add_argument("--ready", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()

    import numpy as np
    from PIL import Image as PilImage
    digest = lambda b: hashlib.sha256(b).hexdigest()
    files = {digest(np.asarray(PilImage.open(f).convert("RGB"), dtype=np.uint8).tobytes()): f.name
             for f in sorted(a.frames.glob("*.png"))}
    Dds.configure_localhost()
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    t = ros_idl_types()
    dp = DomainParticipant(a.domain)
    sensor = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile,
                 Policy.History.KeepLast(100))
    reader = DataReader(dp, Topic(dp, "rt/" + a.topic.strip("/"), t["Image"]), qos=sensor)
    a.ready.write_text("up\n")
    images, last = [], time.monotonic()
    while len(images) < a.n and time.monotonic() - last < a.quiet:
        got = reader.take(N=100)
        for m in got:
            images.append({"stamp": m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                           "frame_id": m.header.frame_id, "width": m.width,
                           "height": m.height, "encoding": m.encoding, "step": m.step,
                           "file": files.get(digest(bytes(m.data)))})
        if got:
            last = time.monotonic()
        else:
            time.sleep(0.01)
    a.out.write_text(json.dumps({"images": images}))


if __name__ == "__main__":
    main()
