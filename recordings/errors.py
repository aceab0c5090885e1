"""The qftrack error hierarchy's root and the errors of recorded runs.

Every error qftrack raises on bad input derives from :class:`QftrackError`; the CLI
prints its message as one line and exits non-zero. Messages name the file, the frame
(or line) and the field, e.g. ``"run.bag: frame 12, field 'ranges': 360 values for 361 angles"``.
"""

from __future__ import annotations

__all__ = ["QftrackError", "RecordingError", "where"]


class QftrackError(Exception):
    """Base class of every error qftrack raises on bad input or configuration."""


class RecordingError(QftrackError):
    """A recorded run cannot be read, written, or is inconsistent."""


def where(path: object = None, frame: int | None = None, field: str | None = None,
          line: int | None = None) -> str:
    """Format the location prefix of an error message: ``file: frame N, field 'x'``."""
    parts = []
    if frame is not None:
        parts.append(f"frame {frame}")
    if line is not None:
        parts.append(f"line {line}")
    if field is not None:
        parts.append(f"field {field!r}")
    head = str(path) if path is not None else "<run>"
    return f"{head}: {', '.join(parts)}" if parts else head
