"""KISS-ICP's removal of the far voxels, run only once the robot has moved ``map_remove_distance``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odometry import LaserOdometry, OdometryConfig, OdometryError


def straight(n: int, step: float = 0.1) -> list[tuple[float, float, float]]:
    return [(step * i, 0.0, 0.0) for i in range(n)]


def map_reach(odo: LaserOdometry) -> float:
    """Distance (m) of the farthest map point from the robot."""
    pts = odo._kiss.local_map.point_cloud()
    t = np.array(odo.pose[:2])  # (the world frame is the map frame: the run starts at the origin)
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
