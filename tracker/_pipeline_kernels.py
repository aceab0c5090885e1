"""A numba kernel of the pipeline (DESIGN §9): the people mask of the registration.

:func:`people_mask` marks the valid beams of a merged scan within ``radius`` of any of a few
leg positions (all in the robot frame). It is the loop of :meth:`tracker.pipeline.Pipeline.
_exclude_mask` over the legs (``(x - lx)² + (y - ly)² <= r²``, NaN never inside) in one
compiled pass over the beams, the same operations in the same order, so the same booleans;
:func:`people_mask_numpy` is that loop in numpy (the reference, and the path without numba).
Compiled on first use, cached on disk.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["HAVE_NUMBA", "people_mask", "people_mask_legs", "people_mask_numpy", "people_mask_xy"]

try:
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency, the fallback is for safety
    HAVE_NUMBA = False

from detection._kernels import _leg_xy_py as _leg_xy  # the packet's legs into the world (compiled)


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


def _people_mask_xy_py(xy: Any, valid: Any, world: Any, px: float, py: float, c: float, s: float,
                       r2: float, out: Any) -> bool:  # pragma: no cover
    """:func:`_people_mask_py` of the columns of ``xy`` (n, 2) and the legs ``world`` (k, 2)
    brought into the robot frame first as :func:`recordings.model.transform_points` does
    with the pose (px, py, θ), ``c`` = cos θ, ``s`` = sin θ (the same operations in its
    order). Every leg is tried for every beam (no early exit: the inner loop over the legs'
    contiguous columns has no branch; 4.8 -> 2.9 µs a call with 10 legs); a beam is in when
    any of its tests ``dx² + dy² <= r2`` holds, the same tests: the same booleans."""
    k = world.shape[0]
    lx = np.empty(k)
    ly = np.empty(k)
    for q in range(k):
        u = world[q, 0]
        v = world[q, 1]
        lx[q] = px + c * u - s * v
        ly[q] = py + s * u + c * v
    any_in = False
    for i in range(xy.shape[0]):
        xi = xy[i, 0]
        yi = xy[i, 1]
        hit = False
        for q in range(k):
            dx = xi - lx[q]
            dy = yi - ly[q]
            hit |= dx * dx + dy * dy <= r2
        hit = hit and valid[i]
        out[i] = hit
        any_in |= hit
    return any_in


def _people_mask_legs_py(xy: Any, valid: Any, leg_robot: Any, cand_idx: Any, codes: Any,
                         wx: float, wy: float, wc: float, ws: float, px: float, py: float,
                         c: float, s: float, r2: float, out: Any) -> bool:  # pragma: no cover
    """:func:`_people_mask_xy_py` of the legs of a frame's segment packet: the rows
    ``cand_idx`` of ``leg_robot`` whose class code is 1 or 2 brought into the world with
    (wx, wy, cos, sin) of the packet's pose by ``detection._kernels.leg_xy``'s compiled pass,
    then into the robot frame and tested by :func:`_people_mask_xy_py` (both compiled: one
    call from Python)."""
    world = _leg_xy(wx, wy, wc, ws, leg_robot, cand_idx, codes)
    return _KERNEL_XY(xy, valid, world, px, py, c, s, r2, out)


_KERNEL = njit(cache=True)(_people_mask_py) if HAVE_NUMBA else None
_KERNEL_XY = njit(cache=True)(_people_mask_xy_py) if HAVE_NUMBA else None
_KERNEL_LEGS = njit(cache=True)(_people_mask_legs_py) if HAVE_NUMBA else None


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


def people_mask_xy(xy: np.ndarray, valid: np.ndarray, legs_world: np.ndarray,
                   pose: tuple[float, float, float], r2: float) -> np.ndarray | None:
    """``people_mask(xy[:, 0], xy[:, 1], valid, transform_points(pose, legs_world), r2)`` in
    one compiled call (the legs' transform inside it, with the same operations: the same
    booleans); ``xy`` (n, 2) the beams in the robot frame, ``pose`` the transform of the
    legs (the inverse of the robot's pose)."""
    if _KERNEL_XY is None:  # pragma: no cover
        from recordings.model import transform_points

        return people_mask(xy[:, 0], xy[:, 1], valid, transform_points(pose, legs_world), r2)
    x, y, th = pose
    out = np.empty(xy.shape[0], dtype=np.bool_)
    hit = _KERNEL_XY(np.ascontiguousarray(xy, np.float64), np.ascontiguousarray(valid, np.bool_),
                     np.ascontiguousarray(legs_world, np.float64), float(x), float(y),
                     math.cos(th), math.sin(th), float(r2), out)
    return out if hit else None


def people_mask_legs(xy: np.ndarray, valid: np.ndarray, packet: Any, pose: tuple[float, float, float],
                     r2: float) -> np.ndarray | None:
    """``people_mask_xy(xy, valid, packet.leg_xy(), pose, r2)`` in one compiled call: the
    legs' world centres of the segment packet (``detection.detector.SegmentPacket``, its
    int64 class codes known: see :func:`packet_legs_ok`) made inside it with the same
    operations (the same booleans)."""
    x, y, th = pose
    wx, wy, wth = packet.pose
    out = np.empty(xy.shape[0], dtype=np.bool_)
    hit = _KERNEL_LEGS(np.ascontiguousarray(xy, np.float64), np.ascontiguousarray(valid, np.bool_),
                       np.ascontiguousarray(packet.leg_robot), packet.cand_idx, packet.codes,
                       float(wx), float(wy), math.cos(wth), math.sin(wth), float(x), float(y),
                       math.cos(th), math.sin(th), float(r2), out)
    return out if hit else None


def packet_legs_ok(packet: Any) -> bool:
    """Whether :func:`people_mask_legs` takes ``packet``'s legs (numba, and the arrays of the
    kinds ``SegmentPacket.leg_xy``'s compiled pass takes)."""
    codes = packet.codes
    return (_KERNEL_LEGS is not None and type(codes) is np.ndarray and codes.dtype == np.int64
            and codes.shape == packet.cand_idx.shape and packet.cand_idx.dtype == np.int64
            and packet.leg_robot.dtype == np.float64)
