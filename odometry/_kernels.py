"""numba kernel of the corridor test (DESIGN §3): the sums of :func:`odometry.registration.information_2d`.

:func:`information_sums` is :func:`odometry.registration.information_sums_reference` (the
numpy reference) in one loop: each point is paired with the first point at least ``min_gap``
further along the scan (a two-pointer walk instead of ``searchsorted``), and the unit
normals of the pairs closer than ``max_gap`` are summed into ``Σ n nᵀ``. ``HAVE_NUMBA`` says
whether numba imports; without it the caller uses the reference (same numbers). Compiled on
first use, cached on disk.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["HAVE_NUMBA", "information_sums"]

try:
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency, the fallback is for safety
    HAVE_NUMBA = False


def _information_sums(xy: np.ndarray, max_gap: float, min_gap: float) -> tuple[float, float, float, int]:
    """``(Σ n_x², Σ n_x n_y, Σ n_y², count)`` of the normals of a scan in beam order."""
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


if HAVE_NUMBA:
    information_sums = njit(cache=True, error_model="numpy")(_information_sums)
else:  # pragma: no cover
    information_sums = None
