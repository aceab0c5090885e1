"""The simulated robot: a smoothed waypoint path, stop-and-go driving, drifting odometry.

The robot drives along a polyline path whose corners are rounded (Chaikin corner
cutting), heading along the path tangent. Its speed follows a stop-and-go schedule:
``bouts`` driving intervals adding up to ``moving_fraction`` of the run, separated by
stops of seeded random lengths, with acceleration limited to ``accel`` m/s².

Wheel odometry integrates the true increments between frames, corrupted by seeded
noise whose variance grows with the distance driven and the angle turned (so the drift
does not depend on the frame rate): for a true increment of translation ``d`` (m) and
rotation ``dθ`` (rad) in the robot frame, the odometry sees translation
``d·(1 + scale_bias) + trans_noise·sqrt(d)·n₁`` along the true direction and rotation
``dθ + rot_noise·sqrt(|dθ|)·n₂ + rot_bias·d + rot_per_m·sqrt(d)·n₃`` (``n`` standard
normal). The defaults give, over 0.5 m, errors of about 2 cm and 1° — the order of real
wheel odometry (the Freiburg logs in ``shared/data/slam``: 3 cm / 1.7–2.9° over their local
relations). When the robot stands still the increments are exactly zero, so the odometry
does not drift; while it moves the error grows. Odometry starts at (0, 0, 0), which is
also the robot's true first pose in the run's "world" frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RobotParams", "smooth_path", "robot_trajectory", "stop_go_schedule", "wheel_odometry",
           "relative_pose", "compose"]


@dataclass(frozen=True)
class RobotParams:
    """Driving and odometry-noise parameters of the robot."""

    speed: float = 0.4  # m/s while driving
    accel: float = 0.5  # m/s²
    moving_fraction: float = 0.0  # of the run's duration
    bouts: int = 3
    scale_bias: float = 0.02  # relative translation bias
    trans_noise: float = 0.02  # m per sqrt(m) driven
    rot_noise: float = 0.03  # rad per sqrt(rad) turned
    rot_bias: float = 0.01  # rad per m driven
    rot_per_m: float = 0.02  # rad per sqrt(m) driven


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """SE(2) composition ``a ⊕ b``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    th = a[2] + b[2]
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.atan2(math.sin(th), math.cos(th)))


def relative_pose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a⁻¹ ⊕ b`` for arrays of poses (N, 3)."""
    dx = b[:, 0] - a[:, 0]
    dy = b[:, 1] - a[:, 1]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dth = np.arctan2(np.sin(b[:, 2] - a[:, 2]), np.cos(b[:, 2] - a[:, 2]))
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy, dth))


def smooth_path(points: np.ndarray, closed: bool, iterations: int = 4,
                spacing: float = 0.02) -> tuple[np.ndarray, np.ndarray, float]:
    """Round the corners of a polyline and resample it by arc length.

    Returns
    -------
    xy : (N, 2) points every ``spacing`` m, arc : (N,) their arc length, length : total.
    """
    p = np.asarray(points, dtype=np.float64)
    for _ in range(iterations):
        q = np.vstack([p, p[:1]]) if closed else p
        a, b = q[:-1], q[1:]
        cut = np.empty((2 * len(a), 2))
        cut[0::2] = 0.75 * a + 0.25 * b
        cut[1::2] = 0.25 * a + 0.75 * b
        if not closed:
            cut = np.vstack([p[:1], cut, p[-1:]])
        p = cut
    if closed:
        p = np.vstack([p, p[:1]])
    seg = np.hypot(*np.diff(p, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(arc[-1])
    s = np.arange(0.0, length, spacing)
    xy = np.column_stack((np.interp(s, arc, p[:, 0]), np.interp(s, arc, p[:, 1])))
    return xy, s, length


def stop_go_schedule(duration: float, params: RobotParams,
                     rng: np.random.Generator) -> list[tuple[float, float]]:
    """Driving intervals ``(start, end)``: ``bouts`` of them, ``moving_fraction`` in total."""
    moving = params.moving_fraction * duration
    if moving <= 0 or params.bouts <= 0:
        return []
    if params.moving_fraction >= 1:
        return [(0.0, duration)]
    bout = moving / params.bouts
    still = duration - moving
    gaps = rng.dirichlet(np.full(params.bouts + 1, 2.0)) * still
    out, t = [], 0.0
    for k in range(params.bouts):
        t += gaps[k]
        out.append((t, t + bout))
        t += bout
    return out


def robot_trajectory(path: np.ndarray, closed: bool, times: np.ndarray,
                     schedule: list[tuple[float, float]], params: RobotParams) -> np.ndarray:
    """True robot poses (S, 3) in the map frame at ``times`` (uniform steps)."""
    xy, arc, length = smooth_path(path, closed)
    tangent = np.gradient(xy, axis=0)
    heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    S = times.shape[0]
    dt = float(times[1] - times[0]) if S > 1 else 0.1
    s = np.zeros(S)
    v = 0.0
    for k in range(1, S):
        t = times[k - 1]
        # brake early enough to stop at the end of the bout
        want = 0.0
        for a, b in schedule:
            if a <= t < b:
                remaining = b - t
                want = min(params.speed, params.accel * remaining)
                break
        dv = np.clip(want - v, -params.accel * dt, params.accel * dt)
        v = max(0.0, v + dv)
        s[k] = s[k - 1] + v * dt
        if not closed and s[k] > length:
            s[k] = length
    if closed:
        s = np.mod(s, length)
    x = np.interp(s, arc, xy[:, 0])
    y = np.interp(s, arc, xy[:, 1])
    th = np.interp(s, arc, heading)
    return np.column_stack((x, y, np.arctan2(np.sin(th), np.cos(th))))


def wheel_odometry(true_poses: np.ndarray, params: RobotParams, rng: np.random.Generator) -> np.ndarray:
    """Drifting wheel odometry (T, 3) from the true poses at the frames (see module doc)."""
    T = true_poses.shape[0]
    out = np.zeros((T, 3))
    if T < 2:
        return out
    inc = relative_pose(true_poses[:-1], true_poses[1:])
    n = rng.standard_normal((T - 1, 3))
    d = np.hypot(inc[:, 0], inc[:, 1])
    root = np.sqrt(d)
    scale = np.where(d > 0, 1.0 + params.scale_bias + params.trans_noise * root * n[:, 0] / np.maximum(d, 1e-300),
                     1.0)
    dth = (inc[:, 2] + params.rot_noise * np.sqrt(np.abs(inc[:, 2])) * n[:, 1]
           + params.rot_bias * d + params.rot_per_m * root * n[:, 2])
    pose = (0.0, 0.0, 0.0)
    for k in range(T - 1):
        # translation along the true increment direction, then the noisy rotation
        if d[k] > 0 or dth[k] != 0:  # standing still: the odometry stays exactly where it is
            pose = compose(pose, (inc[k, 0] * scale[k], inc[k, 1] * scale[k], float(dth[k])))
        out[k + 1] = pose
    return out
