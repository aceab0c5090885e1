"""SegmentBatch: compact patterns (one row per point), the padded view, sub-batches, joins."""

from __future__ import annotations

import numpy as np
import pytest

from detection.patterns import SegmentBatch


def _batch(rng, n_points, windows=3, lags=4):
    n_points = np.asarray(n_points)
    v = rng.random((int(n_points.sum()), windows, lags))
    v[:, :, lags - 1] = np.nan  # a lag without a grid yet
    n = len(n_points)
    return SegmentBatch(rng.random(n), n_points, rng.random(n), v)


def test_padded_view_puts_each_point_in_its_segment_row_and_back():
    rng = np.random.default_rng(1)
    b = _batch(rng, [2, 5, 1])
    P = b.pnew
    assert P.shape == (3, 3, 4, 5) and (b.windows, b.lags) == (3, 4)
    assert b.offsets.tolist() == [0, 2, 7, 8]
    for i, m in enumerate(b.n_points):
        for h in range(5):
            if h < m:
                np.testing.assert_array_equal(P[i, :, :, h], b.values[b.offsets[i] + h])
            else:
                assert np.isnan(P[i, :, :, h]).all()
    back = SegmentBatch.from_padded(b.gap, b.n_points, b.width, P)
    np.testing.assert_array_equal(back.values, b.values)
    assert b.pnew is P  # made once


def test_take_and_concatenate_keep_each_segments_points():
    rng = np.random.default_rng(2)
    b = _batch(rng, [3, 1, 4, 2])
    sub = b.take(np.array([2, 0]))
    assert sub.n_points.tolist() == [4, 3]
    np.testing.assert_array_equal(sub.values, np.concatenate([b.values[4:8], b.values[0:3]]))
    np.testing.assert_array_equal(sub.gap, b.gap[[2, 0]])
    np.testing.assert_array_equal(b.take(np.array([True, False, False, True])).values,
                                  np.concatenate([b.values[0:3], b.values[8:10]]))
    assert len(b.take(np.zeros(0, int))) == 0
    both = SegmentBatch.concatenate([sub, b])
    np.testing.assert_array_equal(both.values, np.concatenate([sub.values, b.values]))
    assert both.n_points.tolist() == [4, 3, 3, 1, 4, 2]
    with pytest.raises(ValueError, match="windows×lags differ"):
        SegmentBatch.concatenate([b, _batch(rng, [1], windows=2)])


def test_inconsistent_shapes_are_refused():
    rng = np.random.default_rng(3)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        SegmentBatch(np.zeros(2), np.array([2, 2]), np.zeros(2), rng.random((3, 2, 2)))
    with pytest.raises(ValueError, match="inconsistent shapes"):
        SegmentBatch(np.zeros(2), np.array([2, 2]), np.zeros(3), rng.random((4, 2, 2)))
    with pytest.raises(ValueError, match="from_padded"):
        SegmentBatch.from_padded(np.zeros(1), np.array([6]), np.zeros(1), rng.random((1, 2, 2, 5)))
