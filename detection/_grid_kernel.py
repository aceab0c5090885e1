"""Compiled inverse sensor model of :class:`detection.grid.OccupancyGrids` (DESIGN §4).

One walk per beam over the traversal of its direction (:func:`traversal`), once per cell per
scan: strong hits, then weak hits, then the crossed cells, in that order of precedence, each
log-odds clamped to ``[l_min, l_max]``; the beams are walked together, 16 samples of each at a
time (neighbouring beams cross neighbouring cells). Two pieces of bookkeeping make it
cheap and let the P_new kernel and the ring skip work:

* ``saturated``, a bit per cell of the newest grid, set where the cell is at ``l_min``: a
  crossing beam cannot change it (``max(l_min + l_free, l_min) = l_min``), so the walk reads
  the bitmap (N²/8 bytes, cache-resident) instead of the grid;
* ``stamp``, per cell, the id of the last grid in which it changed: a stored grid with id g
  equals the newest grid at every cell whose stamp is ``<= g``, so P_new reads a past grid
  only at the cells that changed since (:mod:`detection._pnew_kernel`);
* ``log``, every changed cell in order (a ring buffer; ``log_end[0]`` counts the entries
  written): a new ring slot copies from the newest grid only the cells the updates since the
  grid it held changed (:func:`copy_logged`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

__all__ = ["GridConstants", "GridMarks", "traversal", "add_scan", "copy_logged", "saturated"]

DIRECTIONS = 4096  # direction bins of the beam traversals (0.088° each)


class GridConstants(NamedTuple):
    """The grid update's constants (made once per :class:`OccupancyGrids`)."""

    cell_size: float  # m
    free_margin: float  # m: cells closer to the hit than this are not marked free
    n_cells: int  # N, the side of the square window in cells
    samples: int  # K, the longest traversal (a diagonal of the window, + 2)
    cos: np.ndarray  # (DIRECTIONS,) cosine of every direction bin
    sin: np.ndarray  # (DIRECTIONS,) sine
    l_free: float  # log-odds step of a crossed cell
    l_occ: float  # of a hit cell
    l_occ_weak: float  # of the hit cell of an isolated return
    l_min: float  # clamp
    l_max: float


def traversal(n_cells: int) -> tuple[int, np.ndarray, np.ndarray]:
    """``(K, cos, sin)``: sample ``k = 0..K−1`` along direction bin ``a`` from the centre of
    the laser's cell is the cell offset ``(⌊0.5 + k·cos a⌋, ⌊0.5 + k·sin a⌋)``."""
    a = (2.0 * math.pi / DIRECTIONS) * np.arange(DIRECTIONS)
    return int(math.ceil(n_cells * math.sqrt(2.0))) + 2, np.cos(a), np.sin(a)


