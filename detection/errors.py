"""Errors of the detection front end (DESIGN §4, §9)."""

from __future__ import annotations

from recordings.errors import QftrackError

__all__ = ["DetectionError", "RuleFileError"]


class DetectionError(QftrackError):
    """Bad input to the detection front end: a scan, a pose, a grid query or a config value."""


class RuleFileError(QftrackError):
    """A rule file cannot be read or does not validate (the message names the rule and field)."""
