"""Issue 8's cheaper odometry glue gives the bits of the plain chain it replaced."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odometry import LaserOdometry, OdometryConfig
from odometry._kernels import HAVE_NUMBA
from odometry.laser_odometry import scan_arrays, scan_arrays_reference
from odometry.registration import information_2d
from recordings.model import MergedScan

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")


@pytest.fixture
def frames(room_frames):
    """24 noisy frames along an arc, with drifting wheel odometry."""
    truth, p = [], (0.0, 0.0, 0.0)
    for _ in range(24):
        truth.append(p)
        p = (p[0] + 0.08 * np.cos(p[2]), p[1] + 0.08 * np.sin(p[2]), p[2] + 0.02)
    odo = [(1.06 * x, 1.06 * y, th + 0.01 * i) for i, (x, y, th) in enumerate(truth)]
    return room_frames(truth, odometry=odo, noise=0.005, seed=3)


def same_arrays(fast, ref) -> None:
    (k0, p0, i0), (k1, p1, i1) = fast, ref
    assert k0.dtype == k1.dtype == np.bool_ and np.array_equal(k0, k1)
    assert p0.dtype == p1.dtype == np.float64 and p0.shape == p1.shape and p0.flags.c_contiguous
    assert p0.tobytes() == p1.tobytes()
    assert (i0[0], i0[1]) == (i1[0], i1[1]) and i0[2].tobytes() == i1[2].tobytes()


def merged_of(xy: np.ndarray, valid: np.ndarray) -> MergedScan:
    n = xy.shape[0]
    with np.errstate(invalid="ignore"):
        ranges = np.hypot(xy[:, 0], xy[:, 1])
    return MergedScan(bearing=np.arctan2(xy[:, 1], xy[:, 0]), ranges=ranges, xy=xy, valid=valid,
                      source=np.zeros(n, np.int32), beam=np.arange(n, dtype=np.int32), wraps=True)


@needs_numba
def test_scan_arrays_match_the_plain_chain_on_room_frames(frames):
    rng = np.random.default_rng(5)
    for f in frames:
        m = f.merged()
        for exclude in (None, rng.random(len(m)) < 0.2, np.zeros(len(m), bool), np.ones(len(m), bool)):
            for lo, hi in ((0.05, 30.0), (1.0, 4.0)):
                same_arrays(scan_arrays(m, exclude, lo, hi, 0.3), scan_arrays_reference(m, exclude, lo, hi, 0.3))
    # the reference is the chain the odometry ran before (mask, gather, column_stack, kernel sums)
    m = frames[0].merged()
    keep, points, info = scan_arrays_reference(m, None, 0.05, 30.0, 0.3)
    assert np.array_equal(points[:, :2], m.xy[keep]) and not points[:, 2].any()
    assert info[0] == information_2d(m.xy[keep], 0.3)[0]


@needs_numba
@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 60), seed=st.integers(0, 2**31 - 1), nan_share=st.floats(0.0, 0.5))
def test_scan_arrays_match_with_nans_and_tiny_scans(n, seed, nan_share):
    rng = np.random.default_rng(seed)
    xy = rng.normal(0.0, 3.0, (n, 2))
    xy[rng.random(n) < nan_share] = np.nan
    xy[rng.random(n) < 0.1, 1] = np.inf
    valid = rng.random(n) > 0.1
    m = merged_of(xy, valid)
    exclude = rng.random(n) < 0.3 if seed % 2 else None
    same_arrays(scan_arrays(m, exclude, 0.05, 6.0, 0.3), scan_arrays_reference(m, exclude, 0.05, 6.0, 0.3))


def test_scan_arrays_fall_back_on_other_dtypes():
    rng = np.random.default_rng(2)
    xy = rng.normal(0.0, 3.0, (40, 2)).astype(np.float32)
    m = merged_of(xy, np.ones(40, bool))
    same_arrays(scan_arrays(m, None, 0.05, 30.0, 0.3), scan_arrays_reference(m, None, 0.05, 30.0, 0.3))


def test_adaptive_threshold_still_gets_the_model_deviation(frames):
    odo = LaserOdometry("kiss", OdometryConfig(fixed_threshold=None))
    assert not odo._fixed_threshold
    seen = []
    inner = odo._kiss.adaptive_threshold.update_model_deviation
    odo._kiss.adaptive_threshold.update_model_deviation = lambda d: (seen.append(d), inner(d))
    for f in frames[:6]:
        odo.register(f)
    assert len(seen) == 6 and all(d.shape == (4, 4) for d in seen)
    assert LaserOdometry("kiss")._fixed_threshold


def test_poses_do_not_depend_on_the_fast_scan_arrays(frames, monkeypatch):
    """The whole registration with the compiled scan arrays and with the plain chain."""
    import odometry.laser_odometry as lo

    def run():
        odo = LaserOdometry("kiss")
        return np.array([tuple(odo.register(f).pose) for f in frames])

    fast = run()
    # the Python steps (the compiled glue calls the kernel itself), with the plain chain
    monkeypatch.setattr(LaserOdometry, "fast", False)
    monkeypatch.setattr(lo, "scan_arrays", lambda *a, **k: scan_arrays_reference(*a[:5]))
    assert fast.tobytes() == run().tobytes()


def kiss_down_sample(points: np.ndarray, voxel: float) -> np.ndarray:
    """KISS-ICP's own ``voxel_down_sample`` (the C++ the kernel replays)."""
    from kiss_icp.voxelization import voxel_down_sample

    return np.asarray(voxel_down_sample(points, voxel))


