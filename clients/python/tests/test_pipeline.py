"""Readers and writers over real iceoryx2 shared memory between two processes: what one
sends the other decodes, gaps are counted per publisher, the events wake the reader, and the
namespace's files are gone when the last node goes."""

import subprocess
import sys
import textwrap

import numpy as np

import gcnloc_client as gc
from conftest import shm_files, unique_namespace

WRITER = textwrap.dedent("""
    import sys, time
    import numpy as np
    import gcnloc_client as gc
    ns = sys.argv[1]
    with gc.Pipeline(ns, "py-writer") as pipe:
        out = pipe.publish("frame/rgb", 4 * 3 * 2)
        sys.stdout.write("open\\n"); sys.stdout.flush()
        sys.stdin.readline()                      # the reader is there
        for i in (0, 1, 2, 4, 5):                 # frame 3 never sent
            h = gc.FrameHeader(frame_id=i, width=4, height=2, pixel_format=gc.RGB8,
                               attribute=gc.ATTRIBUTES["rgb"], id_stride=1,
                               class_id=gc.NO_CLASS)
            out.send(h, np.full((2, 4, 3), i, dtype=np.uint8))
        sys.stdout.write("sent\\n"); sys.stdout.flush()
        sys.stdin.readline()
""")


def test_frames_between_processes_decode_and_gaps_are_counted():
    ns = unique_namespace("pipe")
    writer = subprocess.Popen([sys.executable, "-c", WRITER, ns], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout.readline() == "open\n"
        with gc.Pipeline(ns, "py-reader") as pipe:
            frames = pipe.subscribe("frame/rgb")
            writer.stdin.write("go\n")
            writer.stdin.flush()
            got = []
            while len(got) < 5:
                r = frames.take(5.0)
                assert r is not None, f"only {len(got)} of 5 frames arrived"
                with r:
                    assert r.header.publisher_pid == writer.pid
                    pixels = r.decode()
                    assert pixels.shape == (2, 4, 3)
                    assert np.all(pixels == r.header.frame_id)
                    got.append(r.header.frame_id)
            assert got == [0, 1, 2, 4, 5]
            assert frames.lost == 1
            assert writer.stdout.readline() == "sent\n"
            writer.stdin.write("end\n")
            writer.stdin.flush()
            assert writer.wait(10) == 0
        assert shm_files(ns) == [], "the last node left the namespace's files behind"
    finally:
        if writer.poll() is None:
            writer.kill()


def test_stats_reports_reach_a_reader():
    ns = unique_namespace("stats")
    import iceoryx2 as iox2
    with gc.Pipeline(ns, "py-stats", instance=0) as pipe:
        service = gc.pipeline._with_limits(
            pipe.node.service_builder(pipe._service_name("stats"))
            .publish_subscribe(gc.StatsMessage), pipe._topic("stats")["limits"]).open_or_create()
        reader = service.subscriber_builder().create()
        pipe.counts["processed"] = 3
        pipe.report(gc.READY, last_frame_id=2)
        sample = reader.receive()
        assert sample is not None
        import ctypes
        raw = bytes((ctypes.c_uint8 * ctypes.sizeof(gc.StatsMessage)).from_address(
            sample.payload_ptr))
        s = gc.decode.stats(raw)
        assert (s.service, s.state, s.counts["processed"], s.last_frame_id) == (
            "py-stats", "ready", 3, 2)
        sample.delete()
        reader.delete()
        del service, iox2
    assert shm_files(ns) == []
