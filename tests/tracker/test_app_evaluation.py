"""Evaluation details: persons made of unlabelled legs, persons unseen for long not asked for."""

from __future__ import annotations

import pytest

from recordings.model import Frame, FrameTruth, LegTruth, PersonTruth
from tracker.app.evaluation import StreamingEvaluator, _persons_from_legs


def test_unlabelled_legs_pair_into_persons():
    legs = [LegTruth(0, -1, 1.0, 0.0, True), LegTruth(1, -1, 1.2, 0.1, True),
            LegTruth(2, -1, 4.0, 0.0, False)]
    persons = sorted(_persons_from_legs(legs), key=lambda p: p.x)
    assert len(persons) == 2
    assert persons[0].x == pytest.approx(1.1) and persons[0].y == pytest.approx(0.05)
    assert persons[0].moving is True and persons[1].moving is False
    assert persons[1].x == pytest.approx(4.0)


def test_labelled_legs_average_per_person():
    legs = [LegTruth(0, 7, 1.0, 0.0), LegTruth(1, 7, 1.4, 0.0), LegTruth(2, 8, 1.2, 0.1)]
    persons = {p.id: p for p in _persons_from_legs(legs)}
    assert set(persons) == {7, 8} and persons[7].x == pytest.approx(1.2)


def _frame(k, visible):
    legs = (LegTruth(0, 1, 1.0, 0.0, True, visible=visible), LegTruth(1, 1, 1.2, 0.0, True, visible=visible))
    truth = FrameTruth("world", persons=(PersonTruth(1, 1.1, 0.0, True),), legs=legs,
                       robot_pose=(0.0, 0.0, 0.0))
    return Frame(k, 0.1 * k, (), (0.0, 0.0, 0.0), truth)


def test_a_person_unseen_for_longer_than_the_window_is_not_asked_for():
    ev = StreamingEvaluator(seen_within=1.0)
    # seen at t = 0, hidden from t = 0.1 on: asked for until t = 1.0, not after
    for k in range(16):
        f = _frame(k, visible=(k == 0))
        ev.add_frame(f, (0.0, 0.0, 0.0), [PersonTruth(1, 1.1, 0.0, True)], [], [])
    m = ev.metrics()
    assert m["misses"] == 11  # frames 0..10 (t <= 1.0 s)
