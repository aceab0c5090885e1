"""Odometry (DESIGN §3): SE(2) poses, KISS-ICP laser odometry checked against wheel odometry,
trajectory metrics (ATE, RPE, Kümmerle relations)."""

from odometry.config import MODES, OdometryConfig
from odometry.errors import OdometryError
from odometry.laser_odometry import LaserOdometry, OdometryResult, poses_for_run
from odometry.se2 import Pose2D, interpolate, interpolate_at, wrap_angle

__all__ = [
    "MODES", "LaserOdometry", "OdometryConfig", "OdometryError", "OdometryResult", "Pose2D",
    "interpolate", "interpolate_at", "poses_for_run", "wrap_angle",
]
