"""ROS1 bags and ROS2 bag folders, read and written through ``rosbags``.

Reading (:class:`BagRun`): any ``sensor_msgs/LaserScan`` topic (all of them by default,
merged per frame: the frame clock is the primary laser, see
:class:`recordings._assemble.FrameAssembler`), wheel odometry from ``nav_msgs/Odometry``
or, when the bag has none, from ``/tf`` (``odom`` → base frame), laser mounting poses
from ``/tf_static`` + ``/tf`` (base frame → laser frame, identity with a note when
absent), and ground truth from a topic whose messages carry poses:

* qftrack's own ``qftrack_msgs/msg/FrameTruth`` (what :func:`write_bag` writes, on
  ``/qftrack/truth``): persons, legs, robot pose, per-beam classes and objects, flags;
* a ``geometry_msgs/PoseArray`` — e.g. leg_tracker's ``/leg_cluster_positions``, leg
  centroids in the laser frame, paired with the scans by message order;
* any message type with a ``pose`` field (``Pose``, ``PoseWithCovariance`` …, or ``x``/``y``)
  and an optional ``id``, with or without a header; without one (or with a zero stamp)
  the bag time is used, and a message belongs to the frame "from this scan until the next".

Writing: :mod:`recordings.rosbag_writer`; the message types and conversions:
:mod:`recordings.rosbag_msgs`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from recordings._assemble import (FrameAssembler, OdomEvent, ScanEvent, TruthEvent, check_scan, note,
                                  parse_stamps_option)
from recordings.errors import RecordingError, where
from recordings.model import Frame, FrameTruth, LaserInfo, LaserScan, LegTruth, PersonTruth, Pose, RunInfo
from recordings.rosbag_msgs import (LASER_TYPE, ODOM_TYPE, POSEARRAY_TYPE, QFTRACK_TRUTH_TOPIC,
                                    QFTRACK_TRUTH_TYPE, TF_TYPE, bag_errors, header_stamp,
                                    truth_from_msg, xy_of, yaw_of)

__all__ = ["BagRun"]


@dataclass
class _Conn:
    topic: str
    msgtype: str
    count: int


class BagRun:
    """A ROS1 bag or ROS2 bag folder as a stream of frames (see the module docstring).

    Parameters
    ----------
    path
        ``*.bag`` (ROS1) or a ROS2 bag folder (or a ``.db3`` / ``.mcap`` file inside one).
    scan_topics
        LaserScan topics to use (a list, or a comma-separated string); the first is the
        primary laser (the frame clock). Default: all LaserScan topics, the one with the
        most messages first (ties in the bag's connection order).
    odom_topic
        A ``nav_msgs/Odometry`` topic, or a ``tf2_msgs/TFMessage`` topic to take
        ``odom_frame`` → ``base_frame`` from; ``""`` for none. Default: the bag's only
        Odometry topic, else ``/tf`` when it holds odom → base transforms, else none.
    truth_topic
        A topic of poses (see the module docstring); ``""`` for none. Default:
        ``/qftrack/truth``, else ``/leg_cluster_positions``, when present.
    truth_frame
        ``"world"``, ``"robot"`` or ``"laser"``: the frame the truth poses are in. Default:
        from the messages' header ``frame_id`` (a laser frame → ``"laser:<id>"``, the base
        frame → ``"robot"``, anything else → ``"world"``).
    truth_kind
        ``"legs"`` or ``"persons"``. Default: ``"legs"`` when the topic name contains
        "leg", else ``"persons"``. Legs without a moving flag get one inferred from their
        displacement (:func:`recordings.truth.infer_leg_motion`).
    stamps
        ``"header"`` (header stamps), ``"bag"`` (bag receive times), ``"nominal:HZ"``
        (message order at HZ) or ``"auto"`` (header stamps, except for bags whose truth is
        paired by order with zero header stamps — leg_tracker's re-written positives —,
        which get message order at the scans' median rate, rounded to 0.1 Hz, with a note).
    bad_stamps
        ``"skip"`` or ``"reject"`` frames whose stamp does not increase.
    base_frame, odom_frame
        TF frame names of the robot and the odometry frame. Default ``base_link`` (or
        ``base_footprint`` when only that is present) and ``odom``.
    angle_increment
        Override every scan's angle increment (rad), e.g. ``math.radians(1)`` for the
        original Intel convention; angle_max is then not checked.
    check_angles
        Check that the range count matches ``angle_min..angle_max`` (default True).
    infer_motion
        Infer moving/static of legs that lack it (default True).
    """

    def __init__(self, path: str | os.PathLike[str], *, scan_topics: str | Sequence[str] | None = None,
                 odom_topic: str | None = None, truth_topic: str | None = None,
                 truth_frame: str | None = None, truth_kind: str | None = None,
                 stamps: str = "auto", bad_stamps: str = "skip", base_frame: str | None = None,
                 odom_frame: str = "odom", angle_increment: float | None = None,
                 check_angles: bool = True, infer_motion: bool = True) -> None:
        from rosbags.highlevel import AnyReader

        p = Path(path)
        if p.is_file() and (p.suffix in (".db3", ".mcap") or p.name == "metadata.yaml"):
            p = p.parent
        self.path = str(path)
        self._p = p
        if bad_stamps not in ("skip", "reject"):
            raise RecordingError(f"{where(path, field='bad_stamps')}: {bad_stamps!r} is not "
                                 f"'skip' or 'reject'")
        if truth_frame not in (None, "world", "robot", "laser"):
            raise RecordingError(f"{where(path, field='truth_frame')}: {truth_frame!r} is not "
                                 f"'world', 'robot' or 'laser'")
        if truth_kind not in (None, "legs", "persons"):
            raise RecordingError(f"{where(path, field='truth_kind')}: {truth_kind!r} is not "
                                 f"'legs' or 'persons'")
        self.bad_stamps = bad_stamps
        self.check_angles = check_angles and angle_increment is None
        self.angle_increment = angle_increment
        self.infer_motion = infer_motion
        self.odom_frame = odom_frame
        ros1 = p.suffix == ".bag"
        self.info = RunInfo(path=self.path, format="ros1" if ros1 else "ros2")
        errors = bag_errors()
        from rosbags.typesys import Stores, get_typestore

        try:
            # types for bags without embedded definitions: Noetic (ROS1) / Humble (ROS2)
            store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
            self._reader = AnyReader([p], default_typestore=store)
            self._reader.open()
        except FileNotFoundError:
            raise RecordingError(f"{path}: no such file or folder") from None
        except errors as exc:
            raise RecordingError(f"{path}: corrupt or truncated bag: {exc}") from None
        try:
            self._setup(scan_topics, odom_topic, truth_topic, truth_frame, truth_kind, stamps,
                        base_frame)
        except RecordingError:
            self.close()
            raise
        except errors as exc:
            self.close()
            raise RecordingError(f"{path}: corrupt or truncated bag: {exc}") from None

    # -- opening -------------------------------------------------------------------------

    def _topics_text(self) -> str:
        return ", ".join(f"{c.topic} ({c.msgtype}, {c.count})" for c in self._conns.values())

    def _setup(self, scan_topics: str | Sequence[str] | None, odom_topic: str | None,
               truth_topic: str | None, truth_frame: str | None, truth_kind: str | None,
               stamps: str, base_frame: str | None) -> None:
        r = self._reader
        self._conns: dict[str, _Conn] = {}  # in the order the bag declares them
        for c in r.connections:
            if c.topic in self._conns:
                self._conns[c.topic].count += c.msgcount
            else:
                self._conns[c.topic] = _Conn(c.topic, c.msgtype, c.msgcount)
        lasers = [c for c in self._conns.values() if c.msgtype == LASER_TYPE]
        if not lasers:
            raise RecordingError(f"{self.path}: no sensor_msgs/LaserScan topic; the bag has: "
                                 f"{self._topics_text() or 'no topics'}")
        if scan_topics is None:
            # most messages first; ties in the order the bag declares them (qftrack's writer
            # declares a frame's scans in Frame.scans order)
            topics = [c.topic for _, c in sorted(enumerate(lasers), key=lambda e: (-e[1].count, e[0]))]
        else:
            topics = ([t.strip() for t in scan_topics.split(",") if t.strip()]
                      if isinstance(scan_topics, str) else list(scan_topics))
            if not topics:
                raise RecordingError(f"{where(self.path, field='scan_topics')}: empty")
            for t in topics:
                c = self._conns.get(t)
                if c is None or c.msgtype != LASER_TYPE:
                    raise RecordingError(
                        f"{where(self.path, field='scan_topics')}: {t!r} is not a LaserScan topic "
                        f"of the bag; the bag has: {self._topics_text()}")
        self.scan_topics = tuple(topics)
        self._tf = self._read_tf()
        self.base_frame = base_frame or ("base_footprint" if "base_footprint" in self._tf_frames
                                         and "base_link" not in self._tf_frames else "base_link")
        # first message of each laser: beams, frame
        self._mounts: dict[str, tuple[Pose, int]] = {}
        for t in topics:
            msg = self._first(t)
            if msg is None:
                raise RecordingError(f"{where(self.path, field='scan_topics')}: topic {t} has no "
                                     f"messages; the bag has: {self._topics_text()}")
            n = len(msg.ranges)
            inc = self.angle_increment if self.angle_increment is not None else msg.angle_increment
            self.info.lasers.append(LaserInfo(topic=t, frame=msg.header.frame_id, beams=n,
                                              fov_deg=math.degrees(min(2 * math.pi, abs(inc) * n))))
            self._mount(msg.header.frame_id)
        self._setup_odometry(odom_topic)
        self._setup_truth(truth_topic, truth_frame, truth_kind)
        if stamps == "auto":
            stamps = self._auto_stamps()
        self.stamp_mode, self.nominal_hz = parse_stamps_option(stamps, self.path, ("header", "bag"))
        self._setup_span()

    def _first(self, topic: str) -> Any:
        conns = [c for c in self._reader.connections if c.topic == topic]
        for c, _, raw in self._reader.messages(connections=conns):
            return self._reader.deserialize(raw, c.msgtype)
        return None

    def _read_tf(self) -> dict[str, tuple[str, Pose, int]]:
        """child → (parent, pose, flip) from /tf_static (all) and /tf (its first messages).

        ``flip`` is −1 for a frame turned upside down (roll ≈ π: its y axis points the
        other way in the plane), else 1.
        """
        tf: dict[str, tuple[str, Pose, int]] = {}
        self._tf_frames: set[str] = set()
        self._tf_odom = False
        r = self._reader
        for topic, limit in (("/tf_static", None), ("/tf", 200)):
            conns = [c for c in r.connections if c.topic == topic and c.msgtype == TF_TYPE]
            if not conns:
                continue
            for k, (c, _, raw) in enumerate(r.messages(connections=conns)):
                if limit is not None and k >= limit:
                    break
                msg = r.deserialize(raw, c.msgtype)
                for tr in msg.transforms:
                    parent = tr.header.frame_id.lstrip("/")
                    child = tr.child_frame_id.lstrip("/")
                    self._tf_frames.update((parent, child))
                    if parent == self.odom_frame:
                        self._tf_odom = True
                        continue
                    q = tr.transform.rotation
                    pose = (float(tr.transform.translation.x), float(tr.transform.translation.y),
                            yaw_of(q))
                    flip = -1 if 1.0 - 2.0 * (q.x * q.x + q.y * q.y) < 0 else 1
                    tf.setdefault(child, (parent, pose, flip))
        return tf

    def _mount(self, frame_id: str) -> tuple[Pose, int]:
        """Pose of ``frame_id`` in the base frame and its flip (−1: mounted upside down);
        identity with a note when there is no transform chain."""
        if frame_id in self._mounts:
            return self._mounts[frame_id]
        f = frame_id.lstrip("/")
        pose: Pose = (0.0, 0.0, 0.0)
        flip = 1
        seen = set()
        while f != self.base_frame and f in self._tf and f not in seen:
            seen.add(f)
            parent, rel, s = self._tf[f]
            # rel ∘ pose, where rel may mirror the plane (y → −y) before rotating
            c, sn = math.cos(rel[2]), math.sin(rel[2])
            px, py = pose[0], s * pose[1]
            pose = (rel[0] + c * px - sn * py, rel[1] + sn * px + c * py, rel[2] + s * pose[2])
            flip *= s
            f = parent
        if f != self.base_frame:
            pose, flip = (0.0, 0.0, 0.0), 1
            note(self.info, f"no transform {self.base_frame} -> {frame_id} in /tf_static or /tf: "
                            f"laser mount taken as identity")
        elif flip < 0:
            note(self.info, f"laser {frame_id} is mounted upside down: its beam angles are "
                            f"negated (angle_min, angle_increment) to lie in the robot's plane")
        self._mounts[frame_id] = (pose, flip)
        return pose, flip

    def _setup_odometry(self, odom_topic: str | None) -> None:
        self.odom_topic: str | None = None
        self.odom_kind: str | None = None
        if odom_topic == "":
            note(self.info, "odometry not read (odom_topic='')")
            return
        if odom_topic is not None:
            c = self._conns.get(odom_topic)
            if c is None or c.msgtype not in (ODOM_TYPE, TF_TYPE):
                raise RecordingError(
                    f"{where(self.path, field='odom_topic')}: {odom_topic!r} is not a "
                    f"nav_msgs/Odometry or tf topic of the bag; the bag has: {self._topics_text()}")
            self.odom_topic = odom_topic
            self.odom_kind = "odom" if c.msgtype == ODOM_TYPE else "tf"
        else:
            odoms = [c.topic for c in self._conns.values() if c.msgtype == ODOM_TYPE]
            if len(odoms) > 1:
                raise RecordingError(
                    f"{where(self.path, field='odom_topic')}: several nav_msgs/Odometry topics "
                    f"({', '.join(odoms)}): choose one with odom_topic=; the bag has: "
                    f"{self._topics_text()}")
            if odoms:
                self.odom_topic, self.odom_kind = odoms[0], "odom"
            elif self._tf_odom and "/tf" in self._conns:
                self.odom_topic, self.odom_kind = "/tf", "tf"
        self.info.has_odometry = self.odom_topic is not None
        if self.odom_topic is None:
            note(self.info, "no odometry (no nav_msgs/Odometry topic, no odom -> base "
                            "transform in /tf): frames have odometry=None")

    def _setup_truth(self, truth_topic: str | None, truth_frame: str | None,
                     truth_kind: str | None) -> None:
        self.truth_topic: str | None = None
        self.truth_type: str | None = None
        self.truth_pairing: str | None = None
        if truth_topic is None:
            for t, ty in ((QFTRACK_TRUTH_TOPIC, QFTRACK_TRUTH_TYPE),
                          ("/leg_cluster_positions", POSEARRAY_TYPE)):
                c = self._conns.get(t)
                if c is not None and c.msgtype == ty:
                    truth_topic = t
                    break
        if not truth_topic:
            return
        c = self._conns.get(truth_topic)
        if c is None:
            raise RecordingError(f"{where(self.path, field='truth_topic')}: no topic "
                                 f"{truth_topic!r}; the bag has: {self._topics_text()}")
        fields = {name for name, _ in self._reader.typestore.fielddefs.get(c.msgtype, ((), ()))[1]}
        if c.msgtype not in (QFTRACK_TRUTH_TYPE, POSEARRAY_TYPE) and not (
                {"pose", "position"} & fields or {"x", "y"} <= fields):
            raise RecordingError(f"{where(self.path, field='truth_topic')}: {truth_topic} "
                                 f"({c.msgtype}) has no 'pose' field; the bag has: "
                                 f"{self._topics_text()}")
        self.truth_topic, self.truth_type = truth_topic, c.msgtype
        self._truth_has_header = "header" in fields
        self._truth_has_id = "id" in fields
        self.truth_frame_opt = truth_frame
        self.truth_kind = truth_kind or ("legs" if "leg" in truth_topic.lower() else "persons")
        primary_count = self._conns[self.scan_topics[0]].count
        if c.msgtype == QFTRACK_TRUTH_TYPE or c.msgtype == POSEARRAY_TYPE:
            self.truth_pairing = "order" if c.count == primary_count else "time"
        else:
            self.truth_pairing = "time"
        if c.msgtype == QFTRACK_TRUTH_TYPE:
            first = self._first(truth_topic)
            self.info.has_truth = bool(first is not None and first.has_truth)
            if not self.info.has_truth:
                return  # the topic is still read, for the frames' flags
            self.info.truth_kind = ("beams" if first.has_beam_class else
                                    ("legs" if len(first.legs) else "persons"))
        else:
            self.info.has_truth = True
            self.info.truth_kind = self.truth_kind
        note(self.info, f"ground truth from {truth_topic} ({c.msgtype}), paired with scans by "
                        f"{'message order' if self.truth_pairing == 'order' else 'time'}")

    def _auto_stamps(self) -> str:
        if self.truth_pairing == "order" and self.truth_type == POSEARRAY_TYPE:
            first = self._first(self.truth_topic)  # type: ignore[arg-type]
            if first is not None and header_stamp(first.header) == 0.0:
                dts = []
                prev = None
                conns = [c for c in self._reader.connections if c.topic == self.scan_topics[0]]
                for k, (c, _, raw) in enumerate(self._reader.messages(connections=conns)):
                    if k >= 200:
                        break
                    s = header_stamp(self._reader.deserialize(raw, c.msgtype).header)
                    if prev is not None and s > prev:
                        dts.append(s - prev)
                    prev = s
                if dts:
                    hz = round(1.0 / float(np.median(dts)), 1)
                    note(self.info, f"truth messages have no stamps (re-written bag): frames "
                                    f"stamped by message order at {hz} Hz (stamps='nominal:{hz}')")
                    return f"nominal:{hz}"
        return "header"

    def _setup_span(self) -> None:
        primary = self.scan_topics[0]
        n = self._conns[primary].count
        self.info.frames = n
        if self.stamp_mode == "nominal":
            assert self.nominal_hz is not None
            self.info.start, self.info.end = 0.0, (n - 1) / self.nominal_hz
            return
        conns = [c for c in self._reader.connections if c.topic == primary]
        first = last = None
        for c, t, raw in self._reader.messages(connections=conns):
            first = self._time(self._reader.deserialize(raw, c.msgtype), t)
            break
        end = self._reader.end_time
        for window in (5e9, 120e9, None):
            start = None if window is None else int(end - window)
            for c, t, raw in self._reader.messages(connections=conns, start=start):
                last = (c, t, raw)
            if last is not None:
                break
        if first is not None and last is not None:
            self.info.start = first
            self.info.end = self._time(self._reader.deserialize(last[2], last[0].msgtype), last[1])

    def _time(self, msg: Any, bag_ns: int) -> float:
        if self.stamp_mode == "header" and hasattr(msg, "header"):
            s = header_stamp(msg.header)
            if s != 0.0:
                return s
        return bag_ns * 1e-9

    # -- streaming -----------------------------------------------------------------------

    def __iter__(self) -> Iterator[Frame]:
        if self._reader is None:
            raise RecordingError(f"{self.path}: run is closed")
        assembler = FrameAssembler(
            path=self.path, info=self.info, primary=self.scan_topics[0],
            secondaries=self.scan_topics[1:], bad_stamps=self.bad_stamps,
            truth_pairing=self.truth_pairing, nominal_hz=self.nominal_hz,
            has_odometry=self.odom_topic is not None)
        frames = assembler.frames(self._events())
        if self.truth_topic and self.truth_type != QFTRACK_TRUTH_TYPE and self.truth_kind == "legs" \
                and self.infer_motion:
            from recordings.truth import infer_leg_motion

            frames = infer_leg_motion(frames)
        errors = bag_errors()
        try:
            yield from frames
        except RecordingError:
            raise
        except errors as exc:
            raise RecordingError(f"{self.path}: corrupt or truncated bag: {exc}") from None

    def _events(self) -> Iterator[ScanEvent | OdomEvent | TruthEvent]:
        r = self._reader
        wanted = set(self.scan_topics)
        if self.odom_topic:
            wanted.add(self.odom_topic)
        if self.truth_topic:
            wanted.add(self.truth_topic)
        conns = [c for c in r.connections if c.topic in wanted]
        seqs: dict[str, int] = {}
        for c, t, raw in r.messages(connections=conns):
            topic = c.topic
            k = seqs.get(topic, 0)
            seqs[topic] = k + 1
            msg = r.deserialize(raw, c.msgtype)
            if topic in self.scan_topics and c.msgtype == LASER_TYPE:
                ts = self._time(msg, t)
                src = header_stamp(msg.header) if self.stamp_mode == "nominal" else None
                yield ScanEvent(topic, ts, self._scan(msg, topic, ts, k), k, src)
            elif topic == self.odom_topic:
                if self.odom_kind == "odom":
                    p = msg.pose.pose
                    yield OdomEvent(self._time(msg, t), (float(p.position.x), float(p.position.y),
                                                         yaw_of(p.orientation)))
                else:
                    for tr in msg.transforms:
                        if (tr.header.frame_id.lstrip("/") == self.odom_frame
                                and tr.child_frame_id.lstrip("/") == self.base_frame):
                            tt = header_stamp(tr.header) if self.stamp_mode == "header" else t * 1e-9
                            yield OdomEvent(tt, (float(tr.transform.translation.x),
                                                 float(tr.transform.translation.y),
                                                 yaw_of(tr.transform.rotation)))
            elif topic == self.truth_topic:
                ev = self._truth(msg, t, k)
                if ev is not None:
                    yield ev

    def _scan(self, msg: Any, topic: str, stamp: float, k: int) -> LaserScan:
        ranges = np.asarray(msg.ranges, dtype=np.float64)
        inc = float(self.angle_increment if self.angle_increment is not None else msg.angle_increment)
        check_scan(self.path, k, topic, ranges, float(msg.angle_min),
                   float(msg.angle_max) if self.check_angles else None, inc)
        mount, flip = self._mount(msg.header.frame_id)
        return LaserScan(stamp=stamp, ranges=ranges, angle_min=flip * float(msg.angle_min),
                         angle_increment=flip * inc, range_min=float(msg.range_min),
                         range_max=float(msg.range_max), mount=mount,
                         frame_id=msg.header.frame_id, topic=topic)

    def _truth_frame_name(self, frame_id: str) -> str:
        f = frame_id.lstrip("/")
        opt = self.truth_frame_opt
        laser_frames = [li.frame.lstrip("/") for li in self.info.lasers]
        if opt == "laser":
            return f"laser:{f if f in laser_frames else laser_frames[0]}"
        if opt in ("world", "robot"):
            return opt
        if f in laser_frames:
            return f"laser:{f}"
        if f == self.base_frame:
            return "robot"
        return "world"

    def _truth(self, msg: Any, bag_ns: int, k: int) -> TruthEvent | None:
        t = self._time(msg, bag_ns)
        if self.truth_type == QFTRACK_TRUTH_TYPE:
            flags = tuple(msg.flags)
            truth = truth_from_msg(msg) if msg.has_truth else None
            return TruthEvent(t, k, truth, flags, bool(msg.has_odometry))  # type: ignore[arg-type]
        frame_id = msg.header.frame_id if self._truth_has_header else ""
        frame = self._truth_frame_name(frame_id)
        if self.truth_type == POSEARRAY_TYPE:
            xys = [(float(p.position.x), float(p.position.y)) for p in msg.poses]
            ids = list(range(len(xys)))
        else:
            xy = xy_of(msg)
            if xy is None:
                raise RecordingError(f"{where(self.path, frame=k, field='pose')}: topic "
                                     f"{self.truth_topic}: message has no position")
            xys = [xy]
            ids = [self._truth_id(msg.id) if self._truth_has_id else 0]
        if self.truth_kind == "legs":
            legs = tuple(LegTruth(id=i, person_id=-1, x=x, y=y) for i, (x, y) in zip(ids, xys))
            return TruthEvent(t, k, FrameTruth(frame=frame, legs=legs))
        persons = tuple(PersonTruth(id=i, x=x, y=y) for i, (x, y) in zip(ids, xys))
        return TruthEvent(t, k, FrameTruth(frame=frame, persons=persons))

    def _truth_id(self, value: Any) -> int:
        """An integer id: integers as they are, strings numbered in order of appearance."""
        text = str(value)
        if text.lstrip("-").isdigit():
            return int(text)
        ids = self.__dict__.setdefault("_str_ids", {})
        return ids.setdefault(text, len(ids))

    def close(self) -> None:
        if getattr(self, "_reader", None) is not None:
            try:
                self._reader.close()
            except bag_errors():
                pass
            self._reader = None

    def __enter__(self) -> "BagRun":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
