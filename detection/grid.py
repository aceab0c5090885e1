"""Occupancy grids in the world frame over time (paper §3, DESIGN §4).

:class:`OccupancyGrids` keeps a log-odds occupancy grid in a square window around the robot
and the grids of the last Λ frames (a ring buffer of Λ + 1 arrays sharing one origin), so that
memory stays bounded on arbitrarily long runs of a moving robot. ``P_occ(t)`` is the grid
after the scan at ``t``; ``P_occ(t − λΔ)`` the grid ``λ`` frames earlier.

Inverse sensor model, applied once per cell per scan: every cell a beam crosses before the
hit (samples every cell side up to ``free_margin`` short of the hit, along a precomputed
traversal of the beam's direction, 4096 bins, from the centre of the laser's cell)
gets ``log(p_free / (1 − p_free))``; the hit cell gets ``log(p_occ / (1 − p_occ))`` (a cell both
crossed and hit in one scan counts as hit). Log-odds are clamped to
``[logit(p_min), logit(p_max)]``. Beams without a return leave the grid unchanged.

Cells are addressed by integer world indices ``(i, j) = floor((x, y) / cell_size)``; the array
element ``[i − i0, j − j0]`` holds cell ``(i, j)`` where ``(i0, j0)`` is the window origin. When
the robot moves farther than ``recenter_distance`` from the window's centre, the window (and
every stored grid) shifts by whole cells; cells that enter it are unknown (P = 0.5).
A pose jump larger than ``max_translation`` / ``max_rotation`` between consecutive frames
resets the grids (the world would otherwise smear): :meth:`OccupancyGrids.update` returns
``True`` and the detector flags the frame ``"grid_reset"``.

Two engines compute the same grids bit for bit (``tests/detection/test_kernels.py``): the
numpy reference (:func:`beam_cells` index arrays and fancy-indexed adds; a new ring slot is a
full copy of the newest grid) and the numba default (:mod:`detection._kernels`): one walk per
beam over the same traversals, crossed cells already at ``logit(p_min)`` skipped through a
bitmap (a crossing beam cannot change them). The numba engine also keeps, per cell, the id of
the last grid in which it changed (:attr:`OccupancyGrids.stamps`) and a log of the last
updates' changed cells (:attr:`OccupancyGrids.change_log`): a new ring slot copies from the
newest grid only the cells logged since the grid it overwrites (a full copy when the log does
not cover them: after a window shift, a pushed grid or an overflow), and P_new reads a past
grid only at the cells of a square that changed since (the others from the newest grid).
The ring is read-only for callers (:meth:`OccupancyGrids.logodds` views, :attr:`ring`).
"""

from __future__ import annotations

import math

import numpy as np

from detection import _kernels
from detection.config import DetectionConfig
from detection.errors import DetectionError

__all__ = ["OccupancyGrids", "beam_cells", "logit", "sigmoid", "traversal_directions",
           "traversal_table"]


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def sigmoid(l: np.ndarray) -> np.ndarray:
    """Probability of occupancy from log-odds."""
    return 1.0 / (1.0 + np.exp(-l))


TRAVERSAL_ANGLES = 4096  # direction bins of the precomputed beam traversals (0.088° each)

