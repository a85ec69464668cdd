"""A ROS 2 robot's graph over rmw_zenoh, written with zenoh-ros2-sdk (an implementation of
rmw_zenoh's wire format independent of gcnloc) and a Zenoh router opened by eclipse-zenoh, as
`ros2 run rmw_zenoh_cpp rmw_zenohd` would: publishes a folder's PNG frames as
`sensor_msgs/msg/Image` (rgb8) on a camera topic once gcnloc's subscription is seen in the
graph, and collects what gcnloc publishes (`/gcnloc/pose`, `/gcnloc/fix`, `/diagnostics`).

    ros2_zenoh_peer.py PORT FRAMES_DIR --topic camera/image_raw --rate 10 --ready R --out peer.json

Writes the file R once the router listens; writes JSON: the frames sent
(index → stamp), and every pose, fix and diagnostics received, with the graph's endpoints
seen (liveliness tokens). Message definitions and type hashes come from rosbags' Jazzy type
store: nothing is downloaded.
"""

import argparse
import json
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh
from PIL import Image
from rosbags.typesys import Stores, get_typestore
from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber

STORE = get_typestore(Stores.ROS2_JAZZY)


def definition(name):
    text, _ = STORE.generate_msgdef(name, ros_version=2)
    return {"msg_definition": text, "type_hash": STORE.hash_rihs01(name)}


def stamp_ns(header):
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def open_router(port):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def tokens(session):
    return [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/**", timeout=2.0)
            if r.ok is not None]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("port", type=int)
    ap.add_argument("frames", type=Path)
    ap.add_argument("--topic", default="camera/image_raw")
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--wait", type=float, default=120.0)
    ap.add_argument("--ready", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()

    router = open_router(a.port)
    a.ready.write_text(f"tcp/127.0.0.1:{a.port}\n")
    conn = {"router_ip": "127.0.0.1", "router_port": a.port}

    lock = threading.Lock()
    got = {"poses": [], "fixes": [], "diagnostics": []}

    def on_pose(m):
        p, c = m.pose.pose, m.pose.covariance
        with lock:
            got["poses"].append({"stamp": stamp_ns(m.header), "frame_id": m.header.frame_id,
                                 "x": p.position.x, "y": p.position.y, "z": p.position.z,
                                 "qz": p.orientation.z, "qw": p.orientation.w,
                                 "covariance": [float(v) for v in c]})

    def on_fix(m):
        with lock:
            got["fixes"].append({"stamp": stamp_ns(m.header), "latitude": m.latitude,
                                 "longitude": m.longitude})

    def on_diag(m):
        with lock:
            for s in m.status:
                got["diagnostics"].append({
                    "stamp": stamp_ns(m.header), "name": s.name, "level": int(s.level),
                    "values": {kv.key: kv.value for kv in s.values}})

    subs = [
        ROS2Subscriber(topic="/gcnloc/pose", msg_type=t, callback=cb, node_name="robot_listener",
                       **definition(t), **conn)
        for t, cb in [("geometry_msgs/msg/PoseWithCovarianceStamped", on_pose)]
    ]
    subs.append(ROS2Subscriber(topic="/gcnloc/fix", msg_type="sensor_msgs/msg/NavSatFix",
                               callback=on_fix, node_name="robot_listener",
                               **definition("sensor_msgs/msg/NavSatFix"), **conn))
    subs.append(ROS2Subscriber(topic="/diagnostics", msg_type="diagnostic_msgs/msg/DiagnosticArray",
                               callback=on_diag, node_name="robot_listener",
                               **definition("diagnostic_msgs/msg/DiagnosticArray"), **conn))

    # gcnloc's subscription to the camera, as `ros2 topic info` would find it.
    camera = a.topic.strip("/").replace("/", "%")
    deadline = time.monotonic() + a.wait
    seen = []
    while time.monotonic() < deadline:
        seen = tokens(router)
        if any("/MS/" in t and f"%{camera}/" in t for t in seen):
            break
        time.sleep(0.2)
    else:
        sys.exit(f"no subscription to {a.topic} in the graph after {a.wait} s: {seen}")

    image = "sensor_msgs/msg/Image"
    pub = ROS2Publisher(topic=a.topic, msg_type=image, node_name="camera_driver",
                        **definition(image), **conn)
    types = pub.session_mgr.store.types
    Header, Time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    files = sorted(a.frames.glob("*.png"))
    sent = []
    for i, f in enumerate(files):
        rgb = np.asarray(Image.open(f).convert("RGB"), dtype=np.uint8)
        ns = time.time_ns()  # as a camera driver stamps its images
        h, w, _ = rgb.shape
        pub.publish(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9),
                                  frame_id="camera"),
                    height=h, width=w, encoding="rgb8", is_bigendian=0, step=w * 3,
                    data=rgb.reshape(-1))
        sent.append({"index": i, "file": f.name, "stamp": ns})
        time.sleep(1.0 / a.rate)

    # Until the last frame's pose is back, or nothing came for 15 s.
    last, count = time.monotonic(), -1
    while time.monotonic() - last < 15.0:
        with lock:
            n = len(got["diagnostics"])
            ids = {d["values"].get("last_frame_id") for d in got["diagnostics"]}
        if str(len(sent) - 1) in ids:
            break
        if n != count:
            last, count = time.monotonic(), n
        time.sleep(0.2)
    time.sleep(0.5)
    with lock:
        out = dict(got, sent=sent, graph=tokens(router))
    a.out.write_text(json.dumps(out))
    for s in subs:
        s.close()
    pub.close()
    router.close()


if __name__ == "__main__":
    main()
