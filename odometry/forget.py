"""Forgetting the voxels of KISS-ICP's local map that no scan has hit for a while (issue 8).

KISS-ICP (Vizzo et al. 2023) keeps a voxel until it lies farther than ``max_range`` from the
robot. A room smaller than that (the simulated hall) keeps every voxel it ever got: the
depth-edge returns between a leg and the wall behind it (mixed pixels) and the legs the
people mask misses fill the floor, one voxel each, and the map grows for the whole run
(≈ 256 bytes a voxel, plus a hash table that doubles and never shrinks). Such junk is hit
once; a wall in view is hit by every scan. So the map here is a sliding window in time as
well as in space:

- every map update records the voxels its points fall in (:class:`HitClock`), with the
  run's clock (the largest frame stamp so far, s);
- every ``interval`` seconds the map is rebuilt (:func:`rebuild_map`) from the voxels hit in
  the last ``after`` seconds: a *new* map from KISS-ICP's ``get_voxel_hash_map`` (so that the
  hash table is sized to what is kept; ``clear()`` would keep the old bucket array), the kept
  points added back in the map's own order, so that every kept voxel holds the same points.

A voxel is KISS-ICP's: the integer cell ``floor(p / voxel_size)`` of a point ``p`` (x, y, z),
packed here into one int64 (:func:`voxel_keys`). Plain numpy (a compiled bookkeeping saved
0.16 ms of a 4.4 ms frame on the hall, under the 10 % that pays for a kernel).
"""

from __future__ import annotations

import numpy as np

from odometry.errors import OdometryError

__all__ = ["HitClock", "voxel_keys", "rebuild_map", "KEY_BITS"]

KEY_BITS = 21  # bits per axis of a packed key: cells -2**20 .. 2**20 - 1 (±104 km at 0.1 m)
_OFFSET = 1 << (KEY_BITS - 1)
_PACK = np.array([1 << (2 * KEY_BITS), 1 << KEY_BITS, 1], np.int64)


def voxel_keys(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """The voxel of each point as one int64: ``floor(p / voxel_size)`` per axis, each offset
    by 2**20 and packed into 21 bits (x high, z low).

    Parameters
    ----------
    points : (n, 3) float array
    voxel_size : float

    Raises
    ------
    OdometryError
        The points are not ``(n, 3)``, or a coordinate is not finite or its cell does not fit
        in 21 bits.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise OdometryError(f"map forgetting: field 'points': expected (n, 3) points, got {pts.shape}")
    cells = pts / voxel_size
    np.floor(cells, out=cells)
    if cells.size and not (cells.min() >= -_OFFSET and cells.max() < _OFFSET):  # (NaN fails too)
        raise OdometryError(f"map forgetting: field 'points': a point is not finite or lies more "
                            f"than {_OFFSET} voxels ({_OFFSET * voxel_size:.0f} m) from the map origin")
    cells += _OFFSET
    return cells.astype(np.int64) @ _PACK  # x·2**42 + y·2**21 + z: the three 21-bit fields


class HitClock:
    """When each voxel was last hit, kept for the voxels hit in the last ``after`` s.

    :meth:`hit` only copies the frame's points into a buffer, with the clock (it must not
    decrease between calls); :meth:`recent` (called every ``interval`` s) folds them in all at
    once — for each voxel (:func:`voxel_keys`) the latest clock it was hit at — and drops the
    voxels last hit before ``now - after``. Their number is :attr:`expired`: 0 means that the
    map, whose voxels all came through :meth:`hit`, has nothing to forget either.
    """

    def __init__(self, voxel_size: float) -> None:
        self.voxel_size = float(voxel_size)
        self._keys = np.empty(0, np.int64)  # sorted unique voxels hit ...
        self._last = np.empty(0, np.float64)  # ... last at these clocks (s)
        # the points hit since the last fold (one buffer, grown by doubling: the frames' points
        # are not left scattered between KISS-ICP's voxels on the heap), frame by frame
        self._points = np.empty((4096, 3))
        self._ends: list[int] = [0]
        self._clocks: list[float] = []
        self._clock = -np.inf
        self.expired = 0  # voxels dropped from the log by the last :meth:`recent`

    def hit(self, points: np.ndarray, clock: float) -> None:
        """Record that ``points`` (map frame, (n, 3)) were added to the map at ``clock`` (s)."""
        if not clock >= self._clock:
            raise OdometryError(f"map forgetting: field 'clock': {clock!r} is before the last "
                                f"hit's {self._clock!r}")
        if np.ndim(points) != 2 or np.shape(points)[1] != 3:
            raise OdometryError(f"map forgetting: field 'points': expected (n, 3) points, got "
                                f"{np.shape(points)}")
        self._clock = clock
        start, end = self._ends[-1], self._ends[-1] + len(points)
        if end > len(self._points):
            grown = np.empty((max(end, 2 * len(self._points)), 3))
            grown[:start] = self._points[:start]
            self._points = grown
        self._points[start:end] = points
        self._ends.append(end)
        self._clocks.append(clock)

    def recent(self, now: float, after: float) -> np.ndarray:
        """Sorted keys (:func:`voxel_keys`) of the voxels hit at a clock ``>= now - after``
        (``after`` the same at every call: a voxel dropped stays out until it is hit again)."""
        if self._clocks:
            n = self._ends[-1]
            keys = np.concatenate((self._keys, voxel_keys(self._points[:n], self.voxel_size)))
            clock = np.concatenate((self._last, np.repeat(self._clocks, np.diff(self._ends))))
            self._ends, self._clocks = [0], []
            order = np.argsort(keys)
            keys, clock = keys[order], clock[order]
            first = np.flatnonzero(np.concatenate(([True], keys[1:] != keys[:-1])))
            self._keys, self._last = keys[first], np.maximum.reduceat(clock, first)
        keep = self._last >= now - after
        self.expired = int(keep.size - np.count_nonzero(keep))
        if self.expired:
            self._keys, self._last = self._keys[keep], self._last[keep]
        return self._keys

    def __len__(self) -> int:
        """Voxels known (as of the last :meth:`recent`)."""
        return len(self._keys)


def rebuild_map(local_map, keep_keys: np.ndarray, voxel_size: float, factory):
    """A new voxel map holding the points of ``local_map`` whose voxel is in ``keep_keys``
    (sorted), added in ``local_map``'s own order; ``local_map`` itself when it keeps them all.

    ``factory()`` makes an empty map of the same parameters. Returns ``(map, dropped points)``.
    """
    pts = local_map.point_cloud()
    if pts.shape[0] == 0:
        return local_map, 0
    k = voxel_keys(pts, voxel_size)
    if keep_keys.size == 0:
        keep = np.zeros(len(k), bool)
    else:
        i = np.minimum(np.searchsorted(keep_keys, k), keep_keys.size - 1)
        keep = keep_keys[i] == k
    dropped = int(len(k) - keep.sum())
    if dropped == 0:
        return local_map, 0
    new = factory()
    if dropped < len(k):
        new.add_points(np.ascontiguousarray(pts[keep]))
    return new, dropped