@needs_numba
@settings(max_examples=80, deadline=None)
@given(n=st.integers(0, 900), seed=st.integers(0, 2**31 - 1),
       voxel=st.sampled_from([0.03, 0.05, 0.1, 0.5, 2.0]), spread=st.sampled_from([0.2, 3.0, 40.0]),
       planar=st.booleans())
def test_down_sample_replays_kiss_icp_rows_and_order(n, seed, voxel, spread, planar):
    from odometry._kernels import down_sample_order, down_sample_pair

    rng = np.random.default_rng(seed)
    points = rng.normal(0.0, spread, (n, 3))
    if planar:
        points[:, 2] = 0.0
    if n > 4:
        points[rng.integers(0, n, n // 4)] = points[rng.integers(0, n, n // 4)]  # repeated points
    order, ok = down_sample_order(points, voxel)
    assert ok
    assert points[order].tobytes() == kiss_down_sample(points, voxel).tobytes()
    a, ok_a, b, ok_b = down_sample_pair(points, voxel, 0.03)
    assert ok_a and ok_b and a.tobytes() == points[order].tobytes()
    assert b.tobytes() == kiss_down_sample(points, 0.03).tobytes()


def test_down_sample_falls_back_to_kiss_icp(frames):
    from odometry._kernels import down_sample_order

    odo = LaserOdometry("kiss")
    # 300 voxels whose hashes share their low 11 bits (x a multiple of 2048 voxels): the probes
    # pass 128 buckets, where tsl::robin_map versions differ; KISS-ICP decides
    points = np.zeros((300, 3))
    points[:, 0] = 0.05 * 2048 * np.arange(300) + 0.01
    assert not down_sample_order(points, 0.05)[1]
    bad = np.array([[0.0, 0.0, 0.0], [np.nan, 1.0, 0.0], [1e12, 0.0, 0.0]])
    assert not down_sample_order(bad[:2], 0.05)[1] and not down_sample_order(bad[::2], 0.05)[1]
    for cloud in (points, np.ascontiguousarray(bad[::2])):
        for fast in (True, False):
            got, src = odo._down_sample_pair(cloud, 0.05, 0.03, fast=fast)
            assert got.tobytes() == kiss_down_sample(cloud, 0.05).tobytes()
            assert src.tobytes() == kiss_down_sample(cloud, 0.03).tobytes()
    # real frames, and source_voxel 0 (the source is every point)
    for f in frames:
        _, cloud, _ = scan_arrays(f.merged(), None, 0.05, 30.0, 0.3)
        got, src = odo._down_sample_pair(cloud, 0.05, 0.0)
        assert got.tobytes() == kiss_down_sample(cloud, 0.05).tobytes() and src is cloud


def test_se3_conversions_are_the_plain_ones():
    from odometry import Pose2D

    rng = np.random.default_rng(4)
    for _ in range(500):
        p = Pose2D(*rng.normal(0.0, 10.0, 2), float(rng.uniform(-4.0, 4.0)))
        T = p.to_se3()
        ref = np.eye(4)
        c, s = np.cos(p.theta), np.sin(p.theta)
        ref[0, 0], ref[0, 1], ref[1, 0], ref[1, 1], ref[0, 3], ref[1, 3] = c, -s, s, c, p.x, p.y
        assert T.tobytes() == ref.tobytes() and T.flags.writeable and T is not p.to_se3()
        assert tuple(Pose2D.from_se3(T)) == tuple(Pose2D.from_matrix(T))
        assert tuple(Pose2D.from_se3(T.ravel())) == tuple(Pose2D.from_matrix(T))
        assert isinstance(Pose2D.from_se3(T), Pose2D)


def test_last_delta_is_kiss_icps_step(frames):
    """KISS-ICP's ``last_delta`` (its own constant-velocity prediction) stays inv(previous
    pose) · pose, now from the planar step (equal to rounding)."""
    odo = LaserOdometry("kiss")
    prev = odo._kiss.last_pose.copy()
    for f in frames[:10]:
        odo.register(f)
        now = odo._kiss.last_pose
        np.testing.assert_allclose(odo._kiss.last_delta, np.linalg.inv(prev) @ now, atol=1e-12)
        prev = now.copy()
    assert np.abs(odo._kiss.last_delta[:2, 3]).max() > 1e-3  # the robot moved


def test_wheel_readings_parse_as_before(frames):
    """The tuple fast path of ``_wheel_step`` reads what the generic path read."""
    import math

    from odometry import OdometryError, Pose2D
    from recordings.model import Frame

    def reference(odom):  # the parsing as it was written before
        p = Pose2D(*(float(v) for v in odom))
        return p if all(math.isfinite(v) for v in p) else None

    f = frames[0]
    for odom in ((1.0, 2.0, 0.5), [1.0, 2.0, 0.5], np.array([1.0, 2.0, 0.5]), (1, 2, 3),
                 (np.float32(0.1), 2.0, -3.0), (1.0, float("nan"), 0.0), (1.0, 2.0, float("inf")),
                 (1.0, 2.0), (4.0,)):
        odo = LaserOdometry("wheel")
        odo._wheel_step(Frame(0, 0.0, f.scans, odom, None))
        got = odo._odom_now
        ref = reference(odom)
        assert (got is None and ref is None) or (tuple(got) == tuple(ref) and type(got) is Pose2D)
    for bad in (("a", 0, 0), (1.0, None, 0.0), (1.0, 2.0, 3.0, 4.0)):
        with pytest.raises(OdometryError, match=r"frame 0, field 'odometry'.*is not \(x, y, theta\)"):
            LaserOdometry("wheel")._wheel_step(Frame(0, 0.0, f.scans, bad, None))
