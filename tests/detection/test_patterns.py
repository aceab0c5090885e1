"""Compact patterns (one row per candidate point) and the padded SegmentBatch view."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from detection import CandidateBatch, DetectionConfig, PeopleDetector
from detection._kernels import HAVE_NUMBA
from detection.patterns import SegmentBatch, pad_patterns
from recordings.simulate import simulate


def _values(rng, n_points, windows=3, lags=4):
    v = rng.random((int(np.sum(n_points)), windows, lags))
    v[:, :, lags - 1] = np.nan  # a lag without a grid yet
    return v


def test_pad_patterns_puts_each_point_in_its_segment_row():
    rng = np.random.default_rng(1)
    n_points = np.array([2, 5, 1])
    v = _values(rng, n_points)
    P = pad_patterns(v, n_points)
    assert P.shape == (3, 3, 4, 5)
    offsets = np.concatenate(([0], np.cumsum(n_points)))
    for i, m in enumerate(n_points):
        for h in range(5):
            if h < m:
                assert np.array_equal(P[i, :, :, h], v[offsets[i] + h], equal_nan=True)
            else:
                assert np.isnan(P[i, :, :, h]).all()
    with pytest.raises(ValueError, match="values of shape"):
        pad_patterns(v[:4], n_points)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba")
def test_pad_kernel_equals_numpy_padding():
    from detection._kernels import pad_patterns as pad_numba
    rng = np.random.default_rng(2)
    for n_points in (np.array([3, 1, 7, 2]), np.array([1]), np.zeros(0, np.int64)):
        v = _values(rng, n_points, 5, 10)
        assert np.array_equal(pad_numba(v, n_points), pad_patterns(v, n_points), equal_nan=True)


def test_candidate_batch_builds_the_padded_view_once_when_read():
    rng = np.random.default_rng(3)
    n_points = np.array([4, 2])
    v = _values(rng, n_points)
    b = CandidateBatch(np.array([0.3, 0.1]), n_points, np.array([0.1, 0.05]), v,
                       np.array([5, 9]))
    assert "pnew" not in vars(b)  # not built yet
    assert (b.windows, b.lags, len(b)) == (3, 4, 2)
    assert np.array_equal(b.offsets, [0, 4, 6])
    P = b.pnew
    assert b.pnew is P and np.array_equal(P, pad_patterns(v, n_points), equal_nan=True)
    assert isinstance(b, SegmentBatch)
    sub = b.take(np.array([1]))
    assert np.array_equal(sub.pnew[0, :, :, :2], P[1, :, :, :2], equal_nan=True)
    joined = SegmentBatch.concatenate([b, sub])
    assert joined.pnew.shape == (3, 3, 4, 4)
    again = pickle.loads(pickle.dumps(b))
    assert np.array_equal(again.pnew, P, equal_nan=True)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        CandidateBatch(np.array([0.3]), n_points, np.array([0.1]), v)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        b.nothing  # noqa: B018


@pytest.mark.parametrize("engine", ["numpy", "numba"] if HAVE_NUMBA else ["numpy"])
def test_detector_batches_hold_the_patterns_compactly(engine):
    """The detector's batch: one row per candidate point, the same values as the padded view,
    and the compact array much smaller than the padded one on a simulated office frame."""
    det = PeopleDetector(DetectionConfig(), engine=engine)
    sizes = []
    for f in simulate("office", seed=3, duration=1.5):
        d = det.detect(f, f.truth.robot_pose)
        b = d.batch
        assert b.values.shape == (int(b.n_points.sum()), 5, 10)
        offs = b.offsets
        for k in range(len(b)):
            m = int(b.n_points[k])
            assert np.array_equal(b.pnew[k, :, :, :m].transpose(2, 0, 1),
                                  b.values[offs[k]:offs[k + 1]], equal_nan=True)
        sizes.append((b.values.size, b.pnew.size))
    assert sum(s[0] for s in sizes) < 0.5 * sum(s[1] for s in sizes)
