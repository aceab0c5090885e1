"""ROS1 bags and ROS2 bag folders: round trips, topic choice, tf mounts, odometry, truth
topics of several shapes, bad bags."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from recordings.errors import RecordingError
from recordings.model import Frame, FrameTruth, LaserScan, LegTruth, PersonTruth
from tests.recordings.frames import frame_differences
from recordings.readers import open_run, write_run
from recordings.rosbag_msgs import quaternion_of, typestore_for, yaw_of


def make_frames(n: int = 8, seed: int = 0) -> list[Frame]:
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        t = 100.0 + 0.1 * i
        r = rng.uniform(0.1, 8.0, 90)
        r[[1, 2, 3]] = [np.nan, np.inf, -2.0]
        front = LaserScan(stamp=t, ranges=r, angle_min=-math.pi / 2, angle_increment=math.pi / 89,
                          range_min=0.05, range_max=10.0, mount=(0.2, 0.0, 0.0), frame_id="front",
                          topic="/front_scan")
        rear = LaserScan(stamp=t + 0.01, ranges=rng.uniform(0.1, 8.0, 60), angle_min=-1.0,
                         angle_increment=2.0 / 59, range_min=0.05, range_max=10.0,
                         mount=(-0.2, 0.05, math.pi), frame_id="rear", topic="/a_rear_scan")
        scans = (front, rear)
        truth = None if i == 5 else FrameTruth(
            frame="world", persons=(PersonTruth(1, 1.0, 2.0 + t, True),),
            legs=(LegTruth(3, 1, 1.1, 2.0, True, 0.07, True), LegTruth(4, 1, 0.9, 2.0, None, None, False)),
            robot_pose=(t, 1.0, -3.0) if i % 2 else None,
            beam_class=tuple(rng.integers(-1, 3, s.beams).astype(np.int8) for s in scans),
            beam_object=tuple(rng.integers(-1, 9, s.beams).astype(np.int32) for s in scans))
        frames.append(Frame(index=i, stamp=t, scans=scans,
                            odometry=None if i == 3 else (0.5 * i, -0.1 * i, 0.3 * i),
                            truth=truth, flags=("no_odometry",) if i == 3 else ()))
    return frames


def read_all(path: Path, **options: Any) -> list[Frame]:
    with open_run(path, **options) as run:
        return list(run)


@pytest.mark.parametrize("name", ["run.bag", "run2", "run.db3", "run.mcap"])
def test_round_trip(tmp_path, name):
    frames = make_frames()
    assert write_run(tmp_path / name, frames) == len(frames)
    back = read_all(tmp_path / name)
    assert len(back) == len(frames)
    for a, b in zip(frames, back):
        assert frame_differences(a, b, float32=True) == []
    # ranges are float32 in a LaserScan; NaN / inf / negative come back as such
    r = back[0].scans[0].ranges
    assert np.isnan(r[1]) and np.isposinf(r[2]) and r[3] == -2.0
    assert back[0].scans[1].mount == pytest.approx((-0.2, 0.05, math.pi))
    assert back[3].odometry is None and back[5].truth is None


def test_written_bag_topics_and_info(tmp_path):
    write_run(tmp_path / "t.bag", make_frames())
    from rosbags.highlevel import AnyReader

    with AnyReader([tmp_path / "t.bag"]) as r:
        topics = {c.topic: c.msgtype for c in r.connections}
    assert topics == {"/front_scan": "sensor_msgs/msg/LaserScan",
                      "/a_rear_scan": "sensor_msgs/msg/LaserScan", "/odom": "nav_msgs/msg/Odometry",
                      "/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage",
                      "/qftrack/truth": "qftrack_msgs/msg/FrameTruth"}
    with open_run(tmp_path / "t.bag") as run:
        info = run.info
    assert info.frames == 8 and info.start == pytest.approx(100.0) and info.end == pytest.approx(100.7)
    # equal counts: the scans keep the order the writer declared (Frame.scans order)
    assert [l.topic for l in info.lasers] == ["/front_scan", "/a_rear_scan"]
    assert info.has_odometry and info.has_truth and info.truth_kind == "beams"


def test_quaternion_yaw():
    class Q:
        def __init__(self, x, y, z, w):
            self.x, self.y, self.z, self.w = x, y, z, w

    for th in np.linspace(-3.1, 3.1, 13):
        assert yaw_of(Q(*quaternion_of(th))) == pytest.approx(th, abs=1e-12)


# -- hand-built bags -----------------------------------------------------------------------

class BagBuilder:
    """Writes arbitrary messages to a ROS1 bag (for the reader's corner cases)."""

    def __init__(self, path: Path, extra_types: dict[str, str] | None = None) -> None:
        from rosbags.rosbag1 import Writer
        from rosbags.typesys import get_types_from_msg

        self.ts = typestore_for(1)
        if extra_types:
            types: dict[str, Any] = {}
            for name, text in extra_types.items():
                types.update(get_types_from_msg(text, name))
            self.ts.register(types)
        self.T = self.ts.types
        self.w = Writer(path)
        self.w.open()
        self.conns: dict[str, Any] = {}

    def header(self, t: float, frame: str) -> Any:
        ns = int(round(t * 1e9))
        return self.T["std_msgs/msg/Header"](
            seq=0, stamp=self.T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id=frame)

    def put(self, topic: str, msgtype: str, msg: Any, t: float) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.w.add_connection(topic, msgtype, typestore=self.ts)
        self.w.write(self.conns[topic], int(round(t * 1e9)), self.ts.serialize_ros1(msg, msgtype))

    def scan(self, topic: str, t: float, frame: str, n: int = 10, angle_max: float | None = None,
             ranges: np.ndarray | None = None, bag_t: float | None = None) -> None:
        inc = 0.1
        self.put(topic, "sensor_msgs/msg/LaserScan", self.T["sensor_msgs/msg/LaserScan"](
            header=self.header(t, frame), angle_min=-0.45,
            angle_max=-0.45 + inc * (n - 1) if angle_max is None else angle_max,
            angle_increment=inc, time_increment=0.0, scan_time=0.0, range_min=0.1, range_max=5.0,
            ranges=np.full(n, 2.0, np.float32) if ranges is None else ranges.astype(np.float32),
            intensities=np.zeros(0, np.float32)), t if bag_t is None else bag_t)

    def tf(self, topic: str, t: float, parent: str, child: str, pose: tuple[float, float, float],
           upside_down: bool = False) -> None:
        T = self.T
        qx, qy, qz, qw = quaternion_of(pose[2])
        if upside_down:  # Rz(yaw) Rx(pi)
            qx, qy, qz, qw = math.cos(pose[2] / 2), math.sin(pose[2] / 2), 0.0, 0.0
        tr = T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=pose[0], y=pose[1], z=0.0),
                rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))
        self.put(topic, "tf2_msgs/msg/TFMessage", T["tf2_msgs/msg/TFMessage"](transforms=[tr]), t)

    def odom(self, topic: str, t: float, pose: tuple[float, float, float]) -> None:
        T = self.T
        qx, qy, qz, qw = quaternion_of(pose[2])
        v = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        self.put(topic, "nav_msgs/msg/Odometry", T["nav_msgs/msg/Odometry"](
            header=self.header(t, "odom"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=pose[0], y=pose[1], z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)),
                covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=v, angular=v), covariance=np.zeros(36))), t)

    def pose(self, x: float, y: float) -> Any:
        T = self.T
        return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                           orientation=T["geometry_msgs/msg/Quaternion"](
                                               x=0.0, y=0.0, z=0.0, w=1.0))

    def close(self) -> None:
        self.w.close()


