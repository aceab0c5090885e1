"""ROS messages of qftrack's bags: the types, and conversions between messages and the model.

The ``rosbags`` typestores used to write (ROS1 Noetic, ROS2 Humble) with qftrack's own
ground-truth message ``qftrack_msgs/msg/FrameTruth`` registered (:func:`typestore_for`),
headings to and from quaternions, header stamps, the position of any pose-carrying
message, and :class:`recordings.model.FrameTruth` to and from the truth message.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from recordings.model import Frame, FrameTruth, LegTruth, PersonTruth

__all__ = ["QFTRACK_TRUTH_TYPE", "QFTRACK_TRUTH_TOPIC", "LASER_TYPE", "ODOM_TYPE", "TF_TYPE",
           "POSEARRAY_TYPE", "typestore_for", "bag_errors", "yaw_of", "quaternion_of",
           "header_stamp", "xy_of", "truth_from_msg", "truth_to_msg"]

QFTRACK_TRUTH_TYPE = "qftrack_msgs/msg/FrameTruth"
QFTRACK_TRUTH_TOPIC = "/qftrack/truth"
LASER_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"
TF_TYPE = "tf2_msgs/msg/TFMessage"
POSEARRAY_TYPE = "geometry_msgs/msg/PoseArray"

# qftrack's ground-truth message (ROS1 .msg syntax; registered in the bag's typestore).
_MSGS = {
    "qftrack_msgs/msg/PersonTruth": "int32 id\nfloat64 x\nfloat64 y\nint8 moving\n",
    "qftrack_msgs/msg/LegTruth": ("int32 id\nint32 person_id\nfloat64 x\nfloat64 y\nint8 moving\n"
                                  "float64 radius\nbool visible\n"),
    "qftrack_msgs/msg/BeamTruth": "int8[] beam_class\nint32[] beam_object\n",
    QFTRACK_TRUTH_TYPE: (
        "# ground truth of one qftrack frame (recordings.model.FrameTruth)\n"
        "std_msgs/Header header\n"
        "bool has_truth\n"
        "string frame\n"
        "qftrack_msgs/PersonTruth[] persons\n"
        "qftrack_msgs/LegTruth[] legs\n"
        "bool has_robot_pose\n"
        "float64[3] robot_pose\n"
        "bool has_beam_class\n"
        "bool has_beam_object\n"
        "qftrack_msgs/BeamTruth[] beams\n"
        "string[] flags\n"
        "bool has_odometry\n"),
}

_TYPESTORES: dict[int, Any] = {}


def typestore_for(ros: int) -> Any:
    """The rosbags typestore used to write (ROS1 Noetic or ROS2 Humble) + qftrack's types."""
    if ros not in _TYPESTORES:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        store = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
        types: dict[str, Any] = {}
        for name, text in _MSGS.items():
            types.update(get_types_from_msg(text, name))
        if TF_TYPE not in store.types:  # the Noetic store lacks tf2_msgs
            types.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms\n", TF_TYPE))
        store.register(types)
        _TYPESTORES[ros] = store
    return _TYPESTORES[ros]


def bag_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as R1Error
    from rosbags.rosbag2 import ReaderError as R2Error
    from rosbags.serde import SerdeError

    return (AnyReaderError, R1Error, R2Error, SerdeError, struct.error, ValueError, KeyError,
            IndexError, EOFError, UnicodeDecodeError, OSError, AssertionError, TypeError)


def yaw_of(q: Any) -> float:
    """Heading (rad) of a quaternion message (rotation about z)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion_of(theta: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``theta`` about z."""
    return 0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0)


def header_stamp(header: Any) -> float:
    """A ROS header's stamp (s)."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def xy_of(msg: Any) -> tuple[float, float] | None:
    """(x, y) of a pose-carrying message or field (Pose, PoseWithCovariance, Point, x/y)."""
    obj = msg
    for _ in range(4):
        if hasattr(obj, "position"):
            return float(obj.position.x), float(obj.position.y)
        if hasattr(obj, "pose"):
            obj = obj.pose
            continue
        if hasattr(obj, "x") and hasattr(obj, "y"):
            return float(obj.x), float(obj.y)
        return None
    return None


def truth_from_msg(msg: Any) -> FrameTruth:
    """The :class:`FrameTruth` of a ``qftrack_msgs/msg/FrameTruth`` message."""
    def moving(v: int) -> bool | None:
        return None if v < 0 else bool(v)

    persons = tuple(PersonTruth(int(p.id), float(p.x), float(p.y), moving(int(p.moving)))
                    for p in msg.persons)
    legs = tuple(LegTruth(int(g.id), int(g.person_id), float(g.x), float(g.y), moving(int(g.moving)),
                          None if math.isnan(g.radius) else float(g.radius), bool(g.visible))
                 for g in msg.legs)
    rp = tuple(float(v) for v in msg.robot_pose) if msg.has_robot_pose else None
    bc = tuple(np.asarray(b.beam_class, dtype=np.int8) for b in msg.beams) if msg.has_beam_class else None
    bo = tuple(np.asarray(b.beam_object, dtype=np.int32) for b in msg.beams) \
        if msg.has_beam_object else None
    return FrameTruth(frame=msg.frame, persons=persons, legs=legs, robot_pose=rp,  # type: ignore[arg-type]
                      beam_class=bc, beam_object=bo)


def truth_to_msg(T: Any, header: Any, frame: Frame) -> Any:
    """The ``qftrack_msgs/msg/FrameTruth`` message of a frame (``T``: the typestore's types;
    ``header``: the message's, its ``frame_id`` the truth's frame)."""
    tr = frame.truth

    def mv(v: bool | None) -> int:
        return -1 if v is None else int(bool(v))

    persons = [] if tr is None else [
        T["qftrack_msgs/msg/PersonTruth"](id=p.id, x=float(p.x), y=float(p.y), moving=mv(p.moving))
        for p in tr.persons]
    legs = [] if tr is None else [
        T["qftrack_msgs/msg/LegTruth"](id=g.id, person_id=g.person_id, x=float(g.x),
                                       y=float(g.y), moving=mv(g.moving),
                                       radius=math.nan if g.radius is None else float(g.radius),
                                       visible=bool(g.visible))
        for g in tr.legs]
    beams = []
    bc = tr.beam_class if tr is not None else None
    bo = tr.beam_object if tr is not None else None
    if bc is not None or bo is not None:
        for k, sc in enumerate(frame.scans):
            beams.append(T["qftrack_msgs/msg/BeamTruth"](
                beam_class=np.asarray(bc[k] if bc is not None else [], dtype=np.int8),
                beam_object=np.asarray(bo[k] if bo is not None else [], dtype=np.int32)))
    rp = tr.robot_pose if tr is not None else None
    return T[QFTRACK_TRUTH_TYPE](
        header=header, has_truth=tr is not None,
        frame=tr.frame if tr is not None else "", persons=persons, legs=legs,
        has_robot_pose=rp is not None,
        robot_pose=np.asarray(rp if rp is not None else (0.0, 0.0, 0.0), dtype=np.float64),
        has_beam_class=bc is not None, has_beam_object=bo is not None, beams=beams,
        flags=list(frame.flags), has_odometry=frame.odometry is not None)
