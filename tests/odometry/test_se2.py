"""SE(2) algebra: group laws, conversions, interpolation (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odometry import OdometryError, Pose2D, interpolate, interpolate_at, wrap_angle
from odometry.se2 import compose_arrays, inverse_arrays, relative_arrays

coord = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-3 * math.pi, 3 * math.pi, allow_nan=False)
poses = st.builds(Pose2D, coord, coord, angle)


def close(a, b, tol=1e-9):
    return (abs(a[0] - b[0]) < tol and abs(a[1] - b[1]) < tol
            and abs(wrap_angle(a[2] - b[2])) < tol)


@settings(max_examples=200, deadline=None)
@given(poses)
def test_inverse_gives_identity(p):
    assert close(p @ p.inverse(), (0, 0, 0), 1e-8)
    assert close(p.inverse() @ p, (0, 0, 0), 1e-8)


@settings(max_examples=200, deadline=None)
@given(poses, poses, poses)
def test_composition_is_associative_and_matches_matrices(a, b, c):
    assert close((a @ b) @ c, a @ (b @ c), 1e-7)
    M = a.to_matrix() @ b.to_matrix()
    assert close(Pose2D.from_matrix(M), a @ b, 1e-8)
    assert close(Pose2D.from_se3(a.to_se3() @ b.to_se3()), a @ b, 1e-8)


@settings(max_examples=200, deadline=None)
@given(poses, poses)
def test_between_is_the_inverse_composed_and_the_matrices(a, b):
    d = a.between(b)
    assert isinstance(d, Pose2D) and -math.pi <= d.theta < math.pi
    assert close(d, a.inverse() @ b, 1e-8)
    assert close(Pose2D.from_matrix(np.linalg.inv(a.to_matrix()) @ b.to_matrix()), d, 1e-8)
    assert close(a @ d, b, 1e-8)


@settings(max_examples=100, deadline=None)
@given(poses)
def test_se3_round_trip_and_planarity(p):
    T = p.to_se3()
    assert T.shape == (4, 4)
    assert T[2, 2] == 1.0 and T[2, 3] == 0.0 and T[0, 2] == 0.0
    assert close(Pose2D.from_se3(T), p, 1e-9)
    assert -math.pi <= Pose2D.from_se3(T).theta <= math.pi


@settings(max_examples=200, deadline=None)
@given(poses, poses, st.floats(0, 1))
def test_interpolation_ends_and_halves(a, b, s):
    assert close(interpolate(a, b, 0.0), a, 1e-7)
    assert close(interpolate(a, b, 1.0), b, 1e-6)
    # geodesic: the step to s of the way is s times the motion (same arc), so the
    # step to 1/2 taken twice is the whole motion
    d = a.between(b)
    m = a.between(interpolate(a, b, s))
    assert abs(wrap_angle(m.theta - s * d.theta)) < 1e-6
    half = a.between(interpolate(a, b, 0.5))
    assert close(half @ half, d, 1e-6)


def test_interpolation_of_pure_rotation_and_arc():
    # a quarter turn on a circle of radius 1: the midpoint is on the circle
    a, b = Pose2D(0, 0, 0), Pose2D(1, 1, math.pi / 2)
    m = interpolate(a, b, 0.5)
    assert math.isclose(math.hypot(m.x, m.y - 1), 1.0, rel_tol=1e-12)
    assert math.isclose(m.theta, math.pi / 4, rel_tol=1e-12)


def test_interpolate_at_times():
    stamps = np.array([0.0, 1.0, 2.0])
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 0, math.pi / 2]], dtype=float)
    assert close(interpolate_at(stamps, P, 0.5), (0.5, 0, 0))
    assert close(interpolate_at(stamps, P, -1.0), (0, 0, 0))
    assert close(interpolate_at(stamps, P, 9.0), P[2])
    assert math.isclose(interpolate_at(stamps, P, 1.5).theta, math.pi / 4)
    with pytest.raises(OdometryError, match="poses of shape"):
        interpolate_at(stamps, P[:2], 0.5)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(coord, coord, angle), min_size=1, max_size=8),
       st.lists(st.tuples(coord, coord, angle), min_size=1, max_size=8))
def test_array_functions_match_pose2d(a_rows, b_rows):
    n = min(len(a_rows), len(b_rows))
    A, B = np.array(a_rows[:n]), np.array(b_rows[:n])
    C, I, R = compose_arrays(A, B), inverse_arrays(A), relative_arrays(A, B)
    for k in range(n):
        a, b = Pose2D(*A[k]), Pose2D(*B[k])
        assert close(C[k], a @ b, 1e-8)
        assert close(I[k], a.inverse(), 1e-8)
        assert close(R[k], a.between(b), 1e-7)


def test_bad_matrix_shape():
    with pytest.raises(OdometryError, match=r"shape \(2, 2\)"):
        Pose2D.from_matrix(np.eye(2))


def test_transform_points():
    p = Pose2D(1.0, 2.0, math.pi / 2)
    out = p.transform(np.array([[1.0, 0.0]]))
    assert np.allclose(out, [[1.0, 3.0]])
