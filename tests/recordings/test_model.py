"""The data model: a frame's merged scan is computed once, shared read-only, and not pickled."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from recordings.model import merge_scans
from recordings.simulate import simulate


@pytest.fixture(scope="module")
def frame():
    return next(iter(simulate("office", seed=3, duration=0.3)))


def test_merged_is_computed_once_and_equals_merge_scans(frame):
    first = frame.merged()
    assert frame.merged() is first
    fresh = merge_scans(frame.scans, frame.truth)
    for name, value in vars(fresh).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(getattr(first, name), value, err_msg=name)


def test_merged_arrays_are_read_only(frame):
    scan = frame.merged()
    with pytest.raises(ValueError, match="read-only"):
        scan.ranges[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        scan.valid[:] = False


def test_pickle_leaves_the_cache_behind(frame):
    frame.merged()
    copy = pickle.loads(pickle.dumps(frame))
    assert "_merged" not in vars(copy)
    np.testing.assert_array_equal(copy.merged().ranges, frame.merged().ranges)
    assert copy.stamp == frame.stamp and len(copy.scans) == len(frame.scans)


def _merge_oracle(scans, truth=None):
    """Beam by beam, from the definition (DESIGN §2): the end point ``r (cos a, sin a)`` moved
    by the mount, its bearing and range around the robot origin (the beam's nominal bearing
    without a return); several lasers sorted by bearing in [−π, π)."""
    rows = []
    for k, sc in enumerate(scans):
        mx, my, mth = sc.mount
        for i, r in enumerate(np.asarray(sc.ranges, dtype=np.float64)):
            a = sc.angle_min + i * sc.angle_increment
            ok = bool(math.isfinite(r) and r > 0 and sc.range_min <= r <= sc.range_max)
            if ok:
                px, py = r * math.cos(a), r * math.sin(a)
                x = mx + math.cos(mth) * px - math.sin(mth) * py
                y = my + math.sin(mth) * px + math.cos(mth) * py
                bearing = math.atan2(y, x)
            else:
                x = y = math.nan
                bearing = mth + a
            if len(scans) > 1:
                bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
            cls = None if truth is None or truth.beam_class is None else int(truth.beam_class[k][i])
            rows.append((bearing, x, y, ok, k, i, cls))
    if len(scans) > 1:
        rows.sort(key=lambda row: row[0])  # (stable: ties keep the lasers' order)
    return rows


def _check_against_oracle(got, rows):
    assert len(got) == len(rows)
    want = np.array([r[:3] for r in rows], dtype=np.float64).reshape(-1, 3)
    np.testing.assert_allclose(got.bearing, want[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got.xy, want[:, 1:], rtol=1e-12, atol=1e-12)  # (NaN where NaN)
    np.testing.assert_allclose(got.ranges, np.hypot(want[:, 1], want[:, 2]), rtol=1e-12, atol=1e-12)
    assert got.valid.tolist() == [r[3] for r in rows]
    assert got.source.tolist() == [r[4] for r in rows] and got.beam.tolist() == [r[5] for r in rows]
    if rows and rows[0][6] is not None:
        assert got.beam_class.tolist() == [r[6] for r in rows]


@pytest.mark.parametrize("seed", range(12))
def test_one_laser_merge_matches_the_oracle(seed):
    from recordings.model import FrameTruth, LaserScan

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 900))
    dtype = np.float32 if seed % 3 == 2 else np.float64
    ranges = rng.uniform(-1.0, 40.0, n) * 10.0 ** rng.uniform(-3, 0, n)
    for value, share in ((np.nan, 0.08), (np.inf, 0.04), (-np.inf, 0.02), (0.0, 0.04), (-0.0, 0.02)):
        ranges[rng.random(n) < share] = value
    ranges = ranges.astype(dtype)
    inc = float(rng.choice([2 * np.pi / n, np.deg2rad(0.5), -np.deg2rad(0.25)]))
    mount = (0.0, 0.0, 0.0) if seed % 2 else tuple(rng.uniform(-0.5, 0.5, 3))
    sc = LaserScan(0.1 * seed, ranges, float(rng.uniform(-np.pi, 0.0)), inc, 0.05, 30.0, mount)
    truth = None
    if seed % 4 == 1:
        truth = FrameTruth(frame="robot", beam_class=(rng.integers(-1, 3, n).astype(np.int8),),
                           beam_object=(rng.integers(-1, 9, n),))
    got = merge_scans((sc,), truth)
    _check_against_oracle(got, _merge_oracle((sc,), truth))
    # one laser keeps its beam order; it wraps when its beams (and one more) go round
    assert got.beam.tolist() == list(range(n))
    assert got.wraps == (abs(inc) * (n + 1) >= 2 * np.pi - 1e-6)
    if truth is not None:  # the truth's own arrays are copied, not shared
        assert got.beam_class is not truth.beam_class[0]


def test_two_lasers_merge_in_bearing_order_and_wrap():
    """A front and a back laser of 180° each (the paper's robots): one 360° scan sorted by
    bearing around the robot origin, wrapping; a single 180° laser does not wrap."""
    from recordings.model import FrameTruth, LaserScan

    rng = np.random.default_rng(4)
    n = 361
    inc = np.pi / (n - 1)
    front = LaserScan(0.0, rng.uniform(0.5, 10.0, n), -np.pi / 2, inc, 0.05, 30.0, (0.2, 0.0, 0.0))
    r = rng.uniform(0.5, 10.0, n)
    r[::7] = np.nan
    back = LaserScan(0.0, r, -np.pi / 2, inc, 0.05, 30.0, (-0.2, 0.0, np.pi))
    truth = FrameTruth(frame="robot", beam_class=(np.zeros(n, np.int8), np.ones(n, np.int8)))
    got = merge_scans((front, back), truth)
    _check_against_oracle(got, _merge_oracle((front, back), truth))
    assert got.wraps and np.all(np.diff(got.bearing) >= 0)
    assert set(got.source.tolist()) == {0, 1}
    assert not merge_scans((front,)).wraps
    empty = merge_scans(())
    assert len(empty) == 0 and not empty.wraps
