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
  the last ``after`` seconds: a *new* ``VoxelHashMap`` (so that the hash table is sized to
  what is kept; ``clear()`` would keep the old bucket array), the kept points added back in
  the map's own order, so that every kept voxel holds the same points as before.

A voxel is KISS-ICP's: the integer cell ``floor(p / voxel_size)`` of a point ``p`` (x, y, z),
packed here into one int64 (:func:`voxel_keys`).

The bookkeeping runs in the pipeline's main process, so it is compiled
(:mod:`odometry._kernels`): :meth:`HitClock.hit` packs each frame's keys at once (one numba
loop) and :meth:`HitClock.recent` folds them with a hash pass (the last clock of each key)
and a sort of the keys new to the log only, merged with the sorted old ones. :func:`voxel_keys_reference` and :class:`HitClockReference` are the numpy code they
replace, the oracles of the tests (same keys, clocks and ``expired``, bit for bit).
"""

from __future__ import annotations

import numpy as np

from odometry import _glue, _kernels
from odometry.errors import OdometryError

__all__ = ["HitClock", "HitClockReference", "voxel_keys", "voxel_keys_reference", "rebuild_map", "KEY_BITS"]

_NO_KEYS = np.empty(0, np.int64)
KEY_BITS = 21  # bits per axis of a packed key: cells -2**20 .. 2**20 - 1 (±104 km at 0.1 m)
_OFFSET = 1 << (KEY_BITS - 1)


def _check_shape(points) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise OdometryError(f"map forgetting: field 'points': expected (n, 3) points, got {pts.shape}")
    return pts


def _out_of_range(voxel_size: float) -> OdometryError:
    return OdometryError(f"map forgetting: field 'points': a point is not finite or lies more "
                         f"than {_OFFSET} voxels ({_OFFSET * voxel_size:.0f} m) from the map origin")


def voxel_keys(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """The voxel of each point as one int64: ``floor(p / voxel_size)`` per axis, each offset
    by 2**20 and packed into 21 bits (x high, z low); :func:`voxel_keys_reference` in one
    compiled loop (the same division, then floor).

    Parameters
    ----------
    points : (n, 3) float array
    voxel_size : float

    Raises
    ------
    OdometryError
        A coordinate is not finite or its cell does not fit in 21 bits.
    """
    if _kernels.voxel_keys_into is None:  # pragma: no cover - numba is a dependency
        return voxel_keys_reference(points, voxel_size)
    pts = np.ascontiguousarray(_check_shape(points))
    out = np.empty(pts.shape[0], np.int64)
    if not _kernels.voxel_keys_into(pts, float(voxel_size), out):
        raise _out_of_range(voxel_size)
    return out


def voxel_keys_reference(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """:func:`voxel_keys` in numpy (the oracle of its tests).

    Parameters
    ----------
    points : (n, 3) float array
    voxel_size : float

    Raises
    ------
    OdometryError
        A coordinate is not finite or its cell does not fit in 21 bits.
    """
    pts = _check_shape(points)
    cells = np.floor(pts / voxel_size)
    if cells.size and not (np.isfinite(cells).all() and cells.min() >= -_OFFSET and cells.max() < _OFFSET):
        raise _out_of_range(voxel_size)
    c = cells.astype(np.int64) + _OFFSET
    return (c[:, 0] << (2 * KEY_BITS)) | (c[:, 1] << KEY_BITS) | c[:, 2]


class HitClockReference:
    """:class:`HitClock` in numpy (the oracle of its tests): :meth:`hit` only stores the
    points and the clock; :meth:`recent` folds them in: for each voxel the latest clock it was hit at
    (the clock must not decrease between calls of :meth:`hit`), then drops the voxels last hit
    before ``now - after`` (their number is :attr:`expired`: 0 means that the map, whose
    voxels all came through :meth:`hit`, has nothing to forget either).
    """

    def __init__(self, voxel_size: float) -> None:
        self.voxel_size = float(voxel_size)
        self._keys = np.empty(0, np.int64)  # sorted unique voxels hit ...
        self._last = np.empty(0, np.float64)  # ... at these clocks (s)
        self._pending: list[tuple[np.ndarray, float]] = []
        self._clock = -np.inf
        self.expired = 0  # voxels dropped from the log by the last :meth:`recent`

    def hit(self, points: np.ndarray, clock: float) -> None:
        """Record that ``points`` (map frame, (n, 3)) were added to the map at ``clock`` (s)."""
        if not clock >= self._clock:
            raise OdometryError(f"map forgetting: field 'clock': {clock!r} is before the last "
                                f"hit's {self._clock!r}")
        self._clock = clock
        if len(points):
            self._pending.append((points, clock))

    def recent(self, now: float, after: float) -> np.ndarray:
        """Sorted keys (:func:`voxel_keys`) of the voxels hit at a clock ``>= now - after``."""
        if self._pending:
            keys = [self._keys] + [voxel_keys_reference(p, self.voxel_size) for p, _ in self._pending]
            last = [self._last] + [np.full(len(p), c) for p, c in self._pending]
            self._pending = []
            k, s = np.concatenate(keys)[::-1], np.concatenate(last)[::-1]
            # the clocks do not decrease, so a voxel's first entry in the reversed list is its last hit
            self._keys, first = np.unique(k, return_index=True)
            self._last = s[first]
        keep = self._last >= now - after
        self.expired = int(keep.size - np.count_nonzero(keep))
        if self.expired:
            self._keys, self._last = self._keys[keep], self._last[keep]
        return self._keys

    def __len__(self) -> int:
        """Voxels known (as of the last :meth:`recent`)."""
        return len(self._keys)


class HitClock:
    """The last time each voxel was hit, kept for the voxels hit in the last ``after`` s.

    :meth:`hit` packs the keys of the frame's points (:func:`voxel_keys`, one compiled loop)
    into a growing buffer; :meth:`recent` folds them in: for each voxel the latest clock it
    was hit at (the clock must not decrease between calls of :meth:`hit`), then drops the
    voxels last hit before ``now - after`` (their number is :attr:`expired`: 0 means that the
    map, whose voxels all came through :meth:`hit`, has nothing to forget either). The same
    keys, clocks and :attr:`expired` as :class:`HitClockReference` (tested); bad points are
    reported by :meth:`recent`, as there.
    """

    def __init__(self, voxel_size: float) -> None:
        self.voxel_size = float(voxel_size)
        self._keys = np.empty(0, np.int64)  # sorted unique voxels hit ...
        self._last = np.empty(0, np.float64)  # ... at these clocks (s)
        self._buf = np.empty(4096, np.int64)  # keys hit since the last fold ...
        self._n = 0
        self._ends: list[int] = []  # ... frame by frame: end of each frame's keys in _buf ...
        self._clocks: list[float] = []  # ... and its clock
        self._bad: np.ndarray | None = None  # first points voxel_keys rejected (raised by recent)
        self._clock = -np.inf
        self.expired = 0  # voxels dropped from the log by the last :meth:`recent`

    def hit(self, points: np.ndarray, clock: float) -> None:
        """Record that ``points`` (map frame, (n, 3)) were added to the map at ``clock`` (s)."""
        self._tick(clock)
        if not len(points):
            return
        if _kernels.voxel_keys_into is None:  # pragma: no cover - numba is a dependency
            self._store(voxel_keys_reference(points, self.voxel_size), clock)
            return
        pts = np.asarray(points, dtype=np.float64)
        if self._bad is None and pts.ndim == 2 and pts.shape[1] == 3:
            need = self._room(pts.shape[0])
            if _kernels.voxel_keys_into(np.ascontiguousarray(pts), self.voxel_size,
                                        self._buf[self._n:need]):
                self._commit(need, clock)
                return
        if self._bad is None:
            self._bad = pts

    def hit_transformed(self, points: np.ndarray, T: np.ndarray, clock: float) -> np.ndarray:
        """:meth:`hit` of the map points ``points`` (n, 3) of a frame at the pose ``T`` (4×4),
        transformed and keyed in one compiled call (:func:`odometry._glue.transform_keys`,
        only when :func:`odometry._glue.matmul_is_fma_chain`); returns the transformed points
        (:func:`odometry._glue.transform_reference`'s bits). The same keys, clocks and errors
        as ``hit(transform_reference(points, T), clock)``."""
        if points.shape[0] < 2:  # numpy's matmul of one row is a gemv: numpy itself
            world = _glue.transform_reference(points, T)
            self.hit(world, clock)
            return world
        self._tick(clock)
        n = points.shape[0]
        if not n or self._bad is not None:  # (nothing more is recorded after bad points)
            return _glue.transform_keys(points, T, self.voxel_size, _NO_KEYS)[0]
        need = self._room(n)
        world, ok = _glue.transform_keys(points, T, self.voxel_size, self._buf[self._n:need])
        if ok:
            self._commit(need, clock)
        else:
            self._bad = world
        return world

    def _tick(self, clock: float) -> None:
        """The run's clock moves to ``clock`` (it must not decrease)."""
        if not clock >= self._clock:
            raise OdometryError(f"map forgetting: field 'clock': {clock!r} is before the last "
                                f"hit's {self._clock!r}")
        self._clock = clock

    def _room(self, n: int) -> int:
        """Grow the key buffer to hold ``n`` more keys; returns the end they will reach."""
        need = self._n + n
        if need > self._buf.size:
            grown = np.empty(max(need, 2 * self._buf.size), np.int64)
            grown[:self._n] = self._buf[:self._n]
            self._buf = grown
        return need

    def _commit(self, need: int, clock: float) -> None:
        """The keys written up to ``need`` are one frame's, hit at ``clock``."""
        self._n = need
        self._ends.append(need)
        self._clocks.append(float(clock))

    def _store(self, keys: np.ndarray, clock: float) -> None:  # pragma: no cover - no numba
        need = self._room(keys.size)
        self._buf[self._n:need] = keys
        self._commit(need, clock)

    def recent(self, now: float, after: float) -> np.ndarray:
        """Sorted keys (:func:`voxel_keys`) of the voxels hit at a clock ``>= now - after``."""
        if self._bad is not None:
            voxel_keys_reference(self._bad, self.voxel_size)  # raises the error of the bad points
        if self._ends:
            if _kernels.fold_hits is None:  # pragma: no cover - numba is a dependency
                ends = np.array([0] + self._ends)
                k = np.concatenate([self._keys, self._buf[:self._n]])[::-1]
                s = np.concatenate([self._last] + [np.full(ends[i + 1] - ends[i], c)
                                                   for i, c in enumerate(self._clocks)])[::-1]
                self._keys, first = np.unique(k, return_index=True)
                self._last = s[first]
            else:
                self._keys, self._last = _kernels.fold_hits(
                    self._keys, self._last, self._buf, np.array(self._ends, np.int64),
                    np.array(self._clocks, np.float64))
            self._n, self._ends, self._clocks = 0, [], []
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
