"""The laser odometry's per-frame glue around KISS-ICP in two compiled calls (issue 8's throughput).

:meth:`odometry.laser_odometry.LaserOdometry.register` spends most of a frame in KISS-ICP's
registration; what is left around it ran as some forty small Python steps a frame (``Pose2D``
compositions and inverses, 4×4 conversions, the checks of :func:`odometry.registration.correct_step`),
each slow on a cache the registration has just emptied. Here they are two numba calls, one
on each side of the registration:

- :func:`glue_front`: the scan's points and corridor sums
  (:func:`odometry._kernels.scan_points_sums`), the prediction of the pose (the wheel step
  from the last fresh reading, or the constant-velocity step; its rotation fused with the
  constant-angular-velocity rotation), its 4×4, and KISS-ICP's down-sampling at both voxel
  sizes (:func:`odometry._kernels.down_sample_order`);
- :func:`glue_back`: the correction the registration found, its checks against the wheel
  step (:func:`odometry.registration.correct_step`), the accepted pose in KISS-ICP's map
  frame and its 4×4, KISS-ICP's ``last_delta``, the world pose and the step from the last
  world pose.

Every number is made by the same operations, in the same order, as the Python it replaces
(:meth:`LaserOdometry._register_kiss_reference`, kept and tested against this bit for bit):
``math.cos`` / ``math.sin`` / ``math.atan2`` are the C library's in both, Python's float ``%``
is replayed by numba, and ``math.hypot`` — which CPython computes itself, not with the C
library's ``hypot`` — is replayed by :func:`py_hypot`. Python's ``min`` / ``max`` of two
floats are written out as the comparisons CPython makes (the same result for NaN and ±0).
"""

from __future__ import annotations

import math

import numpy as np

from odometry._kernels import HAVE_NUMBA

__all__ = ["HAVE_NUMBA", "py_hypot", "glue_front", "glue_back", "front_constants", "back_gates",
           "information_eigen_fast",
           "transform_keys", "transform_reference", "matmul_is_fma_chain"]

_PI, _TAU = math.pi, 2 * math.pi

