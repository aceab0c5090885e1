"""Stages of the laser odometry as plain functions on numpy arrays (DESIGN §3).

``scan_points`` selects the points to register, ``information_2d`` measures how well a scan
constrains the translation (the corridor check), ``correct_step`` applies the checks and the
fusion of a registration with the wheel-odometry prediction, ``seen_through`` finds the map
points that the current scan sees through (people who walked away: pruned from the map),
``beam_times`` gives KISS-ICP's deskew its per-point times.
"""

from __future__ import annotations

import math

import numpy as np

from odometry.se2 import Pose2D, wrap_angle

__all__ = ["scan_points", "beam_times", "information_2d", "correct_step", "StepCheck",
           "seen_through"]


def scan_points(xy: np.ndarray, valid: np.ndarray, ranges: np.ndarray, exclude: np.ndarray | None,
                min_range: float, max_range: float) -> np.ndarray:
    """Mask of the beams to register: valid, inside ``[min_range, max_range]``, not excluded.

    ``ranges`` are the distances of the points ``xy`` from the robot (as in
    :class:`recordings.model.MergedScan`), so a range in bounds means a finite point."""
    with np.errstate(invalid="ignore"):
        keep = valid & (ranges >= min_range) & (ranges <= max_range)
    if exclude is not None:
        keep &= ~exclude
    return keep


def seen_through(points: np.ndarray, bearing: np.ndarray, ranges: np.ndarray, valid: np.ndarray,
                 margin: float, wraps: bool = True) -> np.ndarray:
    """Mask of map points in free space now: the current scan's beams pass beyond them.

    A point (robot frame) at range ``r`` and bearing ``b`` is seen through when the beam
    nearest to ``b`` and both its neighbours are valid and return farther than ``r + margin``
    (a static surface cannot lie in front of a return; the three beams keep grazing walls
    between two beams). Points off the scan's bearings, or where a beam has no return, are
    kept (not seen through).

    Parameters
    ----------
    points : (m, 2) float
        Map points in the robot frame.
    bearing, ranges, valid : (n,) arrays
        The merged scan (:class:`recordings.model.MergedScan`), ranges from the robot origin.
    margin : float
        Metres a return must lie beyond the point.
    wraps : bool
        The beams cover the whole circle (the first and last beam are neighbours).
    """
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    n = int(bearing.shape[0])
    if n < 3 or pts.shape[0] == 0:
        return np.zeros(pts.shape[0], bool)
    order = np.argsort(bearing, kind="stable")
    b = bearing[order]
    with np.errstate(invalid="ignore"):
        rng = np.where(valid[order] & np.isfinite(ranges[order]), ranges[order], -np.inf)
    pb = np.arctan2(pts[:, 1], pts[:, 0])
    pr = np.hypot(pts[:, 0], pts[:, 1])
    if wraps:  # bearings in [b0, b0 + 2π): searchsorted gives 1..n, n being beam 0 again
        pb = b[0] + np.mod(pb - b[0], 2.0 * math.pi)
    k = np.searchsorted(b, pb)
    if wraps:
        k1, k0 = k % n, (k - 1) % n
    else:
        k1, k0 = np.minimum(k, n - 1), np.maximum(k - 1, 0)

    def gap(j: np.ndarray) -> np.ndarray:
        d = b[j] - pb
        return np.abs(wrap_angle(d)) if wraps else np.abs(d)

    nearest = np.where(gap(k1) < gap(k0), k1, k0)
    step = float(np.median(np.diff(b)))
    inside = gap(nearest) <= 1.5 * step
    lo, hi = nearest - 1, nearest + 1
    if wraps:
        lo, hi = lo % n, hi % n
    else:
        lo, hi = np.maximum(lo, 0), np.minimum(hi, n - 1)
    near = np.minimum(np.minimum(rng[lo], rng[nearest]), rng[hi])
    return inside & (near > pr + margin)


