"""A missed track walks with its group (TrackerConfig.group_radius / group_velocity_blend)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tracker import LegMeasurement, MultiTargetTracker, TrackerConfig, TrackerError
from tracker.motion import CVMotion, IMMMotion
from tracker.motion_batch import blend_velocity_many

from . import oracles


def _motions(rng):
    R = np.eye(2) * 0.01
    cv = CVMotion(rng.normal(size=2), R, 1.5, 1.0)
    imm = IMMMotion(rng.normal(size=2), R, 1.5, 0.05, 0.1, 1.0, p_cv=0.7)
    for m in (cv, imm):
        oracles.predict(m, 0.1)
        oracles.update(m, rng.normal(size=2), R)
    return cv, imm


def test_blend_velocity_moves_the_velocity_only():
    rng = np.random.default_rng(3)
    cv, imm = _motions(rng)
    v = np.array([[1.0, -0.5], [0.3, 0.8]])
    before = [(m.x.copy(), m.P.copy()) for m in (cv, imm)]
    cv_mode = imm.cv.x[:, 0].copy()
    static_mode = imm.static.x[:, 0].copy()
    blend_velocity_many([cv, imm], v, 0.7)
    # CV: v ← 0.3 v + 0.7 v_group, position and covariance untouched
    np.testing.assert_allclose(cv.x[2:], 0.3 * before[0][0][2:] + 0.7 * v[0], atol=1e-12)
    np.testing.assert_array_equal(cv.x[:2], before[0][0][:2])
    np.testing.assert_array_equal(cv.P, before[0][1])
    # IMM: only the constant-velocity mode moves; the estimate is Σ μ_r x_r again
    np.testing.assert_allclose(imm.cv.x[2:, 0], 0.3 * cv_mode[2:] + 0.7 * v[1], atol=1e-12)
    np.testing.assert_array_equal(imm.static.x[:, 0], static_mode)
    mu = imm.imm.mu
    np.testing.assert_allclose(imm.x, mu[0] * imm.cv.x[:, 0] + mu[1] * imm.static.x[:, 0],
                               atol=1e-12)
    np.testing.assert_array_equal(imm.P, before[1][1])


def _pair_legs(t: float, y: float, speed: float) -> list[LegMeasurement]:
    x = speed * t
    return [LegMeasurement(x - 0.1, y + 0.1), LegMeasurement(x + 0.1, y - 0.1)]


def _walk_side_by_side(config: TrackerConfig):
    """Two persons 0.6 m apart walk at 1 m/s for 2.8 s; then the group slows to 0.4 m/s and
    the second person is missed from frame 32 on (4 frames). Returns the second person's track speed at
    the end and the identities (coasting up to 5 misses, not the default 3: the 4 frames)."""
    tracker = MultiTargetTracker(dataclasses.replace(config, max_misses=5))
    t, x_a, x_b, v = 0.0, 0.0, 0.0, 1.0
    out = []
    for k in range(36):
        if k == 28:
            v = 0.4
        legs = [LegMeasurement(x_a - 0.1, 0.0), LegMeasurement(x_a + 0.1, 0.05)]
        if k < 32:
            legs += [LegMeasurement(x_b - 0.1, 0.6), LegMeasurement(x_b + 0.1, 0.65)]
        out = tracker.step(legs, t)
        t += 0.1
        x_a += v * 0.1
        x_b += v * 0.1
    second = [tr for tr in out if tr.confirmed and tr.y > 0.3]
    return second, x_b - 0.1 * v


@pytest.mark.parametrize("association", ["jpda", "gnn"])
def test_hidden_group_member_slows_down_with_its_group(association):
    with_group, x_true = _walk_side_by_side(TrackerConfig(association=association))
    alone, _ = _walk_side_by_side(TrackerConfig(association=association, group_radius=0.0))
    assert len(with_group) == 1 and len(alone) == 1
    # the missed track takes the detected neighbour's 0.4 m/s and stays on its person
    assert abs(with_group[0].vx - 0.4) < abs(alone[0].vx - 0.4)
    assert abs(with_group[0].x - x_true) < abs(alone[0].x - x_true)
    assert abs(with_group[0].x - x_true) < 0.15


def test_group_velocity_needs_a_near_detected_neighbour():
    far = TrackerConfig(group_radius=0.3)  # the neighbour is 0.6 m away: no pull
    off = TrackerConfig(group_radius=0.0)
    a, _ = _walk_side_by_side(far)
    b, _ = _walk_side_by_side(off)
    assert a[0].vx == pytest.approx(b[0].vx, abs=1e-12)
    assert a[0].x == pytest.approx(b[0].x, abs=1e-12)


@pytest.mark.parametrize("field, value, match", [
    ("group_radius", -0.1, "group_radius"),
    ("group_velocity_blend", 1.5, "group_velocity_blend"),
    ("group_velocity_blend", -0.2, "group_velocity_blend"),
])
def test_config_bad_group_fields(field, value, match):
    with pytest.raises(TrackerError, match=match):
        TrackerConfig(**{field: value})
