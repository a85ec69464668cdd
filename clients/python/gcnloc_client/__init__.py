"""gcnloc-client: a client of a gcnloc pipeline on the official iceoryx2 Python binding.

- `protocol`: the constants and layouts, checked field by field against
  `gcnloc protocol --json` (`check_protocol`);
- `decode`: typed decoders of every payload (frames and vectors as numpy arrays over the
  sample, image lists, graphs, localizations, stats);
- `pipeline`: `Pipeline` (a namespace's topics), `Input` / `Output` (readers and writers with
  gcnloc's wake-up events, new-reader wait and gap counting), the stats reports;
- `teacher`: `Teacher`, an outside teacher for a map from a descriptor function.

docs/clients.md in the gcnloc repository is the guide."""

from . import decode
from .decode import Graph, Localization, PayloadError, Pose, Stats
from .pipeline import LOSSY_READER, Args, Input, Output, Pipeline, Received, release_namespace
from .protocol import (
    ATTRIBUTE_NAMES, ATTRIBUTES, BYTES, CLASS_ID8, DISTANCE, EXIT_BAD_INPUT, F32, FINISHED,
    GRAPH_KINDS, GRAY8, NEAREST_IMAGES, NO_CLASS, NO_FRAME, RANK, RAW, READY, RECIPROCAL_RANK,
    RGB8, SPARSE_IDS, STOPPING, FrameHeader, ProtocolMismatch, StatsMessage, bundled_protocol,
    check_protocol, protocol,
)
from .teacher import Teacher, TeacherError, map_info, reciprocal_ranks, student_reads

__version__ = "0.1.0"
