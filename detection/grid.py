"""Occupancy grids in the world frame over time (paper §3, DESIGN §4).

:class:`OccupancyGrids` keeps a log-odds occupancy grid in a square window around the robot
and the grids of the last Λ frames (a ring buffer of Λ + 1 arrays sharing one origin), so that
memory stays bounded on arbitrarily long runs of a moving robot. ``P_occ(t)`` is the grid
after the scan at ``t``; ``P_occ(t − λΔ)`` the grid ``λ`` frames earlier.

Inverse sensor model, applied once per cell per scan (:func:`detection._grid_kernel.add_scan`):
every cell a beam crosses before the hit (one sample per cell side, up to ``free_margin``
short of the hit, along a precomputed traversal of the beam's direction, 4096 bins, from the
centre of the laser's cell) gets ``log(p_free / (1 − p_free))``; the hit cell gets
``log(p_occ / (1 − p_occ))`` (a cell both crossed and hit in one scan counts as hit; a strong
hit over a weak one). Log-odds are clamped to ``[logit(p_min), logit(p_max)]``. Beams without
a return leave the grid unchanged.

Cells are addressed by integer world indices ``(i, j) = floor((x, y) / cell_size)``; the array
element ``[i − i0, j − j0]`` holds cell ``(i, j)`` where ``(i0, j0)`` is the window origin. When
the robot moves farther than ``recenter_distance`` from the window's centre, the window (and
every stored grid) shifts by whole cells; cells that enter it are unknown (P = 0.5).
A pose jump larger than ``max_translation`` / ``max_rotation`` between consecutive frames
resets the grids (the world would otherwise smear): :meth:`OccupancyGrids.update` returns
``True`` and the detector flags the frame ``"grid_reset"``.

Per cell the grids keep the id of the last grid that changed it (:attr:`OccupancyGrids.stamps`):
P_new reads a past grid only at the cells that changed since; and a log of the changed cells:
a new ring slot copies only the cells changed since the grid it held.
"""

from __future__ import annotations

import math

import numpy as np

from detection import _grid_kernel as kernel
from detection._pnew_kernel import maxima_cache
from detection.config import DetectionConfig
from detection.errors import DetectionError

__all__ = ["OccupancyGrids", "logit", "sigmoid"]


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def sigmoid(l: np.ndarray) -> np.ndarray:
    """Probability of occupancy from log-odds."""
    return 1.0 / (1.0 + np.exp(-l))


