"""CARMEN text logs (``.clf`` / ``.log``): ``FLASER``, ``RLASER``, ``ROBOTLASER1``, ``ODOM``.

Line formats (whitespace-separated; ``#`` comments and other message types are skipped)::

    FLASER n r_0 … r_{n-1} x y θ odom_x odom_y odom_θ ipc_timestamp hostname logger_timestamp
    RLASER   (same as FLASER, the rear laser)
    ROBOTLASER1 laser_type start_angle fov angular_res max_range accuracy remission_mode
                n r_0 … r_{n-1} n_remissions v_0 … laser_x laser_y laser_θ robot_x robot_y robot_θ
                tv rv forward_safety side_safety turn_axis ipc_timestamp hostname logger_timestamp
    ODOM x y θ tv rv accel ipc_timestamp hostname logger_timestamp

``FLASER`` / ``RLASER`` beams span ``fov_deg`` (default 180°) from ``-fov/2``
counter-clockwise in ``n - 1`` steps (361 beams → 0.5°); the front laser is mounted at
the robot origin heading forward, the rear one turned by π. ``ROBOTLASER1`` gives its
own angles and its mount (the laser pose in the robot pose's frame). Readings
``>= range_max`` (default 81.0 m; 81.91 m in mit-csail means "no return") are not
returns. Wheel odometry: the odometry pose of each laser line (``odom_*`` of FLASER /
RLASER, ``robot_*`` of ROBOTLASER1), or, with ``odometry="ODOM"``, the ``ODOM`` lines
interpolated at the frame time. Timestamps: the ipc timestamp (default; the one the
Freiburg ``.relations`` files use) or, with ``stamps="logger"``, the logger timestamp.
A malformed line raises :class:`RecordingError` naming the line and the field.
"""

from __future__ import annotations

import math
import os
from typing import Iterator

import numpy as np

from recordings.errors import RecordingError, where
from recordings.model import Frame, LaserInfo, LaserScan, Pose, RunInfo
from recordings._assemble import FrameAssembler, OdomEvent, ScanEvent, check_scan, note

__all__ = ["CarmenRun", "LASER_TYPES"]

LASER_TYPES = ("FLASER", "RLASER", "ROBOTLASER1")


