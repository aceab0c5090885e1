"""CARMEN logs: FLASER / RLASER / ROBOTLASER1 / ODOM lines, stamps, bad lines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from recordings.errors import RecordingError
from recordings.readers import open_run


def flaser(word: str, ranges, pose, odom, ipc: float, logger: float) -> str:
    r = " ".join(f"{v:.2f}" for v in ranges)
    return (f"{word} {len(ranges)} {r} {pose[0]} {pose[1]} {pose[2]} {odom[0]} {odom[1]} {odom[2]} "
            f"{ipc:.6f} host {logger:.6f}")


def robotlaser(ranges, laser_pose, robot_pose, ipc: float, logger: float) -> str:
    n = len(ranges)
    r = " ".join(f"{v:.2f}" for v in ranges)
    return (f"ROBOTLASER1 0 -1.5707963 3.1415926 {math.pi / (n - 1):.9f} 81.9 0.01 0 {n} {r} 0 "
            f"{laser_pose[0]} {laser_pose[1]} {laser_pose[2]} {robot_pose[0]} {robot_pose[1]} "
            f"{robot_pose[2]} 0 0 0.3 0.2 0 {ipc:.6f} host {logger:.6f}")


def write_log(tmp_path, lines, name="run.clf"):
    path = tmp_path / name
    path.write_text("# CARMEN log\nPARAM robot_width 0.5 host 0.0\n" + "\n".join(lines) + "\n")
    return path


def test_flaser_geometry_odometry_and_no_return(tmp_path):
    lines = []
    for k in range(5):
        ranges = np.full(361, 2.5)
        ranges[10] = 81.91
        lines.append(flaser("FLASER", ranges, (9, 9, 9), (k * 0.1, 0.0, 0.01 * k), 1000.0 + 0.2 * k,
                            0.2 * k + 0.05))
    path = write_log(tmp_path, lines)
    with open_run(path) as run:
        frames = list(run)
        info = run.info
    assert info.format == "carmen" and info.frames == 5 and info.has_odometry
    assert info.start == pytest.approx(1000.0) and info.end == pytest.approx(1000.8)
    assert info.lasers[0].beams == 361 and any("PARAM (1)" in n for n in info.notes)
    sc = frames[0].scans[0]
    assert sc.angle_min == pytest.approx(-math.pi / 2)
    assert math.degrees(sc.angle_increment) == pytest.approx(0.5)
    assert sc.angles()[-1] == pytest.approx(math.pi / 2)
    assert sc.mount == (0.0, 0.0, 0.0)
    assert not sc.valid()[10] and sc.valid().sum() == 360  # 81.91 m means no return
    assert frames[3].odometry == pytest.approx((0.3, 0.0, 0.03))
    assert [f.stamp for f in frames] == pytest.approx([1000.0 + 0.2 * k for k in range(5)])
    logger = list(open_run(path, stamps="logger"))
    assert [f.stamp for f in logger] == pytest.approx([0.2 * k + 0.05 for k in range(5)])


def test_rear_laser_attached_and_turned(tmp_path):
    lines = []
    for k in range(4):
        t = 10.0 + 0.2 * k
        lines.append(flaser("FLASER", [1.0] * 181, (0, 0, 0), (0, 0, 0), t, t))
        lines.append(flaser("RLASER", [2.0] * 181, (0, 0, 0), (0, 0, 0), t + 0.03, t + 0.03))
    frames = list(open_run(write_log(tmp_path, lines)))
    assert len(frames) == 4 and all(len(f.scans) == 2 for f in frames)
    rear = frames[0].scans[1]
    assert rear.topic == "RLASER" and rear.mount == (0.0, 0.0, math.pi)
    # the rear laser's straight-ahead beam points backwards in the robot frame
    assert rear.points_robot()[90] == pytest.approx((-2.0, 0.0), abs=1e-9)
    only_rear = list(open_run(tmp_path / "run.clf", scan_topics="RLASER"))
    assert [f.stamp for f in only_rear] == pytest.approx([10.03 + 0.2 * k for k in range(4)])
    assert all(len(f.scans) == 1 and f.scans[0].topic == "RLASER" for f in only_rear)
    with pytest.raises(RecordingError, match=r"field 'scan_topics': no ROBOTLASER1 lines.*FLASER \(4\)"):
        open_run(tmp_path / "run.clf", scan_topics="ROBOTLASER1")


def test_robotlaser1_mount_from_laser_and_robot_pose(tmp_path):
    # the laser 0.1 m ahead along the robot's heading 0.5 rad, turned by 0.2 rad
    laser = (1.0 + 0.1 * math.cos(0.5), 2.0 + 0.1 * math.sin(0.5), 0.7)
    lines = [robotlaser([3.0] * 181, laser, (1.0, 2.0, 0.5), 5.0 + 0.1 * k, 0.1 * k)
             for k in range(3)]
    frames = list(open_run(write_log(tmp_path, lines, "r.log")))
    sc = frames[0].scans[0]
    assert sc.mount == pytest.approx((0.1, 0.0, 0.2), abs=1e-9)
    assert frames[1].odometry == pytest.approx((1.0, 2.0, 0.5))
    assert sc.beams == 181 and sc.angle_increment == pytest.approx(math.pi / 180)


def test_odom_lines_interpolated(tmp_path):
    lines = []
    for k in range(4):
        t = 1.0 + 0.2 * k
        lines.append(f"ODOM {k * 1.0} 0 0 0 0 0 {t - 0.1:.6f} host {t - 0.1:.6f}")
        lines.append(flaser("FLASER", [1.0] * 181, (0, 0, 0), (9, 9, 9), t, t))
    lines.append("ODOM 4.0 0 0 0 0 0 1.700000 host 1.700000")
    frames = list(open_run(write_log(tmp_path, lines), odometry="ODOM"))
    assert [f.odometry[0] for f in frames] == pytest.approx([0.5, 1.5, 2.5, 3.5])


@pytest.mark.parametrize("line, match", [
    ("FLASER 5 1 2 3 4 0 0 0 0 0 0 1.0 host 1.0", r"line 4, field 'ranges': 4 values for num_readings=5"),
    ("FLASER x 1 2", r"line 4, field 'num_readings': 'x' is not a number"),
    ("FLASER 3 1 2 zz 0 0 0 0 0 0 1.0 host 1.0", r"line 4, field 'ranges\[2\]': 'zz' is not a number"),
    ("FLASER 3 1 2 3 0 0 0 0 0 0 abc host 1.0", r"line 4, field 'ipc_timestamp': 'abc'"),
    ("FLASER 3 1 2 3 0 0 0 q 0 0 1.0 host 1.0", r"line 4, field 'odom_x'"),
])
def test_bad_lines_name_line_and_field(tmp_path, line, match):
    good = flaser("FLASER", [1.0] * 3, (0, 0, 0), (0, 0, 0), 0.5, 0.5)
    path = write_log(tmp_path, [good, line])
    with pytest.raises(RecordingError, match=match):
        list(open_run(path))


def test_bad_first_line_fails_at_open(tmp_path):
    path = write_log(tmp_path, ["FLASER 2 1.0"])
    with pytest.raises(RecordingError, match=r"run\.clf: line 3, field 'ranges'"):
        open_run(path)


def test_backwards_stamps_skipped_or_rejected(tmp_path):
    stamps = [1.0, 1.2, 1.1, 1.2, 1.4]
    lines = [flaser("FLASER", [1.0] * 3, (0, 0, 0), (0, 0, 0), t, t) for t in stamps]
    path = write_log(tmp_path, lines)
    with open_run(path) as run:
        frames = list(run)
        assert any("2 frame(s) skipped" in n for n in run.info.notes)
    assert [f.stamp for f in frames] == [1.0, 1.2, 1.4]
    with pytest.raises(RecordingError, match=r"frame 2, field 'stamp'"):
        list(open_run(path, bad_stamps="reject"))


def test_log_without_laser_lines(tmp_path):
    path = write_log(tmp_path, ["ODOM 0 0 0 0 0 0 1.0 host 1.0"])
    with pytest.raises(RecordingError, match=r"no laser lines.*ODOM \(1\)"):
        open_run(path)
    with pytest.raises(RecordingError, match="not one of ipc, logger"):
        open_run(write_log(tmp_path, [flaser("FLASER", [1.0] * 3, (0, 0, 0), (0, 0, 0), 1, 1)], "b.clf"),
                 stamps="header")
