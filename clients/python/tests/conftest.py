"""Shared fixtures. Tests that need gcnloc's binaries find them through GCNLOC_ROOT (a
gcnloc checkout; its binaries in target/release, else target/debug, or the folder
GCNLOC_BIN_DIR names) and skip with a message saying so when it is not set."""

import os
import uuid
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


def _root():
    root = os.environ.get("GCNLOC_ROOT")
    return Path(root).resolve() if root else None


@pytest.fixture(scope="session")
def gcnloc_root():
    root = _root()
    if root is None:
        pytest.skip("needs gcnloc's binaries: set GCNLOC_ROOT to a built gcnloc checkout")
    return root


@pytest.fixture(scope="session")
def bin_dir(gcnloc_root):
    named = os.environ.get("GCNLOC_BIN_DIR")
    candidates = [Path(named)] if named else [gcnloc_root / "target/release",
                                              gcnloc_root / "target/debug"]
    for d in candidates:
        if (d / "gcnloc").exists():
            return d.resolve()
    pytest.skip(f"no gcnloc binary in {', '.join(map(str, candidates))}: build it "
                "(cargo build --release) or set GCNLOC_BIN_DIR")


@pytest.fixture(scope="session")
def gcnloc(bin_dir):
    return str(bin_dir / "gcnloc")


def unique_namespace(what):
    """A namespace of its own per test; it starts with `t` like the Rust suite's, so
    scripts/test.sh's check that nothing is left in /dev/shm covers it."""
    return f"tpy{what}{uuid.uuid4().hex[:8]}"


def shm_files(namespace):
    return sorted(f for f in os.listdir("/dev/shm") if f.startswith(f"gcnloc_{namespace}_"))
