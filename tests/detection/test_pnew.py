"""P_new (paper Eq. 1–3, 16–17): direct loops over cells vs the max-filter code."""

from __future__ import annotations

import numpy as np
import pytest

from detection import DetectionConfig, DetectionError
from detection.grid import OccupancyGrids, logit
from detection.pnew import pnew_at_cells, pnew_grid, pnew_summary, segment_patterns


def eq1(p_now, p_ref, i, j):
    """Eq. 1: P_new^{ij}(t, t') = P_occ^{ij}(t) · (1 − P_occ^{ij}(t'))."""
    return p_now[i, j] * (1.0 - p_ref[i, j])


def eq2(p_now, p_ref, i, j, w, outside=0.5):
    """Eq. 2: the minimum over the (2w+1)² window of P_occ^{ij}(t)·(1 − P_occ^{i+k,j+l}(t'))
    (cells outside the grid unknown, P = 0.5)."""
    best = np.inf
    for k in range(-w, w + 1):
        for l in range(-w, w + 1):
            a, b = i + k, j + l
            q = p_ref[a, b] if 0 <= a < p_ref.shape[0] and 0 <= b < p_ref.shape[1] else outside
            best = min(best, p_now[i, j] * (1.0 - q))
    return best


@pytest.mark.parametrize("w", [0, 1, 3])
def test_pnew_grid_matches_eq2_loops(w):
    rng = np.random.default_rng(w)
    p_now, p_ref = rng.random((17, 13)), rng.random((17, 13))
    fast = pnew_grid(p_now, p_ref, w)
    for i in range(17):
        for j in range(13):
            assert fast[i, j] == pytest.approx(eq2(p_now, p_ref, i, j, w), abs=1e-12)
            if w == 0:
                assert fast[i, j] == pytest.approx(eq1(p_now, p_ref, i, j), abs=1e-12)


def _random_grids(seed, lags=4, pushes=6, grid_size=2.0, engine="auto"):
    rng = np.random.default_rng(seed)
    cfg = DetectionConfig(grid_size=grid_size, recenter_distance=0.5, lags=lags)
    g = OccupancyGrids(cfg, engine=engine)
    for _ in range(pushes):
        g.push_logodds(rng.uniform(logit(cfg.p_min), logit(cfg.p_max), (g.n_cells, g.n_cells)))
    return g, rng


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("seed", range(3))
def test_pnew_at_cells_matches_eq2_on_random_grids(seed, engine):
    g, rng = _random_grids(seed, engine=engine)
    W = 3
    cells = rng.integers(W, g.n_cells - W, size=(25, 2))
    fast = pnew_at_cells(g, cells, W)
    assert fast.shape == (25, W + 1, g.lags)
    p_now = g.probability(0)
    for lag in range(1, g.lags + 1):
        p_ref = g.probability(lag)
        for n, (i, j) in enumerate(cells):
            for w in range(W + 1):
                assert fast[n, w, lag - 1] == pytest.approx(eq2(p_now, p_ref, i, j, w), abs=1e-6)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_missing_lags_are_nan_and_cells_near_border_rejected(engine):
    g, rng = _random_grids(0, lags=5, pushes=3, engine=engine)
    out = pnew_at_cells(g, np.array([[10, 10]]), 2)
    assert np.isfinite(out[:, :, :2]).all() and np.isnan(out[:, :, 2:]).all()
    with pytest.raises(DetectionError, match="border"):
        pnew_at_cells(g, np.array([[1, 10]]), 2)
    with pytest.raises(DetectionError, match="border"):
        pnew_at_cells(g, np.array([[10, g.n_cells + 3]]), 2)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_segment_patterns_eq3_and_summaries_eq16_17(engine):
    g, rng = _random_grids(7, engine=engine)
    W = 4
    n_points = np.array([3, 1, 6])
    cells = rng.integers(W, g.n_cells - W, size=(n_points.sum(), 2))
    cells[1] = cells[0]  # two points in one cell share its value (Eq. 3)
    P = segment_patterns(g, cells, n_points, W)
    assert P.shape == (3, W + 1, g.lags, 6)
    p_now = g.probability(0)
    start = np.concatenate([[0], np.cumsum(n_points)[:-1]])
    for m in range(3):
        for h in range(6):
            if h >= n_points[m]:
                assert np.isnan(P[m, :, :, h]).all()
                continue
            i, j = cells[start[m] + h]
            for lag in range(1, g.lags + 1):
                for w in range(W + 1):
                    assert P[m, w, lag - 1, h] == pytest.approx(
                        eq2(p_now, g.probability(lag), i, j, w), abs=1e-6)
    assert P[0, :, :, 0] == pytest.approx(P[0, :, :, 1])
    w0 = 3
    avg, lag = pnew_summary(P, n_points, w0)
    for m in range(3):
        sums = [sum(P[m, w0, l, h] for h in range(n_points[m])) for l in range(g.lags)]
        assert avg[m] == pytest.approx(max(sums) / n_points[m])  # Eq. 16
        assert lag[m] == int(np.argmax(sums)) + 1  # Eq. 17, λ in 1..Λ


def test_summary_without_lags_is_nan():
    P = np.full((2, 5, 10, 3), np.nan)
    avg, lag = pnew_summary(P, np.array([3, 2]), 3)
    assert np.isnan(avg).all() and np.isnan(lag).all()
