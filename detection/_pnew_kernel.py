"""Compiled candidate selection and P_new of :mod:`detection.pnew` (paper Eq. 1–3).

* :func:`candidate_cells` — the coarse size prefilter and the grid cells of the candidates;
* :func:`pnew_at` — Eq. 2 by the max-filter identity ``min_{k,l} P(t)(1 − P(t')) =
  P(t)(1 − max_{k,l} P(t'))`` for every cell, window and lag: nested maxima of the log-odds
  over the squares of half-size w = 0..W, then the sigmoid; a past grid is read only at the
  cells that changed since it (:attr:`detection.grid.OccupancyGrids.stamps`), and a past
  grid's maxima around a cell are kept across frames (:class:`MaximaCache`);
* :func:`summary` — Eq. 16–17 of the candidates' patterns.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np


__all__ = ["CandidateLimits", "MaximaCache", "candidate_cells", "maxima_cache", "pnew_at",
           "summary"]


class CandidateLimits(NamedTuple):
    """The coarse size prefilter and the grid it reads (DetectionConfig's values)."""

    cell_size: float
    n_cells: int
    margin: int  # every point's cell at least this far inside the window (W)
    max_width: float
    min_points: int
    max_points: int


@numba.njit(cache=True, nogil=True)
def candidate_cells(xy, beams, offsets, width, pose, origin, k):  # pragma: no cover - compiled
    """(candidate mask (M,), local cells (P, 2) of the candidates' points).

    Segment m (beams ``beams[offsets[m]:offsets[m + 1]]`` of the robot-frame points ``xy``)
    is a candidate when every point's cell (world point ``(x + c·px − s·py, y + s·px + c·py)``
    with ``pose = (x, y, c, s)``, local cell = floor(world / cell_size) − ``origin``) lies
    ``k.margin`` cells inside the window and its width and point count are within ``k``'s
    bounds."""
    x, y, c, s = pose
    N = k.n_cells
    M = offsets.shape[0] - 1
    cand = np.zeros(M, np.bool_)
    cells = np.empty((beams.shape[0], 2), np.int64)
    for m in range(M):
        ok = True
        for p in range(offsets[m], offsets[m + 1]):
            px, py = xy[beams[p], 0], xy[beams[p], 1]
            ci = np.int64(np.floor((x + c * px - s * py) / k.cell_size)) - origin[0]
            cj = np.int64(np.floor((y + s * px + c * py) / k.cell_size)) - origin[1]
            cells[p, 0], cells[p, 1] = ci, cj
            ok = ok and k.margin <= ci < N - k.margin and k.margin <= cj < N - k.margin
        n = offsets[m + 1] - offsets[m]
        cand[m] = ok and width[m] <= k.max_width and k.min_points <= n <= k.max_points
    q = 0
    for m in range(M):  # the candidates' points' cells, in order
        if cand[m]:
            for p in range(offsets[m], offsets[m + 1]):
                cells[q] = cells[p]
                q += 1
    return cand, cells[:q]


class MaximaCache(NamedTuple):
    """Square maxima of stored grids around cells, kept across frames: a stored grid never
    changes while it is in the ring, so its maxima around a cell that stays a candidate need
    not be made again (only the newest grid's). Entry e holds, for cell ``cell[e]`` and the
    grid ids ``oldest[e]..newest[e]``, ``1 − P_occ`` of the maxima of grid id g over the
    squares of half-size w = 0..W at ``vals[e, g % S, w]``. Valid while the window does not
    move (:meth:`detection.grid.OccupancyGrids` clears it on every shift, reset or push)."""

    entry: np.ndarray  # (N·N,) int32: the entry of a cell, −1 none
    cell: np.ndarray  # (E,) int64: the cell of an entry, −1 none
    used: np.ndarray  # (E,) int64: the call that last used an entry (not recycled in it)
    oldest: np.ndarray  # (E,) int64
    newest: np.ndarray  # (E,) int64
    vals: np.ndarray  # (E, S, W + 1) float64
    state: np.ndarray  # (2,) int64: the next entry to recycle, the call counter


def maxima_cache(n_cells: int, slots: int, windows: int, capacity: int) -> MaximaCache:
    """An empty :class:`MaximaCache` for an N × N window, S ring slots and W."""
    return MaximaCache(np.full(n_cells * n_cells, -1, np.int32), np.full(capacity, -1, np.int64),
                       np.full(capacity, -1, np.int64), np.ones(capacity, np.int64),
                       np.zeros(capacity, np.int64), np.zeros((capacity, slots, windows + 1)),
                       np.zeros(2, np.int64))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _maxima(flat, base, N, i, j, W, stamp, ids, n_ids, newest_id, same, out):  # pragma: no cover - compiled
    """``out[q, w]`` = the max log-odds of grid id ``ids[q]`` (ring offset ``base[q]``, q <
    ``n_ids``) over the square of half-size w around local cell (i, j).

    Grid g equals the newest grid (``base[0]``, id ``newest_id``) at every cell whose
    ``stamp`` (the id of the last grid that changed it) is <= g: the square's cells unchanged
    since the oldest asked-for grid are read once, from the newest grid (their maxima by
    Chebyshev distance d from the centre in ``same[d]``), the others from each grid
    (``out[q, d]``); then the nested maxima over d <= w. ``same`` is (W + 1,) scratch."""
    oldest = newest_id
    for q in range(n_ids):
        oldest = min(oldest, ids[q])
    same[:] = -np.inf
    out[:n_ids] = -np.inf
    newest = np.uint64(base[0])
    for r in range(2 * W + 1):
        row = (i - W + r) * N + j - W
        for t in range(2 * W + 1):
            d = max(abs(r - W), abs(t - W))
            c = np.uint64(row + t)  # (inside the window: unsigned, no wraparound checks)
            v = np.float64(flat[newest + c])
            if n_ids == 1 or stamp[c] <= oldest:  # the same in every asked-for grid
                same[d] = max(same[d], v)
                continue
            for q in range(n_ids):  # the newest value unless the cell changed since grid q
                pv = np.float64(flat[np.uint64(base[q]) + c]) if stamp[c] > ids[q] else v
                out[q, d] = max(out[q, d], pv)
    for q in range(n_ids):
        m = -np.inf
        for w in range(W + 1):
            m = max(m, max(same[w], out[q, w]))
            out[q, w] = m


@numba.njit(cache=True, nogil=True, error_model="numpy")
def pnew_at(ring, slots, stamp, grid_id, cells, cache, out):  # pragma: no cover - compiled
    """``out[p, w, λ−1]`` = P_new (Eq. 2) at local cell ``cells[p]`` for window w = 0..W
    (``out.shape[1] = W + 1``) and lag λ = 1..A (``slots[λ]`` the ring slot of the grid λ
    frames back, ``slots[0]`` the newest, id ``grid_id``); NaN for λ > A. The cells lie at
    least W cells inside the window; the maxima come from ``cache`` where it has them."""
    A = slots.shape[0] - 1
    W = out.shape[1] - 1
    S, N = ring.shape[0], ring.shape[1]
    E = cache.cell.shape[0]
    flat = ring.reshape(-1)
    out[:, :, A:] = np.nan
    call = cache.state[1] + 1
    cache.state[1] = call
    ids = np.empty(A + 1, np.int64)
    base = np.empty(A + 1, np.int64)
    m = np.empty((A + 1, W + 1))
    same = np.empty(W + 1)
    lag_slot = (grid_id - 1 - np.arange(A)) % S  # where the entries keep grid λ frames back
    for p in range(cells.shape[0]):
        i, j = cells[p, 0], cells[p, 1]
        f = i * N + j
        e = cache.entry[f]
        if e < 0:  # a new entry: recycle the next one not used in this call
            e = cache.state[0]
            while cache.used[e] == call:
                e = (e + 1) % E
            cache.state[0] = (e + 1) % E
            if cache.cell[e] >= 0:
                cache.entry[cache.cell[e]] = -1
            cache.entry[f], cache.cell[e] = e, f
            cache.oldest[e], cache.newest[e] = 1, 0
        cache.used[e] = call
        n = 0  # the grids (ids grid_id − A .. grid_id) whose maxima the entry lacks
        for q in range(A + 1):
            g = grid_id - q
            if not cache.oldest[e] <= g <= cache.newest[e]:
                ids[n], base[n] = g, slots[q] * N * N
                n += 1
        if n:  # (then ids[0] is the newest grid: the entry was made before this call)
            _maxima(flat, base, N, i, j, W, stamp, ids, n, grid_id, same, m)
            for q in range(n):
                for w in range(W + 1):
                    cache.vals[e, ids[q] % S, w] = 1.0 - 1.0 / (1.0 + math.exp(-m[q, w]))
            cache.oldest[e], cache.newest[e] = grid_id - A, grid_id
        p_now = 1.0 / (1.0 + math.exp(-np.float64(flat[slots[0] * N * N + f])))
        for w in range(W + 1):
            for a in range(A):
                out[p, w, a] = p_now * cache.vals[e, lag_slot[a], w]


@numba.njit(cache=True, nogil=True)
def summary(values, n_points, window):  # pragma: no cover - compiled
    """Eq. 16–17 at ``window`` of the compact patterns ``values`` of segments of ``n_points``
    points: ``average_pnew = max_λ Σ_h P[w, λ, h] / nPoints`` over the lags with a value,
    ``t_pnew`` the first maximising λ (NaN, NaN without one)."""
    n = n_points.shape[0]
    avg = np.full(n, np.nan)
    lag = np.full(n, np.nan)
    first = 0
    for i in range(n):
        best = -np.inf
        for a in range(values.shape[2]):
            t = 0.0
            for h in range(first, first + n_points[i]):
                t += values[h, window, a]
            if t > best:  # (NaN, a lag without a grid, never is)
                best = t
                avg[i] = t / n_points[i]
                lag[i] = a + 1
        first += n_points[i]
    return avg, lag
