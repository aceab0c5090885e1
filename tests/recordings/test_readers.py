"""Format detection, write_run dispatch, the frame assembler, and the simulated round trip."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from recordings.errors import RecordingError
from recordings.model import Frame, FrameTruth, LaserScan, PersonTruth, RunInfo
from recordings._assemble import FrameAssembler, OdomEvent, ScanEvent, TruthEvent, interpolate_pose
from tests.recordings.frames import frame_differences
from recordings.readers import detect_format, open_run, write_run


def scan(t: float, topic: str = "/a", n: int = 5) -> LaserScan:
    return LaserScan(stamp=t, ranges=np.full(n, 1.0), angle_min=0.0, angle_increment=0.1,
                     range_min=0.1, range_max=5.0, frame_id=topic.strip("/"), topic=topic)


def test_detect_format(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        detect_format(tmp_path / "missing.bag")
    (tmp_path / "empty.npz").write_bytes(b"")
    with pytest.raises(RecordingError, match="empty file"):
        detect_format(tmp_path / "empty.npz")
    (tmp_path / "x.npz").write_bytes(b"hello world")
    with pytest.raises(RecordingError, match=r"x\.npz: not an \.npz archive"):
        detect_format(tmp_path / "x.npz")
    (tmp_path / "data.bin").write_bytes(b"\x00\x01binary")
    with pytest.raises(RecordingError, match="unknown run format"):
        open_run(tmp_path / "data.bin")
    (tmp_path / "log.txt").write_text("FLASER 1 1.0 0 0 0 0 0 0 1.0 h 1.0\n")
    assert detect_format(tmp_path / "log.txt") == "carmen"
    (tmp_path / "a.bag").write_bytes(b"#ROSBAG V2.0\n")
    assert detect_format(tmp_path / "a.bag") == "ros1"
    (tmp_path / "folder").mkdir()
    with pytest.raises(RecordingError, match="not a ROS2 bag"):
        detect_format(tmp_path / "folder")
    (tmp_path / "folder" / "metadata.yaml").write_text("x: 1\n")
    assert detect_format(tmp_path / "folder") == "ros2"
    (tmp_path / "folder" / "folder_0.db3").write_bytes(b"")
    assert detect_format(tmp_path / "folder" / "folder_0.db3") == "ros2"
    assert detect_format(tmp_path / "folder" / "metadata.yaml") == "ros2"


def test_write_run_dispatch(tmp_path):
    frames = [Frame(i, 0.1 * i, (scan(0.1 * i),), odometry=(0.0, 0.0, 0.0)) for i in range(3)]
    with pytest.raises(RecordingError, match=r"cannot tell the format to write from the suffix '\.csv'"):
        write_run(tmp_path / "x.csv", frames)
    for name, fmt in (("a.npz", "npz"), ("b.bag", "ros1"), ("c", "ros2"), ("d.mcap", "ros2")):
        assert write_run(tmp_path / name, frames) == 3
        assert detect_format(tmp_path / name) == fmt
        if fmt == "ros2":  # the folder, its storage file or its metadata.yaml
            inner = sorted(p for p in (tmp_path / name).iterdir() if p.name != "metadata.yaml")
            for p in (inner[0], tmp_path / name / "metadata.yaml"):
                with open_run(p) as run:
                    assert len(list(run)) == 3
        with pytest.raises(RecordingError, match="exists already"):
            write_run(tmp_path / name, frames)
    with pytest.raises(RecordingError, match="does not exist"):
        write_run(tmp_path / "nofolder" / "x.npz", frames)
    with pytest.raises(RecordingError, match=r"chunk_size not understood by the writer of \.bag"):
        write_run(tmp_path / "e.bag", frames, chunk_size=2)


def test_package_exports_open_and_write():
    code = ("import recordings, recordings.readers as r; "
            "assert recordings.open_run and recordings.write_run and recordings.segment_true_class; "
            "print(recordings.segment_true_class([1, 1, 0]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "mp"


def test_interpolate_pose_wraps_the_short_way():
    p = interpolate_pose((0.0, 0.0, 3.0), (2.0, 0.0, -3.0), 0.5)
    assert p[0] == pytest.approx(1.0)
    assert math.cos(p[2]) == pytest.approx(-1.0, abs=1e-3)  # through pi, not through 0


def _assemble(events, **kw):
    info = RunInfo(path="mem", format="test")
    asm = FrameAssembler(path="mem", info=info, primary="/a", **kw)
    return list(asm.frames(events)), info


def test_assembler_time_pairing_from_this_scan_until_the_next():
    ev = []
    for k in range(4):
        t = 1.0 + 0.1 * k
        ev.append(ScanEvent("/a", t, scan(t), k))
        ev.append(TruthEvent(t + 0.05, k, FrameTruth(persons=(PersonTruth(k, 0.0, 0.0),))))
    ev.insert(0, TruthEvent(0.5, 99, FrameTruth(persons=(PersonTruth(99, 0.0, 0.0),))))
    frames, _ = _assemble(ev, truth_pairing="time")
    assert [sorted(p.id for p in f.truth.persons) for f in frames] == [[0, 99], [1], [2], [3]]


def test_assembler_order_pairing_survives_skipped_frames():
    stamps = [1.0, 1.1, 1.05, 1.2]
    ev = []
    for k, t in enumerate(stamps):
        ev.append(TruthEvent(0.0, k, FrameTruth(persons=(PersonTruth(k, 0.0, 0.0),))))
        ev.append(ScanEvent("/a", t, scan(t), k))
    frames, info = _assemble(ev, truth_pairing="order")
    assert [f.truth.persons[0].id for f in frames] == [0, 1, 3]
    assert [f.index for f in frames] == [0, 1, 2]
    assert info.frames == 3 and any("1 frame(s) skipped" in n for n in info.notes)


def test_assembler_odometry_interpolation_and_tolerance():
    ev = [OdomEvent(0.0, (0.0, 0.0, 0.0)), OdomEvent(1.0, (1.0, 2.0, 0.5))]
    ev += [ScanEvent("/a", t, scan(t), k) for k, t in enumerate([0.25, 1.0, 1.5, 3.0])]
    frames, _ = _assemble(sorted(ev, key=lambda e: e.t), has_odometry=True)
    assert frames[0].odometry == pytest.approx((0.25, 0.5, 0.125))
    assert frames[1].odometry == (1.0, 2.0, 0.5)  # exact at a message time
    assert frames[2].odometry == (1.0, 2.0, 0.5)  # within 1 s after the last: nearest
    assert frames[3].odometry is None and frames[3].flags == ("no_odometry",)


@pytest.mark.parametrize("lasers", ["360", "dual"])
def test_simulated_run_round_trips_through_all_formats(tmp_path, lasers):
    """The issue's done-criterion: a simulated run written to .npz, ROS1 and ROS2 reads back
    identical (bags: ranges and angles at float32, the precision of a LaserScan)."""
    sim = pytest.importorskip("recordings.simulate")
    frames = list(sim.simulate("office", seed=1, duration=2, lasers=lasers))
    assert len(frames[0].scans) == (1 if lasers == "360" else 2)
    assert len(frames) > 10 and frames[0].truth is not None
    assert frames[0].truth.beam_class is not None
    for name in ("sim.npz", "sim.bag", "sim_ros2", "sim.mcap"):
        assert write_run(tmp_path / name, frames) == len(frames)
        with open_run(tmp_path / name) as run:
            back = list(run)
            assert run.info.has_truth and run.info.has_odometry
            assert run.info.lasers[0].beams == frames[0].scans[0].beams
        assert len(back) == len(frames)
        f32 = not name.endswith(".npz")
        for a, b in zip(frames, back):
            assert frame_differences(a, b, float32=f32, atol=0.0 if not f32 else 1e-9) == [], name
        # merged scans (what detection sees) agree too
        ma, mb = frames[5].merged(), back[5].merged()
        assert np.array_equal(ma.beam_class, mb.beam_class)
        assert np.allclose(ma.xy, mb.xy, equal_nan=True, atol=1e-5)


def _frames_for_fuzz(n: int = 6) -> list[Frame]:
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        sc = LaserScan(stamp=0.1 * i, ranges=rng.uniform(0.2, 5, 40), angle_min=-1.0,
                       angle_increment=0.05, range_min=0.1, range_max=6.0, frame_id="laser",
                       topic="/scan")
        tr = FrameTruth(persons=(PersonTruth(1, 1.0, 0.1 * i, True),), robot_pose=(0.0, 0.0, 0.0),
                        beam_class=(rng.integers(-1, 3, 40).astype(np.int8),))
        out.append(Frame(i, 0.1 * i, (sc,), odometry=(0.1 * i, 0.0, 0.0), truth=tr))
    return out


@pytest.mark.parametrize("name", ["f.npz", "f.bag", "f.clf"])
def test_damaged_files_give_recording_errors_only(tmp_path, name):
    """Random byte damage never escapes as anything but a RecordingError (or reads)."""
    src = tmp_path / ("src" + name[1:])
    if name.endswith(".clf"):
        lines = [f"FLASER 40 {' '.join(['1.50'] * 40)} 0 0 0 {0.1 * k} 0 0 {1 + 0.1 * k:.6f} h {0.1 * k:.6f}"
                 for k in range(20)]
        src.write_text("\n".join(lines) + "\n")
    else:
        write_run(src, _frames_for_fuzz(), **({"chunk_size": 2} if name.endswith(".npz") else {}))
    data = src.read_bytes()
    outcomes = {"ok": 0, "error": 0}
    for seed in range(40):
        rng = np.random.default_rng(seed)
        b = bytearray(data)
        for _ in range(int(rng.integers(1, 20))):
            b[int(rng.integers(13, len(b)))] = int(rng.integers(0, 256))
        path = tmp_path / f"{seed}{name}"
        path.write_bytes(bytes(b))
        try:
            with open_run(path) as run:
                for f in run:
                    f.merged()
            outcomes["ok"] += 1
        except RecordingError as exc:
            assert str(path) in str(exc)
            outcomes["error"] += 1
    assert outcomes["error"] > 0
