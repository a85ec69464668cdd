"""The topics of a gcnloc pipeline, opened with the official iceoryx2 binding the way the
gcnloc services open them: the pipeline's file prefix (`gcnloc_<namespace>_`), the same type
names and limits, the wake-up events (id 1 when a sample is loaned, id 2 after it is sent),
the wait for a newly joined reader, gap counting per publisher, the stats reports the launcher
reads, and the namespace's management file removed when the last process of the pipeline goes
(docs/protocol.md, docs/clients.md). Only the binding's own API (iceoryx2 0.10.0) is used."""

import ctypes
import os
import time

import iceoryx2 as iox2

from . import decode as _decode
from .protocol import (
    NO_FRAME, READY, SPARSE_IDS, STOPPING, FrameHeader, StatsMessage, check_protocol,
)

# A blocking gcnloc writer that sees a new reader wakes it and waits this long once before it
# sends to it (iceoryx2 0.10 drops samples for a reader not yet attached to a new connection).
READER_ATTACH_GRACE_S = 0.2
# The subscriber port name of a reader that must never hold a writer back.
LOSSY_READER = "lossy"


class Args:
    """The options the launcher appends to every command line:
    `--namespace NS --instance I --instances N`; the rest is kept in `rest`."""

    def __init__(self, argv):
        self.namespace, self.instance, self.instances, self.rest = "gcnloc", 0, 1, []
        it = iter(argv)
        for a in it:
            if a in ("--namespace", "--instance", "--instances"):
                value = next(it, None)
                if value is None:
                    raise SystemExit(f"{a} needs a value")
                if a == "--namespace":
                    self.namespace = value
                elif a == "--instance":
                    self.instance = int(value)
                else:
                    self.instances = int(value)
            else:
                self.rest.append(a)
        if not 0 <= self.instance < max(self.instances, 1):
            raise SystemExit(f"--instance {self.instance} is not below --instances {self.instances}")

    def takes(self, frame_id):
        """Whether this instance processes frame `frame_id` (ids mod N)."""
        return frame_id % max(self.instances, 1) == self.instance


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


def _event_id(topic_info, meaning):
    return iox2.EventId.new(next(i for i, what in topic_info["event"]["event_ids"]
                                 if what.startswith(meaning)))


