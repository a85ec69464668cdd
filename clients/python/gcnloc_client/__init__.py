"""A client of a gcnloc pipeline on the official iceoryx2 Python binding.

The layouts below are ctypes copies of gcnloc's `#[repr(C)]` messages; `check_protocol()`
compares them, field by field, with what `gcnloc protocol --json` says the code has, and
`Pipeline` checks them before it opens anything. The rest opens topics the way the gcnloc
services do: the pipeline's file prefix (`gcnloc_<namespace>_`), the same type names, the
same limits, and the wake-up event after every sample (docs/protocol.md, docs/clients.md).
"""

import ctypes
import json
import os
import subprocess
import time

import iceoryx2 as iox2

FRAME_HEADER_TYPE = "gcnloc_shared::messages::FrameHeader"
STATS_TYPE = "gcnloc_shared::messages::StatsMessage"

# FrameHeader.pixel_format, .attribute and .feature values (`gcnloc protocol --json`).
RGB8, GRAY8, CLASS_ID8, F32, BYTES = 1, 2, 3, 4, 5
ATTRIBUTES = {"rgb": 0, "canny": 1, "depth": 2, "segment": 3}
RECIPROCAL_RANK = 4
NO_CLASS = 0xFFFFFFFF
READY, FINISHED, STOPPING = 1, 2, 3
EXIT_BAD_INPUT = 2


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


