"""The data model: a frame's merged scan is computed once, shared read-only, and not pickled."""

from __future__ import annotations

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


def _same_bits(a, b, name):
    assert a.dtype == b.dtype, name
    assert a.shape == b.shape, name
    assert a.tobytes() == b.tobytes(), name


@pytest.mark.parametrize("seed", range(8))
def test_one_laser_merge_gives_the_reference_bits(seed):
    from recordings.model import FrameTruth, LaserScan, _merge_scans_reference

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 900))
    dtype = np.float32 if seed % 3 == 2 else np.float64
    ranges = rng.uniform(-1.0, 40.0, n).astype(dtype)
    ranges[rng.random(n) < 0.1] = np.nan
    ranges[rng.random(n) < 0.05] = np.inf
    ranges[rng.random(n) < 0.05] = 0.0
    inc = float(rng.choice([2 * np.pi / n, np.deg2rad(0.5), -np.deg2rad(0.25)]))
    mount = (0.0, 0.0, 0.0) if seed % 2 else tuple(rng.uniform(-0.5, 0.5, 3))
    sc = LaserScan(0.1 * seed, ranges, float(rng.uniform(-np.pi, 0.0)), inc, 0.05, 30.0, mount)
    truth = None
    if seed % 4 == 1:
        truth = FrameTruth(frame="robot", beam_class=(rng.integers(-1, 3, n).astype(np.int8),),
                           beam_object=(rng.integers(-1, 9, n),))
    for _ in range(2):  # the geometry made, then read from the cache
        got, want = merge_scans((sc,), truth), _merge_scans_reference((sc,), truth)
        assert got.wraps == want.wraps
        for name, value in vars(want).items():
            if isinstance(value, np.ndarray):
                _same_bits(getattr(got, name), value, name)
            else:
                assert getattr(got, name) == value, name
    if truth is not None:  # the truth's own arrays are copied, not shared
        assert got.beam_class is not truth.beam_class[0]


def test_one_laser_merge_kernel_gives_the_reference_bits_on_many_scans():
    """The compiled one-laser path (validity, end points, ranges in one loop; numpy's own
    arctan2 written over the valid beams) against the reference on scans of every kind; the
    geometry cache shared by keys equal in value (an int and a float angle)."""
    from recordings.model import LaserScan, _merge_kernel, _merge_scans_reference

    pytest.importorskip("numba")
    assert _merge_kernel() is not None
    rng = np.random.default_rng(31)
    for k in range(150):
        n = int(rng.integers(1, 1100))
        ranges = rng.uniform(-1.0, 45.0, n) * 10.0 ** rng.uniform(-3, 0, n)
        for value, share in ((np.nan, 0.08), (np.inf, 0.04), (-np.inf, 0.02), (0.0, 0.04),
                             (-0.0, 0.02), (1e-310, 0.01)):
            ranges[rng.random(n) < share] = value
        inc = float(rng.choice([2 * np.pi / n, np.deg2rad(0.5), -np.deg2rad(0.25), 1e-3]))
        mount = [(0.0, 0.0, 0.0), (0, 0, 0), tuple(rng.uniform(-0.5, 0.5, 3)),
                 (0.2, -0.1, float(rng.uniform(-4, 4)))][k % 4]
        angle_min = [0, 0.0, float(rng.uniform(-np.pi, 0.0)), -np.pi][k % 4]
        lo, hi = [(0.05, 30.0), (0, 40), (0.5, 8.0)][k % 3]
        sc = LaserScan(0.1 * k, ranges, angle_min, inc, lo, hi, mount)
        got, want = merge_scans((sc,), None), _merge_scans_reference((sc,), None)
        assert got.wraps == want.wraps and got.beam_class is None
        for name, value in vars(want).items():
            if isinstance(value, np.ndarray):
                _same_bits(getattr(got, name), value, name)