def test_multi_laser_merge_mounts_and_tf_odometry(tmp_path):
    path = tmp_path / "m.bag"
    b = BagBuilder(path)
    b.tf("/tf_static", 0.0, "base_link", "mount_plate", (0.1, 0.0, 0.0))
    b.tf("/tf_static", 0.0, "mount_plate", "left", (0.0, 0.2, math.pi / 2))
    b.tf("/tf_static", 0.0, "base_link", "right", (0.0, -0.2, -math.pi / 2))
    for i in range(6):
        t = 1.0 + 0.1 * i
        b.scan("/left", t, "left")
        if i != 2:  # the right laser misses one frame, and lags by 30 ms
            b.scan("/right", t + 0.03, "right")
        b.tf("/tf", t - 0.05, "odom", "base_link", (t, 2 * t, 0.1))
    b.close()
    with open_run(path) as run:
        frames = list(run)
        info = run.info
    assert len(frames) == 6 and info.has_odometry
    assert [len(f.scans) for f in frames] == [2, 2, 1, 2, 2, 2]
    left, right = frames[0].scans
    assert left.topic == "/left" and left.mount == pytest.approx((0.1, 0.2, math.pi / 2))
    assert right.mount == pytest.approx((0.0, -0.2, -math.pi / 2))
    assert right.stamp == pytest.approx(1.03)
    # odometry interpolated at the frame time: at tau = t - 0.05 the tf says (t, 2t), so at
    # the frame time t it is halfway to the next one
    assert frames[3].odometry == pytest.approx((1.35, 2.7, 0.1))
    assert frames[0].odometry == pytest.approx((1.05, 2.1, 0.1))
    assert frames[5].odometry == pytest.approx((1.5, 3.0, 0.1))  # after the last tf: nearest
    m = frames[0].merged()
    assert len(m) == 20 and np.all(np.diff(m.bearing) >= 0)


