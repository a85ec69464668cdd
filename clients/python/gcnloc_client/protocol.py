"""The gcnloc message protocol in Python: the constants, the `#[repr(C)]` layouts as ctypes
structures (the header and the stats report, which live in shared memory as they are) and as
numpy dtypes (the graph prefix and the localization, which are little-endian byte payloads),
and `check_protocol()`, which compares every one of them, field by field, with what
`gcnloc protocol --json` says the running gcnloc has (docs/protocol.md)."""

import ctypes
import json
import os
import subprocess

import numpy as np

FRAME_HEADER_TYPE = "gcnloc_shared::messages::FrameHeader"
STATS_TYPE = "gcnloc_shared::messages::StatsMessage"

# FrameHeader.pixel_format values.
RGB8, GRAY8, CLASS_ID8, F32, BYTES = 1, 2, 3, 4, 5
# FrameHeader.attribute values, by name.
ATTRIBUTES = {"rgb": 0, "canny": 1, "depth": 2, "segment": 3}
ATTRIBUTE_NAMES = {v: k for k, v in ATTRIBUTES.items()}
# FrameHeader.feature values of a teacher's F32 vectors.
RAW, DISTANCE, RANK, RECIPROCAL_RANK, NEAREST_IMAGES = 1, 2, 3, 4, 5
# FrameHeader.flags bit 0: this publisher's ids are not consecutive (graphs).
SPARSE_IDS = 1
# FrameHeader.class_id when the place is unknown or not in the map.
NO_CLASS = 0xFFFFFFFF
# StatsMessage.state values.
READY, FINISHED, STOPPING, WAITING = 1, 2, 3, 4
STATE_NAMES = {READY: "ready", FINISHED: "finished", STOPPING: "stopping",
               WAITING: "waiting"}
# StatsMessage.last_frame_id when nothing was processed yet.
NO_FRAME = 0xFFFFFFFFFFFFFFFF
# The exit code for bad input (the launcher does not restart a program that exits with it).
EXIT_BAD_INPUT = 2
# Graph kinds (the first u32 of a graph payload).
GRAPH_KINDS = {1: "mvil", 2: "svsl", 3: "svsl-noedges"}
# Localization flags bit 0: the student says "I don't know".
UNKNOWN = 1


class ProtocolMismatch(Exception):
    """The layouts here differ from those of the gcnloc that runs the pipeline."""


class _Message(ctypes.Structure):
    """A gcnloc message: iceoryx2 compares its type name (`gcnloc protocol --json`)."""

    TYPE = ""

    @classmethod
    def type_name(cls):
        return cls.TYPE


