"""Recorded runs: the data model, readers and writers, ground truth, the simulator.

``open_run(path, **options)`` opens a ``.npz`` run, a ROS1 bag, a ROS2 bag folder or a
CARMEN log for streaming; ``write_run(path, frames)`` writes ``.npz`` / ROS1 / ROS2
(see :mod:`recordings.readers`, ``docs/formats.md``).
"""

from recordings.errors import QftrackError, RecordingError
from recordings.model import (CLASS_CODES, CLASS_NAMES, NO_RETURN, Frame, FrameTruth, LaserInfo,
                              LaserScan, LegTruth, MergedScan, PersonTruth, Run, RunInfo,
                              merge_scans)
from recordings.readers import open_run, write_run
from recordings.truth import segment_true_class

__all__ = [
    "CLASS_CODES", "CLASS_NAMES", "NO_RETURN", "Frame", "FrameTruth", "LaserInfo", "LaserScan",
    "LegTruth", "MergedScan", "PersonTruth", "QftrackError", "RecordingError", "Run", "RunInfo",
    "merge_scans", "open_run", "write_run", "segment_true_class",
]
