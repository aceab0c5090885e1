"""SE(2) poses: composition, inversion, interpolation, and KISS-ICP's 4×4 SE(3) matrices.

A pose ``(x, y, theta)`` maps points of a child frame into its parent frame:
``p_parent = R(theta) p_child + (x, y)``. ``a @ b`` is the pose of frame ``b`` (given in
frame ``a``) in ``a``'s parent. Angles are wrapped to ``[-pi, pi)``.

The array functions (``compose_arrays``, ``inverse_arrays``, ``relative_arrays``) do the
same on ``(n, 3)`` arrays for the metrics.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from odometry.errors import OdometryError

__all__ = [
    "Pose2D",
    "wrap_angle",
    "interpolate",
    "interpolate_at",
    "compose_arrays",
    "inverse_arrays",
    "relative_arrays",
]


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle (or array of angles) to ``[-pi, pi)``."""
    if isinstance(a, np.ndarray):
        return np.mod(a + np.pi, 2 * np.pi) - np.pi
    return (float(a) + math.pi) % (2 * math.pi) - math.pi


class Pose2D(NamedTuple):
    """A rigid planar pose (metres, radians)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def __matmul__(self, other: "Pose2D | tuple[float, float, float]") -> "Pose2D":  # type: ignore[override]
        """Compose: the pose ``other`` (expressed in ``self``) in ``self``'s parent frame."""
        ox, oy, ot = other
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(self.x + c * ox - s * oy, self.y + s * ox + c * oy,
                      wrap_angle(self.theta + float(ot)))

    def inverse(self) -> "Pose2D":
        """The pose of the parent frame in this frame (``p @ p.inverse() == identity``)."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, wrap_angle(-self.theta))

    def between(self, other: "Pose2D | tuple[float, float, float]") -> "Pose2D":
        """The relative pose ``self⁻¹ @ other`` (``other`` seen from ``self``):
        ``(R(θ)ᵀ (t_other − t), θ_other − θ)``."""
        ox, oy, ot = other
        c, s = math.cos(self.theta), math.sin(self.theta)
        dx, dy = ox - self.x, oy - self.y
        return Pose2D(c * dx + s * dy, c * dy - s * dx, wrap_angle(float(ot) - self.theta))

    def transform(self, xy: np.ndarray) -> np.ndarray:
        """Map points ``(n, 2)`` from this pose's frame into its parent frame."""
        xy = np.asarray(xy, dtype=np.float64)
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.column_stack((self.x + c * xy[:, 0] - s * xy[:, 1],
                                self.y + s * xy[:, 0] + c * xy[:, 1]))

    @property
    def translation_norm(self) -> float:
        return math.hypot(self.x, self.y)

    def to_matrix(self) -> np.ndarray:
        """The 3×3 homogeneous matrix."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s, self.x], [s, c, self.y], [0.0, 0.0, 1.0]])

    def to_se3(self) -> np.ndarray:
        """The 4×4 SE(3) matrix KISS-ICP uses (z = 0, roll = pitch = 0)."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s, 0.0, self.x], [s, c, 0.0, self.y],
                         [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])

    @classmethod
    def from_matrix(cls, T: np.ndarray) -> "Pose2D":
        """From a 3×3 SE(2) or a 4×4 SE(3) matrix (z, roll and pitch are dropped)."""
        T = np.asarray(T, dtype=np.float64)
        if T.shape == (3, 3):
            return cls(float(T[0, 2]), float(T[1, 2]), math.atan2(T[1, 0], T[0, 0]))
        if T.shape == (4, 4):
            return cls(float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0]))
        raise OdometryError(f"pose matrix: shape {T.shape}, expected (3, 3) or (4, 4)")

    @classmethod
    def from_se3(cls, T: np.ndarray) -> "Pose2D":
        """From KISS-ICP's 4×4 SE(3) pose (its yaw; z, roll and pitch are dropped)."""
        if isinstance(T, np.ndarray) and T.shape == (4, 4):
            return cls(float(T[0, 3]), float(T[1, 3]), math.atan2(float(T[1, 0]), float(T[0, 0])))
        return cls.from_matrix(np.asarray(T).reshape(4, 4))


def interpolate(a: Pose2D | Sequence[float], b: Pose2D | Sequence[float], s: float) -> Pose2D:
    """The pose a fraction ``s`` of the way from ``a`` to ``b`` (geodesic on SE(2)).

    The relative motion ``a⁻¹ b`` is scaled in its Lie-algebra coordinates
    (constant-velocity arc), so ``s = 0`` gives ``a`` and ``s = 1`` gives ``b``.
    """
    a, b = Pose2D(*a), Pose2D(*b)
    d = a.between(b)
    th = d.theta
    # log map of d: (v, th) with t = V(th) v
    if abs(th) < 1e-9:
        vx, vy = d.x, d.y
    else:
        half = th / 2.0
        k = half / math.tan(half)
        vx = k * d.x + half * d.y
        vy = -half * d.x + k * d.y
    th_s = s * th
    vx, vy = s * vx, s * vy
    if abs(th_s) < 1e-9:
        step = Pose2D(vx, vy, th_s)
    else:
        sa, ca = math.sin(th_s), math.cos(th_s)
        step = Pose2D((sa * vx - (1 - ca) * vy) / th_s, ((1 - ca) * vx + sa * vy) / th_s, th_s)
    return a @ step


def interpolate_at(stamps: np.ndarray, poses: np.ndarray, t: float) -> Pose2D:
    """The pose at time ``t`` from poses ``(n, 3)`` at increasing ``stamps`` (clamped at the ends)."""
    stamps = np.asarray(stamps, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    if stamps.ndim != 1 or poses.shape != (stamps.shape[0], 3) or stamps.shape[0] == 0:
        raise OdometryError(f"interpolate_at: {stamps.shape} stamps for poses of shape {poses.shape}")
    i = int(np.searchsorted(stamps, t))
    if i <= 0:
        return Pose2D(*poses[0])
    if i >= stamps.shape[0]:
        return Pose2D(*poses[-1])
    t0, t1 = stamps[i - 1], stamps[i]
    s = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
    return interpolate(poses[i - 1], poses[i], s)


def inverse_arrays(p: np.ndarray) -> np.ndarray:
    """Inverse of each pose of an ``(n, 3)`` array."""
    p = np.asarray(p, dtype=np.float64)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    return np.stack([-c * p[..., 0] - s * p[..., 1], s * p[..., 0] - c * p[..., 1],
                     wrap_angle(-p[..., 2])], axis=-1)


def compose_arrays(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise ``a @ b`` of two ``(n, 3)`` pose arrays."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([a[..., 0] + c * b[..., 0] - s * b[..., 1],
                     a[..., 1] + s * b[..., 0] + c * b[..., 1],
                     wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def relative_arrays(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise ``a⁻¹ @ b``."""
    return compose_arrays(inverse_arrays(a), b)
