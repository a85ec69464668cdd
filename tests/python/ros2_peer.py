"""A ROS 2 robot's graph, written with implementations independent of gcnloc: over rmw_zenoh
(`--rmw zenoh`) zenoh-ros2-sdk through a Zenoh router that eclipse-zenoh opens as
`ros2 run rmw_zenoh_cpp rmw_zenohd` would; over DDS (`--rmw dds`) a Cyclone DDS participant
(the `cyclonedds` package) with ROS 2's topic and type names and the types of the
sensor_msgs / geometry_msgs / diagnostic_msgs IDL, on this host (loopback, unicast discovery:
what ROS 2 Jazzy's LOCALHOST discovery range configures). Once gcnloc's subscription to the
camera topic is seen, publishes a folder's PNG frames as `sensor_msgs/msg/Image` (rgb8,
stamped now, as a camera driver does) and collects what gcnloc publishes (`/gcnloc/pose`,
`/gcnloc/fix`, `/diagnostics`).

    ros2_peer.py --rmw zenoh --port PORT FRAMES_DIR --topic camera/image_raw --rate 10 \
        --ready R --out peer.json

Writes the file R once it is up (the router listens, the participant exists); writes JSON:
the frames sent (index → stamp), and every pose, fix and diagnostics received, and over
rmw_zenoh the graph's liveliness tokens. Message definitions and type hashes come from
rosbags' Jazzy type store: nothing is downloaded.
"""

import argparse
import io
import json
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image as PilImage

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
POSE = "geometry_msgs/msg/PoseWithCovarianceStamped"
FIX = "sensor_msgs/msg/NavSatFix"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"


class Collected:
    """What gcnloc sent, by the callbacks of either middleware."""

    def __init__(self):
        self.lock = threading.Lock()
        self.poses, self.fixes, self.diagnostics = [], [], []

    @staticmethod
    def stamp_ns(header):
        return header.stamp.sec * 10**9 + header.stamp.nanosec

    def pose(self, m):
        p = m.pose.pose
        with self.lock:
            self.poses.append({"stamp": self.stamp_ns(m.header), "frame_id": m.header.frame_id,
                               "x": p.position.x, "y": p.position.y, "z": p.position.z,
                               "qz": p.orientation.z, "qw": p.orientation.w,
                               "covariance": [float(v) for v in m.pose.covariance]})

    def fix(self, m):
        with self.lock:
            self.fixes.append({"stamp": self.stamp_ns(m.header), "latitude": m.latitude,
                               "longitude": m.longitude})

    def diagnostic(self, m):
        with self.lock:
            for s in m.status:
                self.diagnostics.append({
                    "stamp": self.stamp_ns(m.header), "name": s.name, "level": int(s.level),
                    "values": {kv.key: kv.value for kv in s.values}})

    def last_frame_ids(self):
        with self.lock:
            return {d["values"].get("last_frame_id") for d in self.diagnostics}


