"""docs/clients.md run as written: its outside teacher (the Python block, which must be
clients/python/examples/thumbnail_teacher.py), its pipeline (the TOML block) and its command,
in a folder laid out like a checkout with the map its commands make (the summer frames, HOG,
RGB and Canny, the default student), on the winter frames. Needs GCNLOC_ROOT."""

import json
import os
import subprocess
import sys

import pytest

from conftest import shm_files, unique_namespace


def block(doc, opening):
    """The fenced block that starts with `opening` (its first lines)."""
    at = doc.index(opening)
    return doc[at:doc.index("```", at)]


@pytest.fixture(scope="module")
def doc(gcnloc_root):
    return (gcnloc_root / "docs/clients.md").read_text()


def test_the_documented_teacher_is_the_example_file(doc, gcnloc_root):
    python = block(doc, '"""An outside teacher in Python')
    example = (gcnloc_root / "clients/python/examples/thumbnail_teacher.py").read_text()
    assert python == example, "docs/clients.md's teacher differs from the example file"


RUN = "target/release/gcnloc run pipelines/outside-teacher.toml"


def commands(doc):
    """The doc's commands that make the outside teacher's map and run it, one per line."""
    opening = "target/release/gcnloc build-map"
    lines = block(doc, opening).strip().splitlines()
    assert lines[-1] == RUN, lines
    return lines


@pytest.fixture(scope="module")
def demo_tree(tmp_path_factory, gcnloc_root, bin_dir, doc):
    """A folder laid out like a checkout: data, .venv (this Python's), target/release (the
    binaries under test), pipelines/, and the map the doc's own commands make before the
    run (maps/summer-hog.gcnloc: HOG, RGB and Canny of the summer frames, the default
    student)."""
    tree = tmp_path_factory.mktemp("demo-tree")
    (tree / "maps").mkdir()
    (tree / "pipelines").mkdir()
    (tree / "target").mkdir()
    os.symlink(gcnloc_root / "data", tree / "data")
    os.symlink(bin_dir, tree / "target/release")
    os.symlink(os.path.dirname(os.path.dirname(os.path.abspath(sys.executable))), tree / ".venv")
    made = commands(doc)[:-1]
    assert [c.split()[1] for c in made] == ["build-map", "train"], made
    for cmd in made:
        out = subprocess.run(cmd.split(), cwd=tree, capture_output=True, text=True)
        assert out.returncode == 0, cmd + "\n" + out.stderr
    return tree


def test_the_documented_outside_teacher_localizes_with_the_default_student(doc, demo_tree):
    python = block(doc, '"""An outside teacher in Python')
    toml = block(doc, '[[service]]\nname = "py-teacher"')
    command = commands(doc)[-1].split()
    example = demo_tree / "clients/python/examples/thumbnail_teacher.py"
    example.parent.mkdir(parents=True)
    example.write_text(python)
    ns = unique_namespace("doc")
    (demo_tree / "pipelines/outside-teacher.toml").write_text(f'namespace = "{ns}"\n{toml}')
    summary = demo_tree / "summary.json"
    out = subprocess.run(command + ["--summary-json", str(summary)], cwd=demo_tree,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    v = json.loads(summary.read_text())
    topics = {t["topic"]: t for t in v["topics"]}
    answers, graphs = topics["localization"], topics["graph"]
    # One answer per graph of the 500 winter frames (W = 10 frame sequences).
    assert answers["received"] == graphs["received"] >= 270, v
    for t in ("rank/rgb", "rank/canny", "images/rgb", "images/canny"):
        assert topics[t]["received"] == 500, (t, v)
    # The thumbnails place frames well above chance.
    assert topics["rank/rgb"]["top1"] > 0.2, v
    print(f"py-teacher: rank/rgb top-1 {topics['rank/rgb']['top1']:.3f}, student top-1 "
          f"{answers.get('top1')}, {answers['received']} localizations")
    assert shm_files(ns) == []