class GridMarks(NamedTuple):
    """The update's bookkeeping arrays (see the module docstring)."""

    mark: np.ndarray  # (N·N,) uint8: the token (1..255) of the last scan that changed a cell
    saturated: np.ndarray  # (⌈N·N / 8⌉,) uint8 bitmap: cell c of the newest grid at l_min
    stamp: np.ndarray  # (N·N,) int32: the id of the last grid in which a cell changed
    log: np.ndarray  # (C,) int64, C a power of two: the changed cells, entry e at e & (C − 1)
    log_end: np.ndarray  # (1,) int64: the entries written


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _change(flat, stamp, log, log_end, c, v, grid_id):  # pragma: no cover - compiled
    flat[c] = v
    stamp[c] = grid_id
    e = log_end[0]
    log[e & (log.shape[0] - 1)] = c
    log_end[0] = e + 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def add_scan(flat, marks, token, grid_id, origin, pose, points, lasers, weak,
             k):  # pragma: no cover - compiled
    """Add one scan to the newest grid ``flat`` (N·N float32 log-odds) in place.

    ``points``, ``lasers`` (n, 2): the beams' end points and laser origins in the robot frame,
    ``pose = (x, y, cos θ, sin θ)`` the robot's in the world; ``weak`` (n,) bool: the hit
    counts ``l_occ_weak``; ``origin`` the world cell (i0, j0) of ``flat[0]``; ``k`` the
    :class:`GridConstants`; ``marks`` the :class:`GridMarks` (``token`` is not in ``mark``
    yet), ``grid_id`` the id of the grid being written. Returns False (and changes nothing)
    when a point or laser is not finite.

    Free cells: from the centre of the laser's cell, along the direction bin
    ``round(atan2 · DIRECTIONS / 2π)`` of the line to the hit (length r), samples
    ``0..⌈(r − free_margin)/cell_size⌉ − 1``, stopping before the traversal leaves the window.
    """
    N = k.n_cells
    x, y, co, si = pose
    l_free = np.float32(k.l_free)
    l_min = np.float32(k.l_min)
    l_max = np.float32(k.l_max)
    mark, sat, stamp, log, log_end = marks
    nb = points.shape[0]
    hits = np.empty((nb, 2))  # the world end points (recordings.model.transform_points)
    for b in range(nb):
        px, py = points[b, 0], points[b, 1]
        hits[b, 0], hits[b, 1] = x + co * px - si * py, y + si * px + co * py
        if not (math.isfinite(hits[b, 0]) and math.isfinite(hits[b, 1])
                and math.isfinite(lasers[b, 0]) and math.isfinite(lasers[b, 1])):
            return False  # (nothing changed)
    for strong in (True, False):  # strong hits win over weak ones
        step = np.float32(k.l_occ if strong else k.l_occ_weak)
        for b in range(nb):
            if weak[b] == strong:
                continue
            i = np.int64(np.floor(hits[b, 0] / k.cell_size)) - origin[0]
            j = np.int64(np.floor(hits[b, 1] / k.cell_size)) - origin[1]
            if i < 0 or i >= N or j < 0 or j >= N:
                continue
            c = i * N + j
            if mark[c] != token:
                mark[c] = token
                v = min(flat[c] + step, l_max)
                if v != flat[c]:
                    _change(flat, stamp, log, log_end, c, v, grid_id)
                    sat[c >> 3] &= np.uint8(255 - (1 << (c & 7)))
    n_ang = k.cos.shape[0]
    scale = n_ang / (2.0 * math.pi)
    cbs = np.empty(nb)
    sbs = np.empty(nb)
    counts = np.zeros(nb, np.int64)
    ois = np.zeros(nb, np.int64)
    ojs = np.zeros(nb, np.int64)
    kmax = 0
    for b in range(nb):
        lx, ly = lasers[b, 0], lasers[b, 1]
        oci = np.floor((x + co * lx - si * ly) / k.cell_size)
        ocj = np.floor((y + si * lx + co * ly) / k.cell_size)
        oi = np.int64(oci) - origin[0]
        oj = np.int64(ocj) - origin[1]
        if oi < 0 or oi >= N or oj < 0 or oj >= N:
            continue
        dx = hits[b, 0] - (oci + 0.5) * k.cell_size
        dy = hits[b, 1] - (ocj + 0.5) * k.cell_size
        a = np.int64(np.rint(math.atan2(dy, dx) * scale)) % n_ang
        cb, sb = k.cos[a], k.sin[a]
        # samples that stay inside the window (conservatively one early)
        ki = (N - oi - 0.5) / cb if cb > 0 else ((oi + 0.5) / -cb if cb < 0 else math.inf)
        kj = (N - oj - 0.5) / sb if sb > 0 else ((oj + 0.5) / -sb if sb < 0 else math.inf)
        inside = max(np.ceil(min(ki, kj)) - 1.0, 0.0)
        want = np.ceil(max(math.hypot(dx, dy) - k.free_margin, 0.0) / k.cell_size)
        counts[b] = np.int64(min(want, inside, float(k.samples)))
        cbs[b], sbs[b], ois[b], ojs[b] = cb, sb, oi, oj
        kmax = max(kmax, counts[b])
    # the crossed cells in bands of 16 samples across all the beams (neighbouring beams share
    # cache lines); a band's cell indices first, in a loop without branches
    cells = np.empty(16, np.int64)
    for s0 in range(0, kmax, 16):
        for b in range(nb):
            n = min(16, counts[b] - s0)
            if n <= 0:
                continue
            cb, sb, oi, oj = cbs[b], sbs[b], ois[b], ojs[b]
            for t in range(n):
                cells[t] = ((oi + np.int64(np.floor(0.5 + (s0 + t) * cb))) * N
                            + oj + np.int64(np.floor(0.5 + (s0 + t) * sb)))
            for t in range(n):
                # inside the window: an unsigned index spares numba's negative-index
                # wraparound (≈ 40 % of the walk)
                c = np.uint64(cells[t])
                if (sat[c >> np.uint64(3)] >> (c & np.uint64(7))) & 1 or mark[c] == token:
                    continue
                mark[c] = token
                v = max(flat[c] + l_free, l_min)
                if v != flat[c]:
                    _change(flat, stamp, log, log_end, c, v, grid_id)
                    if v == l_min:
                        sat[c >> np.uint64(3)] |= np.uint8(1 << (c & np.uint64(7)))
    return True


@numba.njit(cache=True, nogil=True)
def copy_logged(dst, src, log, start, end):  # pragma: no cover - compiled
    """Copy into the flat grid ``dst`` the cells of ``src`` named by the log entries
    ``start..end − 1``."""
    mask = log.shape[0] - 1
    for e in range(start, end):
        c = log[e & mask]
        dst[c] = src[c]


@numba.njit(cache=True, nogil=True)
def saturated(flat, l_min, sat):  # pragma: no cover - compiled
    """The bitmap ``sat`` of the cells of ``flat`` at ``l_min`` (as float32)."""
    lm = np.float32(l_min)
    sat[:] = 0
    for c in range(flat.shape[0]):
        if flat[c] == lm:
            sat[c >> 3] |= np.uint8(1 << (c & 7))