_TABLES: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def traversal_table(n_cells: int, n_angles: int = TRAVERSAL_ANGLES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Precomputed beam traversals: ``(T, cos, sin)`` with ``T[a, k]`` the flat offset
    ``di · n_cells + dj`` of sample ``k`` (one per cell side) along direction bin ``a`` from the
    centre of the origin cell: ``(di, dj) = floor(0.5 + k · (cos a, sin a))``. Cached per size."""
    key = (int(n_cells), int(n_angles))
    if key not in _TABLES:
        K = int(math.ceil(n_cells * math.sqrt(2.0))) + 2
        a = (2.0 * math.pi / n_angles) * np.arange(n_angles)
        ca, sa = np.cos(a), np.sin(a)
        k = np.arange(K, dtype=np.float64)
        di = np.floor(0.5 + k[None, :] * ca[:, None]).astype(np.int32)
        dj = np.floor(0.5 + k[None, :] * sa[:, None]).astype(np.int32)
        _TABLES[key] = (di * np.int32(n_cells) + dj, ca, sa)
    return _TABLES[key]


_DIRS: dict[tuple[int, int], tuple[int, np.ndarray, np.ndarray]] = {}


def traversal_directions(n_cells: int, n_angles: int = TRAVERSAL_ANGLES) -> tuple[int, np.ndarray, np.ndarray]:
    """``(K, cos, sin)`` of :func:`traversal_table` without the table itself (the numba engine
    recomputes its entries ``floor(0.5 + k · (cos, sin))`` with the same float64 operations)."""
    key = (int(n_cells), int(n_angles))
    if key not in _DIRS:
        a = (2.0 * math.pi / n_angles) * np.arange(n_angles)
        _DIRS[key] = (int(math.ceil(n_cells * math.sqrt(2.0))) + 2, np.cos(a), np.sin(a))
    return _DIRS[key]


def beam_exit(oi: np.ndarray, oj: np.ndarray, ca: np.ndarray, sa: np.ndarray, n_cells: int) -> np.ndarray:
    """Samples of each traversal that stay inside the window (conservatively one early):
    ``max(⌈min(k_i, k_j)⌉ − 1, 0)`` with ``k_i = (N − oi − 0.5)/cos`` (cos > 0),
    ``(oi + 0.5)/(−cos)`` (cos < 0), ∞ (cos = 0), and likewise ``k_j`` with sin."""
    N = n_cells
    with np.errstate(divide="ignore", invalid="ignore"):
        ki = np.where(ca > 0, (N - oi - 0.5) / ca, np.where(ca < 0, (oi + 0.5) / -ca, np.inf))
        kj = np.where(sa > 0, (N - oj - 0.5) / sa, np.where(sa < 0, (oj + 0.5) / -sa, np.inf))
    return np.maximum(np.ceil(np.minimum(ki, kj)) - 1.0, 0.0)


def beam_cells(origins: np.ndarray, hits: np.ndarray, cell_size: float, free_margin: float,
               grid_origin: tuple[int, int], n_cells: int,
               weak: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat indices of the cells crossed (free) and hit (occupied) by each beam.

    Free cells come from the precomputed traversal (:func:`traversal_table`) from the centre
    of the cell holding the beam origin, along the direction bin (``round(atan2 · n_angles /
    2π)``) of the line from that centre to the hit, r being the length of that line:
    samples ``k = 0..⌈(r − free_margin)/cell_size⌉ − 1``, one per cell side,
    stopping where the traversal leaves the window (:func:`beam_exit`). The free list may
    hold hit cells (the update lets hits win) and repetitions. Hit cells are exact; hits
    outside the window are dropped.

    Parameters
    ----------
    origins, hits : (n, 2) float
        World coordinates of each beam's laser origin and end point.
    grid_origin : (i0, j0)
        World cell index of array element [0, 0].
    n_cells : int
        Side of the square window in cells.
    weak : (n,) bool, optional
        Beams whose hit goes to the third list.

    Returns
    -------
    (free, occupied, occupied_weak) : int64 arrays of flat indices
        ``(i − i0) * n_cells + (j − j0)``.
    """
    i0, j0 = grid_origin
    N = n_cells
    hit_ij = np.floor(hits / cell_size).astype(np.int64) - (i0, j0)
    inside = ((hit_ij >= 0) & (hit_ij < N)).all(axis=1)
    weak = np.zeros(hits.shape[0], bool) if weak is None else np.asarray(weak, bool)
    strong_in, weak_in = inside & ~weak, inside & weak
    occupied = hit_ij[strong_in, 0] * N + hit_ij[strong_in, 1]
    occupied_weak = hit_ij[weak_in, 0] * N + hit_ij[weak_in, 1]
    if hits.shape[0] == 0:
        return np.zeros(0, np.int64), occupied, occupied_weak
    T, ca, sa = traversal_table(N)
    n_ang, K = T.shape
    o_cell = np.floor(origins / cell_size)
    # aim from the origin cell's centre at the hit, so that the walk ends on the hit
    d = hits - (o_cell + 0.5) * cell_size
    r = np.hypot(d[:, 0], d[:, 1])
    a = np.rint(np.arctan2(d[:, 1], d[:, 0]) * (n_ang / (2.0 * math.pi))).astype(np.int64) % n_ang
    oi = o_cell[:, 0].astype(np.int64) - i0
    oj = o_cell[:, 1].astype(np.int64) - j0
    o_in = (oi >= 0) & (oi < N) & (oj >= 0) & (oj < N)
    want = np.ceil(np.maximum(r - free_margin, 0.0) / cell_size)
    counts = np.minimum(want, beam_exit(oi, oj, ca[a], sa[a], N))
    counts = np.where(o_in, np.minimum(counts, K), 0).astype(np.int64)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.int64), occupied, occupied_weak
    starts = np.cumsum(counts) - counts
    idx = np.arange(total, dtype=np.int64) + np.repeat(a * K - starts, counts)
    free = T.reshape(-1)[idx] + np.repeat(oi * N + oj, counts)
    return free, occupied, occupied_weak


