"""The cheaper per-frame paths of the odometry give the numbers of the plain ones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odometry import LaserOdometry, OdometryConfig, OdometryError, Pose2D
from odometry.se2 import wrap_angle


def reference_compose(a, b):
    """``Pose2D.__matmul__`` as it was written before (through ``wrap_angle``)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2]))


def reference_inverse(a):
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2]))


def test_pose_algebra_is_bit_identical_to_the_reference():
    rng = np.random.default_rng(11)
    for _ in range(2000):
        a = Pose2D(*rng.normal(0.0, 20.0, 2), float(rng.uniform(-12.0, 12.0)))
        b = Pose2D(*rng.normal(0.0, 20.0, 2), float(rng.uniform(-12.0, 12.0)))
        assert tuple(a @ b) == reference_compose(a, b)
        assert tuple(a.inverse()) == reference_inverse(a)
        assert tuple(a.between(b)) == reference_compose(reference_inverse(a), b)
        assert isinstance(a @ b, Pose2D) and isinstance(a.between(tuple(b)), Pose2D)
        assert -math.pi <= (a @ b).theta < math.pi
    # numpy scalars and a plain tuple on the right, as the callers pass them
    p = Pose2D(1.0, 2.0, 3.0) @ (np.float64(0.5), np.float64(-0.25), np.float64(1.0))
    assert p == Pose2D(*reference_compose((1.0, 2.0, 3.0), (0.5, -0.25, 1.0)))


def straight(n: int, step: float = 0.1) -> list[tuple[float, float, float]]:
    return [(step * i, 0.0, 0.0) for i in range(n)]


def map_reach(odo: LaserOdometry) -> float:
    """Distance (m) of the farthest map point from the robot."""
    pts = odo._kiss.local_map.point_cloud()
    t = odo._kiss.last_pose[:2, 3]
    return float(np.hypot(pts[:, 0] - t[0], pts[:, 1] - t[1]).max())


def test_map_remove_distance_bounds_the_far_points(corridor_frames):
    frames = corridor_frames(straight(60), odometry=straight(60))
    reach = {}
    for d in (0.0, 1.0):
        odo = LaserOdometry("kiss", OdometryConfig(max_range=6.0, map_remove_distance=d))
        reach[d] = []
        for f in frames:
            odo.register(f)
            reach[d].append(map_reach(odo))
        assert odo.pose.x == pytest.approx(frames[-1].truth.robot_pose[0], abs=0.05)
    slack = 0.2  # KISS-ICP tests a voxel's first point; the others lie within its diagonal
    assert max(reach[0.0]) <= 6.0 + slack
    assert max(reach[1.0]) <= 6.0 + 1.0 + slack
    # the removal really waits: the map reaches beyond max_range between two removals
    assert max(reach[1.0]) > 6.0 + 0.5


def test_map_remove_distance_keeps_the_same_points_near_the_robot(room_frames):
    truth = [(0.05 * i, 0.01 * i, 0.01 * i) for i in range(30)]
    frames = room_frames(truth, odometry=truth)
    clouds = []
    for d in (0.0, 0.5):
        odo = LaserOdometry("kiss", OdometryConfig(map_remove_distance=d))
        poses = [odo.register(f).pose for f in frames]
        clouds.append((np.array(poses), np.sort(odo._kiss.local_map.point_cloud(), axis=0)))
    # the room lies within max_range: nothing is ever removed, so the two runs are the same
    np.testing.assert_allclose(clouds[0][0], clouds[1][0], atol=1e-9)
    np.testing.assert_allclose(clouds[0][1], clouds[1][1], atol=1e-9)


def test_map_remove_distance_is_checked():
    with pytest.raises(OdometryError, match="map_remove_distance"):
        OdometryConfig(map_remove_distance=-1.0)
    with pytest.raises(OdometryError, match="map_remove_distance"):
        OdometryConfig(map_remove_distance=math.nan)
