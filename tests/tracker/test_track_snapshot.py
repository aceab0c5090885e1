"""Track snapshots made without the frozen dataclass's ``__init__`` (``Track._of``, issue 8
speed) are the objects ``Track(**fields)`` makes: every field, nothing else, same values."""

from __future__ import annotations

import dataclasses

import numpy as np

from tracker.config import TrackerConfig
from tracker.tracker import MultiTargetTracker
from tracker.types import LegMeasurement, Track


def test_track_of_equals_the_dataclass_constructor():
    fields = dict(id=3, stamp=1.5, x=1.0, y=-2.0, vx=0.5, vy=0.0, covariance=np.eye(4),
                  moving=True, p_moving=0.8, confirmed=True, status="confirmed",
                  legs=(LegMeasurement(1.0, -2.0, "mp", 0.9),), mode_probability=0.7, hits=4,
                  misses=0, age=5, flags=("occluded",))
    a, b = Track._of(**fields), Track(**fields)
    assert type(a) is Track
    assert vars(a).keys() == vars(b).keys() == {f.name for f in dataclasses.fields(Track)}
    for name in vars(b):
        assert getattr(a, name) is getattr(b, name)
    assert repr(a) == repr(b) and a.speed == b.speed and a.position == b.position
    try:
        a.x = 0.0
    except dataclasses.FrozenInstanceError:
        pass
    else:  # pragma: no cover
        raise AssertionError("a snapshot must stay frozen")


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
