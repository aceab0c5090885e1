"""Writing frames as a ROS1 bag or a ROS2 bag folder, through ``rosbags``.

:func:`write_bag` writes scans on their topics, ``/odom``, ``/tf`` (odom → base_link),
``/tf_static`` (base_link → each laser frame) and ``/qftrack/truth`` (every frame, with
``has_truth``), so that a written run reads back identical through
:class:`recordings.rosbag.BagRun` (ranges and angles to ``float32``, the precision of
``sensor_msgs/LaserScan``; odometry headings wrapped to (−π, π]).
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from recordings.errors import RecordingError, where
from recordings.model import Frame, Pose
from recordings.rosbag_msgs import (LASER_TYPE, ODOM_TYPE, QFTRACK_TRUTH_TOPIC, QFTRACK_TRUTH_TYPE,
                                    TF_TYPE, quaternion_of, truth_to_msg, typestore_for)

__all__ = ["write_bag"]


class _BagWriter:
    """Writes frames to a ROS1 bag or a ROS2 bag folder (see :func:`write_bag`)."""

    def __init__(self, path: Path, ros: int, storage: str) -> None:
        self.ros = ros
        self.ts = typestore_for(ros)
        T = self.ts.types
        self.T = T
        if ros == 1:
            from rosbags.rosbag1 import Writer as W1

            self.writer: Any = W1(path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer as W2

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = W2(path, version=9, storage_plugin=plugin)
        self.writer.open()
        self.conns: dict[str, Any] = {}
        self.seq = 0
        self.mounts: dict[str, Pose] = {}

    def conn(self, topic: str, msgtype: str, latching: bool = False) -> Any:
        c = self.conns.get(topic)
        if c is None:
            if self.ros == 1:
                c = self.writer.add_connection(topic, msgtype, typestore=self.ts,
                                               latching=1 if latching else None)
            else:
                c = self.writer.add_connection(topic, msgtype, typestore=self.ts)
            self.conns[topic] = c
        return c

    def put(self, topic: str, msgtype: str, msg: Any, ns: int, latching: bool = False) -> None:
        c = self.conn(topic, msgtype, latching)
        data = (self.ts.serialize_ros1(msg, msgtype) if self.ros == 1
                else self.ts.serialize_cdr(msg, msgtype))
        self.writer.write(c, ns, data)

    def header(self, ns: int, frame_id: str) -> Any:
        T = self.T
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        if self.ros == 1:
            self.seq += 1
            return T["std_msgs/msg/Header"](seq=self.seq, stamp=stamp, frame_id=frame_id)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def transform(self, ns: int, parent: str, child: str, pose: Pose) -> Any:
        T = self.T
        qx, qy, qz, qw = quaternion_of(pose[2])
        return T["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=pose[0], y=pose[1], z=0.0),
                rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))

    def frame(self, frame: Frame, path: Path) -> None:
        T = self.T
        if not (math.isfinite(frame.stamp) and frame.stamp >= 0):
            raise RecordingError(f"{where(path, frame=frame.index, field='stamp')}: ROS time must be "
                                 f">= 0, got {frame.stamp}")
        ns = int(round(frame.stamp * 1e9))
        new = [sc for sc in frame.scans if self.mounts.get(sc.frame_id) != sc.mount]
        if new:
            for sc in new:
                self.mounts[sc.frame_id] = sc.mount
            msg = T["tf2_msgs/msg/TFMessage"](transforms=[
                self.transform(ns, "base_link", f, m) for f, m in self.mounts.items()])
            self.put("/tf_static", TF_TYPE, msg, ns, latching=True)
        for sc in frame.scans:
            sns = int(round(sc.stamp * 1e9)) if sc.stamp >= 0 else ns
            n = sc.beams
            msg = T[LASER_TYPE](
                header=self.header(sns, sc.frame_id), angle_min=sc.angle_min,
                angle_max=sc.angle_min + sc.angle_increment * (n - 1),
                angle_increment=sc.angle_increment, time_increment=0.0, scan_time=0.0,
                range_min=sc.range_min, range_max=sc.range_max,
                ranges=np.asarray(sc.ranges, dtype=np.float32),
                intensities=np.zeros(0, dtype=np.float32))
            self.put(sc.topic, LASER_TYPE, msg, ns)
        if frame.odometry is not None:
            x, y, th = frame.odometry
            qx, qy, qz, qw = quaternion_of(th)
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))
            zero6 = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
            msg = T[ODOM_TYPE](
                header=self.header(ns, "odom"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=zero6, angular=zero6),
                    covariance=np.zeros(36)))
            self.put("/odom", ODOM_TYPE, msg, ns)
            self.put("/tf", TF_TYPE, T["tf2_msgs/msg/TFMessage"](
                transforms=[self.transform(ns, "odom", "base_link", frame.odometry)]), ns)
        header = self.header(ns, frame.truth.frame if frame.truth is not None else "")
        self.put(QFTRACK_TRUTH_TOPIC, QFTRACK_TRUTH_TYPE, truth_to_msg(T, header, frame), ns)

    def close(self) -> None:
        self.writer.close()


def write_bag(path: str | os.PathLike[str], frames: Iterable[Frame], *, overwrite: bool = False,
              storage: str | None = None) -> int:
    """Write frames as a ROS1 bag (``*.bag``) or a ROS2 bag folder (anything else).

    ``storage`` (ROS2): ``"sqlite3"`` (default; also for ``*.db3``) or ``"mcap"`` (default
    for ``*.mcap``). The bag is written under a temporary name beside ``path`` and renamed
    when complete; if the frame stream raises, the frames written so far are kept at
    ``path`` and the error is re-raised.

    Returns
    -------
    int
        The number of frames written.
    """
    from rosbags.rosbag1 import WriterError as W1Error
    from rosbags.rosbag2 import WriterError as W2Error

    p = Path(path)
    ros = 1 if p.suffix == ".bag" else 2
    if storage is None:
        storage = "mcap" if p.suffix == ".mcap" else "sqlite3"
    if storage not in ("sqlite3", "mcap"):
        raise RecordingError(f"{where(p, field='storage')}: {storage!r} is not 'sqlite3' or 'mcap'")
    if p.exists() and not overwrite:
        raise RecordingError(f"{p}: exists already (pass overwrite=True to replace it)")
    if not p.parent.is_dir():
        raise RecordingError(f"{p}: folder {p.parent} does not exist")
    # written inside a hidden folder beside the target, under the target's own name (a ROS2
    # bag names its storage file after its folder), then moved into place
    work = p.with_name(f".{p.name}.partial")
    _remove(work)
    work.mkdir()
    tmp = work / p.name
    count = 0

    def finish() -> None:
        w.close()
        _remove(p)
        os.replace(tmp, p)
        work.rmdir()

    try:
        w = _BagWriter(tmp, ros, storage)
    except (W1Error, W2Error, OSError) as exc:
        _remove(work)
        raise RecordingError(f"{p}: cannot write: {exc}") from None
    try:
        for frame in frames:
            w.frame(frame, p)
            count += 1
    except BaseException:
        finish()
        raise
    finish()
    return count


def _remove(p: Path) -> None:
    if p.is_dir():
        shutil.rmtree(p)
    elif p.exists():
        p.unlink()