class Pipeline:
    """The topics of one pipeline (a namespace), for the program `name`, instance `instance`.

    `protocol_json` is what `gcnloc protocol --json` prints (`protocol()`); the layouts here
    are checked against it before anything opens. Use it as a context manager, or call
    `close()`: the node goes, and the namespace's files with it when no process of the
    pipeline is left."""

    def __init__(self, namespace, name, instance=0, protocol_json=None):
        if protocol_json is None:
            from .protocol import bundled_protocol
            protocol_json = bundled_protocol()
        self.p = protocol_json
        check_protocol(self.p)
        self.namespace, self.name, self.instance = namespace, name, instance
        self.prefix = self.p["file_prefix"].replace("<namespace>", namespace)
        iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
        self.config = iox2.config.default()
        self.config.global_cfg.prefix = iox2.FileName.new(self.prefix)
        node_name = self.p["node_names"].replace("<service>", name).replace(
            "<instance>", str(instance))
        self.node = (iox2.NodeBuilder.new().config(self.config)
                     .name(iox2.NodeName.new(node_name))
                     .create(iox2.ServiceType.Ipc))
        self.topics = {t["topic"]: t for t in self.p["topics"]}
        self.ports = []
        self.stats = None
        self.counts = {"published": 0, "processed": 0, "dropped": 0, "skipped": 0}
        self.last_frame_id = NO_FRAME
        self._last_report = 0.0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _topic(self, topic):
        t = self.topics.get(topic)
        if t is None:
            raise KeyError(f"no topic {topic!r} in the protocol (gcnloc protocol --json lists them)")
        return t

    def _service_name(self, topic):
        return iox2.ServiceName.new(self.p["service_name"]
                                    .replace("<namespace>", self.namespace)
                                    .replace("<topic>", topic))

    def _frame_service(self, topic):
        t = self._topic(topic)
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

    def subscribe(self, topic, lossy=False):
        """A reader of `topic`. A `lossy` one never holds gcnloc's writers back: they skip it
        while it is full (a viewer, a logger), and it counts the frames it missed."""
        port = Input(self, topic, lossy)
        self.ports.append(port)
        return port

    def publish(self, topic, max_bytes, block=True):
        """A writer of `topic`, for payloads of up to `max_bytes` (more are allocated when a
        larger one is sent). `block`: wait for a full reader (the gcnloc default; the binding
        cannot skip a full lossy reader as gcnloc's writers do, so a viewer that stops
        reading holds it back too); otherwise a full reader loses the sample."""
        port = Output(self, topic, max_bytes, block)
        self.ports.append(port)
        return port

    def _stats_publisher(self):
        if self.stats is None:
            limits = self._topic("stats")["limits"]
            service = _with_limits(self.node.service_builder(self._service_name("stats"))
                                   .publish_subscribe(StatsMessage), limits).open_or_create()
            self.stats = service.publisher_builder().create()
        return self.stats

    def report(self, state=READY, last_frame_id=None):
        """Sends a stats report: READY once the ports are open (the launcher's readiness
        signal) and then once a second (`tick()`), STOPPING at the end. The counts are
        `self.counts`; `dropped` is what the inputs counted as lost."""
        m = StatsMessage()
        name = self.name.encode()[:32]
        m.service[: len(name)] = list(name)
        m.instance, m.pid, m.state = self.instance, os.getpid(), state
        dropped = sum(p.lost for p in self.ports if isinstance(p, Input))
        m.published = self.counts["published"]
        m.processed = self.counts["processed"]
        m.dropped = self.counts["dropped"] + dropped
        m.skipped = self.counts["skipped"]
        m.last_frame_id = self.last_frame_id if last_frame_id is None else last_frame_id
        m.stamp_ns = time.time_ns()
        sample = self._stats_publisher().loan_uninit()
        sample.write_payload(m).send()
        self._last_report = time.monotonic()

    def tick(self):
        """Sends the once-a-second report when a second has passed since the last one."""
        if time.monotonic() - self._last_report >= 1.0:
            self.report(READY)

    def close(self, state=STOPPING):
        """Sends the last report, closes the ports and the node, and removes the namespace's
        management file when no process of the pipeline is alive any more."""
        if self.node is None:
            return
        try:
            self.report(state)
        except Exception:  # the report is best effort on the way out
            pass
        for p in self.ports:
            p.close()
        self.ports = []
        if self.stats is not None:
            self.stats.delete()
            self.stats = None
        # The binding drops a node with its last reference (its ports hold one each).
        self.node = None
        release_namespace(self.config, self.prefix)


def alive_nodes(config):
    """The alive nodes' views of the pipeline whose iceoryx2 config is `config`."""
    return [state._0 for state in iox2.Node.list(iox2.ServiceType.Ipc, config)
            if isinstance(state, iox2.NodeState.Alive)]


def release_namespace(config, prefix):
    """Removes iceoryx2's management file of the pipeline from /dev/shm once no process of it
    is alive (it outlives every node otherwise), as gcnloc's own last process does."""
    try:
        if alive_nodes(config):
            return
    except Exception:
        return
    try:
        names = os.listdir("/dev/shm")
    except OSError:
        return
    for name in names:
        if name.startswith(prefix) and name.endswith(".global_mgmt"):
            try:
                os.remove(os.path.join("/dev/shm", name))
            except OSError:
                pass


class Received:
    """A sample held from shared memory: `header` (a FrameHeader), `payload` (a memoryview
    over the sample, no copy), `decode()`; `release()` (or leaving a `with` block) gives the
    sample back — views of it are invalid after that."""

    def __init__(self, topic, sample, header, payload):
        self.topic, self._sample, self.header, self.payload = topic, sample, header, payload

    def decode(self):
        """The payload decoded by its topic's kind (gcnloc_client.decode)."""
        return _decode.decode(self.topic, self.header, self.payload)

    def release(self):
        if self._sample is not None:
            self.payload.release()
            self._sample.delete()
            self._sample = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


