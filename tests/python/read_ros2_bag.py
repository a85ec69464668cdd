"""Reads a ROS 2 bag folder that gcnloc wrote (`--format ros2`) with two implementations
independent of gcnloc, and prints what they read as JSON:

- `rosbags` (its rosbag2 reader, from metadata.yaml, and its own Jazzy type store to decode
  the CDR): each topic's type, type hash and QoS as the metadata says them, the type hash and
  message definition rosbags' type store gives for that type, the message counts of the
  metadata; the images (whether each one's pixels equal the PNG of FRAMES' poses.csv row of
  its index, and its header), the poses (position, heading, covariance), the fixes and the
  diagnostics (every key and value);
- `mcap-ros2-support` (Foxglove's ROS 2 decoder, built from the schemas the MCAP file holds):
  the messages per topic and the poses' positions, which must be what rosbags read.

usage: read_ros2_bag.py BAG FRAMES_FOLDER
"""

import collections
import csv
import json
import math
import pathlib
import sys

import numpy as np
from mcap_ros2.reader import read_ros2_messages
from PIL import Image
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

bag, frames = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
with open(frames / "poses.csv") as f:
    names = [row["name"] for row in csv.DictReader(f)]
store = get_typestore(Stores.ROS2_JAZZY)


def yaw(q):
    return 2 * math.atan2(q.z, q.w)


def stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


topics, images, poses, fixes, diagnostics = {}, [], [], [], []
with Reader(bag) as reader:
    for c in reader.connections:
        msgdef, _ = store.generate_msgdef(c.msgtype, ros_version=2)
        topics[c.topic] = {
            "type": c.msgtype,
            "hash": c.digest,
            "store_hash": store.hash_rihs01(c.msgtype),
            "definition_is_the_stores": c.msgdef.data == msgdef,
            "reliability": [q.reliability.name.lower() for q in c.ext.offered_qos_profiles],
            "count": c.msgcount,
        }
    for c, log_time, raw in reader.messages():
        m = store.deserialize_cdr(raw, c.msgtype)
        if c.msgtype == "sensor_msgs/msg/Image":
            i = len([x for x in images if x["topic"] == c.topic])
            same = None
            if c.topic == "/gcnloc/frame/rgb" and i < len(names):
                png = np.asarray(Image.open(frames / names[i]).convert("RGB"))
                pixels = np.frombuffer(m.data, np.uint8)
                same = (m.height, m.width) == png.shape[:2] and bytes(pixels) == png.tobytes()
            images.append({"topic": c.topic, "encoding": m.encoding, "width": m.width,
                           "height": m.height, "step": m.step, "frame_id": m.header.frame_id,
                           "stamp": stamp(m.header), "log_time": log_time, "pixels_equal": same})
        elif c.msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped":
            p = m.pose.pose
            poses.append({"x": p.position.x, "y": p.position.y, "z": p.position.z,
                          "heading": yaw(p.orientation), "frame_id": m.header.frame_id,
                          "stamp": stamp(m.header), "covariance": list(m.pose.covariance)})
        elif c.msgtype == "sensor_msgs/msg/NavSatFix":
            fixes.append({"latitude": m.latitude, "longitude": m.longitude,
                          "status": m.status.status, "stamp": stamp(m.header),
                          "covariance": list(m.position_covariance),
                          "covariance_type": m.position_covariance_type})
        elif c.msgtype == "diagnostic_msgs/msg/DiagnosticArray":
            for s in m.status:
                diagnostics.append({"level": s.level, "name": s.name, "message": s.message,
                                    "stamp": stamp(m.header),
                                    "values": {kv.key: kv.value for kv in s.values}})

foxglove = collections.Counter()
foxglove_poses = []
for mcap_file in sorted(bag.glob("*.mcap")):
    for msg in read_ros2_messages(str(mcap_file)):
        foxglove[msg.channel.topic] += 1
        if msg.schema.name == "geometry_msgs/msg/PoseWithCovarianceStamped":
            p = msg.ros_msg.pose.pose.position
            foxglove_poses.append([p.x, p.y])

print(json.dumps({
    "topics": topics,
    "images": images,
    "poses": poses,
    "fixes": fixes,
    "diagnostics": diagnostics,
    "foxglove_counts": foxglove,
    "foxglove_poses": foxglove_poses,
}))