class OccupancyGrids:
    """The log-odds grid of the current frame and of the last Λ frames (bounded window).

    Parameters
    ----------
    config
        Uses ``cell_size``, ``grid_size``, ``lags``, ``recenter_distance``, ``p_occ``,
        ``p_free``, ``p_occ_isolated``, ``p_min``, ``p_max``, ``free_margin``,
        ``max_translation``, ``max_rotation``.
    """

    def __init__(self, config: DetectionConfig | None = None) -> None:
        self.config = c = config or DetectionConfig()
        self.cell_size = float(c.cell_size)
        self.n_cells = N = c.grid_cells
        self.lags = int(c.lags)
        K, cos, sin = kernel.traversal(N)
        self.constants = kernel.GridConstants(
            self.cell_size, float(c.free_margin), N, K, cos, sin, logit(c.p_free),
            logit(c.p_occ), logit(c.p_occ_isolated), logit(c.p_min), logit(c.p_max))
        self._ring = np.zeros((self.lags + 1, N, N), np.float32)
        self._shift = np.zeros((N, N), np.float32)  # scratch of the window shifts
        self.marks = kernel.GridMarks(np.zeros(N * N, np.uint8), np.zeros(-(-N * N // 8), np.uint8),
                                      np.zeros(N * N, np.int32), np.zeros(1 << 17, np.int64),
                                      np.zeros(1, np.int64))
        # the log's entry count before the update of grid id g, at [g % (Λ + 1)]
        self._log_starts = np.zeros(self.lags + 1, np.int64)
        self._token = 0
        self.maxima = maxima_cache(N, self.lags + 1, c.windows, 4096)
        self.reset()

    # -- state -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget every grid (all cells unknown); the next update starts a new history."""
        self._ring.fill(0.0)
        self.marks.saturated.fill(0)
        self.marks.stamp.fill(0)  # ids restart at 1; every stored grid is the empty grid 0
        self._log_from = 1  # the updates from this grid id on are logged (window unchanged)
        self.forget_maxima()
        self._slot = 0
        self._count = 0  # grids stored since the last reset (current included)
        self._pose: tuple[float, float, float] | None = None
        self.origin = (0, 0)
        self._last_scan = (np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, bool))

    def forget_maxima(self, capacity: int | None = None) -> None:
        """Empty the cache of square maxima (:class:`detection._pnew_kernel.MaximaCache`),
        with room for at least ``capacity`` cells if given: its cells are local cells and its
        grid ids those since the last reset."""
        m = self.maxima
        if capacity is not None and capacity > m.cell.shape[0]:
            self.maxima = maxima_cache(self.n_cells, m.vals.shape[1], m.vals.shape[2] - 1,
                                       capacity)
            return
        m.entry.fill(-1)
        m.cell.fill(-1)
        m.used.fill(-1)

    @property
    def available_lags(self) -> int:
        """How many past grids exist (0 right after a reset), at most Λ."""
        return max(0, min(self._count - 1, self.lags))

    @property
    def pose(self) -> tuple[float, float, float] | None:
        return self._pose

    @property
    def grid_id(self) -> int:
        """The number of grids stored since the last reset (the newest grid's id)."""
        return self._count

    @property
    def ring(self) -> np.ndarray:
        """The raw ring buffer (Λ + 1, N, N) of log-odds (read-only for callers); index it
        with :meth:`slot`."""
        return self._ring

    @property
    def stamps(self) -> np.ndarray:
        """(N·N,) int32: per cell, the id of the last grid in which it changed (0: in none
        since the last reset); a stored grid with id g equals the newest grid at every cell
        whose stamp is <= g."""
        return self.marks.stamp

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

    def logodds(self, lag: int = 0) -> np.ndarray:
        """The log-odds array (read-only view) of the grid ``lag`` frames back."""
        view = self._ring[self.slot(lag)].view()
        view.flags.writeable = False
        return view

    def probability(self, lag: int = 0) -> np.ndarray:
        """P_occ of every cell of the window, ``lag`` frames back (a new array)."""
        return sigmoid(self.logodds(lag).astype(np.float64))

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

    def update(self, pose: tuple[float, float, float], points: np.ndarray,
               lasers: np.ndarray, weak: np.ndarray | None = None) -> bool:
        """Add one scan: the valid beams' end points and laser origins in the robot frame,
        the robot pose in the world.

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
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        lasers = np.ascontiguousarray(lasers, dtype=np.float64).reshape(-1, 2)
        if lasers.shape != points.shape:
            raise DetectionError(f"occupancy grid: field 'points': shape {points.shape} does not "
                                 f"match field 'lasers' {lasers.shape}")
        weak = np.zeros(points.shape[0], bool) if weak is None else np.ascontiguousarray(weak, bool)
        if weak.shape != (points.shape[0],):
            raise DetectionError(f"occupancy grid: field 'weak': shape {weak.shape}, need "
                                 f"({points.shape[0]},)")
        jumped = self.is_jump((x, y, th))
        if jumped:
            self.reset()
        self._recenter(x, y)
        self._new_slot()
        self._token = self._token % 255 + 1
        if self._token == 1:
            self.marks.mark.fill(0)
        if not kernel.add_scan(self._ring[self._slot].reshape(-1), self.marks, self._token,
                               self._count, self.origin, (x, y, math.cos(th), math.sin(th)),
                               points, lasers, weak, self.constants):
            raise DetectionError("occupancy grid: field 'points': a beam end point or laser "
                                 "position is not finite")
        self._pose = (x, y, th)
        self._last_scan = (points, lasers, weak)
        return jumped

    def _new_slot(self) -> None:
        """Make the next ring slot a copy of the newest grid (the grid the update writes):
        only the cells the updates since the grid the slot held (id ``count − Λ``; 0, the
        empty grid, while the ring fills) changed, when the log holds them all."""
        S = self.lags + 1
        if self._count:
            new = (self._slot + 1) % S
            first = max(self._count - self.lags, 0) + 1  # the first update since that grid
            start, end = int(self._log_starts[first % S]), int(self.marks.log_end[0])
            if first >= self._log_from and end - start <= self.marks.log.shape[0]:
                kernel.copy_logged(self._ring[new].reshape(-1), self._ring[self._slot].reshape(-1),
                                   self.marks.log, start, end)
            else:
                self._ring[new] = self._ring[self._slot]
            self._slot = new
        self._count += 1
        self._log_starts[self._count % S] = self.marks.log_end[0]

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
        stamp = self.marks.stamp.reshape(n, n)
        self._log_from = self._count + 1  # the log's cells are those of the old window
        if abs(di) >= n or abs(dj) >= n:
            self._ring.fill(0.0)
            stamp.fill(0)  # every stored grid is the same (unknown) grid
        else:
            src = (slice(max(di, 0), n + min(di, 0)), slice(max(dj, 0), n + min(dj, 0)))
            dst = (slice(max(-di, 0), n + min(-di, 0)), slice(max(-dj, 0), n + min(-dj, 0)))
            # one grid at a time through a kept scratch grid (a temporary copy of the whole
            # ring would leave 16 MB of freed heap resident after every shift, issue 8)
            for grid in self._ring:
                self._shift[...] = grid
                grid.fill(0.0)
                grid[dst] = self._shift[src]
            # the stamps move with the cells (cells entering are unknown in every grid: 0)
            moved = np.zeros_like(stamp)
            moved[dst] = stamp[src]
            stamp[...] = moved
        kernel.saturated(self._ring[self._slot].reshape(-1), self.constants.l_min,
                         self.marks.saturated)
        self.forget_maxima()
        self.origin = (ci, cj)

    def push_logodds(self, logodds: np.ndarray) -> None:
        """Store a whole log-odds grid (N × N, current window) as the newest frame's grid.

        For replaying stored grids and for tests; values are clamped like an update's.
        """
        g = np.asarray(logodds, dtype=np.float32)
        if g.shape != (self.n_cells, self.n_cells):
            raise DetectionError(f"occupancy grid: field 'logodds': shape {g.shape}, need "
                                 f"({self.n_cells}, {self.n_cells})")
        self._new_slot()
        self._ring[self._slot] = np.clip(g, self.constants.l_min, self.constants.l_max)
        self.marks.stamp.fill(self._count)  # the pushed grid may differ anywhere
        self._log_from = self._count + 1
        self.forget_maxima()
        kernel.saturated(self._ring[self._slot].reshape(-1), self.constants.l_min,
                         self.marks.saturated)
        self._last_scan = (np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, bool))

    def scan_probability(self) -> np.ndarray:
        """The grid of the last scan alone (paper Fig. 2a): p_free, p_occ or 0.5 (unknown)."""
        N, k = self.n_cells, self.constants
        flat = np.zeros(N * N, np.float32)
        # the same walk on an empty grid without clamps: each cell keeps the one step it got
        wide = k._replace(l_min=-1e9, l_max=1e9)
        scratch = kernel.GridMarks(*(np.zeros_like(a) for a in self.marks))
        x, y, th = self._pose if self._pose is not None else (0.0, 0.0, 0.0)
        kernel.add_scan(flat, scratch, 1, 1, self.origin, (x, y, math.cos(th), math.sin(th)),
                        *self._last_scan, wide)
        c = self.config
        out = np.full(N * N, 0.5)
        out[flat == np.float32(k.l_free)] = c.p_free
        out[flat == np.float32(k.l_occ_weak)] = c.p_occ_isolated
        out[flat == np.float32(k.l_occ)] = c.p_occ
        return out.reshape(N, N)
