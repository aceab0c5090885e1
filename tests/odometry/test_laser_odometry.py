"""LaserOdometry on hand-made scans: accuracy, bad input, modes, corridor and exclusion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odometry import LaserOdometry, OdometryConfig, OdometryError, Pose2D, poses_for_run
from recordings.model import Frame, FrameTruth, LaserScan


def path(n: int, step: float = 0.08, turn: float = 0.02) -> list[tuple[float, float, float]]:
    """A gentle arc from the origin: (x, y, θ) of each frame."""
    p, out = Pose2D(), []
    for _ in range(n):
        out.append(tuple(p))
        p = p @ Pose2D(step, 0.0, turn)
    return out


def drifting(poses, scale=1.06, rot_bias=0.01):
    """Wheel odometry with a scale error and a heading bias per step."""
    odo = [Pose2D()]
    for a, b in zip(poses[:-1], poses[1:]):
        d = Pose2D(*a).between(b)
        odo.append(odo[-1] @ Pose2D(scale * d.x, scale * d.y, d.theta + rot_bias))
    return [tuple(o) for o in odo]


def final_error(result_pose, truth):
    return math.hypot(result_pose.x - truth[0], result_pose.y - truth[1])


def test_kiss_beats_drifting_wheel_odometry_in_a_room(room_frames):
    truth = path(40)
    frames = room_frames(truth, odometry=drifting(truth), noise=0.005, seed=1)
    kiss = [r.pose for _, r in poses_for_run(frames, "kiss")]
    wheel = [r.pose for _, r in poses_for_run(frames, "wheel")]
    e_kiss, e_wheel = final_error(kiss[-1], truth[-1]), final_error(wheel[-1], truth[-1])
    assert e_wheel > 0.15
    assert e_kiss < 0.03
    assert abs(kiss[-1].theta - truth[-1][2]) < math.radians(0.5)


def test_pure_registration_without_odometry(room_frames):
    truth = path(25)
    frames = room_frames(truth, odometry=None, noise=0.003, seed=2)
    odo = LaserOdometry("kiss")
    results = [odo.register(f) for f in frames]
    assert results[0].flags[0] == "first_frame"
    assert all("no_odometry" in r.flags for r in results[1:])
    assert final_error(results[-1].pose, truth[-1]) < 0.05
    # wheel mode without odometry keeps the pose and says why
    w = [r for _, r in poses_for_run(frames, "wheel")]
    assert w[-1].pose == Pose2D() and "no_odometry" in w[-1].flags


def test_too_few_points_keep_the_prediction(room_frames):
    truth = path(6)
    frames = room_frames(truth, odometry=truth)
    sc = frames[4].scans[0]
    r = np.full(sc.beams, np.inf)
    r[:5] = sc.ranges[:5]
    frames[4] = Frame(4, frames[4].stamp, (LaserScan(sc.stamp, r, sc.angle_min, sc.angle_increment,
                                                     sc.range_min, sc.range_max),),
                      frames[4].odometry, frames[4].truth)
    odo = LaserOdometry("kiss")
    res = [odo.register(f) for f in frames]
    assert "few_points" in res[4].flags and "few_points" not in res[3].flags
    predicted = res[3].pose @ Pose2D(*truth[3]).between(truth[4])
    assert res[4].pose == pytest.approx(tuple(predicted), abs=1e-9)
    assert final_error(res[5].pose, truth[5]) < 0.02


def test_nan_ranges_are_no_returns(room_frames):
    truth = path(12)
    frames = room_frames(truth, odometry=truth)
    out = []
    for f in frames:
        sc = f.scans[0]
        r = sc.ranges.copy()
        r[::3] = np.nan
        out.append(Frame(f.index, f.stamp, (LaserScan(sc.stamp, r, sc.angle_min, sc.angle_increment,
                                                      sc.range_min, sc.range_max),),
                         f.odometry, f.truth))
    all_nan = out[5].scans[0]
    out[5] = Frame(5, out[5].stamp, (LaserScan(all_nan.stamp, np.full(all_nan.beams, np.nan),
                                               all_nan.angle_min, all_nan.angle_increment,
                                               all_nan.range_min, all_nan.range_max),),
                   out[5].odometry, out[5].truth)
    res = [r for _, r in poses_for_run(out, "kiss")]
    assert "few_points" in res[5].flags
    assert all(np.isfinite(tuple(r.pose)).all() for r in res)
    assert final_error(res[-1].pose, truth[-1]) < 0.02


@pytest.mark.parametrize("deskew", [False, True])
def test_equal_and_decreasing_stamps_do_not_crash(room_frames, deskew):
    truth = path(10)
    frames = room_frames(truth, odometry=truth)
    # stamps 0, 0, 0, ..., then one going back in time
    frames = [Frame(f.index, 0.0 if f.index < 6 else 1.0 - 0.1 * f.index, f.scans, f.odometry, f.truth)
              for f in frames]
    odo = LaserOdometry("kiss", OdometryConfig(deskew=deskew))
    res = [odo.register(f) for f in frames]
    assert all("stamp_not_increasing" in r.flags for r in res[1:6])
    assert "stamp_not_increasing" in res[7].flags
    # deskewing these instantaneous synthetic scans distorts them by up to half a step
    assert final_error(res[-1].pose, truth[-1]) < (0.1 if deskew else 0.02)


def test_corridor_keeps_the_wheel_motion_along_the_axis(corridor_frames):
    truth = [(0.1 * k, 0.0, 0.0) for k in range(30)]
    frames = corridor_frames(truth, odometry=truth, noise=0.005, seed=4)
    res = [r for _, r in poses_for_run(frames, "kiss")]
    assert sum("degenerate" in r.flags for r in res) > 20
    assert res[-1].pose.x == pytest.approx(2.9, abs=0.05)  # not shortened towards 0
    assert abs(res[-1].pose.y) < 0.03


def test_exclude_mask_leaves_points_out(room_frames):
    truth = path(5)
    frames = room_frames(truth, odometry=truth)
    odo = LaserOdometry("kiss")
    odo.register(frames[0])
    n_all = odo.diagnostics.n_points
    mask = np.zeros(len(frames[1].merged()), dtype=bool)
    mask[:100] = True
    odo.register(frames[1], exclude=mask)
    assert n_all == int(frames[0].merged().valid.sum())
    assert odo.diagnostics.n_points == int((~mask & frames[1].merged().valid).sum()) < n_all - 50
    with pytest.raises(OdometryError, match=r"frame 2, field 'exclude': expected a bool mask of 720 beams"):
        odo.register(frames[2], exclude=np.zeros(10, dtype=bool))
    with pytest.raises(OdometryError, match=r"field 'exclude'"):
        odo.register(frames[2], exclude=np.zeros(720))


def test_truth_mode_and_its_errors(room_frames):
    truth = path(4)
    frames = room_frames(truth, odometry=truth)
    res = [r for _, r in poses_for_run(frames, "truth")]
    assert res[3].pose == pytest.approx(truth[3])
    bare = Frame(7, 0.7, frames[0].scans, None, None)
    with pytest.raises(OdometryError, match=r"frame 7, field 'truth.robot_pose'"):
        LaserOdometry("truth").register(bare)
    robot_frame = Frame(8, 0.8, frames[0].scans, None, FrameTruth("robot", robot_pose=(0, 0, 0)))
    with pytest.raises(OdometryError, match=r"field 'truth.frame'"):
        LaserOdometry("truth").register(robot_frame)


def test_anchor_in_the_truth_world_frame(room_frames):
    start = (1.0, 0.5, 0.3)
    truth = [tuple(Pose2D(*start) @ Pose2D(*p)) for p in path(8)]
    frames = room_frames(truth, odometry=path(8))
    for mode in ("kiss", "wheel"):
        res = [r for _, r in poses_for_run(frames, mode)]
        assert res[0].pose == pytest.approx(start)
        assert final_error(res[-1].pose, truth[-1]) < 0.02
    first = [r for _, r in poses_for_run(frames, "wheel", OdometryConfig(anchor="first"))]
    assert first[0].pose == Pose2D()


def test_bad_mode_config_and_odometry(room_frames):
    with pytest.raises(OdometryError, match="mode 'icp' is not one of kiss, wheel, truth"):
        LaserOdometry("icp")
    with pytest.raises(OdometryError, match="field 'voxel_size'"):
        OdometryConfig(voxel_size=0.0)
    with pytest.raises(OdometryError, match="field 'min_range'"):
        OdometryConfig(min_range=40.0)
    with pytest.raises(OdometryError, match="field 'translation_weight'"):
        OdometryConfig(translation_weight=1.5)
    with pytest.raises(OdometryError, match=r"unknown field\(s\) 'voxel'"):
        OdometryConfig.from_mapping({"voxel": 0.1})
    f = room_frames(path(1), odometry=path(1))[0]
    for odom in (("a", 0, 0), (1.0, None, 0.0), (1.0, 2.0), (1.0, 2.0, 3.0, 4.0), 5.0):
        bad = Frame(3, 0.3, f.scans, odom, f.truth)
        with pytest.raises(OdometryError, match=r"frame 3, field 'odometry'.*is not \(x, y, theta\)"):
            LaserOdometry("kiss").register(bad)
    # a reading that is not finite is no reading; numpy and integer values are readings
    for odom, flagged in (((1.0, float("nan"), 0.0), True), ((1.0, 2.0, float("inf")), True),
                          (np.array([1.0, 2.0, 0.5]), False), ((1, 2, 3), False)):
        odo = LaserOdometry("wheel")
        odo.register(f)
        res = odo.register(Frame(1, 0.4, f.scans, odom, f.truth))
        assert ("no_odometry" in res.flags) == flagged


def turning(n: int, step: float = 0.05, seed: int = 0) -> list[tuple[float, float, float]]:
    """A path whose turn rate changes smoothly (0.02 to 0.1 rad a frame)."""
    p, out = Pose2D(), []
    for i in range(n):
        out.append(tuple(p))
        p = p @ Pose2D(step, 0.0, 0.06 + 0.04 * math.sin(0.3 * i + seed))
    return out


def test_velocity_fusion_trusts_good_wheel_odometry(room_frames):
    truth = turning(30)
    frames = room_frames(truth, odometry=truth, noise=0.002, seed=3)
    odo = LaserOdometry("kiss")
    res = [odo.register(f) for f in frames]
    assert 0.0 < odo.diagnostics.velocity_weight < 0.2
    assert final_error(res[-1].pose, truth[-1]) < 0.02
    assert abs(res[-1].pose.theta - truth[-1][2]) < math.radians(0.5)


def test_velocity_fusion_distrusts_lagging_wheel_odometry(room_frames):
    # the wheel odometry reports the pose of two frames earlier: its rotation per step is
    # that of an earlier step, worse than a constant-angular-velocity prediction
    truth = turning(30)
    lagging = [truth[0], truth[0]] + truth[:-2]
    frames = room_frames(truth, odometry=lagging, noise=0.002, seed=3)
    fused = LaserOdometry("kiss")
    res = [fused.register(f) for f in frames]
    assert fused.diagnostics.velocity_weight > 0.5
    assert abs(res[-1].pose.theta - truth[-1][2]) < math.radians(1.0)
    plain = LaserOdometry("kiss", OdometryConfig(velocity_fusion=False))
    [plain.register(f) for f in frames]
    assert plain.diagnostics.velocity_weight == 0.0


def test_velocity_fusion_config_is_checked():
    with pytest.raises(OdometryError, match="velocity_ema"):
        OdometryConfig(velocity_ema=0.0)
    with pytest.raises(OdometryError, match="velocity_fusion"):
        OdometryConfig(velocity_fusion="yes")
    with pytest.raises(OdometryError, match="velocity_max_dt"):
        OdometryConfig(velocity_max_dt=-1.0)
