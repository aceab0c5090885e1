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
``np.column_stack`` → ``information_sums``; tested).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["HAVE_NUMBA", "information_sums", "scan_points_sums"]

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