class FrameHeader(_Message):
    """The user header of every frame, vector, graph and localization topic."""

    TYPE = FRAME_HEADER_TYPE
    _fields_ = [
        ("frame_id", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("dataset_index", ctypes.c_uint64),
        ("latitude", ctypes.c_double),
        ("longitude", ctypes.c_double),
        ("odometry_m", ctypes.c_double),
        ("class_id", ctypes.c_uint32),
        ("width", ctypes.c_uint32),
        ("height", ctypes.c_uint32),
        ("pixel_format", ctypes.c_uint32),
        ("attribute", ctypes.c_uint32),
        ("id_stride", ctypes.c_uint32),
        ("producer_id", ctypes.c_uint32),
        ("feature", ctypes.c_uint32),
        ("publisher_pid", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
    ]

    def place(self):
        """The ground-truth place class, or None when unknown."""
        return None if self.class_id == NO_CLASS else self.class_id

    def __repr__(self):
        fields = ", ".join(f"{n}={getattr(self, n)}" for n, _ in self._fields_)
        return f"FrameHeader({fields})"


class StatsMessage(_Message):
    """The payload of `stats`: a service's Ready/Finished/Stopping signal and counters."""

    TYPE = STATS_TYPE
    _fields_ = [
        ("service", ctypes.c_uint8 * 32),
        ("instance", ctypes.c_uint32),
        ("pid", ctypes.c_uint32),
        ("state", ctypes.c_uint32),
        ("reopened", ctypes.c_uint32),
        ("published", ctypes.c_uint64),
        ("processed", ctypes.c_uint64),
        ("dropped", ctypes.c_uint64),
        ("skipped", ctypes.c_uint64),
        ("queue_depth", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("window_p50_us", ctypes.c_float),
        ("window_p99_us", ctypes.c_float),
        ("total_p50_us", ctypes.c_float),
        ("total_p99_us", ctypes.c_float),
        ("window_rate_hz", ctypes.c_float),
        ("_pad2", ctypes.c_uint32),
        ("progress_done", ctypes.c_uint64),
        ("progress_total", ctypes.c_uint64),
        ("last_frame_id", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
    ]


# The graph payload's prefix and the localization payload (little endian, unaligned).
GRAPH_PREFIX = np.dtype([
    ("kind", "<u4"), ("nodes", "<u4"), ("values_per_node", "<u4"), ("edges", "<u4"),
    ("first_frame_id", "<u8"), ("last_frame_id", "<u8"),
    ("joined_ns", "<u8"), ("published_ns", "<u8"),
])
LOCALIZATION = np.dtype(
    [("last_frame_id", "<u8"), ("class", "<u4"), ("probability", "<f4"), ("top_entries", "<u4")]
    + [f for i in range(5) for f in ((f"top{i}_class", "<u4"), (f"top{i}_probability", "<f4"))]
    + [("capture_ns", "<u8"), ("joined_ns", "<u8"), ("graph_published_ns", "<u8"),
       ("graph_received_ns", "<u8"), ("published_ns", "<u8"), ("flags", "<u4")]
)
POSE = np.dtype(
    [("last_frame_id", "<u8"), ("class", "<u4"), ("probability", "<f4"), ("flags", "<u4"),
     ("_pad", "<u4"), ("x_m", "<f8"), ("y_m", "<f8"), ("heading_rad", "<f8")]
    + [(f"cov_{r}{c}", "<f8") for r in "xyh" for c in "xyh"]
    + [("latitude", "<f8"), ("longitude", "<f8"), ("route_m", "<f8"), ("capture_ns", "<u8")]
)
# Bits of a pose's flags: the student abstains; x, y, heading and latitude/longitude are a
# position (else x is the distance along the route).
POSE_UNKNOWN = 1
POSE_POSITIONED = 2

_CTYPE_NAMES = {
    ctypes.c_uint8: "u8", ctypes.c_uint32: "u32", ctypes.c_uint64: "u64",
    ctypes.c_float: "f32", ctypes.c_double: "f64",
}
_DTYPE_NAMES = {"<u4": "u32", "<u8": "u64", "<f4": "f32", "<f8": "f64"}


def _ctype_name(t):
    if hasattr(t, "_length_"):
        return f"[{_CTYPE_NAMES[t._type_]}; {t._length_}]"
    return _CTYPE_NAMES[t]


def _struct_fields(struct):
    return [(name, _ctype_name(t), getattr(struct, name).offset, ctypes.sizeof(t))
            for name, t in struct._fields_]


def _dtype_fields(dtype):
    return [(name, _DTYPE_NAMES[dtype.fields[name][0].str], dtype.fields[name][1],
             dtype.fields[name][0].itemsize) for name in dtype.names]


def protocol(gcnloc="gcnloc"):
    """What `gcnloc protocol --json` prints (`gcnloc`: the binary's path or name)."""
    try:
        out = subprocess.run([gcnloc, "protocol", "--json"], check=True, capture_output=True)
    except FileNotFoundError:
        raise ProtocolMismatch(
            f"{gcnloc!r} not found: give the gcnloc binary's path "
            "(target/release/gcnloc of a checkout)") from None
    return json.loads(out.stdout)


def check_protocol(p):
    """Raises ProtocolMismatch unless every layout here matches protocol `p` (the dict of
    `gcnloc protocol --json`): the header, the stats report, the graph prefix and the
    localization, each by type name, size and every field's name, type, offset and size."""
    for key, size, fields, type_name in (
        ("frame_header", ctypes.sizeof(FrameHeader), _struct_fields(FrameHeader),
         FRAME_HEADER_TYPE),
        ("stats_message", ctypes.sizeof(StatsMessage), _struct_fields(StatsMessage),
         STATS_TYPE),
        ("graph_prefix", GRAPH_PREFIX.itemsize, _dtype_fields(GRAPH_PREFIX), None),
        ("localization", LOCALIZATION.itemsize, _dtype_fields(LOCALIZATION), None),
        ("pose", POSE.itemsize, _dtype_fields(POSE), None),
    ):
        layout = p[key]
        if type_name is not None and layout["type_name"] != type_name:
            raise ProtocolMismatch(f"{key}: type {layout['type_name']}, here {type_name}")
        if layout["size"] != size:
            raise ProtocolMismatch(f"{key}: {layout['size']} bytes, here {size}")
        theirs = [(f["name"], f["type"], f["offset"], f["size"]) for f in layout["fields"]]
        if fields != theirs:
            raise ProtocolMismatch(f"{key}: fields {theirs}, here {fields}")


def bundled_protocol():
    """The protocol this package was written against: a copy of `gcnloc protocol --json`
    kept with it (a test of the gcnloc repository keeps it equal to the code's)."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "protocol.json")
    with open(path) as f:
        return json.load(f)
