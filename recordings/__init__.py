"""Recorded runs: the data model, readers and writers, ground truth, the simulator.

``open_run(path, **options)`` opens a ``.npz`` run, a ROS1 bag, a ROS2 bag folder or a
CARMEN log for streaming; ``write_run(path, frames)`` writes ``.npz`` / ROS1 / ROS2
(see :mod:`recordings.readers`, ``docs/formats.md``).
"""

from recordings.errors import QftrackError, RecordingError
from recordings.model import (CLASS_CODES, CLASS_NAMES, NO_RETURN, Frame, FrameTruth, LaserInfo,
                              LaserScan, LegTruth, MergedScan, PersonTruth, Run, RunInfo,
                              merge_scans)

__all__ = [
    "CLASS_CODES", "CLASS_NAMES", "NO_RETURN", "Frame", "FrameTruth", "LaserInfo", "LaserScan",
    "LegTruth", "MergedScan", "PersonTruth", "QftrackError", "RecordingError", "Run", "RunInfo",
    "merge_scans", "open_run", "write_run", "frame_differences", "segment_true_class",
]


def open_run(path, **options):  # type: ignore[no-untyped-def]
    """Open a recorded run, choosing the reader from the file (see ``recordings.readers``)."""
    from recordings.readers import open_run as _open

    return _open(path, **options)


def write_run(path, frames, *, overwrite=False, **options):  # type: ignore[no-untyped-def]
    """Write frames as ``.npz``, a ROS1 ``.bag`` or a ROS2 bag folder (``recordings.readers``)."""
    from recordings.readers import write_run as _write

    return _write(path, frames, overwrite=overwrite, **options)


def frame_differences(a, b, **options):  # type: ignore[no-untyped-def]
    """What differs between two frames (``recordings.readers.frame_differences``)."""
    from recordings.readers import frame_differences as _diff

    return _diff(a, b, **options)


def segment_true_class(beam_class_codes):  # type: ignore[no-untyped-def]
    """True class ('mp'/'sp'/'so') of a segment from its beams' codes (``recordings.truth``)."""
    from recordings.truth import segment_true_class as _cls

    return _cls(beam_class_codes)
