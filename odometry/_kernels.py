"""numba kernels of the laser odometry (DESIGN §3): the corridor test's sums and the scan's points.

:func:`information_sums` is :func:`odometry.registration.information_sums_reference` (the
numpy reference) in one loop: each point is paired with the first point at least ``min_gap``
further along the scan (a two-pointer walk instead of ``searchsorted``), and the unit
normals of the pairs closer than ``max_gap`` are summed into ``Σ n nᵀ``. ``HAVE_NUMBA`` says
whether numba imports; without it the caller uses the reference (same numbers). Compiled on
first use, cached on disk.

:func:`scan_points_sums` does a frame's first steps in one call (issue 8's throughput): the
mask of :func:`odometry.registration.scan_points`, the kept points gathered into the ``(m, 3)``
array KISS-ICP takes (z = 0), and :func:`information_sums` of those points (the same loop on
the same values, so the same bits as the reference chain ``scan_points`` → ``xy[keep]`` →
``np.column_stack`` → ``information_sums``; tested). :func:`down_sample_pair` is KISS-ICP's
``voxel_down_sample`` at two voxel sizes in one call, replaying its hash table so that the rows
come in KISS-ICP's own order (tested against KISS-ICP; where the replay cannot be sure, it
says so and the caller asks KISS-ICP).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["HAVE_NUMBA", "information_sums", "scan_points_sums", "down_sample_order", "down_sample_pair",
           "voxel_keys_into", "fold_hits"]

try:
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency, the fallback is for safety
    HAVE_NUMBA = False


def _information_sums(xy: np.ndarray, max_gap: float, min_gap: float) -> tuple[float, float, float, int]:
    """``(Σ n_x², Σ n_x n_y, Σ n_y², count)`` of the normals of a scan in beam order.

    ``xy`` is ``(n, 2)`` or wider (only its first two columns are read); ``n >= 1``."""
    n = xy.shape[0]
    s = np.empty(n)
    s[0] = 0.0
    for k in range(1, n):
        s[k] = s[k - 1] + math.hypot(xy[k, 0] - xy[k - 1, 0], xy[k, 1] - xy[k - 1, 1])
    a = b = c = 0.0
    count = 0
    j = 0
    for i in range(n):
        target = s[i] + min_gap
        while j < n and s[j] < target:
            j += 1
        if j >= n:
            break
        dx, dy = xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1]
        length = math.hypot(dx, dy)
        if length >= 0.5 * min_gap and length < max_gap:
            tx, ty = dx / length, dy / length
            a += ty * ty
            b -= ty * tx
            c += tx * tx
            count += 1
    return a, b, c, count


def _scan_points_sums(xy: np.ndarray, valid: np.ndarray, ranges: np.ndarray, exclude: np.ndarray,
                      min_range: float, max_range: float, max_gap: float, min_gap: float):
    """``(keep, points, a, b, c, count)``: the beams to register (valid, finite, inside
    ``[min_range, max_range]``, not ``exclude``d; an empty ``exclude`` excludes none), their
    points ``(m, 3)`` with z = 0, and the corridor sums of the points (zeros when m < 3, where
    :func:`odometry.registration.information_2d` does not look at them)."""
    n = xy.shape[0]
    masked = exclude.shape[0] > 0
    keep = np.empty(n, np.bool_)
    m = 0
    for i in range(n):
        r = ranges[i]
        k = (valid[i] and math.isfinite(xy[i, 0]) and math.isfinite(xy[i, 1]) and math.isfinite(r)
             and r >= min_range and r <= max_range)
        if masked and exclude[i]:
            k = False
        keep[i] = k
        if k:
            m += 1
    points = np.empty((m, 3))
    j = 0
    for i in range(n):
        if keep[i]:
            points[j, 0] = xy[i, 0]
            points[j, 1] = xy[i, 1]
            points[j, 2] = 0.0
            j += 1
    if m < 3:
        return keep, points, 0.0, 0.0, 0.0, 0
    a, b, c, count = _information_sums_jit(points, max_gap, min_gap)
    return keep, points, a, b, c, count


if HAVE_NUMBA:
    information_sums = njit(cache=True, error_model="numpy")(_information_sums)
    _information_sums_jit = information_sums
    scan_points_sums = njit(cache=True, error_model="numpy")(_scan_points_sums)
else:  # pragma: no cover
    information_sums = None
    scan_points_sums = None


# -- KISS-ICP's voxel_down_sample, in its own output order ------------------------------------

#: probe distances at which versions of tsl::robin_map start to differ (some grow the table
#: on the next insert once a probe reaches 128 buckets): from there the caller asks KISS-ICP
_PROBE_LIMIT = 128
_INT_LIMIT = 2147483647.0


def _down_sample_order(points: np.ndarray, voxel: float) -> tuple[np.ndarray, bool]:
    """``(order, ok)``: the rows of ``points`` that KISS-ICP's ``VoxelDownsample`` keeps
    (the first point of each voxel ``floor(p / voxel)``), in the order it returns them.

    KISS-ICP inserts the points, in input order, into a ``tsl::robin_map<Voxel, point>``
    reserved for ``n`` entries (``2n`` buckets rounded up to a power of two, so that the
    table never grows) with the hash ``x·73856093 ^ y·19349669 ^ z·83492791`` (32-bit
    unsigned), and returns the map's values in bucket order. This is that table: robin-hood
    insertion with linear probing (an entry farther from its ideal bucket than the one in
    the way takes that bucket and carries the other one on). ``ok`` is False when a point
    is not finite, a voxel index leaves the int range, or a probe reaches
    ``_PROBE_LIMIT`` buckets (a rehash in some versions): the caller then asks KISS-ICP.
    """
    n = points.shape[0]
    empty = np.empty(0, np.int64)
    if n == 0:
        return empty, True
    buckets = 1
    while buckets < 2 * n:
        buckets <<= 1
    mask = buckets - 1
    dist = np.full(buckets, -1, np.int16)  # -1: empty (a probe never reaches _PROBE_LIMIT)
    keys = np.empty((buckets, 3), np.int32)
    vals = np.empty(buckets, np.int32)
    cx, cy, cz, cv = np.int32(0), np.int32(0), np.int32(0), np.int32(0)
    count = 0  # entries in the table
    for i in range(n):
        fx = np.floor(points[i, 0] / voxel)  # (a float, as std::floor; NaN stays NaN)
        fy = np.floor(points[i, 1] / voxel)
        fz = np.floor(points[i, 2] / voxel)
        if not (abs(fx) < _INT_LIMIT and abs(fy) < _INT_LIMIT and abs(fz) < _INT_LIMIT):
            return empty, False  # (NaN fails too)
        kx, ky, kz = np.int32(fx), np.int32(fy), np.int32(fz)
        h = ((np.uint32(np.int64(kx) & 0xFFFFFFFF) * np.uint32(73856093))
             ^ (np.uint32(np.int64(ky) & 0xFFFFFFFF) * np.uint32(19349669))
             ^ (np.uint32(np.int64(kz) & 0xFFFFFFFF) * np.uint32(83492791)))
        b = np.int64(h) & mask
        d = 0
        found = False
        while d <= dist[b]:
            if keys[b, 0] == kx and keys[b, 1] == ky and keys[b, 2] == kz:
                found = True
                break
            b = (b + 1) & mask
            d += 1
        if found:
            continue
        count += 1
        if d >= _PROBE_LIMIT:
            return empty, False
        if dist[b] < 0:
            dist[b] = d
            keys[b, 0], keys[b, 1], keys[b, 2] = kx, ky, kz
            vals[b] = i
            continue
        # robin hood: take bucket b, carry its entry on
        cx, cy, cz, cv, cd = kx, ky, kz, np.int32(i), np.int16(d)
        while True:
            if dist[b] < 0:
                dist[b] = cd
                keys[b, 0], keys[b, 1], keys[b, 2] = cx, cy, cz
                vals[b] = cv
                break
            if cd > dist[b]:
                cd, dist[b] = dist[b], cd
                tx, ty, tz, tv = keys[b, 0], keys[b, 1], keys[b, 2], vals[b]
                keys[b, 0], keys[b, 1], keys[b, 2], vals[b] = cx, cy, cz, cv
                cx, cy, cz, cv = tx, ty, tz, tv
            b = (b + 1) & mask
            cd = np.int16(cd + 1)
            if cd >= _PROBE_LIMIT:
                return empty, False
    order = np.empty(count, np.int64)
    j = 0
    for b in range(buckets):
        if dist[b] >= 0:
            order[j] = vals[b]
            j += 1
    return order, True


def _gather(points: np.ndarray, order: np.ndarray) -> np.ndarray:
    out = np.empty((order.shape[0], 3))
    for j in range(order.shape[0]):
        i = order[j]
        out[j, 0], out[j, 1], out[j, 2] = points[i, 0], points[i, 1], points[i, 2]
    return out


def _down_sample_pair(points: np.ndarray, voxel_a: float, voxel_b: float):
    """``(points_a, ok_a, points_b, ok_b)``: the rows :func:`_down_sample_order` keeps at
    two voxel sizes, gathered, in one call (``voxel_b <= 0``: ``points_b`` is empty)."""
    order_a, ok_a = _down_sample_order(points, voxel_a)
    if voxel_b > 0.0:
        order_b, ok_b = _down_sample_order(points, voxel_b)
    else:
        order_b, ok_b = np.empty(0, np.int64), True
    return _gather(points, order_a), ok_a, _gather(points, order_b), ok_b


if HAVE_NUMBA:
    _down_sample_order = njit(cache=True, error_model="numpy")(_down_sample_order)
    _gather = njit(cache=True, error_model="numpy")(_gather)
    down_sample_order = _down_sample_order
    down_sample_pair = njit(cache=True, error_model="numpy")(_down_sample_pair)
else:  # pragma: no cover
    down_sample_order = down_sample_pair = None


# map forgetting (issue 8): voxel keys and the fold of HitClock (odometry.forget), same bits as
# the numpy references there (voxel_keys_reference, HitClockReference)
_KEY_BITS = 21
_KEY_OFFSET = 1 << (_KEY_BITS - 1)


def _voxel_keys_into(points: np.ndarray, voxel_size: float, out: np.ndarray) -> bool:
    """``out[i]`` = the packed key of ``floor(points[i] / voxel_size)`` (x high, z low), as
    :func:`odometry.forget.voxel_keys_reference`; False (``out`` partly written) when a cell is
    not finite or does not fit in 21 bits."""
    lo, hi = -float(_KEY_OFFSET), float(_KEY_OFFSET)
    ok = True
    for i in range(points.shape[0]):  # no early exit, so that the loop vectorizes
        cx = np.floor(points[i, 0] / voxel_size)
        cy = np.floor(points[i, 1] / voxel_size)
        cz = np.floor(points[i, 2] / voxel_size)
        ok &= (cx >= lo) & (cx < hi) & (cy >= lo) & (cy < hi) & (cz >= lo) & (cz < hi)
        # a cell out of range gives a meaningless key here, and False below
        cx, cy, cz = min(max(cx, lo), hi), min(max(cy, lo), hi), min(max(cz, lo), hi)
        out[i] = (((np.int64(cx) + _KEY_OFFSET) << (2 * _KEY_BITS))
                  | ((np.int64(cy) + _KEY_OFFSET) << _KEY_BITS) | (np.int64(cz) + _KEY_OFFSET))
    return ok


def _hash_slot(tkey: np.ndarray, bits: int, k: np.int64) -> int:
    """The slot of the hash table ``tkey`` (2**bits keys, -1 = empty) that holds key ``k``, or
    the empty slot where it goes: Fibonacci hashing, linear probing."""
    mask = np.uint64((1 << bits) - 1)
    h = (np.uint64(k) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(64 - bits)
    while True:
        s = tkey[np.int64(h)]
        if s < 0 or s == k:
            return np.int64(h)
        h = (h + np.uint64(1)) & mask


def _insert_run(tkey: np.ndarray, tclock: np.ndarray, bits: int, keys: np.ndarray, lo: int,
                hi: int, clock: float, fresh: np.ndarray, m: int, m_max: int) -> tuple[int, int]:
    """Set the clock of ``keys[lo:hi]`` in the table to ``clock``, a key not there yet added
    (and appended to ``fresh[m:]``); stops early when ``m`` reaches ``m_max`` (the table must
    grow). Returns ``(where it stopped, m)``."""
    mask = np.uint64((1 << bits) - 1)
    shift = np.uint64(64 - bits)
    for j in range(lo, hi):
        if m >= m_max:
            return j, m
        k = keys[j]
        hu = (np.uint64(k) * np.uint64(0x9E3779B97F4A7C15)) >> shift  # as _hash_slot
        while True:
            s = tkey[np.int64(hu)]
            if s < 0 or s == k:
                break
            hu = (hu + np.uint64(1)) & mask
        h = np.int64(hu)
        if s < 0:
            tkey[h] = k
            fresh[m] = k
            m += 1
        tclock[h] = clock
    return hi, m


def _fold_hits(old_keys: np.ndarray, old_last: np.ndarray, keys: np.ndarray, ends: np.ndarray,
               clocks: np.ndarray):
    """``(sorted unique keys, last clock of each)`` of ``old_keys`` (at ``old_last``) followed
    by the chunks ``keys[ends[c-1]:ends[c]]`` at ``clocks[c]``: a later entry of a key wins
    (the clocks do not decrease), as ``np.unique`` of the reversed entries in
    :meth:`odometry.forget.HitClockReference.recent`. An open-addressing hash (key and clock
    side by side, at most 11/16 full) over the entries, then a sort of the keys new to the log
    only, merged with ``old_keys`` (sorted, unique). Keys are >= 0 (offset packing), so -1
    marks an empty slot."""
    n_old = old_keys.shape[0]
    n_new = ends[-1] if ends.shape[0] else 0
    bits = 10
    while ((1 << bits) * 11 >> 4) < n_old + (n_old >> 2) + 64:  # room for a quarter more
        bits += 1
    tkey = np.full(1 << bits, -1, np.int64)
    tclock = np.empty(1 << bits, np.float64)
    for j in range(n_old):
        h = _hash_slot(tkey, bits, old_keys[j])
        tkey[h], tclock[h] = old_keys[j], old_last[j]
    fresh = np.empty(n_new, np.int64)  # keys not in old_keys, in the order first seen
    m = 0
    start = 0
    for c in range(ends.shape[0]):
        j = start
        while j < ends[c]:
            j, m = _insert_run(tkey, tclock, bits, keys, j, ends[c], clocks[c], fresh, m,
                               ((1 << bits) * 11 >> 4) - n_old)
            if j < ends[c]:  # 11/16 full: grow and re-insert
                bits += 1
                nkey = np.full(1 << bits, -1, np.int64)
                nclock = np.empty(1 << bits, np.float64)
                for h2 in range(tkey.shape[0]):
                    if tkey[h2] >= 0:
                        h3 = _hash_slot(nkey, bits, tkey[h2])
                        nkey[h3], nclock[h3] = tkey[h2], tclock[h2]
                tkey, tclock = nkey, nclock
        start = ends[c]
    fresh = np.sort(fresh[:m])
    keys_out = np.empty(n_old + m, np.int64)
    last_out = np.empty(n_old + m, np.float64)
    a, b = 0, 0
    for o in range(n_old + m):  # merge the two sorted runs (they share no key)
        if b >= m or (a < n_old and old_keys[a] < fresh[b]):
            k = old_keys[a]
            a += 1
        else:
            k = fresh[b]
            b += 1
        keys_out[o], last_out[o] = k, tclock[_hash_slot(tkey, bits, k)]
    return keys_out, last_out


if HAVE_NUMBA:
    voxel_keys_into = njit(cache=True, error_model="numpy")(_voxel_keys_into)
    _hash_slot = njit(cache=True, error_model="numpy")(_hash_slot)
    _insert_run = njit(cache=True, error_model="numpy")(_insert_run)
    fold_hits = njit(cache=True, error_model="numpy")(_fold_hits)
else:  # pragma: no cover
    voxel_keys_into = fold_hits = None