def beam_times(source: np.ndarray, beam: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Per-point times in [0, 1] from the beam order of each scan (for KISS-ICP's deskew).

    Returns an empty array when the times would all be equal (KISS-ICP aborts the process
    when deskewing with all-equal times).
    """
    n = counts[source].astype(np.float64)
    t = np.where(n > 1, beam / np.maximum(n - 1, 1), 0.0)
    if t.size < 2 or float(t.max() - t.min()) <= 0.0:
        return np.empty(0)
    return t


def information_2d(xy: np.ndarray, max_gap: float,
                   min_gap: float = 0.1) -> tuple[float, float, np.ndarray]:
    """How well a scan fixes the translation: the eigen-decomposition of ``A = Σ n nᵀ``.

    ``xy`` are the registered points in beam order. Each point is paired with the first point
    at least ``min_gap`` further along the scan (so that range noise does not swamp the
    direction); a pair closer than ``max_gap`` (and at least ``min_gap / 2`` apart) gives the
    unit tangent ``t = e^{iθ}`` of the surface between them and its normal ``n`` (point-to-line
    ICP's Jacobian with respect to the translation). With ``m`` pairs, ``Σ n nᵀ = m I − Σ t tᵀ``
    and, in the double-angle form, ``S = Σ e^{2iθ}``: the eigenvalues are ``(m ∓ |S|) / 2``
    and the weak direction (the eigenvector of ``λ_min``) is the mean tangent, at the angle
    ``arg(S) / 2``.

    Returns ``(λ_min, λ_max, e_min)``: a small ``λ_min / λ_max`` means the scan does not fix
    the translation along ``e_min`` (a corridor).
    """
    if xy.shape[0] < 3:
        return 0.0, 0.0, np.array([1.0, 0.0])
    z = np.ascontiguousarray(xy, dtype=np.float64).view(np.complex128).ravel()  # x + iy
    s = np.zeros(z.shape[0])  # arc length along the scan
    np.cumsum(np.abs(np.diff(z)), out=s[1:])
    j = np.searchsorted(s, s + min_gap)  # (non-decreasing: the pairs are a prefix of the points)
    k = int(np.searchsorted(j, z.shape[0]))
    d = z[j[:k]] - z[:k]
    length = np.abs(d)
    t = d[(length >= 0.5 * min_gap) & (length < max_gap)]
    m = t.shape[0]
    if m == 0:
        return 0.0, 0.0, np.array([1.0, 0.0])
    t /= np.abs(t)
    S = complex(t @ t)  # Σ e^{2iθ}
    phi = 0.5 * math.atan2(S.imag, S.real)
    return 0.5 * (m - abs(S)), 0.5 * (m + abs(S)), np.array([math.cos(phi), math.sin(phi)])


class StepCheck:
    """Outcome of :func:`correct_step`: the accepted correction and the flags raised."""

    __slots__ = ("correction", "flags")

    def __init__(self, correction: Pose2D, flags: tuple[str, ...]) -> None:
        self.correction = correction
        self.flags = flags


def correct_step(correction: Pose2D, prior_step: Pose2D, info: tuple[float, float, np.ndarray], *,
                 gate_translation: float, gate_translation_rel: float, gate_rotation: float,
                 degeneracy_ratio: float, translation_weight: float,
                 degeneracy_full: float | None = None, gate_lateral: float | None = None,
                 along_track_weight: float = 1.0) -> StepCheck:
    """Check a registration against the wheel-odometry prediction and fuse them.

    ``correction`` = prediction⁻¹ · registration (in the predicted robot frame),
    ``prior_step`` = the wheel-odometry step. Rules, in order:

    1. the correction exceeds the gate (``gate_translation + gate_translation_rel·|step|`` m,
       its sideways part ``gate_lateral + gate_translation_rel·|step|`` m — a wheeled robot
       does not slide sideways — or ``gate_rotation`` rad): reject it (correction =
       identity, flag ``fallback_wheel``);
    2. the scan is degenerate (``λ_min / λ_max`` of ``Σ n nᵀ`` below ``degeneracy_full``):
       the translation correction along the weak direction is scaled by
       ``(ratio − degeneracy_ratio) / (degeneracy_full − degeneracy_ratio)`` clipped to
       [0, 1] — dropped below ``degeneracy_ratio`` (flag ``degenerate``);
    3. scale the translation correction by ``translation_weight``, and its component along
       the direction of travel (of the wheel step) by ``along_track_weight`` as well (wheel
       encoders measure the distance travelled well; the heading is what drifts).
    """
    lam_min, lam_max, e = info
    dt = math.hypot(correction.x, correction.y)
    bound = gate_translation + gate_translation_rel * math.hypot(prior_step.x, prior_step.y)
    lateral_bound = math.inf if gate_lateral is None else (
        gate_lateral + gate_translation_rel * math.hypot(prior_step.x, prior_step.y))
    if dt > bound or abs(correction.y) > lateral_bound or abs(correction.theta) > gate_rotation:
        return StepCheck(Pose2D(), ("fallback_wheel",))
    flags: tuple[str, ...] = ()
    cx, cy = correction.x, correction.y
    full = degeneracy_ratio if degeneracy_full is None else max(degeneracy_full, degeneracy_ratio)
    ratio = lam_min / lam_max if lam_max > 0.0 else 0.0
    if ratio < full or lam_max <= 0.0:
        keep = 0.0 if full <= degeneracy_ratio else min(1.0, max(0.0, (ratio - degeneracy_ratio)
                                                                 / (full - degeneracy_ratio)))
        along = (1.0 - keep) * (cx * e[0] + cy * e[1])
        cx, cy = cx - along * e[0], cy - along * e[1]
        flags = ("degenerate",)
    norm = math.hypot(prior_step.x, prior_step.y)
    if along_track_weight != 1.0 and norm > 1e-6:
        ux, uy = prior_step.x / norm, prior_step.y / norm
        along = (1.0 - along_track_weight) * (cx * ux + cy * uy)
        cx, cy = cx - along * ux, cy - along * uy
    return StepCheck(Pose2D(translation_weight * cx, translation_weight * cy,
                            wrap_angle(correction.theta)), flags)
