"""The oracle detector: the legs the ground truth says are visible (issue 7).

Fed to the tracker instead of the QFTR detector (``qftrack track RUN --detector truth``)
it separates tracker errors from detector errors. This is an application-side helper: it
reads :class:`recordings.model.Frame` truth, which the tracking core never does.
"""

from __future__ import annotations


import numpy as np

from recordings.model import Frame, FrameTruth, Pose, PersonTruth, compose_poses, transform_points
from tracker.errors import TrackerError
from tracker.types import LegMeasurement

__all__ = ["RecentTruth", "truth_legs", "truth_persons", "truth_to_world"]




def truth_to_world(frame: Frame, pose: Pose | None = None) -> Pose:
    """The pose mapping the frame's truth coordinates into the world frame.

    ``"world"`` → identity; ``"robot"`` → the robot pose (``pose``, else the truth's
    ``robot_pose``); ``"laser:<frame_id>"`` → robot pose ∘ that laser's mount.
    """
    truth = _truth(frame)
    if truth.frame == "world":
        return (0.0, 0.0, 0.0)
    robot = pose if pose is not None else truth.robot_pose
    if robot is None:
        raise TrackerError(f"frame {frame.index}: field 'truth.frame': truth in frame "
                           f"{truth.frame!r} needs a robot pose (none given, none in the truth)")
    robot = (float(robot[0]), float(robot[1]), float(robot[2]))
    if truth.frame == "robot":
        return robot
    if truth.frame.startswith("laser:"):
        frame_id = truth.frame[len("laser:"):]
        for scan in frame.scans:
            if scan.frame_id == frame_id:
                return compose_poses(robot, scan.mount)
        raise TrackerError(f"frame {frame.index}: field 'truth.frame': no scan has frame_id "
                           f"{frame_id!r}")
    raise TrackerError(f"frame {frame.index}: field 'truth.frame': unknown frame {truth.frame!r}")


def _truth(frame: Frame) -> FrameTruth:
    if frame.truth is None:
        raise TrackerError(f"frame {frame.index}: field 'truth': the oracle detector needs "
                           "ground truth and this frame has none")
    return frame.truth


def _cls(moving: bool | None) -> str | None:
    return None if moving is None else ("mp" if moving else "sp")


def truth_legs(frame: Frame, pose: Pose | None = None) -> list[LegMeasurement]:
    """The visible legs of ``frame`` in the world frame, with their true classes.

    Each :class:`LegMeasurement` has ``cls`` ``'mp'``/``'sp'`` from the leg's ``moving``
    flag (None when unknown), ``score`` 1, and the :class:`recordings.model.LegTruth` as
    ``segment``. ``pose`` is the robot pose in the world frame, used when the truth is in
    the robot or a laser frame (default: the truth's own ``robot_pose``).
    """
    truth = _truth(frame)
    legs = [leg for leg in truth.legs if leg.visible]
    if not legs:
        return []
    T = truth_to_world(frame, pose)
    xy = transform_points(T, np.array([(leg.x, leg.y) for leg in legs], dtype=np.float64))
    return [LegMeasurement(float(p[0]), float(p[1]), _cls(leg.moving), 1.0, segment=leg)
            for p, leg in zip(xy, legs)]


def truth_persons(frame: Frame, pose: Pose | None = None, *,
                  visible_only: bool = False) -> list[PersonTruth]:
    """The persons of ``frame`` in the world frame (what the metrics compare tracks with).

    With ``visible_only`` only persons with at least one visible leg are kept (persons the
    sensor cannot see at all are then neither required nor counted).
    """
    truth = _truth(frame)
    persons = list(truth.persons)
    if visible_only:
        seen = {leg.person_id for leg in truth.legs if leg.visible}
        persons = [p for p in persons if p.id in seen]
    if not persons:
        return []
    T = truth_to_world(frame, pose)
    xy = transform_points(T, np.array([(p.x, p.y) for p in persons], dtype=np.float64))
    return [PersonTruth(p.id, float(q[0]), float(q[1]), p.moving) for p, q in zip(persons, xy)]


class RecentTruth:
    """The persons to evaluate against: those seen (a visible leg) within the last ``seconds``.

    A person the sensor has not seen for longer cannot be asked of a tracker; one hidden
    for a moment still can (a coasting track on it is right, not a false positive).
    Feed frames in order with :meth:`persons`.
    """

    def __init__(self, seconds: float = 1.0):
        self.seconds = float(seconds)
        self._last_seen: dict[int, float] = {}

    def persons(self, frame: Frame, pose: Pose | None = None) -> list[PersonTruth]:
        truth = _truth(frame)
        for leg in truth.legs:
            if leg.visible:
                self._last_seen[leg.person_id] = frame.stamp
        keep = {pid for pid, t in self._last_seen.items() if frame.stamp - t <= self.seconds + 1e-9}
        return [p for p in truth_persons(frame, pose) if p.id in keep]