def test_secondary_laser_outside_half_period_is_not_attached(tmp_path):
    path = tmp_path / "h.bag"
    b = BagBuilder(path)
    for i in range(5):
        b.scan("/a", 0.1 * i + 1, "a")
        if i == 0:
            b.scan("/b", 1.06, "b")  # 60 ms after frame 0, 40 ms before frame 1
    b.scan("/b", 1.9, "b")  # 500 ms after the last frame
    b.close()
    frames = read_all(path, scan_topics="/a,/b")  # half a period of /a: 50 ms
    assert [len(f.scans) for f in frames] == [1, 2, 1, 1, 1]
    assert frames[1].scans[1].stamp == pytest.approx(1.06)
    frames = read_all(path, scan_topics=["/b", "/a"])  # /b is now the frame clock
    assert frames[0].stamp == pytest.approx(1.06) and frames[0].scans[0].topic == "/b"
    assert len(frames) == 2


def test_topic_errors_list_the_topics(tmp_path):
    path = tmp_path / "e.bag"
    b = BagBuilder(path)
    for i in range(3):
        b.scan("/scan", 1 + 0.1 * i, "laser")
        b.odom("/odom_a", 1 + 0.1 * i, (0.0, 0.0, 0.0))
        b.odom("/odom_b", 1 + 0.1 * i, (1.0, 0.0, 0.0))
    b.close()
    with pytest.raises(RecordingError, match=r"several nav_msgs/Odometry topics.*/odom_a "
                                             r"\(nav_msgs/msg/Odometry, 3\)"):
        open_run(path)
    with pytest.raises(RecordingError, match=r"'/nope' is not a LaserScan topic.*/scan \(sensor_msgs"):
        open_run(path, scan_topics="/nope", odom_topic="/odom_a")
    with pytest.raises(RecordingError, match=r"field 'truth_topic'.*no topic '/gt'.*/odom_b"):
        open_run(path, odom_topic="/odom_a", truth_topic="/gt")
    frames = read_all(path, odom_topic="/odom_b")
    assert frames[1].odometry == pytest.approx((1.0, 0.0, 0.0))
    frames = read_all(path, odom_topic="")
    assert all(f.odometry is None and f.flags == ("no_odometry",) for f in frames)


