"""ATE, RPE and the Kümmerle relation error against hand-computed values; relations files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odometry import OdometryError
from odometry.metrics import LOCAL_SPAN_S, align_se2, ate, relation_error, rpe
from odometry.relations import Relations, load_relations, match_stamps
from odometry.se2 import Pose2D, compose_arrays

STAMPS = np.array([0.0, 1.0, 12.0])
POSES = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, math.pi / 2]])


def write_relations(tmp_path, lines):
    p = tmp_path / "run.relations"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_relation_error_by_hand(tmp_path):
    # 0→1: measured 1.2 m straight ahead, estimated 1.0 m: 0.2 m, 0°.
    # 1→12: estimated (0, 1, 90°), measured (0, 1, 90° + 0.05 rad): 0 m, 0.05 rad.
    path = write_relations(tmp_path, [
        "0.0 1.0 1.2 0.0 0 0 0 0.0",
        f"1.0 12.0 0.0 1.0 0 0 0 {math.pi / 2 + 0.05}",
    ])
    rel = load_relations(path)
    local = relation_error(STAMPS, POSES, rel, max_span=LOCAL_SPAN_S)
    assert local.count == 1
    assert local.trans_mean_m == pytest.approx(0.2, abs=1e-12)
    assert local.rot_mean_deg == pytest.approx(0.0, abs=1e-12)
    every = relation_error(STAMPS, POSES, rel)
    assert every.count == 2
    assert every.trans_mean_m == pytest.approx(0.1, abs=1e-12)
    assert every.rot_mean_deg == pytest.approx(math.degrees(0.05) / 2, abs=1e-9)
    assert every.to_dict() == {"trans_mean_m": every.trans_mean_m,
                               "rot_mean_deg": every.rot_mean_deg, "count": 2}


def test_relation_error_matches_within_tolerance(tmp_path):
    path = write_relations(tmp_path, ["0.0004 0.9996 1.0 0.0 0 0 0 0.0"])
    r = relation_error(STAMPS, POSES, load_relations(path), tolerance=1e-3)
    assert r.count == 1 and r.trans_mean_m == pytest.approx(0.0, abs=1e-12)


def test_relations_matching_no_scan_say_how_many_matched(tmp_path):
    path = write_relations(tmp_path, ["0.5 1.5 1.0 0 0 0 0 0", "100.0 101.0 1.0 0 0 0 0 0"])
    with pytest.raises(OdometryError, match=r"run.relations: 0 of 2 relations matched"):
        relation_error(STAMPS, POSES, load_relations(path))
    # one matches in full but it is not local
    path = write_relations(tmp_path, ["1.0 12.0 0 1 0 0 0 1.5707963", "0.5 1.5 1.0 0 0 0 0 0"])
    with pytest.raises(OdometryError, match=r"1 of 2 relations matched .* 0 usable with t2 - t1 < 10 s"):
        relation_error(STAMPS, POSES, load_relations(path), max_span=10.0)


@pytest.mark.parametrize("line, message", [
    ("1 2 3", r"line 1: 3 values, expected 8"),
    ("1 2 x 0 0 0 0 0", r"line 1, field 'x': 'x' is not a number"),
    ("1 2 0 0 0 0 0 nan", r"line 1, field 'yaw': 'nan' is not finite"),
])
def test_bad_relations_files(tmp_path, line, message):
    path = write_relations(tmp_path, ["# comment", line])
    with pytest.raises(OdometryError, match=message.replace("line 1", "line 2")):
        load_relations(path)


def test_missing_and_empty_relations_files(tmp_path):
    with pytest.raises(OdometryError, match="cannot read relations file"):
        load_relations(tmp_path / "nope.relations")
    with pytest.raises(OdometryError, match="no relations in the file"):
        load_relations(write_relations(tmp_path, ["# only a comment"]))


def test_match_stamps_nearest():
    s = np.array([0.0, 1.0, 2.0])
    assert match_stamps(s, np.array([0.9995, 1.6, -0.0001, 2.0]), 1e-3).tolist() == [1, -1, 0, 2]
    assert match_stamps(np.array([5.0]), np.array([5.0, 6.0]), 1e-3).tolist() == [0, -1]


def test_ate_by_hand():
    ref = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], dtype=float)
    est = ref + [0.3, 0.4, 0.0]
    assert ate(est, ref, align=False) == pytest.approx(0.5)
    assert ate(est, ref) == pytest.approx(0.0, abs=1e-12)
    one_off = ref.copy()
    one_off[2, 1] = 1.0
    assert ate(one_off, ref, align=False) == pytest.approx(0.5)


def test_alignment_recovers_a_rigid_motion():
    rng = np.random.default_rng(3)
    ref = np.column_stack((rng.uniform(-5, 5, (30, 2)), rng.uniform(-3, 3, 30)))
    motion = np.array([2.0, -1.0, 0.7])
    est = compose_arrays(np.broadcast_to(Pose2D(*motion).inverse(), ref.shape), ref)
    assert np.allclose(align_se2(est, ref), motion, atol=1e-9)
    assert ate(est, ref) == pytest.approx(0.0, abs=1e-9)
    assert ate(est, ref, align=False) > 1.0


def test_rpe_by_hand():
    ref = np.array([[k, 0, 0] for k in range(5)], dtype=float)
    # every estimated step is (1.1 m, 0, 0.02 rad), every true step (1 m, 0, 0):
    # error (1 m)⁻¹ · (1.1 m, 0.02 rad) = (0.1 m, 0.02 rad)
    est = [Pose2D()]
    for _ in range(4):
        est.append(est[-1] @ Pose2D(1.1, 0.0, 0.02))
    est = np.array(est)
    t, r = rpe(est, ref)
    assert t == pytest.approx(0.1, abs=1e-12)
    assert r == pytest.approx(math.degrees(0.02), abs=1e-9)
    t2, _ = rpe(est, ref, delta=2)
    assert t2 > t


def test_metric_inputs_are_checked():
    with pytest.raises(OdometryError, match=r"\(3, 3\) and true poses \(2, 3\)"):
        ate(np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(OdometryError, match="NaN"):
        ate(np.full((2, 3), np.nan), np.zeros((2, 3)))
    with pytest.raises(OdometryError, match="delta 0"):
        rpe(np.zeros((3, 3)), np.zeros((3, 3)), delta=0)
    rel = Relations(np.zeros(1), np.ones(1), np.zeros((1, 3)))
    with pytest.raises(OdometryError, match="stamps for poses"):
        relation_error(np.zeros(2), np.zeros((3, 3)), rel)