class StatsMessage(_Message):
    """The payload of `stats`: a service's Ready/Finished/Stopping signal and counters."""

    TYPE = STATS_TYPE
    _fields_ = [
        ("service", ctypes.c_uint8 * 32),
        ("instance", ctypes.c_uint32),
        ("pid", ctypes.c_uint32),
        ("state", ctypes.c_uint32),
        ("_pad0", ctypes.c_uint32),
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


_CTYPE_NAMES = {
    ctypes.c_uint8: "u8",
    ctypes.c_uint32: "u32",
    ctypes.c_uint64: "u64",
    ctypes.c_float: "f32",
    ctypes.c_double: "f64",
}


class ProtocolMismatch(Exception):
    """The ctypes layouts here differ from the gcnloc that runs the pipeline."""


def _ctype_name(t):
    if hasattr(t, "_length_"):
        return f"[{_CTYPE_NAMES[t._type_]}; {t._length_}]"
    return _CTYPE_NAMES[t]


def protocol(gcnloc="gcnloc"):
    """What `gcnloc protocol --json` prints (gcnloc: the binary's path)."""
    out = subprocess.run([gcnloc, "protocol", "--json"], check=True, capture_output=True)
    return json.loads(out.stdout)


def check_protocol(p):
    """Raises ProtocolMismatch unless FrameHeader and StatsMessage match protocol `p`."""
    for struct, key in ((FrameHeader, "frame_header"), (StatsMessage, "stats_message")):
        layout = p[key]
        if layout["type_name"] != struct.type_name():
            raise ProtocolMismatch(f"{key}: type {layout['type_name']}, here {struct.type_name()}")
        if layout["size"] != ctypes.sizeof(struct):
            raise ProtocolMismatch(f"{key}: {layout['size']} bytes, here {ctypes.sizeof(struct)}")
        ours = [(name, _ctype_name(t), getattr(struct, name).offset, ctypes.sizeof(t))
                for name, t in struct._fields_]
        theirs = [(f["name"], f["type"], f["offset"], f["size"]) for f in layout["fields"]]
        if ours != theirs:
            raise ProtocolMismatch(f"{key}: fields {theirs}, here {ours}")


class Args:
    """The options the launcher appends to every command line."""

    def __init__(self, argv):
        self.namespace, self.instance, self.instances, self.rest = "gcnloc", 0, 1, []
        it = iter(argv)
        for a in it:
            if a == "--namespace":
                self.namespace = next(it)
            elif a == "--instance":
                self.instance = int(next(it))
            elif a == "--instances":
                self.instances = int(next(it))
            else:
                self.rest.append(a)

    def takes(self, frame_id):
        """Whether this instance processes frame `frame_id` (ids mod N)."""
        return frame_id % self.instances == self.instance


def _with_limits(builder, limits):
    """A publish-subscribe service builder with a topic's limits (`limits` in the JSON)."""
    return (builder
            .max_publishers(limits["max_publishers"])
            .max_subscribers(limits["max_subscribers"])
            .max_nodes(limits["max_nodes"])
            .subscriber_max_buffer_size(limits["subscriber_max_buffer_size"])
            .subscriber_max_borrowed_samples(limits["subscriber_max_borrowed_samples"])
            .history_size(limits["history_size"])
            .enable_safe_overflow(limits["enable_safe_overflow"]))


class Pipeline:
    """The topics of one pipeline (namespace), opened as the gcnloc services open them."""

    def __init__(self, namespace, name, instance=0, protocol_json=None):
        self.p = protocol_json
        check_protocol(self.p)
        self.namespace, self.name, self.instance = namespace, name, instance
        config = iox2.config.default()
        config.global_cfg.prefix = iox2.FileName.new(
            self.p["file_prefix"].replace("<namespace>", namespace))
        self.node = (iox2.NodeBuilder.new().config(config)
                     .name(iox2.NodeName.new(f"{name}-{instance}"))
                     .create(iox2.ServiceType.Ipc))
        self.topics = {t["topic"]: t for t in self.p["topics"]}
        self.stats = None
        self.counts = {"published": 0, "processed": 0, "skipped": 0}

    def _service_name(self, topic):
        return iox2.ServiceName.new(self.p["service_name"]
                                    .replace("<namespace>", self.namespace)
                                    .replace("<topic>", topic))

    def _frame_service(self, topic):
        t = self.topics[topic]
        limits, event = t["limits"], t["event"]
        name = self._service_name(topic)
        data = _with_limits(self.node.service_builder(name)
                            .publish_subscribe(iox2.Slice[ctypes.c_uint8])
                            .user_header(FrameHeader), limits).open_or_create()
        events = (self.node.service_builder(name).event()
                  .event_id_max_value(event["event_id_max_value"])
                  .max_notifiers(event["max_notifiers"])
                  .max_listeners(event["max_listeners"])
                  .max_nodes(event["max_nodes"])
                  .open_or_create())
        return data, events

    def subscribe(self, topic):
        return Input(self, topic)

    def publish(self, topic, max_bytes):
        return Output(self, topic, max_bytes)

    def _stats_publisher(self):
        if self.stats is None:
            limits = self.topics["stats"]["limits"]
            service = _with_limits(self.node.service_builder(self._service_name("stats"))
                                   .publish_subscribe(StatsMessage), limits).open_or_create()
            self.stats = service.publisher_builder().create()
        return self.stats

    def report(self, state=0, last_frame_id=0xFFFFFFFFFFFFFFFF):
        """Sends a stats message (state READY once the ports are open, then 0 once a
        second, STOPPING at the end), as the gcnloc services do."""
        m = StatsMessage()
        name = self.name.encode()[:32]
        m.service[: len(name)] = list(name)
        m.instance, m.pid, m.state = self.instance, os.getpid(), state
        m.published = self.counts["published"]
        m.processed = self.counts["processed"]
        m.skipped = self.counts["skipped"]
        m.last_frame_id = last_frame_id
        m.stamp_ns = time.time_ns()
        sample = self._stats_publisher().loan_uninit()
        sample.write_payload(m).send()


class Input:
    """A reader of a frame topic: `receive()` gives (FrameHeader, bytes) or None."""

    def __init__(self, pipeline, topic):
        data, events = pipeline._frame_service(topic)
        self.subscriber = data.subscriber_builder().create()
        self.listener = events.listener_builder().create()
        self.topic = topic

    def receive(self, timeout_s=0.1):
        sample = self.subscriber.receive()
        if sample is None:
            # Sleep on the topic's event until the publisher sends (event id 2).
            try:
                self.listener.timed_wait_all(iox2.Duration.from_millis(int(timeout_s * 1000)))
            except Exception:
                time.sleep(timeout_s)
            sample = self.subscriber.receive()
            if sample is None:
                return None
        header = FrameHeader.from_buffer_copy(
            ctypes.string_at(sample.user_header_ptr, ctypes.sizeof(FrameHeader)))
        payload = sample.payload()
        data = ctypes.string_at(payload.as_ptr(), payload.len()) if hasattr(payload, "as_ptr") \
            else bytes(payload)
        sample.delete()
        return header, data


class Output:
    """A writer of a frame topic: `send(header, payload)` loans, writes, sends, wakes."""

    def __init__(self, pipeline, topic, max_bytes):
        data, events = pipeline._frame_service(topic)
        self.publisher = (data.publisher_builder()
                          .initial_max_slice_len(max_bytes)
                          .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
                          .create())
        self.notifier = events.notifier_builder().create()
        self.sent = iox2.EventId.new(
            next(i for i, what in pipeline.topics[topic]["event"]["event_ids"]
                 if what.startswith("a sample was sent")))
        self.pipeline = pipeline

    def send(self, header, payload):
        header.publisher_pid = os.getpid()
        sample = self.publisher.loan_slice_uninit(len(payload))
        ctypes.memmove(sample.user_header_ptr, ctypes.byref(header), ctypes.sizeof(header))
        ctypes.memmove(sample.payload_ptr, payload, len(payload))
        sample.assume_init().send()
        self.notifier.notify_with_custom_event_id(self.sent)
        self.pipeline.counts["published"] += 1
