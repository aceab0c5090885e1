"""The check / fusion stage and the corridor test, against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odometry import LaserOdometry, OdometryConfig, Pose2D
from odometry.registration import beam_times, correct_step, information_2d

GATES = dict(gate_translation=0.25, gate_translation_rel=0.5, gate_rotation=math.radians(20),
             degeneracy_ratio=0.05, degeneracy_full=0.3, translation_weight=1.0, gate_lateral=0.1)
ROUND = (1.0, 1.0, np.array([1.0, 0.0]))  # isotropic information: not degenerate


def test_gates_reject_large_corrections():
    step = Pose2D(0.2, 0.0, 0.0)
    ok = correct_step(Pose2D(0.05, 0.02, 0.01), step, ROUND, **GATES)
    assert ok.flags == () and tuple(ok.correction) == pytest.approx((0.05, 0.02, 0.01))
    # 0.25 + 0.5 * 0.2 = 0.35 m
    assert correct_step(Pose2D(0.36, 0.0, 0.0), step, ROUND, **GATES).flags == ("fallback_wheel",)
    # sideways: 0.1 + 0.5 * 0.2 = 0.2 m
    side = correct_step(Pose2D(0.0, 0.21, 0.0), step, ROUND, **GATES)
    assert side.flags == ("fallback_wheel",) and side.correction == Pose2D()
    assert correct_step(Pose2D(0.0, 0.0, math.radians(21)), step, ROUND, **GATES).flags == ("fallback_wheel",)


def test_corridor_blend_along_the_weak_direction():
    step = Pose2D(0.1, 0.0, 0.0)
    weak_x = (0.0, 1.0, np.array([1.0, 0.0]))  # nothing constrains x
    c = correct_step(Pose2D(0.08, 0.03, 0.0), step, weak_x, **GATES)
    assert c.flags == ("degenerate",) and tuple(c.correction) == pytest.approx((0.0, 0.03, 0.0))
    # ratio 0.175, halfway between 0.05 and 0.3: half of the correction along x is kept
    half = (0.175, 1.0, np.array([1.0, 0.0]))
    c = correct_step(Pose2D(0.08, 0.03, 0.0), step, half, **GATES)
    assert tuple(c.correction) == pytest.approx((0.04, 0.03, 0.0))
    assert correct_step(Pose2D(0.08, 0.03, 0.0), step, (0.31, 1.0, np.array([1.0, 0.0])),
                        **GATES).flags == ()


def test_translation_and_along_track_weights():
    step = Pose2D(0.2, 0.0, 0.0)
    g = dict(GATES, translation_weight=0.5)
    assert tuple(correct_step(Pose2D(0.1, 0.04, 0.02), step, ROUND, **g).correction) == \
        pytest.approx((0.05, 0.02, 0.02))
    g = dict(GATES, along_track_weight=0.0)
    assert tuple(correct_step(Pose2D(0.1, 0.04, 0.02), step, ROUND, **g).correction) == \
        pytest.approx((0.0, 0.04, 0.02))


def test_information_of_a_corridor_and_a_corner():
    x = np.linspace(-5, 5, 200)
    walls = np.concatenate([np.column_stack((x, np.full_like(x, -1.2))),
                            np.column_stack((x[::-1], np.full_like(x, 1.2)))])
    lo, hi, e = information_2d(walls, 0.3)
    assert lo / hi < 1e-6 and abs(e[0]) == pytest.approx(1.0)
    y = np.linspace(0, 5, 100)
    corner = np.concatenate([np.column_stack((x[100:], np.zeros(100))), np.column_stack((np.zeros(100), y))])
    lo, hi, _ = information_2d(corner, 0.3)
    assert lo / hi > 0.5
    assert information_2d(np.zeros((2, 2)), 0.3)[1] == 0.0


def test_beam_times_never_all_equal():
    t = beam_times(np.zeros(5, dtype=int), np.arange(5), np.array([5]))
    assert t.tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert beam_times(np.zeros(1, dtype=int), np.array([0]), np.array([1])).size == 0
    assert beam_times(np.zeros(3, dtype=int), np.array([2, 2, 2]), np.array([5])).size == 0


def test_stale_odometry_is_not_counted_twice(room_frames):
    """Odometry repeated for 3 scans, then catching up: the catch-up is not added on top of
    the motion the registration already found."""
    p, truth = Pose2D(), []
    for _ in range(14):
        truth.append(tuple(p))
        p = p @ Pose2D(0.1, 0.0, 0.02)
    odo = list(truth)
    for k in (6, 7, 8):
        odo[k] = odo[5]
    frames = room_frames(truth, odometry=odo, noise=0.003, seed=5)
    lo = LaserOdometry("kiss")
    res = [lo.register(f) for f in frames]
    assert all("odometry_stale" in res[k].flags for k in (6, 7, 8))
    assert "odometry_stale" not in res[9].flags
    for k in (8, 9, 13):
        assert math.hypot(res[k].pose.x - truth[k][0], res[k].pose.y - truth[k][1]) < 0.02


def _information_reference(xy, max_gap, min_gap=0.1):
    """Straight from the definition: each point paired with the first one at least ``min_gap``
    further along the scan, ``Σ n nᵀ`` of the unit normals of the pairs in range, and numpy's
    eigen-decomposition of it."""
    n, s = len(xy), [0.0]
    for k in range(1, n):
        s.append(s[-1] + math.hypot(*(xy[k] - xy[k - 1])))
    A, m = np.zeros((2, 2)), 0
    for i in range(n):
        j = next((j for j in range(n) if s[j] >= s[i] + min_gap), None)
        if j is None:
            continue
        d = xy[j] - xy[i]
        length = math.hypot(*d)
        if 0.5 * min_gap <= length < max_gap:
            normal = np.array([-d[1], d[0]]) / length
            A += np.outer(normal, normal)
            m += 1
    if m == 0:
        return 0.0, 0.0, None
    w, V = np.linalg.eigh(A)
    return max(w[0], 0.0), w[1], V[:, 0]


def test_information_matches_the_definition_on_random_scans():
    rng = np.random.default_rng(7)
    for k in range(200):
        n = int(rng.integers(3, 300))
        xy = np.cumsum(rng.normal(0.0, 0.05, (n, 2)), axis=0)
        if k % 4 == 0:  # nearly a straight wall
            xy[:, 1] *= 0.01 * rng.random()
        if k % 7 == 0:  # gaps wider than max_gap
            xy[n // 2:] += 1.0
        lo, hi, e = information_2d(xy, 0.3)
        lo_r, hi_r, e_r = _information_reference(xy, 0.3)
        assert (lo, hi) == pytest.approx((lo_r, hi_r), rel=1e-9, abs=1e-9)
        assert abs(math.hypot(*e) - 1.0) < 1e-12
        if e_r is not None and hi_r - lo_r > 1e-6:
            assert abs(float(e @ e_r)) == pytest.approx(1.0, abs=1e-6)
    # not C-contiguous input (a column slice) gives the same
    xy = np.cumsum(rng.normal(0.0, 0.05, (50, 3)), axis=0)
    assert information_2d(xy[:, :2], 0.3)[:2] == pytest.approx(information_2d(xy[:, :2].copy(), 0.3)[:2])


def test_adaptive_threshold_gets_the_model_deviation(room_frames):
    truth = [(0.05 * i, 0.0, 0.01 * i) for i in range(6)]
    odo = LaserOdometry("kiss", OdometryConfig(fixed_threshold=None))
    seen = []
    inner = odo._kiss.adaptive_threshold.update_model_deviation
    odo._kiss.adaptive_threshold.update_model_deviation = lambda d: (seen.append(d), inner(d))
    for f in room_frames(truth, odometry=truth):
        odo.register(f)
    assert len(seen) == 6 and all(d.shape == (4, 4) for d in seen)