if HAVE_NUMBA:
    from llvmlite import ir
    from numba import njit, types
    from numba.extending import intrinsic

    from odometry._kernels import _down_sample_order, _gather, scan_points_sums

    @intrinsic
    def _fma(typingctx, a, b, c):
        """``a * b + c`` rounded once (LLVM's ``llvm.fma.f64``: the exact product error)."""
        sig = types.float64(types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            d = ir.DoubleType()
            fn = builder.module.globals.get("llvm.fma.f64")
            if fn is None:
                fn = ir.Function(builder.module, ir.FunctionType(d, [d, d, d]), name="llvm.fma.f64")
            return builder.call(fn, args)

        return sig, codegen
else:  # pragma: no cover - numba is a dependency
    def _fma(a: float, b: float, c: float) -> float:
        raise NotImplementedError


def py_hypot(x: float, y: float) -> float:
    """CPython 3.11's ``math.hypot(x, y)`` (``vector_norm`` in ``Modules/mathmodule.c``):
    the coordinates scaled by a power of two, squared exactly (the product's error by an
    fma), summed with compensation, the square root corrected once; subnormal maxima divided
    by the maximum instead. The same bits as ``math.hypot`` (tested on millions of pairs),
    which the C library's ``hypot`` (numba's ``math.hypot``, ``np.hypot``) is not."""
    ax, ay = abs(x), abs(y)
    m = 0.0
    if ax > m:
        m = ax
    if ay > m:
        m = ay
    if math.isinf(m):
        return m
    if math.isnan(ax) or math.isnan(ay):
        return math.nan
    if m == 0.0:
        return m
    e = math.frexp(m)[1]
    if e < -1023:  # ldexp(1.0, -e) would overflow: divide by the maximum
        csum, frac = 1.0, 0.0
        for v in (ax, ay):
            q = v / m
            q = q * q
            old = csum
            csum += q
            frac += (old - csum) + q
        return m * math.sqrt(csum - 1.0 + frac)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (ax, ay):
        q = v * scale  # lossless scaling
        hi = q * q
        lo = _fma(q, q, -hi)  # lossless squaring
        s = csum + hi  # lossless addition (|csum| >= |hi|)
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi = -h * h
    lo = _fma(-h, h, -hi)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    q = csum - 1.0 + (frac1 + frac2)
    h += q / (2.0 * h)  # differential correction
    return h / scale


def _wrap(a: float) -> float:
    """``wrap_angle`` / the wrap of ``Pose2D``: ``(a + π) % 2π − π`` (Python's float ``%``)."""
    return (a + _PI) % _TAU - _PI


def _compose(ax: float, ay: float, at: float, bx: float, by: float, bt: float):
    """``Pose2D.__matmul__``: ``a @ b``."""
    c, s = math.cos(at), math.sin(at)
    return ax + c * bx - s * by, ay + s * bx + c * by, _wrap(at + bt)


def _between(ax: float, ay: float, at: float, bx: float, by: float, bt: float):
    """``Pose2D.between``: ``a.inverse() @ b``."""
    c, s = math.cos(at), math.sin(at)
    ix, iy, it = -c * ax - s * ay, s * ax - c * ay, _wrap(-at)
    return _compose(ix, iy, it, bx, by, bt)


def _se3(x: float, y: float, t: float) -> np.ndarray:
    """``Pose2D.to_se3``: the 4×4 KISS-ICP takes."""
    c, s = math.cos(t), math.sin(t)
    T = np.zeros((4, 4))
    T[0, 0], T[0, 1], T[1, 0], T[1, 1] = c, -s, s, c
    T[2, 2] = T[3, 3] = 1.0
    T[0, 3], T[1, 3] = x, y
    return T


def _py_max(a: float, b: float) -> float:
    """Python's ``max(a, b)`` of two floats (``b`` only when ``b > a``)."""
    return b if b > a else a


def _py_min(a: float, b: float) -> float:
    """Python's ``min(a, b)`` of two floats (``b`` only when ``b < a``)."""
    return b if b < a else a


def information_eigen_fast(a: float, b: float, c: float, count: int):
    """:func:`odometry.registration.information_eigen` as ``(λ_min, λ_max, e0, e1)``."""
    if count == 0:
        return 0.0, 0.0, 1.0, 0.0
    mean, dev = 0.5 * (a + c), py_hypot(0.5 * (a - c), b)
    lam_min, lam_max = mean - dev, mean + dev
    if dev <= 1e-12 * _py_max(mean, 1e-300):
        e0, e1 = 1.0, 0.0
    elif a >= c:
        e0, e1 = -b, a - lam_min
        h = py_hypot(e0, e1)
        e0, e1 = e0 / h, e1 / h
    else:
        e0, e1 = c - lam_min, -b
        h = py_hypot(e0, e1)
        e0, e1 = e0 / h, e1 / h
    return _py_max(lam_min, 0.0), lam_max, e0, e1


def front_constants(min_range: float, max_range: float, normal_radius: float, min_points: int,
                    voxel_a: float, voxel_b: float, max_dt: float) -> np.ndarray:
    """The ``consts`` of :func:`glue_front` (read-only)."""
    out = np.array([min_range, max_range, normal_radius, min_points, voxel_a, voxel_b, max_dt],
                   dtype=np.float64)
    out.setflags(write=False)
    return out


def back_gates(gate_translation: float, gate_translation_rel: float, gate_rotation: float,
               gate_lateral: float | None, degeneracy_ratio: float, degeneracy_full: float | None,
               along_track_weight: float, translation_weight: float) -> np.ndarray:
    """The ``gates`` of :func:`glue_back` from :func:`odometry.registration.correct_step`'s
    arguments (read-only): ``gate_lateral`` None is no sideways gate, ``degeneracy_full`` is
    made as ``correct_step`` makes it (``max(degeneracy_full, degeneracy_ratio)``, or
    ``degeneracy_ratio`` when None)."""
    full = degeneracy_ratio if degeneracy_full is None else max(degeneracy_full, degeneracy_ratio)
    out = np.array([gate_translation, gate_translation_rel, gate_rotation,
                    0.0 if gate_lateral is None else 1.0,
                    0.0 if gate_lateral is None else gate_lateral, degeneracy_ratio, full,
                    along_track_weight, translation_weight], dtype=np.float64)
    out.setflags(write=False)
    return out


def glue_front(xy, valid, ranges, exclude, consts, last_pose, case, r0x, r0y, r0t, r1x, r1y, r1t,
               ox, oy, ot, fresh, sx, sy, st, has_step, fuse, omega, dtn, var0, var1):
    """Everything of a frame before KISS-ICP's registration, in one call.

    Parameters
    ----------
    xy, valid, ranges, exclude
        As :func:`odometry._kernels.scan_points_sums`.
    consts : (7,) float array
        The configuration (:func:`front_constants`): ``min_range, max_range, normal_radius``
        (``scan_points_sums``' range limits and ``max_gap``; its ``min_gap`` is 0.1),
        ``min_points`` (fewer kept points: no fusion and no down-sampling, the frame keeps
        its prediction), KISS-ICP's two down-sampling voxels ``voxel_a, voxel_b`` (the map's
        points, the source; ``voxel_b <= 0``: the source is all the points), ``max_dt``.
    last_pose : (4, 4) float array
        KISS-ICP's last pose; its planar part is the last pose ``L`` (``Pose2D.from_se3``).
    case : int
        0: the first frame (prediction: identity); 1: a wheel reading ``o`` and a reference
        ``(r0 = odometry, r1 = map pose)`` at the last fresh reading (prediction
        ``r1 @ r0⁻¹ o``, or ``L`` when the reading is not ``fresh``); 2: otherwise (``L @ s``).
    sx, sy, st, has_step
        The wheel step (:meth:`LaserOdometry._wheel_step`).
    fuse : bool
        The rotation may be fused (velocity fusion on, a pose and an angular velocity
        ``omega`` known); it is when the step is known and ``0 < dtn <= max_dt``, with the
        constant-velocity weight ``var0 / (var0 + var1)``.

    Returns
    -------
    tuple
        ``keep, points, map_points, source, ok, lam_min, lam_max, e0, e1, gx, gy, gt, sx, sy,
        st, has_step, lx, ly, lt, weight, pred_wheel, pred_cv, G``: ``ok`` False when the
        down-sampling must be asked of KISS-ICP (or was not done: fewer than ``min_points``);
        ``weight`` NaN when the rotation was not fused; ``G`` the 4×4 of the prediction ``g``.
    """
    min_range, max_range, normal_radius = consts[0], consts[1], consts[2]
    min_points, voxel_a, voxel_b, max_dt = consts[3], consts[4], consts[5], consts[6]
    keep, points, a, b, c, count = scan_points_sums(xy, valid, ranges, exclude, min_range,
                                                    max_range, normal_radius, 0.1)
    n = points.shape[0]
    if n < 3:
        lam_min, lam_max, e0, e1 = 0.0, 0.0, 1.0, 0.0
    else:
        lam_min, lam_max, e0, e1 = information_eigen_fast(a, b, c, count)
    lx, ly, lt = last_pose[0, 3], last_pose[1, 3], math.atan2(last_pose[1, 0], last_pose[0, 0])
    if case == 0:
        gx, gy, gt = 0.0, 0.0, 0.0
    elif case == 1:
        if fresh:
            dx, dy, dt = _between(r0x, r0y, r0t, ox, oy, ot)
            gx, gy, gt = _compose(r1x, r1y, r1t, dx, dy, dt)
        else:  # a stale reading: no motion
            gx, gy, gt = lx, ly, lt
        sx, sy, st = _between(lx, ly, lt, gx, gy, gt)
        has_step = True
    else:
        gx, gy, gt = _compose(lx, ly, lt, sx, sy, st)
    weight = pred_wheel = pred_cv = math.nan
    empty = np.empty((0, 3))
    if n < min_points:
        return (keep, points, empty, empty, False, lam_min, lam_max, e0, e1, gx, gy, gt, sx, sy, st,
                has_step, lx, ly, lt, weight, pred_wheel, pred_cv, _se3(gx, gy, gt))
    if fuse and has_step and 0.0 < dtn <= max_dt:
        qx, qy, qt = _between(lx, ly, lt, gx, gy, gt)
        th_cv = omega * dtn
        weight = var0 / (var0 + var1)
        pred_wheel, pred_cv = qt, th_cv
        gx, gy, gt = _compose(lx, ly, lt, qx, qy, (1.0 - weight) * qt + weight * th_cv)
        sx, sy, st = _between(lx, ly, lt, gx, gy, gt)
    order_a, ok = _down_sample_order(points, voxel_a)
    map_points = _gather(points, order_a)
    if voxel_b > 0.0:
        order_b, ok_b = _down_sample_order(points, voxel_b)
        source = _gather(points, order_b)
        ok = ok and ok_b
    else:
        source = points
    return (keep, points, map_points, source, ok, lam_min, lam_max, e0, e1, gx, gy, gt, sx, sy, st,
            has_step, lx, ly, lt, weight, pred_wheel, pred_cv, _se3(gx, gy, gt))


def glue_back(T, gx, gy, gt, sx, sy, st, has_step, lam_min, lam_max, e0, e1, gates, lx, ly, lt,
              ax, ay, at, px, py, pt):
    """Everything of a frame after KISS-ICP's registration ``T``, in one call.

    ``g`` is the prediction, ``s`` the wheel step, ``(lam_min, lam_max, e0, e1)`` the corridor
    test, ``gates`` those of :func:`odometry.registration.correct_step` (:func:`back_gates`),
    ``L`` the last pose in the map frame, ``A`` the anchor (the map frame in the world), ``P``
    the last world pose.

    Returns
    -------
    tuple
        ``cx, cy, ct, flag, qx, qy, qt, Tq, D, wx, wy, wt, dx, dy, dt``: the accepted correction
        ``c`` (``flag`` 1: ``fallback_wheel``, 2: ``degenerate``, 0: neither), the pose
        ``q = g @ c`` in the map frame and its 4×4 ``Tq``, KISS-ICP's ``last_delta`` ``D`` (the
        4×4 of ``L⁻¹ q``), the world pose ``w = A @ q`` and the step ``d = P⁻¹ w``.
    """
    cx, cy, ct = _between(gx, gy, gt, T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0]))
    gate_translation, gate_translation_rel, gate_rotation = gates[0], gates[1], gates[2]
    has_lateral, gate_lateral, degeneracy_ratio = gates[3] != 0.0, gates[4], gates[5]
    degeneracy_full, along_track_weight, translation_weight = gates[6], gates[7], gates[8]
    flag = 0
    if has_step:  # correct_step
        dt_ = py_hypot(cx, cy)
        bound = gate_translation + gate_translation_rel * py_hypot(sx, sy)
        lateral_bound = math.inf
        if has_lateral:
            lateral_bound = gate_lateral + gate_translation_rel * py_hypot(sx, sy)
        if dt_ > bound or abs(cy) > lateral_bound or abs(ct) > gate_rotation:
            cx, cy, ct = 0.0, 0.0, 0.0
            flag = 1
        else:
            full = degeneracy_full
            ratio = lam_min / lam_max if lam_max > 0.0 else 0.0
            if ratio < full or lam_max <= 0.0:
                if full <= degeneracy_ratio:
                    keep = 0.0
                else:
                    keep = _py_min(1.0, _py_max(0.0, (ratio - degeneracy_ratio)
                                                / (full - degeneracy_ratio)))
                along = (1.0 - keep) * (cx * e0 + cy * e1)
                cx, cy = cx - along * e0, cy - along * e1
                flag = 2
            norm = py_hypot(sx, sy)
            if along_track_weight != 1.0 and norm > 1e-6:
                ux, uy = sx / norm, sy / norm
                along = (1.0 - along_track_weight) * (cx * ux + cy * uy)
                cx, cy = cx - along * ux, cy - along * uy
            cx, cy, ct = translation_weight * cx, translation_weight * cy, _wrap(ct)
    qx, qy, qt = _compose(gx, gy, gt, cx, cy, ct)
    Tq = _se3(qx, qy, qt)
    dlx, dly, dlt = _between(lx, ly, lt, qx, qy, qt)
    D = _se3(dlx, dly, dlt)
    wx, wy, wt = _compose(ax, ay, at, qx, qy, qt)
    dx, dy, dt = _between(px, py, pt, wx, wy, wt)
    return cx, cy, ct, flag, qx, qy, qt, Tq, D, wx, wy, wt, dx, dy, dt


