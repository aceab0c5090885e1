"""Compiled kernels (numba) of the grid update and of P_new at cells; optional.

Same definitions as the vectorized numpy code in :mod:`detection.grid` and
:mod:`detection.pnew` (which the tests compare against reference loops); numba is used only
when it is installed and the config's ``engine`` allows it. ``benchmarks/bench_detection.py``
measures both engines side by side.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["AVAILABLE", "trace_update", "pnew_cells"]

try:  # pragma: no cover - depends on the environment
    import numba
except ImportError:  # pragma: no cover
    numba = None

AVAILABLE = numba is not None


def _trace_update_py(grid, seen, token, origins, hits, weak, cell_size, free_margin, i0, j0,
                     l_free, l_occ, l_occ_weak, l_min, l_max):  # pragma: no cover - compiled below
    """Inverse sensor model on ``grid`` (N × N float32 log-odds), once per cell per scan:
    hits first (they win; strong hits before ``weak`` ones, which add ``l_occ_weak``), then
    the cells crossed by each beam (samples every cell side up to ``free_margin`` short of
    the hit). ``seen`` (N × N int32) marks the cells done in this scan with ``token``."""
    n = grid.shape[0]
    nb = hits.shape[0]
    for rnd in range(2):
        for b in range(nb):
            if weak[b] != rnd:
                continue
            ci = int(math.floor(hits[b, 0] / cell_size)) - i0
            cj = int(math.floor(hits[b, 1] / cell_size)) - j0
            if 0 <= ci < n and 0 <= cj < n and seen[ci, cj] != token:
                seen[ci, cj] = token
                v = grid[ci, cj] + (l_occ if rnd == 0 else l_occ_weak)
                grid[ci, cj] = v if v < l_max else l_max
    for b in range(nb):
        dx = hits[b, 0] - origins[b, 0]
        dy = hits[b, 1] - origins[b, 1]
        r = math.hypot(dx, dy)
        if r <= 0:
            continue
        count = int(math.ceil(max(r - free_margin, 0.0) / cell_size))
        ux = dx * (1.0 / r)
        uy = dy * (1.0 / r)
        ox = origins[b, 0] / cell_size - i0
        oy = origins[b, 1] / cell_size - j0
        for k in range(count):
            px = ox + k * ux
            py = oy + k * uy
            if px < 0 or py < 0 or px >= n or py >= n:
                continue
            ci = int(px)
            cj = int(py)
            if seen[ci, cj] != token:
                seen[ci, cj] = token
                v = grid[ci, cj] + l_free
                grid[ci, cj] = v if v > l_min else l_min


def _pnew_cells_py(ring, slots, cells, W, out):  # pragma: no cover - compiled below
    """out[c, w, a] = P_occ(t)·(1 − max over the (2w+1)² square of P_occ(t − λ)) with the
    grids ring[slots[0]] (current) and ring[slots[a]] (λ = a), log-odds in."""
    n = cells.shape[0]
    cur = slots[0]
    for c in range(n):
        i = cells[c, 0]
        j = cells[c, 1]
        p_now = 1.0 / (1.0 + math.exp(-float(ring[cur, i, j])))
        for a in range(1, slots.shape[0]):
            g = ring[slots[a]]
            m = g[i, j]
            out[c, 0, a - 1] = p_now * (1.0 - 1.0 / (1.0 + math.exp(-float(m))))
            for w in range(1, W + 1):
                for l in range(j - w, j + w + 1):
                    v = g[i - w, l]
                    if v > m:
                        m = v
                    v = g[i + w, l]
                    if v > m:
                        m = v
                for k in range(i - w + 1, i + w):
                    v = g[k, j - w]
                    if v > m:
                        m = v
                    v = g[k, j + w]
                    if v > m:
                        m = v
                out[c, w, a - 1] = p_now * (1.0 - 1.0 / (1.0 + math.exp(-float(m))))


if AVAILABLE:  # pragma: no cover - depends on the environment
    trace_update = numba.njit(cache=True, nogil=True)(_trace_update_py)
    pnew_cells = numba.njit(cache=True, nogil=True)(_pnew_cells_py)
else:  # pragma: no cover
    trace_update = None
    pnew_cells = None