def test_no_laser_topic(tmp_path):
    path = tmp_path / "nolaser.bag"
    b = BagBuilder(path)
    b.odom("/odom", 1.0, (0.0, 0.0, 0.0))
    b.close()
    with pytest.raises(RecordingError, match=r"no sensor_msgs/LaserScan topic.*/odom \(nav_msgs"):
        open_run(path)


def test_run_without_odometry_is_allowed_and_flagged(tmp_path):
    path = tmp_path / "noodom.bag"
    b = BagBuilder(path)
    for i in range(3):
        b.scan("/scan", 1 + 0.1 * i, "laser")
    b.close()
    with open_run(path) as run:
        frames = list(run)
        assert not run.info.has_odometry
        assert any("no odometry" in n for n in run.info.notes)
        assert any("mount taken as identity" in n for n in run.info.notes)
    assert [f.odometry for f in frames] == [None] * 3
    assert all("no_odometry" in f.flags for f in frames)
    assert frames[0].scans[0].mount == (0.0, 0.0, 0.0)


def test_range_count_must_match_angles(tmp_path):
    path = tmp_path / "count.bag"
    b = BagBuilder(path)
    b.scan("/scan", 1.0, "laser")
    b.scan("/scan", 1.1, "laser", n=10, angle_max=-0.45 + 0.1 * 10)  # 11 angles, 10 ranges
    b.close()
    with open_run(path) as run:
        it = iter(run)
        with pytest.raises(RecordingError, match=r"count\.bag: frame 1, field 'ranges': topic /scan: "
                                                 r"10 values for 11 angles"):
            list(it)
    assert len(read_all(path, check_angles=False)) == 2


def test_bad_ranges_are_no_returns_not_errors(tmp_path):
    path = tmp_path / "nan.bag"
    b = BagBuilder(path)
    b.scan("/scan", 1.0, "laser", ranges=np.array([np.nan, np.inf, -np.inf, -1.0, 0.0, 0.05, 2.0,
                                                   6.0, 3.0, 1.0]))
    b.close()
    (f,) = read_all(path)
    assert f.scans[0].valid().tolist() == [False] * 5 + [False, True, False, True, True]


def test_backwards_and_repeated_stamps(tmp_path):
    path = tmp_path / "back.bag"
    b = BagBuilder(path)
    stamps = [1.0, 1.1, 1.1, 1.05, 1.2, 1.3]
    for k, t in enumerate(stamps):
        b.scan("/scan", t, "laser", bag_t=1.0 + 0.1 * k)
    b.close()
    with open_run(path) as run:
        frames = list(run)
        notes = run.info.notes
    assert [f.stamp for f in frames] == pytest.approx([1.0, 1.1, 1.2, 1.3])
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert any("2 frame(s) skipped" in n for n in notes)
    with pytest.raises(RecordingError, match=r"frame 2, field 'stamp': timestamp 1\.100000 does not "
                                             r"increase"):
        read_all(path, bad_stamps="reject")
    # bag times increase: stamps='bag' sees no problem; nominal stamps follow message order
    assert len(read_all(path, stamps="bag")) == 6
    assert [f.stamp for f in read_all(path, stamps="nominal:4")] == pytest.approx(
        [0, 0.25, 0.5, 0.75, 1.0, 1.25])
    nominal = read_all(path, stamps="nominal:4")
    assert ["gap" in f.flags for f in nominal] == [False, False, True, True, False, False]


def test_nominal_stamps_ignore_equal_bag_times(tmp_path):
    path = tmp_path / "same.bag"
    b = BagBuilder(path)
    for k in range(4):
        b.scan("/scan", 1.0 + 0.1 * k, "laser", bag_t=5.0)  # re-written: one bag time for all
    b.close()
    assert len(read_all(path, stamps="bag")) == 1  # bag times repeat: 3 skipped
    assert len(read_all(path, stamps="nominal:10")) == 4
    with pytest.raises(RecordingError, match="bad rate"):
        open_run(path, stamps="nominal:x")
    with pytest.raises(RecordingError, match="not understood"):
        open_run(path, stampz="bag")


