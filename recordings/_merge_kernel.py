"""The compiled part of :func:`recordings.model.merge_scans` for one laser (issue 8's throughput).

Imported on the first one-laser merge (numba is heavy to import, and ``recordings`` is at the
bottom of the import graph); :func:`merge_one_arrays` is None when numba is missing, and the
merge stays numpy's.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["merge_one_arrays"]


def _merge_one_arrays(ranges: np.ndarray, range_min: float, range_max: float, cos_a: np.ndarray,
                      sin_a: np.ndarray, nominal: np.ndarray, x: float, y: float, c: float,
                      s: float):
    """``(valid, xy, ranges_robot, bearing, cols)`` of one laser's scan, each value made by the
    operations :func:`recordings.model._merge_scans_reference` makes it with (its numpy
    ufuncs do them one at a time, so the same bits):

    - ``valid``: :meth:`LaserScan.valid` (finite, > 0, inside ``[range_min, range_max]``);
    - ``xy``: the end point ``r (cos a, sin a)`` (``r`` NaN without a return) moved by the
      mount ``(x, y)`` and rotated by ``(c, s)``: ``(x + c px − s py, y + s px + c py)``;
    - ``ranges_robot``: ``hypot`` of ``xy`` (the C library's, as ``np.hypot``);
    - ``bearing``: the nominal bearing where there is no return; the caller writes
      ``np.arctan2`` of ``xy`` over the others (numpy's own ``arctan2``, which is not the C
      library's on every CPU), from ``cols`` (2, n): the columns of ``xy``, contiguous (the
      same values; numpy's loop is faster on them).
    """
    n = ranges.shape[0]
    valid = np.empty(n, np.bool_)
    xy = np.empty((n, 2))
    out = np.empty(n)
    bearing = np.empty(n)
    cols = np.empty((2, n))
    for i in range(n):
        r = ranges[i]
        ok = math.isfinite(r) and r > 0.0 and r >= range_min and r <= range_max
        valid[i] = ok
        if not ok:
            r = math.nan
            bearing[i] = nominal[i]
        px, py = r * cos_a[i], r * sin_a[i]
        u = x + c * px - s * py
        v = y + s * px + c * py
        xy[i, 0], xy[i, 1] = u, v
        cols[0, i], cols[1, i] = u, v
        out[i] = math.hypot(u, v)
    return valid, xy, out, bearing, cols


try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency
    merge_one_arrays = None
else:
    merge_one_arrays = njit(cache=True, error_model="numpy")(_merge_one_arrays)
