"""A numba kernel of the pipeline (DESIGN §9): the people mask of the registration.

:func:`people_mask` marks the valid beams of a merged scan within ``radius`` of any of a few
leg positions (all in the robot frame). It is the loop of :meth:`tracker.pipeline.Pipeline.
_exclude_mask` over the legs (``(x - lx)² + (y - ly)² <= r²``, NaN never inside) in one
compiled pass over the beams, the same operations in the same order, so the same booleans;
:func:`people_mask_numpy` is that loop in numpy (the reference, and the path without numba).
Compiled on first use, cached on disk.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["HAVE_NUMBA", "people_mask", "people_mask_numpy"]

try:
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency, the fallback is for safety
    HAVE_NUMBA = False


def people_mask_numpy(x: np.ndarray, y: np.ndarray, valid: np.ndarray, legs: np.ndarray,
                      r2: float) -> np.ndarray:
    """Bool mask of the beams ``valid & any_leg((x - lx)² + (y - ly)² <= r2)``, leg by leg
    over contiguous columns (numpy)."""
    mask = np.zeros(len(x), dtype=bool)
    for lx, ly in legs:
        mask |= (x - lx) ** 2 + (y - ly) ** 2 <= r2  # NaN (no return) is False
    mask &= valid
    return mask


def _people_mask_py(x: Any, y: Any, valid: Any, legs: Any, r2: float, out: Any) -> bool:  # pragma: no cover
    """:func:`people_mask_numpy` as loops (compiled): ``out`` filled, True when a beam is in."""
    any_in = False
    for i in range(x.shape[0]):
        if not valid[i]:
            out[i] = False
            continue
        xi = x[i]
        yi = y[i]
        hit = False
        for k in range(legs.shape[0]):
            dx = xi - legs[k, 0]
            dy = yi - legs[k, 1]
            if dx * dx + dy * dy <= r2:
                hit = True
                break
        out[i] = hit
        any_in = any_in or hit
    return any_in


_KERNEL = njit(cache=True)(_people_mask_py) if HAVE_NUMBA else None


def people_mask(x: np.ndarray, y: np.ndarray, valid: np.ndarray, legs: np.ndarray,
                r2: float) -> np.ndarray | None:
    """The mask of :func:`people_mask_numpy`, or None when no beam is in it (compiled when
    numba is installed). ``x``, ``y`` float64 (n,), ``valid`` bool (n,), ``legs`` (k, 2)."""
    if _KERNEL is None:  # pragma: no cover
        mask = people_mask_numpy(x, y, valid, legs, r2)
        return mask if mask.any() else None
    out = np.empty(len(x), dtype=np.bool_)
    hit = _KERNEL(np.ascontiguousarray(x, np.float64), np.ascontiguousarray(y, np.float64),
                  np.ascontiguousarray(valid, np.bool_), np.ascontiguousarray(legs, np.float64),
                  float(r2), out)
    return out if hit else None
