"""The decoders against bytes gcnloc's Rust code wrote: `gcnloc protocol --samples`, kept
in data/samples.json (the gcnloc test tests/protocol_samples.rs keeps the copy equal to the
code's output; with GCNLOC_ROOT the binary's own output is decoded too)."""

import ctypes
import json
import math
import subprocess

import numpy as np
import pytest

import gcnloc_client as gc
from conftest import DATA


def committed():
    with open(DATA / "samples.json") as f:
        return json.load(f)["samples"]


def header_of(sample):
    raw = bytes.fromhex(sample["header_hex"])
    assert len(raw) == ctypes.sizeof(gc.FrameHeader)
    return gc.FrameHeader.from_buffer_copy(raw)


def check(sample):
    topic, value = sample["topic"], sample["value"]
    payload = bytes.fromhex(sample["payload_hex"])
    if topic == "stats":
        s = gc.decode.stats(payload)
        assert s.service == value["service"] and s.state == "ready"
        assert (s.instance, s.pid, s.queue_depth) == (value["instance"], value["pid"],
                                                      value["queue_depth"])
        for k in ("published", "processed", "dropped", "skipped"):
            assert s.counts[k] == value[k], k
        assert (s.p50_us, s.p99_us, s.rate_hz) == (value["window_p50_us"],
                                                   value["window_p99_us"],
                                                   value["window_rate_hz"])
        assert s.progress == (value["progress_done"], value["progress_total"])
        assert (s.last_frame_id, s.stamp_ns) == (value["last_frame_id"], value["stamp_ns"])
        return
    h = header_of(sample)
    for name, v in sample["header"].items():
        if v is None:  # JSON has no NaN: an unknown position
            assert math.isnan(getattr(h, name)), name
        else:
            assert getattr(h, name) == v, name
    # The payload as a memoryview, as it comes from shared memory.
    got = gc.decode.decode(topic, h, memoryview(payload))
    if topic.startswith("frame/"):
        assert got.shape == ((h.height, h.width, 3) if h.pixel_format == gc.RGB8
                             else (h.height, h.width))
        assert got.ravel().tolist() == value["pixels"]
    elif topic.startswith("rank/"):
        assert got.dtype == np.float32
        assert got.tolist() == pytest.approx(value["values"], abs=0)
    elif topic.startswith("images/"):
        assert got.tolist() == value["positions"]
    elif topic == "graph":
        assert got.kind == gc.GRAPH_KINDS[value["kind"]]
        assert (got.first_frame_id, got.last_frame_id) == (value["first_frame_id"],
                                                           value["last_frame_id"])
        assert (got.joined_ns, got.published_ns) == (value["joined_ns"], value["published_ns"])
        assert got.features.shape == (value["nodes"], value["values_per_node"])
        assert got.features.ravel().tolist() == value["features"]
        assert got.edges.tolist() == value["edges"]
        assert got.label == h.class_id and got.feature == h.feature
    elif topic == "localization":
        assert (got.last_frame_id, got.place) == (value["last_frame_id"], value["class"])
        assert got.probability == value["probability"]
        assert [list(t) for t in got.top] == value["top"]
        assert got.stamps_ns == value["stamps_ns"]
        assert got.unknown == value["unknown"]
        assert got.truth == h.class_id and got.model_id == h.producer_id
    elif topic == "pose":
        assert (got.last_frame_id, got.place) == (value["last_frame_id"], value["class"])
        assert (got.probability, got.unknown, got.positioned) == (
            value["probability"], value["unknown"], value["positioned"])
        assert (got.x_m, got.y_m, got.heading_rad) == (
            value["x_m"], value["y_m"], value["heading_rad"])
        assert got.covariance.ravel().tolist() == value["covariance"]
        assert got.latitude == value["latitude"] and math.isnan(got.longitude)
        assert value["longitude"] is None
        assert (got.route_m, got.capture_ns) == (value["route_m"], value["capture_ns"])
        assert got.model_id == h.producer_id
    else:
        raise AssertionError(f"a sample of topic {topic} the test does not know")


def test_every_kind_of_message_is_in_the_samples():
    topics = {s["topic"] for s in committed()}
    assert {"frame/rgb", "frame/canny", "frame/segment-ids", "rank/rgb", "images/canny",
            "graph", "localization", "pose", "stats"} <= topics


@pytest.mark.parametrize("sample", committed(), ids=lambda s: s["topic"])
def test_decoders_read_what_gcnloc_wrote(sample):
    check(sample)


def test_decoders_read_what_this_gcnloc_writes(gcnloc):
    out = subprocess.run([gcnloc, "protocol", "--samples"], check=True, capture_output=True)
    for sample in json.loads(out.stdout)["samples"]:
        check(sample)


def test_a_frame_view_is_over_the_payload_not_a_copy():
    s = next(s for s in committed() if s["topic"] == "frame/rgb")
    buf = bytearray.fromhex(s["payload_hex"])
    pixels = gc.decode.frame(header_of(s), memoryview(buf))
    buf[0] = 7
    assert pixels[0, 0, 0] == 7


@pytest.mark.parametrize("topic", ["frame/rgb", "rank/rgb", "images/canny", "graph",
                                   "localization", "pose", "stats"])
def test_a_payload_of_the_wrong_size_is_refused_naming_it(topic):
    s = next(s for s in committed() if s["topic"] == topic)
    payload = bytes.fromhex(s["payload_hex"])[:-4]
    h = None if topic == "stats" else header_of(s)
    with pytest.raises(gc.PayloadError) as e:
        gc.decode.decode(topic, h, payload)
    assert "bytes" in str(e.value)
