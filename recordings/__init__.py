"""Recorded runs: the data model, readers and writers, ground truth, the simulator."""

from recordings.errors import QftrackError, RecordingError
from recordings.model import (CLASS_CODES, CLASS_NAMES, Frame, FrameTruth, LaserInfo, LaserScan,
                              LegTruth, MergedScan, PersonTruth, Run, RunInfo, merge_scans)

__all__ = [
    "CLASS_CODES", "CLASS_NAMES", "Frame", "FrameTruth", "LaserInfo", "LaserScan", "LegTruth",
    "MergedScan", "PersonTruth", "QftrackError", "RecordingError", "Run", "RunInfo",
    "merge_scans", "open_run",
]


def open_run(path, **options):
    """Open a recorded run, choosing the reader from the file (see ``recordings.readers``)."""
    from recordings.readers import open_run as _open

    return _open(path, **options)
