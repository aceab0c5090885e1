"""The probability that an object is new (paper Eq. 1–3, 16–17; DESIGN §4).

Eq. 2 takes, for every cell (i, j), the minimum over a (2w+1)² window of
``P_occ^{ij}(t) · (1 − P_occ^{i+k, j+l}(t'))``; since the first factor does not depend on
(k, l) this equals ``P_occ^{ij}(t) · (1 − max_{k,l} P_occ^{i+k, j+l}(t'))`` (Eq. 1 is w = 0).
The front end needs the value only at the cells of candidate segments' points (Eq. 3), so
:func:`pnew_at_cells` gathers one (2W+1)² patch of every past grid around each distinct
cell, takes the nested maxima for w = 0..W and combines them with the current grid.
:func:`pnew_grid` evaluates Eq. 2 over a whole grid (plots) with
``scipy.ndimage.maximum_filter``.

Cells outside the stored window count as unknown (P_occ = 0.5) in the max-filter of
:func:`pnew_grid`; :func:`pnew_at_cells` requires every cell to lie at least W cells inside.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.ndimage import maximum_filter

from detection import _kernels
from detection.errors import DetectionError
from detection.grid import OccupancyGrids, sigmoid
from detection.patterns import pad_patterns

__all__ = ["pnew_grid", "pnew_at_cells", "patterns_and_summary", "patterns_of_cells",
           "segment_patterns", "segment_values", "pnew_summary", "values_summary"]


def pnew_grid(p_now: np.ndarray, p_ref: np.ndarray, w: int) -> np.ndarray:
    """Eq. 2 on a whole grid: ``P_new(t, t', w)`` for every cell (probabilities in, out)."""
    if p_now.shape != p_ref.shape or p_now.ndim != 2:
        raise DetectionError(f"pnew_grid: grids of shapes {p_now.shape} and {p_ref.shape}")
    if w < 0:
        raise DetectionError(f"pnew_grid: field 'w' must be >= 0, got {w}")
    m = maximum_filter(p_ref, size=2 * w + 1, mode="constant", cval=0.5) if w else p_ref
    return p_now * (1.0 - m)


def pnew_at_cells(grids: OccupancyGrids, cells: np.ndarray, windows: int) -> np.ndarray:
    """Eq. 2 at the given local cells for every lag λ = 1..Λ and window w = 0..W.

    Parameters
    ----------
    grids
        The occupancy grids, current grid included.
    cells : (n, 2) int
        Local array indices, each at least ``windows`` cells inside the window.
    windows
        W, the largest window half-size.

    Returns
    -------
    (n, W + 1, Λ) float64
        ``P_new`` per cell, window and lag; NaN for lags whose grid does not exist yet.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    W, L = int(windows), grids.lags
    n = cells.shape[0]
    out = np.full((n, W + 1, L), np.nan)
    if n == 0:
        return out
    if not grids.inside(cells, margin=W).all():
        raise DetectionError(f"pnew_at_cells: field 'cells': a cell lies within {W} cells of "
                             f"the grid window's border or outside it")
    ring = grids.ring
    p_now = sigmoid(ring[grids.slot(0), cells[:, 0], cells[:, 1]].astype(np.float64))
    A = grids.available_lags
    if A == 0:
        return out
    slots = np.array([grids.slot(lag) for lag in range(1, A + 1)], dtype=np.int64)
    if grids.engine == "numba":
        # the same nested maxima of log-odds, compiled; the sigmoid as below (bit-identical)
        m = _kernels.patch_max(ring, slots, cells, W)  # (n, W + 1, A)
        out[:, :, :A] = p_now[:, None, None] * (1.0 - sigmoid(m.astype(np.float64)))
        return out
    k = 2 * W + 1
    # every (2W+1)² window of every past grid as a view, window axes first: the gather
    # below yields one row per window cell, (k, k, A, n) -> (k², A·n)
    views = sliding_window_view(ring, (k, k), axis=(1, 2)).transpose(3, 4, 0, 1, 2)
    flat = views[:, :, slots[:, None], cells[None, :, 0] - W, cells[None, :, 1] - W]
    flat = flat.reshape(k * k, A * n)
    # the square of half-size w = the rings 0..w (Chebyshev distance from the centre)
    m = flat[_rings(W)[0][0]]
    for w in range(W + 1):
        if w:
            m = np.maximum(m, flat[_rings(W)[w]].max(axis=0))
        # max log-odds = max probability (the sigmoid is increasing)
        out[:, w, :A] = (p_now[None, :] * (1.0 - sigmoid(m.reshape(A, n).astype(np.float64)))).T
    return out


_RINGS: dict[int, list[np.ndarray]] = {}


def _rings(W: int) -> list[np.ndarray]:
    """Flat indices into a (2W+1)² window of the cells at Chebyshev distance 0..W."""
    if W not in _RINGS:
        d = np.arange(2 * W + 1) - W
        cheb = np.maximum(np.abs(d)[:, None], np.abs(d)[None, :]).ravel()
        _RINGS[W] = [np.flatnonzero(cheb == w) for w in range(W + 1)]
    return _RINGS[W]


def segment_patterns(grids: OccupancyGrids, cells: np.ndarray, n_points: np.ndarray,
                     windows: int) -> np.ndarray:
    """The spatio-temporal patterns ``P[i, w, λ−1, h]`` of candidate segments (Eq. 3).

    Parameters
    ----------
    cells : (sum n_points, 2) int
        Local cell of every point of every candidate, segments concatenated in order.
    n_points : (n,) int
        Points per candidate.

    Returns
    -------
    (n, W + 1, Λ, H) float64 with H = max(n_points), NaN-padded (``SegmentBatch.pnew``).
    """
    n_points = np.asarray(n_points, dtype=np.int64)
    if n_points.shape[0] == 0:
        return np.full((0, int(windows) + 1, grids.lags, 0), np.nan)
    flat = cells[:, 0] * grids.n_cells + cells[:, 1]
    uniq, inverse = np.unique(flat, return_inverse=True)
    ucells = np.column_stack((uniq // grids.n_cells, uniq % grids.n_cells))
    return patterns_of_cells(grids, ucells, inverse, n_points, windows)


def segment_values(grids: OccupancyGrids, cells: np.ndarray, windows: int) -> np.ndarray:
    """The compact patterns (sum n_points, W + 1, Λ) of candidate segments' points (Eq. 3):
    :func:`pnew_at_cells` at the point cells ``cells`` (each distinct cell once), one row per
    point in order; :func:`detection.patterns.pad_patterns` gives :func:`segment_patterns`."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    flat = cells[:, 0] * grids.n_cells + cells[:, 1]
    uniq, inverse = np.unique(flat, return_inverse=True)
    ucells = np.column_stack((uniq // grids.n_cells, uniq % grids.n_cells))
    return pnew_at_cells(grids, ucells, int(windows))[inverse]


def values_summary(values: np.ndarray, n_points: np.ndarray,
                   window: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pnew_summary` of the compact patterns ``values`` (sum n_points, W + 1, Λ): the
    same values, from the padded patterns of window ``window`` alone."""
    w = int(window)
    return pnew_summary(pad_patterns(values[:, w:w + 1], n_points), n_points, 0)


def patterns_of_cells(grids: OccupancyGrids, ucells: np.ndarray, inverse: np.ndarray,
                      n_points: np.ndarray, windows: int) -> np.ndarray:
    """:func:`segment_patterns` from the distinct cells ``ucells`` (u, 2) of the points and the
    row ``inverse[p]`` of every point in them (numba engine: compiled square maxima and one
    pass writing the padded array; the sigmoids in numpy, so the values are bit-identical)."""
    n_points = np.asarray(n_points, dtype=np.int64)
    n, W, L = n_points.shape[0], int(windows), grids.lags
    H = int(n_points.max()) if n else 0
    if n == 0:
        return np.full((n, W + 1, L, H), np.nan)
    if grids.engine == "numba":
        return patterns_and_summary(grids, ucells, inverse, n_points, W, 0)[0]
    out = np.full((n, W + 1, L, H), np.nan)
    values = pnew_at_cells(grids, ucells, W)
    owner = np.repeat(np.arange(n), n_points)
    h = np.arange(inverse.shape[0]) - np.repeat(np.cumsum(n_points) - n_points, n_points)
    out[owner, :, :, h] = values[inverse]
    return out


def patterns_and_summary(grids: OccupancyGrids, ucells: np.ndarray, inverse: np.ndarray,
                         n_points: np.ndarray, windows: int,
                         window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(patterns, average_pnew, t_pnew): :func:`patterns_of_cells` and :func:`pnew_summary` at
    ``window`` together. The numba engine computes both in two compiled passes with the
    square maxima of past grids (as sigmoids) kept across frames and shared with the newest
    grid where no cell of the square changed since (:func:`detection._kernels.pnew_patterns`);
    the values equal the numpy engine's bit for bit."""
    n_points = np.asarray(n_points, dtype=np.int64)
    W = int(windows)
    if grids.engine != "numba":
        P = patterns_of_cells(grids, ucells, inverse, n_points, W)
        return (P, *pnew_summary(P, n_points, window))
    ucells = np.asarray(ucells, np.int64).reshape(-1, 2)
    if n_points.shape[0] == 0:
        return (np.full((0, W + 1, grids.lags, 0), np.nan), np.zeros(0), np.zeros(0))
    if ucells.shape[0] and (ucells.min() < W or ucells.max() >= grids.n_cells - W):
        raise DetectionError(f"patterns_of_cells: field 'ucells': a cell lies within {W} "
                             f"cells of the grid window's border or outside it")
    slots = grids.slots()
    cache = grids.patch_cache(W, ucells.shape[0])
    return _kernels.pnew_patterns(grids.ring, slots, ucells, np.asarray(inverse, np.int64),
                                  n_points, W, grids.lags, grids.grid_id, grids.epoch,
                                  grids.stamps, cache, grids.change_log, window)


def pnew_summary(pnew: np.ndarray, n_points: np.ndarray, window: int,
                 engine: str = "numpy") -> tuple[np.ndarray, np.ndarray]:
    """average_pnew (Eq. 16) and t_pnew (Eq. 17) at window half-size ``window``.

    ``average_pnew = max_λ Σ_h P[w, λ, h] / nPoints``; ``t_pnew`` is the maximising lag λ
    (1..Λ; the smallest on ties). Both are NaN when no lag is available yet. ``engine``
    ``"numba"`` gives the same values (numpy's summation order) from one compiled loop.
    """
    if _kernels.resolve_engine(engine) == "numba":
        return _kernels.pnew_summary(pnew, n_points, window)
    n = pnew.shape[0]
    avg = np.full(n, np.nan)
    lag = np.full(n, np.nan)
    if n == 0:
        return avg, lag
    sums = np.nansum(pnew[:, window], axis=2)  # (n, Λ), NaN padding ignored
    have = ~np.isnan(pnew[:, window, :, 0])  # lags with a reference grid
    sums = np.where(have, sums, -np.inf)
    best = np.argmax(sums, axis=1)
    ok = have.any(axis=1)
    avg[ok] = sums[ok, best[ok]] / np.asarray(n_points)[ok]
    lag[ok] = best[ok] + 1
    return avg, lag