class Input:
    """A reader of a frame topic. `take(timeout_s)` gives a `Received` (zero copy) or None;
    `receive(timeout_s)` gives (FrameHeader, bytes) copies or None. Both sleep on the topic's
    wake-up event while nothing is there. `lost` counts the frames missing from each
    publisher's id sequence (stepping by its `id_stride`; none for sparse ids)."""

    def __init__(self, pipeline, topic, lossy=False):
        data, events = pipeline._frame_service(topic)
        builder = data.subscriber_builder()
        if lossy:
            builder = builder.name(iox2.PortName.new(LOSSY_READER))
        self.subscriber = builder.create()
        self.listener = events.listener_builder().create()
        self.topic = topic
        self.lost = 0
        self._next = {}
        self.pipeline = pipeline
        # Receiving once attaches this reader to the writers' connections (docs/protocol.md).
        self._pending = self.subscriber.receive()

    def _sample(self, timeout_s):
        if self._pending is not None:
            sample, self._pending = self._pending, None
            return sample
        sample = self.subscriber.receive()
        deadline = time.monotonic() + timeout_s
        while sample is None:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            # Sleep on the topic's event until a writer loans (id 1) or sends (id 2).
            self.listener.timed_wait(iox2.Duration.from_secs_f64(min(left, 0.1)))
            sample = self.subscriber.receive()
        return sample

    def wait(self, timeout_s):
        """Sleeps until a writer of the topic loans or sends a sample, or `timeout_s`."""
        if self._pending is None:
            self.listener.timed_wait(iox2.Duration.from_secs_f64(max(timeout_s, 0.0)))

    def _count(self, sample, header):
        if header.flags & SPARSE_IDS:
            return
        stride = max(header.id_stride, 1)
        lane = (sample.header.publisher_id.value, header.frame_id % stride)
        expected = self._next.get(lane)
        if expected is not None and header.frame_id > expected:
            self.lost += (header.frame_id - expected) // stride
        self._next[lane] = header.frame_id + stride

    def take(self, timeout_s=0.1):
        sample = self._sample(timeout_s)
        if sample is None:
            return None
        header = FrameHeader.from_buffer_copy(
            (ctypes.c_uint8 * ctypes.sizeof(FrameHeader)).from_address(sample.user_header_ptr))
        self._count(sample, header)
        payload = sample.payload().as_memory_view()
        return Received(self.topic, sample, header, payload)

    def receive(self, timeout_s=0.1):
        got = self.take(timeout_s)
        if got is None:
            return None
        with got:
            return got.header, bytes(got.payload)

    def close(self):
        if self._pending is not None:
            self._pending.delete()
            self._pending = None
        self.subscriber.delete()
        self.listener.delete()
        self.subscriber = self.listener = None


class Output:
    """A writer of a frame topic: `send(header, payload)` loans a sample, announces it (event
    id 1), writes header and payload in place, sends it and wakes the readers (event id 2).
    It sets `publisher_pid`. The readers already there when it opens are woken and given
    READER_ATTACH_GRACE_S to attach; one that joins later is woken before the next send and
    never waited for, as gcnloc's writers do."""

    def __init__(self, pipeline, topic, max_bytes, block=True):
        data, events = pipeline._frame_service(topic)
        strategy = (iox2.BackpressureStrategy.RetryUntilDelivered if block
                    else iox2.BackpressureStrategy.DiscardData)
        self.data = data
        self.publisher = (data.publisher_builder()
                          .initial_max_slice_len(max(int(max_bytes), 1))
                          .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
                          .backpressure_strategy(strategy)
                          .create())
        self.notifier = events.notifier_builder().create()
        info = pipeline._topic(topic)
        self.announce = _event_id(info, "a sample is being written")
        self.sent = _event_id(info, "a sample was sent")
        self.pipeline, self.topic = pipeline, topic
        self.known_readers = 0
        self.connect_new_readers(grace=True)

    def connect_new_readers(self, grace=False):
        readers = self.data.dynamic_config.number_of_subscribers
        if readers > self.known_readers:
            self.publisher.update_connections()
            self.notifier.notify_with_custom_event_id(self.sent)
            if grace:
                time.sleep(READER_ATTACH_GRACE_S)
        self.known_readers = readers

    def send(self, header, payload):
        """Sends `payload` (bytes, or any buffer such as a numpy array) with `header`."""
        view = memoryview(payload).cast("B")
        self.connect_new_readers()
        sample = self.publisher.loan_slice_uninit(len(view))
        self.notifier.notify_with_custom_event_id(self.announce)
        header.publisher_pid = os.getpid()
        ctypes.memmove(sample.user_header_ptr, ctypes.byref(header), ctypes.sizeof(header))
        if len(view):
            target = (ctypes.c_uint8 * len(view)).from_address(sample.payload_ptr)
            memoryview(target).cast("B")[:] = view
        sample.assume_init().send()
        self.notifier.notify_with_custom_event_id(self.sent)
        self.pipeline.counts["published"] += 1

    def close(self):
        self.publisher.delete()
        self.notifier.delete()
        self.publisher = self.notifier = self.data = None
