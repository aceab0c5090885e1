"""Pruning KISS-ICP's local map of the points the current scan sees through (issue 8)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odometry import LaserOdometry, OdometryConfig
from odometry.errors import OdometryError
from odometry.registration import seen_through
from recordings.simulate import simulate


def _seen_through_reference(points, bearing, ranges, valid, margin, wraps):
    """Straight from the definition, one point at a time."""
    n = len(bearing)
    out = np.zeros(len(points), bool)
    steps = np.diff(np.sort(bearing))
    step = float(np.median(steps))
    for i, (x, y) in enumerate(points):
        b, r = math.atan2(y, x), math.hypot(x, y)
        if wraps:
            gaps = [abs((bb - b + math.pi) % (2 * math.pi) - math.pi) for bb in bearing]
        else:
            gaps = [abs(bb - b) for bb in bearing]
        order = np.argsort(bearing, kind="stable")
        pos = {int(k): j for j, k in enumerate(order)}  # beam -> rank in bearing order
        k = int(np.argmin(gaps))
        if gaps[k] > 1.5 * step:
            continue
        j = pos[k]
        ranks = [(j - 1) % n, j, (j + 1) % n] if wraps else [max(j - 1, 0), j, min(j + 1, n - 1)]
        beams = [int(order[q]) for q in ranks]
        if all(valid[q] and math.isfinite(ranges[q]) and ranges[q] > r + margin for q in beams):
            out[i] = True
    return out


def _circle_scan(n: int, radius: float, start: float = -math.pi):
    bearing = start + (2 * math.pi / n) * np.arange(n)
    return bearing, np.full(n, radius), np.ones(n, bool)


def test_points_in_front_of_a_wall_are_seen_through_and_the_wall_is_not():
    bearing, ranges, valid = _circle_scan(720, 5.0)
    valid[10:20] = False  # no return there: unknown, keep
    ranges[10:20] = np.nan
    pts = np.array([[3.0, 0.0], [0.0, 4.6], [5.0, 0.0], [0.0, -7.0], [-4.75, 0.0]])
    b_bad = bearing[15]
    pts = np.vstack([pts, [[2.0 * math.cos(b_bad), 2.0 * math.sin(b_bad)]]])
    got = seen_through(pts, bearing, ranges, valid, margin=0.3)
    # 3 m and 4.6 m are in front of the 5 m wall; on the wall, behind it, within the margin
    # and where the beams have no return are kept
    assert got.tolist() == [True, True, False, False, False, False]


def test_seen_through_matches_the_reference_on_random_scans():
    rng = np.random.default_rng(8)
    for wraps, n in ((True, 360), (False, 181)):
        span = 2 * math.pi if wraps else math.pi
        bearing = -span / 2 + (span / n) * np.arange(n)
        if wraps:
            bearing[0] = math.pi  # the merged scan's first beam may sit at +π
        ranges = rng.uniform(0.5, 10.0, n)
        valid = rng.random(n) > 0.1
        ranges[~valid] = np.nan
        pts = rng.uniform(-11, 11, (400, 2))
        got = seen_through(pts, bearing, ranges, valid, 0.3, wraps)
        want = _seen_through_reference(pts, bearing, ranges, valid, 0.3, wraps)
        assert got.tolist() == want.tolist()
        assert 0 < got.sum() < len(pts)


def test_pruning_bounds_the_map_and_keeps_the_trajectory():
    run = simulate("hall", seed=11, duration=30.0)
    frames = list(run)
    truth = np.array([f.truth.robot_pose for f in frames])[:, :2]
    settings = {"off": OdometryConfig(map_prune_interval=0),
                "at once": OdometryConfig(map_prune_interval=50, map_prune_hits=1),
                "three in a row": OdometryConfig(map_prune_interval=50)}
    assert settings["three in a row"].map_prune_hits == 3  # the default rule once pruning is on
    out = {}
    for name, cfg in settings.items():
        odo = LaserOdometry("kiss", cfg)
        poses = np.array([odo.register(f).pose[:2] for f in frames])
        out[name] = (len(odo._kiss.local_map.point_cloud()), odo.pruned,
                     float(np.hypot(*(poses - truth).T).mean()))
    n_all, pruned_off, err_off = out["off"]
    assert pruned_off == 0
    for name in ("at once", "three in a row"):
        n_pruned, pruned_on, err_on = out[name]
        assert pruned_on > 0 and n_pruned < n_all, name
        assert err_on < err_off + 0.01, name  # the registration does not get worse by more than 1 cm
    assert out["at once"][0] < 0.8 * n_all  # walkers' traces removed
    assert out["three in a row"][1] < out["at once"][1]  # fewer points go


def test_prune_config_is_checked():
    with pytest.raises(OdometryError, match="map_prune_interval"):
        OdometryConfig(map_prune_interval=-1)
    with pytest.raises(OdometryError, match="map_prune_interval"):
        OdometryConfig(map_prune_interval=True)
    with pytest.raises(OdometryError, match="map_prune_margin"):
        OdometryConfig(map_prune_margin=-0.1)


def _ring_scan(radius: float, near: dict[int, float] | None = None):
    """A 720-beam 360° scan of a round wall of ``radius`` m around the robot (beam i at
    i · 0.5°), with some beams returning at ``near[i]`` m instead."""
    from recordings.model import merge_scans, LaserScan

    ranges = np.full(720, radius)
    for i, r in (near or {}).items():
        ranges[i] = r
    scan = LaserScan(0.0, ranges, 0.0, math.radians(0.5), 0.05, 30.0)
    return merge_scans((scan,))


def _map_with(points: np.ndarray, config: OdometryConfig) -> LaserOdometry:
    odo = LaserOdometry("kiss", config)
    odo._kiss.local_map.add_points(np.column_stack((points, np.zeros(len(points)))))
    return odo


def _wall_and_leg():
    bearings = np.radians(np.arange(0.0, 360.0, 5.0))
    wall = 5.0 * np.column_stack((np.cos(bearings), np.sin(bearings)))
    leg = np.array([[2.0, 0.0], [0.0, 1.0]])  # bearing 0 at 2 m, bearing 90° at 1 m
    return wall, leg


def _has(odo: LaserOdometry, p) -> bool:
    pts = odo._kiss.local_map.point_cloud()[:, :2]
    return bool((np.hypot(*(pts - np.asarray(p)).T) < 1e-9).any())


def test_a_point_goes_after_the_given_consecutive_sightings_through_it():
    wall, leg = _wall_and_leg()
    odo = _map_with(np.vstack((wall, leg)), OdometryConfig(map_prune_interval=1, map_prune_hits=3))
    free = _ring_scan(5.0)
    odo._prune_map(free)
    odo._prune_map(free)
    assert _has(odo, leg[0]) and _has(odo, leg[1]) and odo.pruned == 0
    # the leg at bearing 0 is back (its beam returns at 2 m): its count starts again
    odo._prune_map(_ring_scan(5.0, {0: 2.0}))
    assert _has(odo, leg[0]) and not _has(odo, leg[1]) and odo.pruned == 1
    odo._prune_map(free)
    odo._prune_map(free)
    assert _has(odo, leg[0])
    odo._prune_map(free)
    assert not _has(odo, leg[0]) and odo.pruned == 2
    assert all(_has(odo, p) for p in wall)  # the wall is never seen through
    assert odo._seen == {}


def test_one_sighting_prunes_at_once_and_the_range_limits_what_is_pruned():
    wall, leg = _wall_and_leg()
    odo = _map_with(np.vstack((wall, leg)), OdometryConfig(map_prune_interval=1, map_prune_hits=1))
    odo._prune_map(_ring_scan(5.0))
    assert not _has(odo, leg[0]) and not _has(odo, leg[1]) and odo.pruned == 2
    odo = _map_with(np.vstack((wall, leg)), OdometryConfig(map_prune_interval=1, map_prune_hits=1,
                                                         map_prune_range=1.5))
    odo._prune_map(_ring_scan(5.0))
    assert _has(odo, leg[0]) and not _has(odo, leg[1]) and odo.pruned == 1  # 2 m is beyond 1.5 m


def test_the_new_map_fields_are_checked():
    with pytest.raises(OdometryError, match="map_prune_hits"):
        OdometryConfig(map_prune_hits=0)
    with pytest.raises(OdometryError, match="map_prune_range"):
        OdometryConfig(map_prune_range=-1.0)
    with pytest.raises(OdometryError, match="heap_trim_interval"):
        OdometryConfig(heap_trim_interval=-5)
    with pytest.raises(OdometryError, match="heap_trim_interval"):
        OdometryConfig(heap_trim_interval=1.5)
