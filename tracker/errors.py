"""The error of the tracking core (DESIGN §7, §9).

:class:`TrackerError` is a :class:`ValueError`: the tracking core imports nothing of the other
packages (not even ``recordings.errors``, the root of the other packages' errors), and the
``qftrack`` command line prints it as one line like every other qftrack error.
"""

from __future__ import annotations

__all__ = ["TrackerError"]


class TrackerError(ValueError):
    """Bad tracker input (measurements, stamps, scan) or an invalid tracker configuration."""
