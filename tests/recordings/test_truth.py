"""Ground truth: segment classes, proximity labels, frame conversions, motion inference, CSV."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from recordings.errors import RecordingError
from recordings.model import CLASS_CODES, NO_RETURN, Frame, FrameTruth, LaserScan, LegTruth, PersonTruth
from recordings.readers import open_run, write_run
from recordings.truth import (convert_truth, frame_beam_labels, infer_leg_motion,
                              label_beams_by_proximity, label_segments_by_proximity, read_truth_csv,
                              segment_true_class, to_frame, write_truth_csv)

MP, SP, SO = CLASS_CODES["mp"], CLASS_CODES["sp"], CLASS_CODES["so"]


def test_segment_true_class_majority_and_ties():
    assert segment_true_class([MP, MP, SO]) == "mp"
    assert segment_true_class([SO, SO, SP]) == "so"
    assert segment_true_class([SO, SP]) == "sp"  # tie with so: the person class
    assert segment_true_class([MP, SP, SO]) == "mp"  # three-way tie: mp first
    assert segment_true_class([SP, SP, MP, MP, SO]) == "mp"
    assert segment_true_class([NO_RETURN, NO_RETURN, SP]) == "sp"  # no-return beams ignored
    assert segment_true_class([]) == "so"
    assert segment_true_class(np.array([NO_RETURN], np.int8)) == "so"


def _labels_reference(xy, legs, radius, unknown="mp"):
    out = []
    for p in xy:
        if not np.all(np.isfinite(p)):
            out.append(NO_RETURN)
            continue
        best, code = None, SO
        for g in legs:
            d = math.hypot(p[0] - g.x, p[1] - g.y)
            if d <= radius and (best is None or d < best):
                best = d
                cls = unknown if g.moving is None else ("mp" if g.moving else "sp")
                code = CLASS_CODES[cls]
        out.append(code)
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 5), st.floats(0.05, 0.5))
def test_label_beams_matches_reference(seed, n_legs, radius):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-2, 2, (40, 2))
    xy[rng.random(40) < 0.2] = np.nan
    legs = [LegTruth(i, 0, *rng.uniform(-2, 2, 2), moving=[True, False, None][i % 3])
            for i in range(n_legs)]
    got = label_beams_by_proximity(xy, legs, radius)
    assert got.dtype == np.int8
    assert got.tolist() == _labels_reference(xy, legs, radius)


def test_label_segments_by_proximity():
    legs = [LegTruth(1, 1, 1.0, 0.0, True), LegTruth(2, 1, 1.0, 0.5, False)]
    got = label_segments_by_proximity(np.array([[1.05, 0.0], [1.0, 0.45], [3.0, 3.0]]), legs, 0.2)
    assert got == ["mp", "sp", "so"]


def _frame(truth, odometry=None, mount=(0.3, 0.1, math.pi / 2)):
    sc = LaserScan(stamp=0.0, ranges=np.full(181, 1.0), angle_min=-math.pi / 2,
                   angle_increment=math.pi / 180, range_min=0.01, range_max=20.0, mount=mount,
                   frame_id="front", topic="/scan")
    return Frame(0, 0.0, (sc,), odometry=odometry, truth=truth)


@settings(max_examples=40, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3.1, 3.1), st.floats(-3, 3), st.floats(-3, 3))
def test_frame_conversions_round_trip(x, y, th, px, py):
    tr = FrameTruth(frame="world", persons=(PersonTruth(1, px, py, True),),
                    legs=(LegTruth(2, 1, px + 0.1, py, True),), robot_pose=(x, y, th))
    f = _frame(tr)
    for target in ("robot", "laser:front"):
        conv = convert_truth(f, target)
        assert conv.frame == target
        back = convert_truth(_frame(conv), "world", robot_pose=(x, y, th))
        assert back.persons[0].x == pytest.approx(px, abs=1e-9)
        assert back.legs[0].y == pytest.approx(py, abs=1e-9)


def test_laser_frame_conversion_by_hand():
    # robot at (1, 2) facing +y; laser at (0.3, 0.1) in the robot frame, turned +90 deg
    tr = FrameTruth(frame="laser:front", legs=(LegTruth(1, 1, 1.0, 0.0, True),))
    f = _frame(tr, odometry=(1.0, 2.0, math.pi / 2))
    robot = convert_truth(f, "robot")
    assert (robot.legs[0].x, robot.legs[0].y) == pytest.approx((0.3, 1.1))
    world = convert_truth(f, "world")
    assert (world.legs[0].x, world.legs[0].y) == pytest.approx((1.0 - 1.1, 2.0 + 0.3))
    assert to_frame(f, np.array([[0.3, 1.1]]), "robot", "laser:front")[0] == pytest.approx([1.0, 0.0])
    with pytest.raises(RecordingError, match="no laser 'rear'"):
        convert_truth(f, "laser:rear")
    with pytest.raises(RecordingError, match="needs a robot pose"):
        convert_truth(_frame(tr), "world")


def test_frame_beam_labels_from_legs():
    # a leg 1 m straight ahead of the laser (laser frame) hits the middle beams
    tr = FrameTruth(frame="laser:front", legs=(LegTruth(1, 1, 1.0, 0.0, False),))
    (codes,) = frame_beam_labels(_frame(tr), radius=0.1)
    assert codes[90] == SP and codes[0] == SO
    assert set(np.flatnonzero(codes == SP)) == set(range(85, 96))  # |2 sin(a/2)| <= 0.1


def _leg_frames(speed, n=20, hz=10.0):
    frames = []
    for i in range(n):
        t = i / hz
        legs = (LegTruth(0, -1, 1.0 + speed * t, 0.0), LegTruth(1, -1, -1.0, 2.0 + 0.005 * (i % 2)))
        frames.append(Frame(i, t, (), truth=FrameTruth(frame="laser:front", legs=legs)))
    return frames


def test_infer_leg_motion():
    out = list(infer_leg_motion(_leg_frames(1.0)))
    assert len(out) == 20 and [f.index for f in out] == list(range(20))
    assert all(f.truth.legs[0].moving is True for f in out)
    assert all(f.truth.legs[1].moving is False for f in out)  # 5 mm sway is static
    slow = list(infer_leg_motion(_leg_frames(0.1)))
    assert all(f.truth.legs[0].moving is False for f in slow)
    single = list(infer_leg_motion(_leg_frames(1.0, n=1)))
    assert single[0].truth.legs[0].moving is None  # nothing to compare with


def test_infer_leg_motion_does_not_compare_across_gaps():
    frames = []
    for i in range(20):
        x = 1.0 if i < 10 else 1.5  # static in each piece, 0.5 m apart across the glue point
        frames.append(Frame(i, i / 10, (), truth=FrameTruth(frame="robot", legs=(LegTruth(0, -1, x, 0.0),)),
                            flags=("gap",) if i == 10 else ()))
    out = list(infer_leg_motion(frames))
    assert [f.truth.legs[0].moving for f in out] == [False] * 20
    glued = [Frame(f.index, f.stamp, (), truth=f.truth) for f in frames]
    assert any(f.truth.legs[0].moving for f in infer_leg_motion(glued))


CSV = """frame,stamp,kind,id,person_id,x,y,moving,frame_name
0,0.0,person,1,,2.0,0.5,1,world
0,0.0,leg,3,1,2.1,0.5,,world
2,0.2,none,,,,,,robot
"""


def test_csv_read_and_round_trip(tmp_path):
    path = tmp_path / "gt.csv"
    path.write_text(CSV)
    got = read_truth_csv(path)
    assert sorted(got) == [0, 2]
    stamp, tr = got[0]
    assert stamp == 0.0 and tr.persons == (PersonTruth(1, 2.0, 0.5, True),)
    assert tr.legs == (LegTruth(3, 1, 2.1, 0.5, None),)
    assert got[2][1].frame == "robot" and not got[2][1].persons
    frames = [Frame(i, 0.1 * i, (), truth=got[i][1] if i in got else None) for i in range(3)]
    out = tmp_path / "out.csv"
    assert write_truth_csv(out, frames) == 3
    again = read_truth_csv(out)
    assert {k: v[1].persons for k, v in again.items()} == {k: v[1].persons for k, v in got.items()}
    assert again[0][1].legs == got[0][1].legs


@pytest.mark.parametrize("row, match", [
    ("0,0.0,car,1,,2.0,0.5,1,world", r"line 2, field 'kind': 'car'"),
    ("x,0.0,person,1,,2.0,0.5,1,world", r"line 2, field 'frame': 'x' is not an integer"),
    ("0,0.0,person,1,,nan,0.5,1,world", r"line 2, field 'x': 'nan' is not finite"),
    ("0,0.0,person,1,,2.0,0.5,yes,world", r"line 2, field 'moving'"),
    ("0,0.0,person,1,,2.0,0.5,1,mars", r"line 2, field 'frame_name': 'mars'"),
    ("0,0.0,person,1,,2.0", r"line 2: 6 columns, expected 9"),
    ("0,0.0,person,,,2.0,0.5,1,world", r"line 2, field 'id': empty"),
])
def test_csv_bad_rows(tmp_path, row, match):
    path = tmp_path / "bad.csv"
    path.write_text(CSV.splitlines()[0] + "\n" + row + "\n")
    with pytest.raises(RecordingError, match=match):
        read_truth_csv(path)


def test_csv_missing_columns_and_file(tmp_path):
    path = tmp_path / "cols.csv"
    path.write_text("frame,kind,x\n0,person,1\n")
    with pytest.raises(RecordingError, match=r"line 1: missing column\(s\) id, y, moving, frame_name"):
        read_truth_csv(path)
    with pytest.raises(RecordingError, match="no such truth CSV"):
        read_truth_csv(tmp_path / "none.csv")


def test_truth_csv_option_of_open_run(tmp_path):
    sc = LaserScan(stamp=0.0, ranges=np.full(10, 2.0), angle_min=-0.5, angle_increment=0.1,
                   range_min=0.1, range_max=5.0)
    frames = [Frame(i, 0.1 * i, (sc,), odometry=(0.0, 0.0, 0.0)) for i in range(4)]
    write_run(tmp_path / "r.npz", frames)
    (tmp_path / "gt.csv").write_text(CSV)
    with open_run(tmp_path / "r.npz", truth_csv=tmp_path / "gt.csv") as run:
        got = list(run)
        assert run.info.has_truth and run.info.truth_kind == "legs"
    assert [f.truth is not None for f in got] == [True, False, True, False]
    assert got[0].truth.persons[0].id == 1