def test_posearray_truth_paired_by_order_with_auto_nominal_stamps(tmp_path):
    """The leg_tracker positives' shape: PoseArray with zero stamps, in the laser frame."""
    path = tmp_path / "legs.bag"
    b = BagBuilder(path)
    T = b.T
    hdr_stamps = [5.0, 5.1333, 5.2667, 20.0, 20.1333, 20.2667]  # two pieces glued together
    for k, t in enumerate(hdr_stamps):
        bag_t = 1.0 + 0.001 * k
        b.put("/leg_cluster_positions", "geometry_msgs/msg/PoseArray", T["geometry_msgs/msg/PoseArray"](
            header=b.header(0.0, "right_laser"), poses=[b.pose(1.0 + 0.2 * k, 0.1), b.pose(1.0, -0.2)]),
            bag_t)
        b.scan("/training_scan", t, "right_laser", bag_t=bag_t + 0.0001)
    b.close()
    with open_run(path) as run:
        frames = list(run)
        info = run.info
    assert info.has_truth and info.truth_kind == "legs"
    assert any("nominal:7.5" in n for n in info.notes)
    assert [f.stamp for f in frames] == pytest.approx([k / 7.5 for k in range(6)])
    # the jump of the recorded stamps (5.27 -> 20.0) is flagged
    assert ["gap" in f.flags for f in frames] == [False, False, False, True, False, False]
    assert all(f.truth.frame == "laser:right_laser" for f in frames)
    assert frames[2].truth.legs[0].x == pytest.approx(1.4)
    # the first leg moves 0.2 m per frame (1.5 m/s), the second stays put
    assert frames[2].truth.legs[0].moving is True and frames[2].truth.legs[1].moving is False
    header = read_all(path, stamps="header")
    assert [f.stamp for f in header] == pytest.approx(hdr_stamps)


PERSON_MSG = "int32 id\ngeometry_msgs/Pose pose\n"  # no header: bag time is used


def test_pose_messages_without_header_belong_from_this_scan_until_the_next(tmp_path):
    path = tmp_path / "persons.bag"
    b = BagBuilder(path, {"test_msgs/msg/Person": PERSON_MSG})
    T = b.T
    for k in range(4):
        t = 1.0 + 0.1 * k
        b.scan("/scan", t, "laser")
        if k != 2:
            for pid in (7, 8):
                b.put("/people", "test_msgs/msg/Person", T["test_msgs/msg/Person"](
                    id=pid, pose=b.pose(float(k), float(pid))), t + 0.02 + 0.01 * pid - 0.07)
    b.close()
    with pytest.raises(RecordingError, match="not 'world'"):
        open_run(path, truth_topic="/people", truth_frame="map")
    with open_run(path, truth_topic="/people", truth_frame="world") as run:
        frames = list(run)
        assert run.info.truth_kind == "persons"
    assert [f.truth is not None for f in frames] == [True, True, False, True]
    assert sorted((p.id, p.x, p.y) for p in frames[1].truth.persons) == [(7, 1.0, 7.0), (8, 1.0, 8.0)]
    assert frames[0].truth.frame == "world"


def test_posestamped_truth_in_robot_frame(tmp_path):
    path = tmp_path / "ps.bag"
    b = BagBuilder(path)
    T = b.T
    for k in range(3):
        t = 2.0 + 0.1 * k
        b.scan("/scan", t, "laser")
        b.put("/gt", "geometry_msgs/msg/PoseStamped", T["geometry_msgs/msg/PoseStamped"](
            header=b.header(t + 0.05, "base_link"), pose=b.pose(3.0, float(k))), t + 0.06)
    b.close()
    frames = read_all(path, truth_topic="/gt")
    assert [f.truth.persons[0].y for f in frames] == [0.0, 1.0, 2.0]
    assert frames[0].truth.frame == "robot"
    with pytest.raises(RecordingError, match=r"/scan \(sensor_msgs/msg/LaserScan\) has no 'pose' field"):
        open_run(path, truth_topic="/scan")