class CarmenRun:
    """A CARMEN log as a stream of frames.

    Parameters
    ----------
    path
        The log file.
    stamps
        ``"ipc"`` (default) or ``"logger"``: which timestamp of each line is the time.
    odometry
        ``"laser"`` (default: the odometry pose carried by each laser line) or ``"ODOM"``
        (``ODOM`` lines, interpolated at the frame times).
    scan_topics
        The laser message types to read (a list or comma-separated string), the first is
        the frame clock; default all of FLASER, ROBOTLASER1, RLASER present, in that order.
        The others are attached when within half a period.
    fov_deg
        Field of view of FLASER / RLASER lines (default 180).
    range_max
        Readings at or above this are no return (default 81.0 m).
    bad_stamps
        ``"skip"`` or ``"reject"`` frames whose stamp does not increase.
    """

    def __init__(self, path: str | os.PathLike[str], *, stamps: str = "ipc", odometry: str = "laser",
                 scan_topics: str | list[str] | None = None, fov_deg: float = 180.0,
                 range_max: float = 81.0, bad_stamps: str = "skip") -> None:
        self.path = str(path)
        for name, value, allowed in (("stamps", stamps, ("ipc", "logger")),
                                     ("odometry", odometry, ("laser", "ODOM")),
                                     ("bad_stamps", bad_stamps, ("skip", "reject"))):
            if value not in allowed:
                raise RecordingError(f"{where(path, field=name)}: {value!r} is not one of "
                                     f"{', '.join(allowed)}")
        if not (0 < fov_deg <= 360):
            raise RecordingError(f"{where(path, field='fov_deg')}: {fov_deg} is not in (0, 360]")
        self.stamps, self.odometry, self.bad_stamps = stamps, odometry, bad_stamps
        self.fov = math.radians(fov_deg)
        self.range_max = float(range_max)
        self.info = RunInfo(path=self.path, format="carmen")
        if isinstance(scan_topics, str):
            scan_topics = [t.strip() for t in scan_topics.split(",") if t.strip()]
        self._scan_pass(list(scan_topics) if scan_topics is not None else None)

    def _scan_pass(self, wanted: list[str] | None) -> None:
        """A quick pass: message counts, beams, first/last stamp of the primary laser."""
        counts: dict[str, int] = {}
        first: dict[str, tuple[int, list[str]]] = {}
        try:
            with open(self.path, "r", errors="replace") as f:
                for lineno, line in enumerate(f, start=1):
                    word = line.split(None, 1)[0] if line.strip() else ""
                    if not word or word.startswith("#"):
                        continue
                    counts[word] = counts.get(word, 0) + 1
                    if word in LASER_TYPES and word not in first:
                        first[word] = (lineno, line.split())
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot read: {exc.strerror}") from None
        present = [t for t in ("FLASER", "ROBOTLASER1", "RLASER") if counts.get(t)]
        if not present:
            raise RecordingError(f"{self.path}: no laser lines (FLASER, RLASER, ROBOTLASER1) in the "
                                 f"log; it has: {', '.join(f'{k} ({v})' for k, v in counts.items()) or 'nothing'}")
        if wanted is None:
            wanted = present
        missing = [t for t in wanted if t not in present]
        if missing or not wanted:
            raise RecordingError(f"{where(self.path, field='scan_topics')}: no {', '.join(missing) or 'laser'} "
                                 f"lines; the log has {', '.join(f'{t} ({counts[t]})' for t in present)}")
        self.primary = primary = wanted[0]
        self.lasers = list(dict.fromkeys(wanted))
        for t in self.lasers:
            lineno, fields = first[t]
            ev = self._parse(t, fields, lineno)
            sc = ev[0]
            self.info.lasers.append(LaserInfo(topic=t, frame=sc.frame_id, beams=sc.beams,
                                              fov_deg=math.degrees(sc.fov)))
        self.info.frames = counts[primary]
        self.info.has_odometry = self.odometry == "laser" or bool(counts.get("ODOM"))
        if self.odometry == "ODOM" and not counts.get("ODOM"):
            note(self.info, "no ODOM lines: frames have odometry=None")
        skipped = sorted(k for k in counts if k not in LASER_TYPES + ("ODOM",))
        if skipped:
            note(self.info, "skipped message types: " + ", ".join(f"{k} ({counts[k]})" for k in skipped))
        # first and last stamp of the primary laser
        self.info.start = self._parse(primary, first[primary][1], first[primary][0])[1]
        last = None
        with open(self.path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            back = min(size, 1 << 16)
            while last is None:
                f.seek(size - back)
                tail = f.read().decode(errors="replace").splitlines()
                cands = [ln for ln in tail[1 if back < size else 0:] if ln.startswith(primary + " ")]
                if cands:
                    last = cands[-1]
                elif back >= size:
                    break
                else:
                    back = min(size, back * 4)
        if last is not None:
            try:
                self.info.end = self._parse(primary, last.split(), None)[1]
            except RecordingError:
                self.info.end = None

    def _num(self, fields: list[str], i: int, lineno: int | None, name: str) -> float:
        try:
            return float(fields[i])
        except IndexError:
            raise RecordingError(f"{where(self.path, line=lineno, field=name)}: line too short "
                                 f"({len(fields)} fields)") from None
        except ValueError:
            raise RecordingError(f"{where(self.path, line=lineno, field=name)}: {fields[i]!r} is "
                                 f"not a number") from None

    def _parse(self, word: str, fields: list[str], lineno: int | None) -> tuple[LaserScan, float, Pose]:
        """(scan, time, odometry pose) of one laser line."""
        num = self._num
        if word in ("FLASER", "RLASER"):
            n = num(fields, 1, lineno, "num_readings")
            if n != int(n) or n < 1:
                raise RecordingError(f"{where(self.path, line=lineno, field='num_readings')}: {fields[1]!r}")
            n = int(n)
            if len(fields) != n + 11:
                raise RecordingError(
                    f"{where(self.path, line=lineno, field='ranges')}: {len(fields) - 11} values "
                    f"for num_readings={n} ({len(fields)} fields, expected {n + 11})")
            ranges = self._ranges(fields[2:2 + n], lineno)
            o = 2 + n
            odom = (num(fields, o + 3, lineno, "odom_x"), num(fields, o + 4, lineno, "odom_y"),
                    num(fields, o + 5, lineno, "odom_theta"))
            ipc = num(fields, o + 6, lineno, "ipc_timestamp")
            logger = num(fields, o + 8, lineno, "logger_timestamp")
            inc = self.fov / (n - 1) if n > 1 else self.fov
            mount = (0.0, 0.0, 0.0) if word == "FLASER" else (0.0, 0.0, math.pi)
            frame_id = "front_laser" if word == "FLASER" else "rear_laser"
            amin = -self.fov / 2
        else:  # ROBOTLASER1
            amin = num(fields, 2, lineno, "start_angle")
            fov = num(fields, 3, lineno, "field_of_view")
            inc = num(fields, 4, lineno, "angular_resolution")
            n_f = num(fields, 8, lineno, "num_readings")
            if n_f != int(n_f) or n_f < 1:
                raise RecordingError(f"{where(self.path, line=lineno, field='num_readings')}: {fields[8]!r}")
            n = int(n_f)
            ranges = self._ranges(fields[9:9 + n], lineno)
            if len(ranges) != n:
                raise RecordingError(f"{where(self.path, line=lineno, field='ranges')}: line too short")
            o = 9 + n
            nrem = num(fields, o, lineno, "num_remissions")
            o += 1 + int(nrem)
            if len(fields) != o + 14:
                raise RecordingError(f"{where(self.path, line=lineno, field='ranges')}: {len(fields)} "
                                     f"fields, expected {o + 14} for {n} readings and "
                                     f"{int(nrem)} remissions")
            lp = (num(fields, o, lineno, "laser_pose_x"), num(fields, o + 1, lineno, "laser_pose_y"),
                  num(fields, o + 2, lineno, "laser_pose_theta"))
            odom = (num(fields, o + 3, lineno, "robot_pose_x"), num(fields, o + 4, lineno, "robot_pose_y"),
                    num(fields, o + 5, lineno, "robot_pose_theta"))
            ipc = num(fields, o + 11, lineno, "ipc_timestamp")
            logger = num(fields, o + 13, lineno, "logger_timestamp")
            c, s = math.cos(odom[2]), math.sin(odom[2])
            dx, dy = lp[0] - odom[0], lp[1] - odom[1]
            mount = (c * dx + s * dy, -s * dx + c * dy,
                     math.atan2(math.sin(lp[2] - odom[2]), math.cos(lp[2] - odom[2])))
            frame_id = "laser"
            if n > 1 and abs(fov - inc * (n - 1)) > abs(inc) * 0.5 + 1e-6:
                raise RecordingError(
                    f"{where(self.path, line=lineno, field='ranges')}: {n} values for a field of "
                    f"view of {fov:.6g} rad at {inc:.6g} rad ({round(fov / inc) + 1} angles)")
        check_scan(self.path, None, word, ranges, amin, None, inc, line=lineno)
        t = ipc if self.stamps == "ipc" else logger
        scan = LaserScan(stamp=t, ranges=ranges, angle_min=amin, angle_increment=inc, range_min=0.0,
                         range_max=self.range_max, mount=mount, frame_id=frame_id, topic=word)
        return scan, t, odom

    def _ranges(self, values: list[str], lineno: int | None) -> np.ndarray:
        try:
            r = np.array(values, dtype=np.float64)
        except ValueError:
            bad = next(i for i, v in enumerate(values) if not _is_float(v))
            raise RecordingError(f"{where(self.path, line=lineno, field=f'ranges[{bad}]')}: "
                                 f"{values[bad]!r} is not a number") from None
        # readings at/above range_max are no return: keep them (valid() excludes them)
        return r

    def _events(self) -> Iterator[ScanEvent | OdomEvent]:
        seq: dict[str, int] = {}
        with open(self.path, "r", errors="replace") as f:
            for lineno, line in enumerate(f, start=1):
                fields = line.split()
                if not fields:
                    continue
                word = fields[0]
                if word in self.lasers:
                    scan, t, odom = self._parse(word, fields, lineno)
                    k = seq.get(word, 0)
                    seq[word] = k + 1
                    if word == self.primary and self.odometry == "laser":
                        yield OdomEvent(t, odom)
                    yield ScanEvent(word, t, scan, k)
                elif word == "ODOM" and self.odometry == "ODOM":
                    if len(fields) != 10:
                        raise RecordingError(f"{where(self.path, line=lineno, field='ODOM')}: "
                                             f"{len(fields)} fields, expected 10")
                    pose = (self._num(fields, 1, lineno, "x"), self._num(fields, 2, lineno, "y"),
                            self._num(fields, 3, lineno, "theta"))
                    t = self._num(fields, 7 if self.stamps == "ipc" else 9, lineno,
                                  f"{self.stamps}_timestamp")
                    yield OdomEvent(t, pose)

    def __iter__(self) -> Iterator[Frame]:
        assembler = FrameAssembler(path=self.path, info=self.info, primary=self.primary,
                                   secondaries=tuple(self.lasers[1:]), bad_stamps=self.bad_stamps,
                                   has_odometry=self.info.has_odometry)
        yield from assembler.frames(self._events())

    def close(self) -> None:
        pass

    def __enter__(self) -> "CarmenRun":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _is_float(v: str) -> bool:
    try:
        float(v)
    except ValueError:
        return False
    return True