_KEY_BITS = 21  # as odometry.forget.KEY_BITS
_KEY_OFFSET = 1 << (_KEY_BITS - 1)


def transform_reference(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    """The map points of a frame at the pose ``T`` (4×4) as the odometry has always made them:
    ``points @ T[:3, :3].T + T[:3, 3]`` (numpy's matmul: BLAS)."""
    return points @ T[:3, :3].T + T[:3, 3]


def transform_keys(points, T, voxel_size, keys):
    """``(world, ok)``: :func:`transform_reference` of ``points`` (n, 3) in one loop, and, when
    ``keys`` is not empty, the voxel key of each world point written to ``keys[:n]``
    (:func:`odometry._kernels.voxel_keys_into`'s arithmetic; ``ok`` False when a cell is not
    finite or does not fit the key, as there).

    Each coordinate is ``fma(p_z, T[j, 2], fma(p_y, T[j, 1], p_x T[j, 0])) + T[j, 3]``: the
    products accumulated by fused multiply-adds in the order of ``k``, the way the BLAS that
    numpy calls here computes this matmul (a gemm) for two points or more; one point goes to
    a gemv, which sums otherwise, so callers take numpy for fewer than two points. That is a
    property of the BLAS build and the CPU, not a promise, so it is checked once per process
    (:func:`matmul_is_fma_chain`) before the odometry uses it."""
    n = points.shape[0]
    world = np.empty((n, 3))
    r00, r01, r02, t0 = T[0, 0], T[0, 1], T[0, 2], T[0, 3]
    r10, r11, r12, t1 = T[1, 0], T[1, 1], T[1, 2], T[1, 3]
    r20, r21, r22, t2 = T[2, 0], T[2, 1], T[2, 2], T[2, 3]
    for i in range(n):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        world[i, 0] = _fma(pz, r02, _fma(py, r01, px * r00)) + t0
        world[i, 1] = _fma(pz, r12, _fma(py, r11, px * r10)) + t1
        world[i, 2] = _fma(pz, r22, _fma(py, r21, px * r20)) + t2
    ok = True
    if keys.shape[0] > 0:
        lo, hi = -float(_KEY_OFFSET), float(_KEY_OFFSET)
        for i in range(n):  # (voxel_keys_into)
            cx = np.floor(world[i, 0] / voxel_size)
            cy = np.floor(world[i, 1] / voxel_size)
            cz = np.floor(world[i, 2] / voxel_size)
            ok &= (cx >= lo) & (cx < hi) & (cy >= lo) & (cy < hi) & (cz >= lo) & (cz < hi)
            cx, cy, cz = min(max(cx, lo), hi), min(max(cy, lo), hi), min(max(cz, lo), hi)
            keys[i] = (((np.int64(cx) + _KEY_OFFSET) << (2 * _KEY_BITS))
                       | ((np.int64(cy) + _KEY_OFFSET) << _KEY_BITS) | (np.int64(cz) + _KEY_OFFSET))
    return world, ok


_MATMUL_FMA: bool | None = None


def matmul_is_fma_chain() -> bool:
    """Whether :func:`transform_keys` gives numpy's matmul to the bit in this process (numba
    there, and the BLAS numpy calls accumulating the products by fused multiply-adds in the
    order of ``k``): random planar clouds at planar poses and at the identity, and 3-D clouds
    at general poses, of 2 to 64 and of up to 5000 points; checked on the first call (a few
    ms), then remembered."""
    global _MATMUL_FMA
    if _MATMUL_FMA is None:
        _MATMUL_FMA = HAVE_NUMBA and _check_matmul()
    return _MATMUL_FMA


def _check_matmul() -> bool:
    rng = np.random.default_rng(20261214)
    none = np.empty(0, np.int64)
    sizes = list(range(2, 65)) + [127, 128, 129, 255, 256, 257, 700, 701, 1023, 1500, 5000]
    for n in sizes:
        for kind in range(4):
            points = rng.uniform(-30.0, 30.0, (n, 3))
            T = np.eye(4)
            if kind == 3:  # a general rigid transform of 3-D points
                q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
                T[:3, :3] = q
                T[:3, 3] = rng.uniform(-100.0, 100.0, 3)
            else:  # what the odometry gives: planar points at a planar pose (kind 2: identity)
                points[:, 2] = 0.0
                if kind < 2:
                    th = rng.uniform(-math.pi, math.pi)
                    c, s = math.cos(th), math.sin(th)
                    T[0, 0], T[0, 1], T[1, 0], T[1, 1] = c, -s, s, c
                    T[0, 3], T[1, 3] = rng.uniform(-100.0, 100.0, 2)
            world, _ = transform_keys(points, T, 0.1, none)
            if world.shape != (n, 3) or world.tobytes() != transform_reference(points, T).tobytes():
                return False
    return True


if HAVE_NUMBA:
    _jit = njit(cache=True, error_model="numpy")
    transform_keys = _jit(transform_keys)
    py_hypot = _jit(py_hypot)
    _wrap = _jit(_wrap)
    _compose = _jit(_compose)
    _between = _jit(_between)
    _se3 = _jit(_se3)
    _py_max = _jit(_py_max)
    _py_min = _jit(_py_min)
    information_eigen_fast = _jit(information_eigen_fast)
    glue_front = _jit(glue_front)
    glue_back = _jit(glue_back)
