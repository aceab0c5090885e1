"""The shipped hand-made rule base separates moving legs from static objects (simulated office)."""

from __future__ import annotations

import numpy as np

from detection.detector import PeopleDetector
from detection.qftr import MP, QFTRClassifier
from detection.rules import handmade_rules_path, load_rules
from recordings.simulate import simulate


def test_handmade_rules_separate_moving_legs_from_static_objects() -> None:
    base = load_rules(handmade_rules_path())
    detector = PeopleDetector(classifier=QFTRClassifier(base))
    true: list[str | None] = []
    pred: list[str | None] = []
    for frame in simulate("office", seed=3, duration=15.0):
        det = detector.detect(frame, frame.truth.robot_pose)
        for k in det.candidate_index:
            seg = det.segments[int(k)]
            true.append(seg.true_class)
            pred.append(seg.pred_class)
    t = np.array(true, dtype=object)
    p = np.array(pred, dtype=object)
    moving, static = t == "mp", t == "so"
    assert moving.sum() > 100 and static.sum() > 1000  # the scenario has both
    recall = np.mean(p[moving] == "mp")
    false_alarm = np.mean(p[static] == "mp")
    precision = np.sum(p[moving] == "mp") / max(1, np.sum(p[moving | static] == "mp"))
    # tuned on seed 1; measured on seed 3 (2026-12-13): recall ≈ 0.8, false alarms ≈ 0.2 %
    assert recall >= 0.5, recall
    assert false_alarm <= 0.02, false_alarm
    assert precision >= 0.9, precision
    assert set(p[~moving & ~static]) <= {"mp", "so"}  # no sp rule in the hand-made base
    assert int(MP) in base.rules.cls
