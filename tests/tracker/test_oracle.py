"""The oracle detector: visible legs in the world frame with their true classes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from recordings.model import Frame, FrameTruth, LaserScan, LegTruth, PersonTruth
from tracker import TrackerError
from tracker.app.oracle import RecentTruth, truth_legs, truth_persons


def make_frame(frame: str = "world", robot=(0.0, 0.0, 0.0), index: int = 0, stamp: float = 0.0,
               visible=(True, False, True)) -> Frame:
    scan = LaserScan(stamp, np.ones(4), 0.0, 0.1, 0.1, 10.0, mount=(0.2, 0.0, math.pi),
                     frame_id="front")
    legs = (LegTruth(0, 0, 1.0, 0.0, True, 0.06, visible[0]),
            LegTruth(1, 0, 1.0, 0.3, True, 0.06, visible[1]),
            LegTruth(2, 1, 3.0, 1.0, False, 0.06, visible[2]))
    persons = (PersonTruth(0, 1.0, 0.15, True), PersonTruth(1, 3.0, 1.1, False))
    return Frame(index, stamp, (scan,), truth=FrameTruth(frame, persons, legs, robot))


def test_world_truth_gives_visible_legs_with_classes():
    legs = truth_legs(make_frame())
    assert [(m.x, m.y, m.cls, m.score) for m in legs] == [(1.0, 0.0, "mp", 1.0), (3.0, 1.0, "sp", 1.0)]
    assert legs[0].segment.id == 0


def test_robot_and_laser_truth_are_converted_with_the_pose():
    pose = (2.0, 1.0, math.pi / 2)
    legs = truth_legs(make_frame("robot"), pose=pose)
    np.testing.assert_allclose([(m.x, m.y) for m in legs], [(2.0, 2.0), (1.0, 4.0)], atol=1e-12)
    # the truth's own robot pose when none is given
    legs = truth_legs(make_frame("robot", robot=pose))
    np.testing.assert_allclose([(m.x, m.y) for m in legs], [(2.0, 2.0), (1.0, 4.0)], atol=1e-12)
    # laser "front" is mounted at (0.2, 0) looking backwards
    legs = truth_legs(make_frame("laser:front", robot=(0.0, 0.0, 0.0)))
    np.testing.assert_allclose([(m.x, m.y) for m in legs], [(-0.8, 0.0), (-2.8, -1.0)], atol=1e-12)
    persons = truth_persons(make_frame("robot"), pose=pose)
    np.testing.assert_allclose([(p.x, p.y) for p in persons], [(1.85, 2.0), (0.9, 4.0)], atol=1e-12)


def test_oracle_errors_name_the_frame_and_field():
    with pytest.raises(TrackerError, match=r"frame 4: field 'truth': .*no"):
        truth_legs(Frame(4, 0.0, ()))
    with pytest.raises(TrackerError, match=r"frame 0: field 'truth.frame': .*needs a robot pose"):
        truth_legs(make_frame("robot", robot=None))
    with pytest.raises(TrackerError, match="no scan has frame_id 'rear'"):
        truth_legs(make_frame("laser:rear"))


def test_recent_truth_keeps_persons_seen_within_the_window():
    rt = RecentTruth(seconds=0.25)
    assert [p.id for p in rt.persons(make_frame(stamp=0.0))] == [0, 1]
    hidden = (False, False, True)
    assert [p.id for p in rt.persons(make_frame(stamp=0.2, visible=hidden))] == [0, 1]
    assert [p.id for p in rt.persons(make_frame(stamp=0.3, visible=hidden))] == [1]
    assert [p.id for p in truth_persons(make_frame(visible=hidden), visible_only=True)] == [1]
