"""The tracker's Track snapshots carry every field, with plain Python values."""

from __future__ import annotations

import dataclasses

import numpy as np

from tracker.config import TrackerConfig
from tracker.tracker import MultiTargetTracker
from tracker.types import LegMeasurement, Track


def test_tracker_snapshots_carry_every_field():
    trk = MultiTargetTracker(TrackerConfig())
    out = []
    for k in range(6):
        legs = [LegMeasurement(0.1 * k + 0.15, 0.0, "mp", 0.9),
                LegMeasurement(0.1 * k - 0.15, 0.02, "mp", 0.8)]
        out = trk.step(legs, 0.1 * k)
    assert out
    names = {f.name for f in dataclasses.fields(Track)}
    for t in out:
        assert set(vars(t)) == names
        same = Track(**{n: getattr(t, n) for n in names})
        assert repr(same) == repr(t)
        assert isinstance(t.x, float) and isinstance(t.p_moving, float) and isinstance(t.moving, bool)
