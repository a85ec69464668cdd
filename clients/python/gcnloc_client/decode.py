"""Typed decoders for every payload of the gcnloc protocol (`gcnloc protocol --json`,
docs/protocol.md). Each takes the message's `FrameHeader` and its payload — any buffer:
`bytes`, or the `memoryview` over shared memory that `Input.take()` gives — and checks the
payload's size against the header before it reads anything (a payload is data from outside).
Frames and vectors come back as numpy arrays *over the payload*, without a copy: they are
valid while the sample is held (`Received`); copy them (`.copy()`) to keep them longer."""

import ctypes
from dataclasses import dataclass, field

import numpy as np

from .protocol import (
    ATTRIBUTE_NAMES, BYTES, CLASS_ID8, F32, GRAPH_KINDS, GRAPH_PREFIX, GRAY8, LOCALIZATION,
    NEAREST_IMAGES, NO_CLASS, POSE, POSE_POSITIONED, POSE_UNKNOWN, RGB8, STATE_NAMES,
    StatsMessage, UNKNOWN,
)


class PayloadError(ValueError):
    """A payload that does not match its header or its topic's layout."""


_CHANNELS = {RGB8: 3, GRAY8: 1, CLASS_ID8: 1}


def _expect(header, payload, nbytes, what):
    n = len(memoryview(payload).cast("B"))
    if n != nbytes:
        raise PayloadError(
            f"frame {header.frame_id}: a {what} of {n} bytes, its header says {nbytes}")


def frame(header, payload):
    """The pixels of an image topic (`frame/*`): an (height, width, 3) uint8 array for RGB8,
    (height, width) for Gray8 and ClassId8 (Cityscapes class ids 0..19)."""
    channels = _CHANNELS.get(header.pixel_format)
    if channels is None:
        raise PayloadError(
            f"frame {header.frame_id}: pixel_format {header.pixel_format} is not an image "
            "(1 rgb8, 2 gray8, 3 class-id8)")
    _expect(header, payload, header.width * header.height * channels, "frame")
    a = np.frombuffer(payload, dtype=np.uint8)
    shape = (header.height, header.width, 3) if channels == 3 else (header.height, header.width)
    return a.reshape(shape)


def vector(header, payload):
    """A teacher's F32 vector (`rank/*`: C values, one per place class, in the map's class
    order; what they are is `header.feature`): a float32 array of `header.width` values."""
    if header.pixel_format != F32:
        raise PayloadError(f"frame {header.frame_id}: pixel_format {header.pixel_format}, not 4 (f32)")
    _expect(header, payload, 4 * header.width * max(header.height, 1), "vector")
    return np.frombuffer(payload, dtype="<f4")


def image_list(header, payload):
    """The nearest map images of an attribute image (`images/*`, feature 5): their positions
    in the bundle (`gcnloc map info`'s `frames`), nearest first, as an int64 array without
    the −1 padding."""
    if header.feature != NEAREST_IMAGES:
        raise PayloadError(f"frame {header.frame_id}: feature {header.feature}, not 5 (images)")
    v = vector(header, payload)
    if not np.all((v == -1) | ((v >= 0) & (v < 2 ** 24) & (v == np.floor(v)))):
        raise PayloadError(f"frame {header.frame_id}: an image list holds a value that is no position")
    return v[v >= 0].astype(np.int64)


@dataclass
class Graph:
    """A scene graph (`graph`): known by its last frame (`last_frame_id` = the header's
    `frame_id`), `label` the place class of its frames when known."""

    kind: str
    first_frame_id: int
    last_frame_id: int
    joined_ns: int
    published_ns: int
    features: np.ndarray  # (nodes, values per node) float32
    edges: np.ndarray  # (edges, 2) uint32, a < b
    label: object = None
    feature: int = 0


def graph(header, payload):
    """A `graph` payload: the prefix (`GRAPH_PREFIX`), N × F f32 features, E (a, b) edges."""
    buf = memoryview(payload).cast("B")
    if header.pixel_format != BYTES or len(buf) < GRAPH_PREFIX.itemsize:
        raise PayloadError(f"graph {header.frame_id}: {len(buf)} bytes, not a graph payload")
    p = np.frombuffer(buf, dtype=GRAPH_PREFIX, count=1)[0]
    n, f, e = int(p["nodes"]), int(p["values_per_node"]), int(p["edges"])
    expected = GRAPH_PREFIX.itemsize + 4 * n * f + 8 * e
    if len(buf) != expected:
        raise PayloadError(
            f"graph {header.frame_id}: {len(buf)} bytes, its prefix says {expected} "
            f"({n} nodes × {f} values, {e} edges)")
    kind = GRAPH_KINDS.get(int(p["kind"]))
    if kind is None:
        raise PayloadError(f"graph {header.frame_id}: unknown kind {int(p['kind'])}")
    at = GRAPH_PREFIX.itemsize
    features = np.frombuffer(buf, dtype="<f4", count=n * f, offset=at).reshape(n, f)
    edges = np.frombuffer(buf, dtype="<u4", count=2 * e, offset=at + 4 * n * f).reshape(e, 2)
    return Graph(kind, int(p["first_frame_id"]), int(p["last_frame_id"]), int(p["joined_ns"]),
                 int(p["published_ns"]), features, edges, header.place(), header.feature)


