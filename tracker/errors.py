"""The errors of the tracker (DESIGN §7, §9).

:class:`TrackerError` derives from :class:`recordings.errors.QftrackError`, the root of every
qftrack error, so that the CLI prints it as one line. ``recordings.errors`` is a leaf module
with no dependencies; importing it is the one link from the tracking core to ``recordings``.
"""

from __future__ import annotations

from recordings.errors import QftrackError

__all__ = ["TrackerError"]


class TrackerError(QftrackError):
    """Bad tracker input (measurements, stamps) or an invalid tracker configuration."""
