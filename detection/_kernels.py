"""numba kernels of the detection front end's two heaviest stages (DESIGN §4).

Each kernel computes exactly what the numpy code of the package computes (the numpy path
stays the reference and the fallback; ``tests/detection/test_kernels.py`` checks them equal):

* :func:`grid_update` — the inverse sensor model of :meth:`detection.grid.OccupancyGrids.update`
  fused with :func:`detection.grid.beam_cells`: the same precomputed traversals (direction
  bin, sample count, window exit), then, once per cell per scan, strong hits
  (``+ l_occ``), weak hits (``+ l_occ_weak``) and crossed cells (``+ l_free``) in that order of
  precedence, clamped like the numpy update. One walk per beam instead of index arrays.
* :func:`patch_max` — the nested maxima of paper Eq. 2 (the max-filter identity
  ``min_{k,l} P(t)(1 − P(t')) = P(t)(1 − max_{k,l} P(t'))``): for every cell and past grid,
  the largest log-odds of the squares of half-size ``w = 0..W``. The sigmoid stays in numpy
  (numpy's vectorized ``exp`` and libm's differ in the last bit), so P_new is bit-identical.
* :func:`scatter_patterns` — the values of the distinct cells copied into the NaN-padded
  ``pnew[i, w, λ−1, h]`` array of :class:`detection.patterns.SegmentBatch`.

``HAVE_NUMBA`` tells whether numba imports; the kernels are compiled on first use (and cached
on disk by numba).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

__all__ = ["ENGINES", "HAVE_NUMBA", "grid_update", "patch_max", "resolve_engine",
           "scatter_patterns"]

try:
    import numba
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency; the numpy path remains
    numba = None
    HAVE_NUMBA = False


def _grid_update_py(flat, mark, token, origins, hits, weak, cell_size, free_margin, i0, j0, N,
                    table, n_ang, ca, sa, l_free, l_occ, l_occ_weak, l_min, l_max):  # pragma: no cover - compiled
    """Add one scan to the flat (N·N) float32 log-odds grid ``flat`` in place.

    ``mark`` (N·N uint8) holds, per cell, the token of the last scan that changed it; a cell is
    changed at most once per scan. ``table`` is the (n_ang, K) int32 traversal table of
    :func:`detection.grid.traversal_table`; ``ca``, ``sa`` its direction cosines/sines.
    Returns the number of cells changed.
    """
    nb = hits.shape[0]
    K = table.shape[1]
    changed = 0
    # hits first: strong ones (round 0) win over weak ones (round 1)
    for rnd in range(2):
        lo = l_occ if rnd == 0 else l_occ_weak
        for b in range(nb):
            if (weak[b] != 0) != (rnd == 1):
                continue
            hi = np.int64(np.floor(hits[b, 0] / cell_size)) - i0
            hj = np.int64(np.floor(hits[b, 1] / cell_size)) - j0
            if hi < 0 or hi >= N or hj < 0 or hj >= N:
                continue
            c = hi * N + hj
            if mark[c] != token:
                mark[c] = token
                v = flat[c] + lo
                flat[c] = v if v < l_max else l_max
                changed += 1
    scale = n_ang / (2.0 * math.pi)
    cbs = np.empty(nb)
    sbs = np.empty(nb)
    counts = np.zeros(nb, np.int64)
    bases = np.zeros(nb, np.int64)
    kmax = 0
    for b in range(nb):
        oci = np.floor(origins[b, 0] / cell_size)
        ocj = np.floor(origins[b, 1] / cell_size)
        oi = np.int64(oci) - i0
        oj = np.int64(ocj) - j0
        if oi < 0 or oi >= N or oj < 0 or oj >= N:
            continue
        dx = hits[b, 0] - (oci + 0.5) * cell_size
        dy = hits[b, 1] - (ocj + 0.5) * cell_size
        r = math.hypot(dx, dy)
        a = np.int64(np.rint(math.atan2(dy, dx) * scale)) % n_ang
        want = np.ceil(max(r - free_margin, 0.0) / cell_size)
        # beam_exit: samples that stay inside the window (conservatively one early)
        cb, sb = ca[a], sa[a]
        if cb > 0:
            ki = (N - oi - 0.5) / cb
        elif cb < 0:
            ki = (oi + 0.5) / -cb
        else:
            ki = math.inf
        if sb > 0:
            kj = (N - oj - 0.5) / sb
        elif sb < 0:
            kj = (oj + 0.5) / -sb
        else:
            kj = math.inf
        ex = max(np.ceil(min(ki, kj)) - 1.0, 0.0)
        cnt = min(min(want, ex), float(K))
        cbs[b] = cb
        sbs[b] = sb
        counts[b] = np.int64(cnt)
        bases[b] = oi * N + oj
        kmax = max(kmax, counts[b])
    # the crossed cells, in bands of 16 samples across all beams (neighbouring beams share
    # cache lines); table[a, k] (detection.grid.traversal_table) recomputed with the same
    # float64 operations
    for k0 in range(0, kmax, 16):
        for b in range(nb):
            cb = cbs[b]
            sb = sbs[b]
            base = bases[b]
            for k in range(k0, min(k0 + 16, counts[b])):
                kf = np.float64(k)
                c = (np.int64(np.floor(0.5 + kf * cb)) * N + np.int64(np.floor(0.5 + kf * sb))
                     + base)
                if mark[c] != token:
                    mark[c] = token
                    v = flat[c] + l_free
                    flat[c] = v if v > l_min else l_min
                    changed += 1
    return changed


def _patch_max_py(ring, slots, cells, W, out):  # pragma: no cover - compiled
    """``out[c, w, a] = max`` of ``ring[slots[a]]`` over the square of half-size ``w`` around
    local cell ``cells[c]`` (log-odds; the cells lie at least W inside the window).

    Per cell and grid: the maxima of the 2W + 1 rows over the column spans ``j − w..j + w``
    grown outwards from the centre column (``row[r, w]``), then the squares as the maxima of
    the rows ``i − w..i + w`` of ``row[·, w]``; branch-free ``max``."""
    n = cells.shape[0]
    A = slots.shape[0]
    k = 2 * W + 1
    row = np.empty((k, W + 1), ring.dtype)
    for a in range(A):
        g = ring[slots[a]]
        for c in range(n):
            i = cells[c, 0]
            j = cells[c, 1]
            for r in range(k):
                gr = g[i - W + r]
                m = gr[j]
                row[r, 0] = m
                for w in range(1, W + 1):
                    m = max(m, max(gr[j - w], gr[j + w]))
                    row[r, w] = m
            for w in range(W + 1):
                m = row[W, w]
                for r in range(W - w, W + w + 1):
                    m = max(m, row[r, w])
                out[c, w, a] = m


def _scatter_patterns_py(values, inverse, n_points, out):  # pragma: no cover - compiled
    """``out[i, :, :A, h] = values[inverse[offset_i + h]]`` for every point h of segment i."""
    n = n_points.shape[0]
    Wp, A = values.shape[1], values.shape[2]
    p = 0
    for i in range(n):
        for h in range(n_points[i]):
            u = inverse[p]
            for w in range(Wp):
                for a in range(A):
                    out[i, w, a, h] = values[u, w, a]
            p += 1


ENGINES = ("auto", "numba", "numpy")


def resolve_engine(engine: str) -> str:
    """``"numba"`` or ``"numpy"`` for an engine name (``"auto"``: numba when it imports)."""
    from detection.errors import DetectionError
    if engine not in ENGINES:
        raise DetectionError(f"detection: field 'engine': {engine!r} is not one of {ENGINES}")
    if engine == "auto":
        return "numba" if HAVE_NUMBA else "numpy"
    if engine == "numba" and not HAVE_NUMBA:  # pragma: no cover
        raise DetectionError("detection: field 'engine': numba is not installed")
    return engine


_COMPILED: dict[str, Callable[..., Any]] = {}


def _kernel(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    if name not in _COMPILED:
        if not HAVE_NUMBA:  # pragma: no cover
            raise RuntimeError("numba is not installed")
        _COMPILED[name] = numba.njit(cache=True, nogil=True)(fn)
    return _COMPILED[name]


def grid_update(flat: np.ndarray, mark: np.ndarray, token: int, origins: np.ndarray,
                hits: np.ndarray, weak: np.ndarray, cell_size: float, free_margin: float,
                grid_origin: tuple[int, int], n_cells: int, table: np.ndarray, ca: np.ndarray,
                sa: np.ndarray, l_free: float, l_occ: float, l_occ_weak: float, l_min: float,
                l_max: float) -> int:
    """The numba inverse sensor model (see the module docstring); ``flat`` changes in place.

    ``flat`` is the newest grid as a flat float32 view, ``mark`` a uint8 array of the same
    size, ``token`` (1..255) a value not in ``mark``. Returns the cells changed.
    """
    f32 = np.float32
    return int(_kernel("grid_update", _grid_update_py)(
        flat, mark, np.uint8(token), origins, hits, weak.view(np.uint8), float(cell_size),
        float(free_margin), np.int64(grid_origin[0]), np.int64(grid_origin[1]),
        np.int64(n_cells), table, np.int64(table.shape[0]), ca, sa, f32(l_free), f32(l_occ),
        f32(l_occ_weak), f32(l_min), f32(l_max)))


def patch_max(ring: np.ndarray, slots: np.ndarray, cells: np.ndarray, windows: int) -> np.ndarray:
    """(n, W + 1, len(slots)) float32: max log-odds of every square of half-size w = 0..W."""
    out = np.empty((cells.shape[0], windows + 1, slots.shape[0]), np.float32)
    _kernel("patch_max", _patch_max_py)(ring, slots.astype(np.int64), cells.astype(np.int64),
                                         np.int64(windows), out)
    return out


def scatter_patterns(values: np.ndarray, inverse: np.ndarray, n_points: np.ndarray,
                     out: np.ndarray) -> None:
    """Copy per-cell values (u, W + 1, A) into the padded patterns ``out`` (n, W + 1, Λ, H)."""
    _kernel("scatter_patterns", _scatter_patterns_py)(values, inverse.astype(np.int64),
                                                       n_points.astype(np.int64), out)
