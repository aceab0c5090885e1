"""Errors of the learning package (example sets, learner, experiments)."""

from __future__ import annotations

from recordings.errors import QftrackError

__all__ = ["LearningError"]


class LearningError(QftrackError):
    """Bad example sets, learner parameters or experiment files."""
