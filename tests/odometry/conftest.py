"""Hand-made planar scans for the odometry tests: a room of line segments, ray-cast exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from recordings.model import Frame, FrameTruth, LaserScan

# A 10 × 6 m room with a pillar and a wall stub: enough structure to fix x, y and θ.
ROOM = np.array([
    [-4, -3, 6, -3], [6, -3, 6, 3], [6, 3, -4, 3], [-4, 3, -4, -3],
    [1, -1, 1.5, -1], [1.5, -1, 1.5, -0.5], [1.5, -0.5, 1, -0.5], [1, -0.5, 1, -1],
    [3, 3, 3, 1.5], [-2, -3, -2, -2],
], dtype=np.float64)
# A corridor 40 m long and 2.4 m wide: nothing fixes the motion along x.
CORRIDOR = np.array([[-20, -1.2, 20, -1.2], [-20, 1.2, 20, 1.2]], dtype=np.float64)


def raycast(walls: np.ndarray, pose: tuple[float, float, float], angles: np.ndarray,
            range_max: float = 30.0) -> np.ndarray:
    """Exact ranges from a laser at ``pose`` along ``angles`` (laser frame) to the walls."""
    x, y, th = pose
    a = angles + th
    dx, dy = np.cos(a)[:, None], np.sin(a)[:, None]
    x1, y1, x2, y2 = (walls[:, k][None, :] for k in range(4))
    ex, ey = x2 - x1, y2 - y1
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((x1 - x) * ey - (y1 - y) * ex) / den
        u = ((x1 - x) * dy - (y1 - y) * dx) / den
    hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    r = np.where(hit, t, np.inf).min(axis=1)
    return np.where(r <= range_max, r, np.inf)


def make_frames(walls: np.ndarray, poses: list[tuple[float, float, float]], *, dt: float = 0.1,
                odometry: list | None = None, noise: float = 0.0, seed: int = 0,
                beams: int = 720) -> list[Frame]:
    """Frames of a 360° laser at the robot origin along ``poses`` (world = first pose)."""
    rng = np.random.default_rng(seed)
    inc = 2 * math.pi / beams
    angles = -math.pi + inc * np.arange(beams)
    frames = []
    for i, p in enumerate(poses):
        r = raycast(walls, p, angles)
        if noise:
            r = r + rng.normal(0.0, noise, r.shape)
        scan = LaserScan(i * dt, r, -math.pi, inc, 0.05, 30.0)
        odo = None if odometry is None else tuple(odometry[i])
        frames.append(Frame(i, i * dt, (scan,), odo, FrameTruth("world", robot_pose=tuple(p))))
    return frames


@pytest.fixture
def room_frames():
    return lambda *a, **k: make_frames(ROOM, *a, **k)


@pytest.fixture
def corridor_frames():
    return lambda *a, **k: make_frames(CORRIDOR, *a, **k)
