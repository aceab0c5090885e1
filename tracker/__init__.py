"""qftrack's tracker: legs fused into person tracks (the tracking core, DESIGN §7).

:class:`MultiTargetTracker` is fed with :class:`LegMeasurement` per frame, configured by
:class:`TrackerConfig`, and returns :class:`Track` snapshots. The core imports none of
``recordings``, ``odometry``, ``detection`` and ``learning``; the application on top of
everything (pipeline, outputs, run settings, evaluation, metrics, oracle, plots, batch, CLI)
is :mod:`tracker.app`. The names are imported lazily so that ``qftrack --help`` (which
reads ``__version__``) does not load scipy and filterpy.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"
__all__ = ["__version__", "LegMeasurement", "MultiTargetTracker", "PersonCandidate", "Track",
           "TrackerConfig", "TrackerError"]

_LAZY = {
    "LegMeasurement": "tracker.types",
    "PersonCandidate": "tracker.types",
    "Track": "tracker.types",
    "TrackerConfig": "tracker.config",
    "TrackerError": "tracker.errors",
    "MultiTargetTracker": "tracker.tracker",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'tracker' has no attribute {name!r}")