class Zenoh:
    """rmw_zenoh: a router on loopback, zenoh-ros2-sdk's nodes through it."""

    def __init__(self, port, got):
        import zenoh
        from rosbags.typesys import Stores, get_typestore
        from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber

        self.store = get_typestore(Stores.ROS2_JAZZY)
        conf = zenoh.Config()
        conf.insert_json5("mode", '"router"')
        conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.router = zenoh.open(conf)
        self.conn = {"router_ip": "127.0.0.1", "router_port": port}
        self.Publisher = ROS2Publisher
        self.subs = [
            ROS2Subscriber(topic=topic, msg_type=t, callback=cb, node_name="robot_listener",
                           **self.definition(t), **self.conn)
            for topic, t, cb in [("/gcnloc/pose", POSE, got.pose), ("/gcnloc/fix", FIX, got.fix),
                                 ("/diagnostics", DIAGNOSTICS, got.diagnostic)]
        ]

    def definition(self, name):
        text, _ = self.store.generate_msgdef(name, ros_version=2)
        return {"msg_definition": text, "type_hash": self.store.hash_rihs01(name)}

    def graph(self):
        return [str(r.ok.key_expr)
                for r in self.router.liveliness().get("@ros2_lv/**", timeout=2.0)
                if r.ok is not None]

    def subscribed(self, topic):
        camera = topic.strip("/").replace("/", "%")
        return any("/MS/" in t and f"%{camera}/" in t for t in self.graph())

    def open_camera(self, topic, jpeg):
        t = COMPRESSED if jpeg else IMAGE
        self.pub = self.Publisher(topic=topic, msg_type=t, node_name="camera_driver",
                                  **self.definition(t), **self.conn)
        types = self.pub.session_mgr.store.types
        self.Header, self.Time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]

    def publish(self, rgb, ns, encoding="rgb8"):
        h, w, _ = rgb.shape
        self.pub.publish(header=self.Header(stamp=self.Time(sec=ns // 10**9, nanosec=ns % 10**9),
                                            frame_id="camera"),
                         height=h, width=w, encoding=encoding, is_bigendian=0, step=w * 3,
                         data=rgb.reshape(-1))

    def publish_jpeg(self, jpeg, ns):
        self.pub.publish(header=self.Header(stamp=self.Time(sec=ns // 10**9, nanosec=ns % 10**9),
                                            frame_id="camera"),
                         format="jpeg", data=np.frombuffer(jpeg, dtype=np.uint8))

    def publish_wrong_type(self, topic, n):
        """`n` std_msgs/msg/String on the camera topic (a misremapped node, say)."""
        t = "std_msgs/msg/String"
        pub = self.Publisher(topic=topic, msg_type=t, node_name="wrong_node",
                             **self.definition(t), **self.conn)
        time.sleep(0.5)
        for i in range(n):
            pub.publish(data=f"not an image {i}")
        pub.close()

    def close(self):
        for s in self.subs:
            s.close()
        self.pub.close()
        self.router.close()


class Dds:
    """DDS: a Cyclone DDS participant with ROS 2's names (`rt/<topic>`,
    `pkg::msg::dds_::Type_`) and QoS (sensor data best effort, the pose reliable)."""

    @staticmethod
    def configure_localhost():
        """Jazzy's LOCALHOST discovery range for Cyclone DDS: loopback, unicast discovery
        (before the library is loaded)."""
        os.environ["CYCLONEDDS_URI"] = (
            "<CycloneDDS><Domain><General><Interfaces><NetworkInterface address=\"127.0.0.1\"/>"
            "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
            "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>32"
            "</MaxAutoParticipantIndex><Peers><Peer address=\"127.0.0.1\"/></Peers>"
            "</Discovery></Domain></CycloneDDS>")

    def __init__(self, domain, got):
        self.configure_localhost()
        from cyclonedds.core import Listener, Policy, Qos
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration

        self.t = ros_idl_types()
        self.dp = DomainParticipant(domain)
        self.Topic, self.DataWriter, self.Policy, self.Qos = Topic, DataWriter, Policy, Qos
        reliable = Qos(Policy.Reliability.Reliable(duration(seconds=1)),
                       Policy.Durability.Volatile, Policy.History.KeepLast(10))
        self.readers = []
        for topic, t, cb in [("rt/gcnloc/pose", self.t["PoseWithCovarianceStamped"], got.pose),
                             ("rt/gcnloc/fix", self.t["NavSatFix"], got.fix),
                             ("rt/diagnostics", self.t["DiagnosticArray"], got.diagnostic)]:
            def on_data(reader, cb=cb):
                for m in reader.take(N=100):
                    cb(m)
            self.readers.append(DataReader(self.dp, Topic(self.dp, topic, t), qos=reliable,
                                           listener=Listener(on_data_available=on_data)))

    def open_camera(self, topic, jpeg):
        sensor = self.Qos(self.Policy.Reliability.BestEffort, self.Policy.Durability.Volatile,
                          self.Policy.History.KeepLast(5))
        t = self.t["CompressedImage" if jpeg else "Image"]
        self.writer = self.DataWriter(
            self.dp, self.Topic(self.dp, "rt/" + topic.strip("/"), t), qos=sensor)

    def publish(self, rgb, ns, encoding="rgb8"):
        h, w, _ = rgb.shape
        t = self.t
        self.writer.write(t["Image"](
            header=t["Header"](stamp=t["Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                               frame_id="camera"),
            height=h, width=w, encoding=encoding, is_bigendian=0, step=w * 3,
            data=rgb.tobytes()))

    def publish_jpeg(self, jpeg, ns):
        t = self.t
        self.writer.write(t["CompressedImage"](
            header=t["Header"](stamp=t["Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                               frame_id="camera"),
            format="jpeg", data=jpeg))

    def publish_wrong_type(self, topic, n):
        sys.exit("--wrong-type: DDS matches no reader of another type on the topic")

    def subscribed(self, topic):
        return len(self.writer.get_matched_subscriptions()) > 0

    def graph(self):
        return []

    def close(self):
        pass


def ros_idl_types():
    """The ROS 2 messages gcnloc reads and writes, as their IDL declares them
    (rosidl's `module sensor_msgs { module msg { struct Image {…}; }; };`), named as DDS
    sees them."""
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.types import array, float64, int8, int32, sequence, uint8, uint16, uint32

    @dataclass
    class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
        sec: int32
        nanosec: uint32

    @dataclass
    class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
        stamp: Time
        frame_id: str

    @dataclass
    class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
        header: Header
        height: uint32
        width: uint32
        encoding: str
        is_bigendian: uint8
        step: uint32
        data: sequence[uint8]

    @dataclass
    class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
        header: Header
        format: str
        data: sequence[uint8]

    @dataclass
    class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
        x: float64
        y: float64
        z: float64

    @dataclass
    class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
        x: float64
        y: float64
        z: float64
        w: float64

    @dataclass
    class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
        position: Point
        orientation: Quaternion

    @dataclass
    class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
        pose: Pose
        covariance: array[float64, 36]

    @dataclass
    class PoseWithCovarianceStamped(
            IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovarianceStamped_"):
        header: Header
        pose: PoseWithCovariance

    @dataclass
    class NavSatStatus(IdlStruct, typename="sensor_msgs::msg::dds_::NavSatStatus_"):
        status: int8
        service: uint16

    @dataclass
    class NavSatFix(IdlStruct, typename="sensor_msgs::msg::dds_::NavSatFix_"):
        header: Header
        status: NavSatStatus
        latitude: float64
        longitude: float64
        altitude: float64
        position_covariance: array[float64, 9]
        position_covariance_type: uint8

    @dataclass
    class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
        key: str
        value: str

    @dataclass
    class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
        level: uint8
        name: str
        message: str
        hardware_id: str
        values: sequence[KeyValue]

    @dataclass
    class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
        header: Header
        status: sequence[DiagnosticStatus]

    return dict(locals())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("frames", type=Path)
    ap.add_argument("--rmw", choices=["zenoh", "dds"], required=True)
    ap.add_argument("--port", type=int, help="rmw_zenoh: the router's port on 127.0.0.1")
    ap.add_argument("--domain", type=int, default=0, help="DDS: the ROS 2 domain")
    ap.add_argument("--topic", default="camera/image_raw")
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--wait", type=float, default=120.0)
    ap.add_argument("--jpeg", action="store_true",
                    help="the frames as CompressedImage, JPEG (Pillow, quality 95)")
    ap.add_argument("--bad-encoding", type=int, default=0,
                    help="first send this many Images of an encoding gcnloc does not read")
    ap.add_argument("--wrong-type", type=int, default=0,
                    help="rmw_zenoh: first send this many std_msgs/msg/String on the topic")
    ap.add_argument("--ready", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()

    got = Collected()
    rmw = Zenoh(a.port, got) if a.rmw == "zenoh" else Dds(a.domain, got)
    a.ready.write_text("up\n")

    # gcnloc's subscription to the camera, as `ros2 topic info` would find it.
    rmw.open_camera(a.topic, a.jpeg)
    deadline = time.monotonic() + a.wait
    while not rmw.subscribed(a.topic):
        if time.monotonic() > deadline:
            sys.exit(f"no subscription to {a.topic} in the graph after {a.wait} s: {rmw.graph()}")
        time.sleep(0.2)
    files = sorted(a.frames.glob("*.png"))
    if a.wrong_type:
        rmw.publish_wrong_type(a.topic, a.wrong_type)
    for _ in range(a.bad_encoding):
        rgb = np.asarray(PilImage.open(files[0]).convert("RGB"), dtype=np.uint8)
        rmw.publish(rgb, time.time_ns(), encoding="yuv422")
        time.sleep(1.0 / a.rate)
    sent = []
    for i, f in enumerate(files):
        ns = time.time_ns()
        if a.jpeg:
            buf = io.BytesIO()
            PilImage.open(f).convert("RGB").save(buf, format="JPEG", quality=95)
            rmw.publish_jpeg(buf.getvalue(), ns)
        else:
            rgb = np.asarray(PilImage.open(f).convert("RGB"), dtype=np.uint8)
            rmw.publish(rgb, ns)
        sent.append({"index": i, "file": f.name, "stamp": ns})
        time.sleep(1.0 / a.rate)

    # Until the last frame's pose is back, or nothing came for 15 s.
    last, count = time.monotonic(), -1
    while time.monotonic() - last < 15.0:
        ids = got.last_frame_ids()
        if str(len(sent) - 1) in ids:
            break
        if len(ids) != count:
            last, count = time.monotonic(), len(ids)
        time.sleep(0.2)
    time.sleep(0.5)
    graph = rmw.graph()
    with got.lock:
        out = {"poses": got.poses, "fixes": got.fixes, "diagnostics": got.diagnostics,
               "sent": sent, "graph": graph}
    a.out.write_text(json.dumps(out))
    rmw.close()


if __name__ == "__main__":
    main()
