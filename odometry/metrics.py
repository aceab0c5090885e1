"""Trajectory metrics: ATE, RPE (Sturm et al., IROS 2012) and the relation error of
Kümmerle et al. ("On measuring the accuracy of SLAM algorithms", Auton. Robots 27, 2009).

Poses are ``(n, 3)`` arrays ``(x, y, theta)`` in one world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from odometry.errors import OdometryError
from odometry.relations import Relations, match_stamps
from odometry.se2 import compose_arrays, inverse_arrays, relative_arrays, wrap_angle

__all__ = ["RelationError", "align_se2", "ate", "rpe", "relation_error", "LOCAL_SPAN_S"]

LOCAL_SPAN_S = 10.0  # relations with t2 − t1 below this are "local" (odometry is judged on them)


def _check(est: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    est = np.asarray(est, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    if est.ndim != 2 or est.shape[1] != 3 or est.shape != ref.shape:
        raise OdometryError(f"trajectory metrics: estimated poses {est.shape} and true poses "
                            f"{ref.shape} must both be (n, 3)")
    if est.shape[0] == 0:
        raise OdometryError("trajectory metrics: no poses")
    if not (np.isfinite(est).all() and np.isfinite(ref).all()):
        raise OdometryError("trajectory metrics: poses contain NaN or inf")
    return est, ref


def align_se2(est: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The rigid motion (x, y, θ) that best maps the positions of ``est`` onto ``ref``.

    Least squares over positions (Horn / Umeyama without scale, in the plane).
    """
    est, ref = _check(est, ref)
    a, b = est[:, :2], ref[:, :2]
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    A, B = a - ma, b - mb
    sxx = float((A * B).sum())  # Σ a·b
    sxy = float((A[:, 0] * B[:, 1] - A[:, 1] * B[:, 0]).sum())  # Σ a×b
    th = math.atan2(sxy, sxx) if (sxx or sxy) else 0.0
    c, s = math.cos(th), math.sin(th)
    t = mb - np.array([c * ma[0] - s * ma[1], s * ma[0] + c * ma[1]])
    return np.array([t[0], t[1], th])


def ate(est: np.ndarray, ref: np.ndarray, align: bool = True) -> float:
    """Absolute trajectory error: RMSE of the positions (m), after :func:`align_se2` if ``align``."""
    est, ref = _check(est, ref)
    if align:
        est = compose_arrays(np.broadcast_to(align_se2(est, ref), est.shape), est)
    d = est[:, :2] - ref[:, :2]
    return float(math.sqrt(np.mean(np.sum(d * d, axis=1))))


def rpe(est: np.ndarray, ref: np.ndarray, delta: int = 1) -> tuple[float, float]:
    """Relative pose error over ``delta`` frames: mean translation (m) and rotation (deg) of
    ``(ref_i⁻¹ ref_{i+δ})⁻¹ (est_i⁻¹ est_{i+δ})``."""
    est, ref = _check(est, ref)
    if delta < 1:
        raise OdometryError(f"rpe: delta {delta} must be >= 1")
    if est.shape[0] <= delta:
        return 0.0, 0.0
    e = relative_arrays(relative_arrays(ref[:-delta], ref[delta:]),
                        relative_arrays(est[:-delta], est[delta:]))
    return float(np.mean(np.hypot(e[:, 0], e[:, 1]))), float(np.degrees(np.mean(np.abs(e[:, 2]))))


@dataclass(frozen=True)
class RelationError:
    """Mean translation (m) and rotation (deg) error over ``count`` relations."""

    trans_mean_m: float
    rot_mean_deg: float
    count: int

    def to_dict(self) -> dict[str, float | int]:
        return {"trans_mean_m": self.trans_mean_m, "rot_mean_deg": self.rot_mean_deg,
                "count": self.count}


def relation_error(stamps: np.ndarray, poses: np.ndarray, relations: Relations, *,
                   max_span: float | None = None, tolerance: float = 1e-3) -> RelationError:
    """Kümmerle et al.'s error: mean over relations of ``|trans|`` and ``|rot|`` of
    ``relation⁻¹ · (T(t1)⁻¹ T(t2))`` (their Eq. 2 with the identity weighting, reported
    separately for translation and rotation).

    Parameters
    ----------
    stamps, poses : (n,), (n, 3)
        Estimated trajectory; each relation stamp is matched to the nearest pose stamp
        within ``tolerance`` seconds.
    max_span : float, optional
        Use only relations with ``|t2 − t1| < max_span`` (``LOCAL_SPAN_S`` for local ones).

    Raises
    ------
    OdometryError
        When no relation matches the stamps (the message says how many matched).
    """
    stamps = np.asarray(stamps, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    if stamps.ndim != 1 or poses.shape != (stamps.shape[0], 3):
        raise OdometryError(f"relation error: {stamps.shape} stamps for poses of shape {poses.shape}")
    i1 = match_stamps(stamps, relations.t1, tolerance)
    i2 = match_stamps(stamps, relations.t2, tolerance)
    matched = (i1 >= 0) & (i2 >= 0)
    use = matched if max_span is None else matched & (relations.span < max_span)
    if not use.any():
        span = "" if max_span is None else f" with t2 - t1 < {max_span:g} s"
        raise OdometryError(
            f"{relations.path}: {int(matched.sum())} of {len(relations)} relations matched the "
            f"run's scan stamps within {tolerance * 1e3:g} ms, {int(use.sum())} usable{span}; "
            f"stamps of the run span {stamps.min() if stamps.size else float('nan'):.3f} to "
            f"{stamps.max() if stamps.size else float('nan'):.3f}")
    est = relative_arrays(poses[i1[use]], poses[i2[use]])
    e = compose_arrays(inverse_arrays(relations.pose[use]), est)
    return RelationError(float(np.mean(np.hypot(e[:, 0], e[:, 1]))),
                         float(np.degrees(np.mean(np.abs(wrap_angle(e[:, 2]))))), int(use.sum()))