@dataclass
class Localization:
    """The student's answer for one graph (`localization`)."""

    last_frame_id: int
    place: int  # the predicted place class (still its best guess when `unknown`)
    probability: float
    top: list  # up to five (class, probability), most probable first
    stamps_ns: list  # capture, vectors joined, graph published, graph received, answer published
    unknown: bool  # "I don't know": below the threshold it chose on the map
    truth: object = None  # the true place class when the source knows it
    model_id: int = 0

    def latencies_ms(self):
        """Capture → joined, → graph published, → received, → answer, in ms."""
        s = self.stamps_ns
        return [(s[i + 1] - s[0]) / 1e6 for i in range(4)]


def localization(header, payload):
    """A `localization` payload (`LOCALIZATION`, 104 bytes)."""
    buf = memoryview(payload).cast("B")
    if len(buf) != LOCALIZATION.itemsize:
        raise PayloadError(
            f"localization {header.frame_id}: {len(buf)} bytes, not {LOCALIZATION.itemsize}")
    m = np.frombuffer(buf, dtype=LOCALIZATION, count=1)[0]
    n = int(m["top_entries"])
    if n > 5:
        raise PayloadError(f"localization {header.frame_id}: {n} top entries, at most 5")
    top = [(int(m[f"top{i}_class"]), float(m[f"top{i}_probability"])) for i in range(n)]
    stamps = [int(m[k]) for k in ("capture_ns", "joined_ns", "graph_published_ns",
                                  "graph_received_ns", "published_ns")]
    return Localization(int(m["last_frame_id"]), int(m["class"]), float(m["probability"]), top,
                        stamps, bool(int(m["flags"]) & UNKNOWN), header.place(),
                        header.producer_id)


@dataclass
class Pose:
    """A localization as a position (`pose`): metres east (x) and north (y) of the map's first
    frame, the route's heading there (radians counter-clockwise from east), the covariance
    over (x, y, heading) as a 3×3 array, latitude/longitude (NaN when the map has none; then
    x is the distance along the route and `positioned` is False)."""

    last_frame_id: int
    place: int
    probability: float
    unknown: bool
    positioned: bool
    x_m: float
    y_m: float
    heading_rad: float
    covariance: object  # numpy (3, 3)
    latitude: float
    longitude: float
    route_m: float  # the place's distance along the route
    capture_ns: int
    model_id: int = 0


def pose(header, payload):
    """A `pose` payload (`POSE`, 152 bytes)."""
    buf = memoryview(payload).cast("B")
    if len(buf) != POSE.itemsize:
        raise PayloadError(f"pose {header.frame_id}: {len(buf)} bytes, not {POSE.itemsize}")
    m = np.frombuffer(buf, dtype=POSE, count=1)[0]
    flags = int(m["flags"])
    cov = np.array([float(m[f"cov_{r}{c}"]) for r in "xyh" for c in "xyh"]).reshape(3, 3)
    return Pose(int(m["last_frame_id"]), int(m["class"]), float(m["probability"]),
                bool(flags & POSE_UNKNOWN), bool(flags & POSE_POSITIONED), float(m["x_m"]),
                float(m["y_m"]), float(m["heading_rad"]), cov, float(m["latitude"]),
                float(m["longitude"]), float(m["route_m"]), int(m["capture_ns"]),
                header.producer_id)


@dataclass
class Stats:
    """A service's stats report (`stats`)."""

    service: str
    instance: int
    pid: int
    state: str
    counts: dict = field(default_factory=dict)  # published, processed, dropped, skipped
    queue_depth: int = 0
    p50_us: float = 0.0  # over the last second
    p99_us: float = 0.0
    rate_hz: float = 0.0
    progress: tuple = (0, 0)  # done, total (0: unknown or endless)
    last_frame_id: object = None
    stamp_ns: int = 0


def stats(payload):
    """A `stats` payload (`StatsMessage`, 144 bytes)."""
    buf = memoryview(payload).cast("B")
    if len(buf) != ctypes.sizeof(StatsMessage):
        raise PayloadError(f"stats: {len(buf)} bytes, not {ctypes.sizeof(StatsMessage)}")
    m = StatsMessage.from_buffer_copy(buf)
    name = bytes(m.service).split(b"\0", 1)[0].decode("utf-8", "replace")
    return Stats(
        name, m.instance, m.pid, STATE_NAMES.get(m.state, str(m.state)),
        {"published": m.published, "processed": m.processed, "dropped": m.dropped,
         "skipped": m.skipped},
        m.queue_depth, m.window_p50_us, m.window_p99_us, m.window_rate_hz,
        (m.progress_done, m.progress_total),
        None if m.last_frame_id == 0xFFFFFFFFFFFFFFFF else m.last_frame_id, m.stamp_ns)


def decode(topic, header, payload):
    """The payload of `topic` decoded by its kind: `frame/*` → pixels, `rank/*` → vector,
    `images/*` → image list, `graph` → Graph, `localization` → Localization, `pose` → Pose,
    `stats` →
    Stats (`header` None)."""
    if topic == "stats":
        return stats(payload)
    if topic.startswith("frame/"):
        return frame(header, payload)
    if topic.startswith("rank/"):
        return vector(header, payload)
    if topic.startswith("images/"):
        return image_list(header, payload)
    if topic == "graph":
        return graph(header, payload)
    if topic == "localization":
        return localization(header, payload)
    if topic == "pose":
        return pose(header, payload)
    raise PayloadError(f"unknown topic {topic!r} (gcnloc protocol --json lists them)")


def attribute_name(header):
    """The attribute a header names (`rgb`, `canny`, `depth`, `segment`)."""
    return ATTRIBUTE_NAMES.get(header.attribute, str(header.attribute))


__all__ = ["PayloadError", "frame", "vector", "image_list", "Graph", "graph", "Localization",
           "localization", "Pose", "pose", "Stats", "stats", "decode", "attribute_name", "NO_CLASS"]