class OccupancyGrids:
    """The log-odds grid of the current frame and of the last Λ frames (bounded window).

    Parameters
    ----------
    config
        Uses ``cell_size``, ``grid_size``, ``lags``, ``recenter_distance``, ``p_occ``,
        ``p_free``, ``p_min``, ``p_max``, ``free_margin``, ``max_translation``, ``max_rotation``.
    engine
        ``"numba"`` (one compiled walk per beam, :func:`detection._kernels.grid_update`),
        ``"numpy"`` (:func:`beam_cells` and fancy-indexed adds: the reference) or ``"auto"``
        (numba when installed). Both give the same grids.
    """

    def __init__(self, config: DetectionConfig | None = None, engine: str = "auto") -> None:
        self.config = config or DetectionConfig()
        self.engine = _kernels.resolve_engine(engine)
        c = self.config
        self.cell_size = float(c.cell_size)
        self.n_cells = c.grid_cells
        self.lags = int(c.lags)
        self.l_occ = logit(c.p_occ)
        self.l_occ_weak = logit(c.p_occ_isolated)
        self.l_free = logit(c.p_free)
        self.l_min = logit(c.p_min)
        self.l_max = logit(c.p_max)
        self._ring = np.zeros((self.lags + 1, self.n_cells, self.n_cells), np.float32)
        self._shift = np.zeros((self.n_cells, self.n_cells), np.float32)  # window shifts
        self._shift.fill(0.0)  # resident from the start, like the ring
        # numba engine: per cell, the number of the last update that changed it
        self._mark = np.zeros(self.n_cells * self.n_cells if self.engine == "numba" else 0, np.uint8)
        self._token = 0
        # numba engine: a bit per cell, set when the newest grid's cell is at l_min
        self._sat = np.zeros(-(-self.n_cells ** 2 // 8) if self.engine == "numba" else 0, np.uint8)
        self._sat_stale = False
        # numba engine: per block of 16 x 16 cells, those whose sat bit is clear (the walk
        # skips bands of samples in blocks without one)
        self._blk = np.zeros(((self.n_cells + 15) >> 4) ** 2 if self.engine == "numba" else 0,
                             np.int32)
        # numba engine: per cell, the id (grid_id) of the last grid in which it changed; a
        # stored grid equals the newest one wherever the stamps are <= its id
        self._stamp = np.zeros(self.n_cells ** 2 if self.engine == "numba" else 0, np.int32)
        # numba engine: the changes of the last updates (past grids' values without reading
        # the past grids, detection._kernels.ChangeLog)
        self._log = (_kernels.ChangeLog(self.n_cells, self.lags + 1) if self.engine == "numba"
                     else None)
        # numba engine: P_new square maxima kept across frames (detection.pnew); valid within
        # one epoch, which ends whenever the stored grids change other than by a new update
        self._epoch = 0
        self._patch_cache: _kernels.PatchCache | None = None
        self.reset()

    # -- state -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget every grid (all cells unknown); the next update starts a new history."""
        self._ring.fill(0.0)
        self._epoch += 1
        self._sat.fill(0)
        self._sat_stale = False
        if self.engine == "numba":
            _kernels.block_counts(self._sat, self.n_cells, self._blk)  # (every bit clear)
        self._stamp.fill(0)  # ids restart at 1; every stored grid is the same (empty) grid
        if self._log is not None:
            self._log.reset()
        self._slot = 0
        self._count = 0  # grids stored since the last reset (current included)
        # numba engine: grid id -> the change log's entry count before the update that wrote it;
        # every update from grid id ``_log_from`` on is logged in the current window's cells
        self._log_starts: dict[int, int] = {}
        self._log_from = 1
        self._pose: tuple[float, float, float] | None = None
        self.origin = (0, 0)
        self._last_beams = (np.zeros((0, 2)), np.zeros((0, 2)))
        self._last_weak = np.zeros(0, bool)
        self._slots_held: tuple[tuple[int, int], np.ndarray] | None = None

    @property
    def available_lags(self) -> int:
        """How many past grids exist (0 right after a reset), at most Λ."""
        return max(0, min(self._count - 1, self.lags))

    @property
    def pose(self) -> tuple[float, float, float] | None:
        return self._pose

    def slot(self, lag: int) -> int:
        """Ring index of the grid ``lag`` frames back (0 = current)."""
        if not isinstance(lag, (int, np.integer)) or lag < 0 or lag > self.available_lags:
            raise DetectionError(f"occupancy grid: field 'lag': {lag!r} not available "
                                 f"(0..{self.available_lags} since the last reset)")
        if self._count == 0:
            raise DetectionError("occupancy grid: no scan has been added yet")
        return (self._slot - int(lag)) % (self.lags + 1)

    def slots(self) -> np.ndarray:
        """Ring indices of the grids 0..:attr:`available_lags` frames back (int64)."""
        if self._count == 0:
            raise DetectionError("occupancy grid: no scan has been added yet")
        return (self._slot - np.arange(self.available_lags + 1, dtype=np.int64)) % (self.lags + 1)

    def _slots_now(self) -> np.ndarray:
        """:meth:`slots`, the same array while the ring has not moved (for the kernels, which
        only read it; not to be changed)."""
        key = (self._slot, self.available_lags)
        held = self._slots_held
        if held is None or held[0] != key:
            held = self._slots_held = (key, self.slots())
        return held[1]

    def logodds(self, lag: int = 0) -> np.ndarray:
        """The log-odds array (read-only view) of the grid ``lag`` frames back."""
        view = self._ring[self.slot(lag)].view()
        view.flags.writeable = False
        return view

    def probability(self, lag: int = 0) -> np.ndarray:
        """P_occ of every cell of the window, ``lag`` frames back (a new array)."""
        return sigmoid(self.logodds(lag).astype(np.float64))

    def patch_cache(self, windows: int, cells: int = 0) -> "_kernels.PatchCache":
        """numba engine: the cross-frame cache of P_new square maxima for window ``windows``
        with room for at least ``cells`` distinct cells in one call (see
        :func:`detection._kernels.pnew_patterns`; valid with :attr:`grid_id`, :attr:`epoch`
        and :attr:`stamps`)."""
        pc = self._patch_cache
        if pc is None or pc.windows != windows or pc.capacity < 2 * cells:
            cap = max(4096, 1 << int(math.ceil(math.log2(max(2 * cells, 1)))))
            self._patch_cache = _kernels.PatchCache(self.n_cells, windows, self.lags + 1, cap)
            self._epoch += 1
        return self._patch_cache

    @property
    def change_log(self) -> "_kernels.ChangeLog | None":
        """numba engine: the log of the last updates' changes (None with numpy)."""
        return self._log

    @property
    def stamps(self) -> np.ndarray:
        """numba engine: (N·N,) int32, per cell the :attr:`grid_id` of the last grid in which
        its value changed (0: in none since the last reset); a stored grid with id g equals
        the newest grid at every cell whose stamp is <= g."""
        return self._stamp

    @property
    def grid_id(self) -> int:
        """The number of grids stored since the last reset (the newest grid's id)."""
        return self._count

    @property
    def epoch(self) -> int:
        """Incremented whenever stored grids change other than by a new frame's update."""
        return self._epoch

    @property
    def ring(self) -> np.ndarray:
        """The raw ring buffer (Λ + 1, N, N) of log-odds; index it with :meth:`slot`."""
        return self._ring

    # -- coordinates -----------------------------------------------------------------------
    def extent(self) -> tuple[float, float, float, float]:
        """World (x_min, x_max, y_min, y_max) of the window."""
        i0, j0 = self.origin
        c, n = self.cell_size, self.n_cells
        return i0 * c, (i0 + n) * c, j0 * c, (j0 + n) * c

    def local_cells(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) array indices of the cells holding world points ``xy`` (may be outside)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.floor(xy / self.cell_size).astype(np.int64) - self.origin

    def inside(self, cells: np.ndarray, margin: int = 0) -> np.ndarray:
        """Mask of local cells at least ``margin`` cells inside the window."""
        cells = np.asarray(cells).reshape(-1, 2)
        return ((cells >= margin) & (cells < self.n_cells - margin)).all(axis=1)

    def occupancy_at(self, xy: np.ndarray, lag: int = 0) -> np.ndarray:
        """P_occ at world points ``xy`` (n, 2), ``lag`` frames back.

        Raises
        ------
        DetectionError
            When a point lies outside the grid window.
        """
        cells = self.local_cells(xy)
        ok = self.inside(cells)
        if not ok.all():
            bad = np.asarray(xy, dtype=np.float64).reshape(-1, 2)[~ok][0]
            x0, x1, y0, y1 = self.extent()
            raise DetectionError(
                f"occupancy grid: field 'xy': point ({bad[0]:.2f}, {bad[1]:.2f}) is outside the "
                f"grid window x [{x0:.2f}, {x1:.2f}), y [{y0:.2f}, {y1:.2f})")
        g = self.logodds(lag)
        return sigmoid(g[cells[:, 0], cells[:, 1]].astype(np.float64))

    # -- update ----------------------------------------------------------------------------
    def is_jump(self, pose: tuple[float, float, float]) -> bool:
        """Whether ``pose`` is too far from the previous pose to continue the grids."""
        if self._pose is None:
            return False
        dx, dy = pose[0] - self._pose[0], pose[1] - self._pose[1]
        dth = (pose[2] - self._pose[2] + math.pi) % (2 * math.pi) - math.pi
        return (math.hypot(dx, dy) > self.config.max_translation
                or abs(dth) > self.config.max_rotation)

    def _recenter(self, x: float, y: float) -> None:
        n = self.n_cells
        ci = int(math.floor(x / self.cell_size)) - n // 2
        cj = int(math.floor(y / self.cell_size)) - n // 2
        if self._count == 0:
            self.origin = (ci, cj)
            return
        i0, j0 = self.origin
        cx = (i0 + n / 2) * self.cell_size
        cy = (j0 + n / 2) * self.cell_size
        if math.hypot(x - cx, y - cy) <= self.config.recenter_distance:
            return
        di, dj = ci - i0, cj - j0
        self._log_from = self._count + 1  # the logged cells are those of the old window
        self._sat_stale = True
        self._epoch += 1
        # the stamps move with the cells (cells entering are unknown in every grid: equal)
        stamp = self._stamp.reshape(n, n) if self.engine == "numba" else None
        if abs(di) >= n or abs(dj) >= n:
            self._ring.fill(0.0)
            if stamp is not None:
                stamp.fill(0)
        else:
            src_i = slice(max(di, 0), n + min(di, 0))
            dst_i = slice(max(-di, 0), n + min(-di, 0))
            src_j = slice(max(dj, 0), n + min(dj, 0))
            dst_j = slice(max(-dj, 0), n + min(-dj, 0))
            # one slot at a time through a preallocated slot: a temporary copy of the whole
            # ring (Λ + 1 grids, 16 MB by default) raised glibc's mmap threshold on its first
            # free, and every later shift left 16 MB of freed heap resident (issue 8)
            for grid in self._ring:
                self._shift[...] = grid
                grid.fill(0.0)
                grid[dst_i, dst_j] = self._shift[src_i, src_j]
            if stamp is not None:
                old_stamp = stamp.copy()
                stamp.fill(0)
                stamp[dst_i, dst_j] = old_stamp[src_i, src_j]
        if self._log is not None:
            self._log.stale = True  # the recent-change bitmap moves: rebuilt from the stamps
        self.origin = (ci, cj)

    def update(self, pose: tuple[float, float, float], origins: np.ndarray,
               hits: np.ndarray, weak: np.ndarray | None = None) -> bool:
        """Add one scan: world beam origins and end points (valid beams only), robot pose.

        ``weak`` flags beams whose hit counts with ``p_occ_isolated`` instead of ``p_occ``
        (the detector flags returns isolated by range jumps on both sides: likely mixed
        pixels); a cell hit by a strong and a weak beam counts as strongly hit.

        Returns
        -------
        bool
            True when the pose jumped and the grids were reset first.
        """
        x, y, th = (float(v) for v in pose)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            raise DetectionError(f"occupancy grid: field 'pose': not finite: {pose!r}")
        origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 2)
        hits = np.ascontiguousarray(hits, dtype=np.float64).reshape(-1, 2)
        if origins.shape != hits.shape:
            raise DetectionError(f"occupancy grid: field 'hits': shape {hits.shape} does not "
                                 f"match field 'origins' {origins.shape}")
        if not (np.isfinite(origins).all() and np.isfinite(hits).all()):
            raise DetectionError("occupancy grid: field 'hits': non-finite beam end points")
        weak = np.zeros(hits.shape[0], bool) if weak is None else np.ascontiguousarray(weak, bool)
        if weak.shape != (hits.shape[0],):
            raise DetectionError(f"occupancy grid: field 'weak': shape {weak.shape}, need "
                                 f"({hits.shape[0]},)")
        return self._add_scan((x, y, th), origins, hits, weak)

    def _add_scan(self, pose: tuple[float, float, float], origins: np.ndarray, hits: np.ndarray,
                  weak: np.ndarray) -> bool:
        """:meth:`update` after its checks: float pose, finite C-contiguous float64 (n, 2)
        ``origins`` and ``hits``, bool (n,) ``weak``."""
        x, y, th = pose
        jumped = self.is_jump(pose)
        if jumped:
            self.reset()
        self._recenter(x, y)
        new = (self._slot + 1) % (self.lags + 1) if self._count else 0
        if self._count:
            self._copy_newest(new)
        self._slot = new
        self._count += 1
        self._pose = (x, y, th)
        flat = self._ring[new].reshape(-1)
        self._last_beams = (origins, hits)
        self._last_weak = weak
        if self.engine == "numba":
            self._token += 1
            if self._token > 255:
                self._mark.fill(0)
                self._token = 1
            if self._sat_stale:
                _kernels.saturated(flat, self.l_min, self._sat)
                _kernels.block_counts(self._sat, self.n_cells, self._blk)
                self._sat_stale = False
            log = self._log
            log.begin(self._stamp, self._count)
            self._log_starts[self._count] = int(log.state[0])
            self._log_starts.pop(self._count - self.lags - 1, None)
            # _kernels.grid_update's call with its constant scalars converted once
            i0, j0 = self.origin
            before, after = self._update_consts()
            _kernels._grid_update_py(flat, self._mark, self._token, origins, hits,
                                     weak.view(np.uint8), *before, int(i0), int(j0), *after,
                                     self._sat, self._stamp,
                                     self._count, log.recent, log.log_c, log.state,
                                     int(log.exp_lo), int(log.exp_hi), int(log.span), self._blk)
            return jumped
        free, occ, occ_weak = beam_cells(origins, hits, self.cell_size,
                                         self.config.free_margin, self.origin, self.n_cells,
                                         weak)
        before, before_weak = flat[occ], flat[occ_weak]
        # each crossed cell once (repeated indices write one value), then hits win,
        # strong hits over weak ones
        flat[free] = np.maximum(flat[free] + np.float32(self.l_free), np.float32(self.l_min))
        lmax = np.float32(self.l_max)
        flat[occ_weak] = np.minimum(before_weak + np.float32(self.l_occ_weak), lmax)
        flat[occ] = np.minimum(before + np.float32(self.l_occ), lmax)
        return jumped

    def _update_consts(self) -> tuple[tuple, tuple]:
        """The grid update's constant arguments before and after the window's origin: (cell
        size, free margin) and (N, K, the direction count, cosines, sines, the five log-odds),
        converted as :func:`_kernels.grid_update` converts them; made when first needed, kept."""
        held = self.__dict__.get("_consts")
        if held is None:
            K, ca, sa = traversal_directions(self.n_cells)
            held = self._consts = (
                (float(self.cell_size), float(self.config.free_margin)),
                (int(self.n_cells), int(K), int(ca.shape[0]), ca, sa, float(self.l_free),
                 float(self.l_occ), float(self.l_occ_weak), float(self.l_min), float(self.l_max)))
        return held

    def _copy_newest(self, new: int) -> None:
        """Make ring slot ``new`` a copy of the newest grid (before the update that writes it).

        The numba engine copies only the cells that the change log names since the slot's
        grid (id ``_count − Λ``, or the empty grid of the last reset): the other cells are
        equal. A full copy when the log does not hold all of those updates."""
        src, dst = self._ring[self._slot], self._ring[new]
        if self.engine == "numba":
            first = max(self._count - self.lags + 1, 1)  # the first update since the slot's grid
            lo = self._log_starts.get(first)
            hi = int(self._log.state[0])
            if first >= self._log_from and lo is not None and lo >= hi - self._log.capacity:
                _kernels.copy_logged(dst.reshape(-1), src.reshape(-1), self._log, lo, hi)
                return
        dst[...] = src

    def push_logodds(self, logodds: np.ndarray) -> None:
        """Store a whole log-odds grid (N × N, current window) as the newest frame's grid.

        For replaying stored grids and for tests; values are clamped like an update's.
        """
        g = np.asarray(logodds, dtype=np.float32)
        if g.shape != (self.n_cells, self.n_cells):
            raise DetectionError(f"occupancy grid: field 'logodds': shape {g.shape}, need "
                                 f"({self.n_cells}, {self.n_cells})")
        new = (self._slot + 1) % (self.lags + 1) if self._count else 0
        self._ring[new] = np.clip(g, self.l_min, self.l_max)
        self._stamp.fill(self._count + 1)  # the pushed grid may differ anywhere
        self._log_from = self._count + 2
        if self._log is not None:
            self._log.invalidate(self._count + 1)
        self._sat_stale = True
        self._epoch += 1
        self._slot = new
        self._count += 1
        self._last_beams = (np.zeros((0, 2)), np.zeros((0, 2)))
        self._last_weak = np.zeros(0, bool)

    def scan_probability(self) -> np.ndarray:
        """The grid of the last scan alone (paper Fig. 2a): p_free, p_occ or 0.5 (unknown)."""
        out = np.full(self.n_cells * self.n_cells, 0.5)
        free, occ, occ_weak = beam_cells(*self._last_beams, self.cell_size,
                                         self.config.free_margin, self.origin, self.n_cells,
                                         self._last_weak)
        out[free] = self.config.p_free
        out[occ_weak] = self.config.p_occ_isolated
        out[occ] = self.config.p_occ
        return out.reshape(self.n_cells, self.n_cells)
