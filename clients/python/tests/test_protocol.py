"""The layouts here against `gcnloc protocol --json`: the copy in the package, and with
GCNLOC_ROOT the binary's own."""

import copy
import json
import subprocess

import pytest

import gcnloc_client as gc


def test_the_bundled_protocol_matches_the_layouts():
    gc.check_protocol(gc.bundled_protocol())


@pytest.mark.parametrize("key", ["frame_header", "stats_message", "graph_prefix", "localization"])
def test_a_moved_field_is_a_mismatch_naming_the_layout(key):
    p = copy.deepcopy(gc.bundled_protocol())
    p[key]["fields"][1]["offset"] += 4
    with pytest.raises(gc.ProtocolMismatch) as e:
        gc.check_protocol(p)
    assert str(e.value).startswith(key)


def test_a_renamed_type_is_a_mismatch():
    p = copy.deepcopy(gc.bundled_protocol())
    p["frame_header"]["type_name"] = "FrameHeader"
    with pytest.raises(gc.ProtocolMismatch):
        gc.check_protocol(p)


def test_the_running_gcnloc_has_the_bundled_protocol(gcnloc):
    live = json.loads(subprocess.run([gcnloc, "protocol", "--json"], check=True,
                                     capture_output=True).stdout)
    gc.check_protocol(live)
    assert live == gc.bundled_protocol()
