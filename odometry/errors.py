"""Errors of the odometry package."""

from __future__ import annotations

from recordings.errors import QftrackError

__all__ = ["OdometryError"]


class OdometryError(QftrackError):
    """Bad odometry input or configuration: a frame, a relations file, a mode, a mask."""