def test_corrupt_and_truncated_bags(tmp_path):
    good = tmp_path / "good.bag"
    write_run(good, make_frames(4))
    data = good.read_bytes()
    trunc = tmp_path / "trunc.bag"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=r"trunc\.bag: corrupt or truncated bag"):
        read_all(trunc)
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + bytes(np.random.default_rng(1).integers(0, 256, 5000,
                                                                                 dtype=np.uint8)))
    with pytest.raises(RecordingError, match=r"garbage\.bag: corrupt or truncated bag"):
        open_run(garbage)
    notbag = tmp_path / "text.bag"
    notbag.write_text("hello")
    with pytest.raises(RecordingError, match=r"text\.bag: not a ROS1 bag"):
        open_run(notbag)


def test_ros2_folder_without_storage_is_an_error(tmp_path):
    folder = tmp_path / "r2"
    folder.mkdir()
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(RecordingError, match=r"r2: corrupt or truncated bag"):
        open_run(folder)


def test_interrupted_bag_write_keeps_frames(tmp_path):
    frames = make_frames(6)

    def stream():
        yield from frames[:4]
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_run(tmp_path / "cut.bag", stream())
    assert len(read_all(tmp_path / "cut.bag")) == 4
    with pytest.raises(RecordingError, match="exists already"):
        write_run(tmp_path / "cut.bag", frames)
    with pytest.raises(RecordingError, match="ROS time must be >= 0"):
        write_run(tmp_path / "neg.bag", [Frame(0, -1.0, frames[0].scans)])


def test_upside_down_laser_is_mirrored_into_the_plane(tmp_path):
    path = tmp_path / "flip.bag"
    b = BagBuilder(path)
    b.tf("/tf_static", 0.0, "base_link", "laser", (0.1, 0.0, 0.3), upside_down=True)
    ranges = np.linspace(1.0, 2.0, 10)
    b.scan("/scan", 1.0, "laser", ranges=ranges)
    b.close()
    with open_run(path) as run:
        (f,) = list(run)
        assert any("upside down" in n for n in run.info.notes)
    sc = f.scans[0]
    assert sc.mount == pytest.approx((0.1, 0.0, 0.3))
    # a beam at angle a of the flipped laser: R(yaw) diag(1, -1) (r cos a, r sin a) + t
    a = -0.45 + 0.1 * np.arange(10)
    lx, ly = ranges * np.cos(a), -ranges * np.sin(a)
    c, s = math.cos(0.3), math.sin(0.3)
    want = np.column_stack((0.1 + c * lx - s * ly, s * lx + c * ly))
    assert np.allclose(sc.points_robot(), want, atol=1e-6)


def test_string_ids_are_numbered_in_order(tmp_path):
    path = tmp_path / "sid.bag"
    b = BagBuilder(path, {"test_msgs/msg/Named": "string id\ngeometry_msgs/Pose pose\n"})
    for k in range(3):
        t = 1.0 + 0.1 * k
        b.scan("/scan", t, "laser")
        for name in ("bob", "alice"):
            b.put("/named", "test_msgs/msg/Named", b.T["test_msgs/msg/Named"](
                id=name, pose=b.pose(1.0, 0.0 if name == "bob" else 1.0)), t + 0.01)
    b.close()
    frames = read_all(path, truth_topic="/named", truth_frame="robot")
    assert [sorted((p.id, p.y) for p in f.truth.persons) for f in frames] == [[(0, 0.0), (1, 1.0)]] * 3


@pytest.mark.parametrize("name", ["r2", "r2.mcap"])
def test_truncated_ros2_storage(tmp_path, name):
    write_run(tmp_path / name, make_frames(4))
    files = sorted(p for p in (tmp_path / name).iterdir() if p.name != "metadata.yaml")
    assert [p.name for p in files] == [f"{name}.db3" if name == "r2" else f"{name}.mcap"]
    data = files[0].read_bytes()
    files[0].write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=rf"{name}: corrupt or truncated bag"):
        read_all(tmp_path / name)
