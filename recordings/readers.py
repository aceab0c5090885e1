"""Choosing a reader or writer for a recorded run, and assembling frames from streams.

:func:`open_run` looks at the path (suffix and magic bytes) and hands it to the reader of
its format: the project's own ``.npz`` (:mod:`recordings.npz`), ROS1 ``.bag`` files and
ROS2 bag folders (:mod:`recordings.rosbag`), CARMEN ``.clf`` / ``.log`` text logs
(:mod:`recordings.carmen`). :func:`write_run` writes a stream of frames as ``.npz``, a
ROS1 bag or a ROS2 bag folder.

Readers of timestamped message streams (bags, CARMEN logs) share :class:`FrameAssembler`:
one frame per message of the *primary* laser (the frame clock); scans of the other lasers
nearest in time within half a primary period are attached; wheel odometry is
interpolated at the frame time; ground-truth messages are paired with frames by message
order or by time ("from this scan until the next"). Timestamps that go backwards or
repeat are skipped with a note in ``info.notes`` or rejected (``bad_stamps=``).
"""

from __future__ import annotations

import inspect
import math
import os
from bisect import bisect_left
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from recordings.errors import RecordingError, where
from recordings.model import Frame, FrameTruth, LaserScan, LegTruth, PersonTruth, Pose, Run, RunInfo

__all__ = [
    "open_run",
    "write_run",
    "detect_format",
    "FrameAssembler",
    "ScanEvent",
    "OdomEvent",
    "TruthEvent",
    "parse_stamps_option",
    "interpolate_pose",
    "check_scan",
    "note",
    "frame_differences",
]

ROS1_MAGIC = b"#ROSBAG V2.0"
ZIP_MAGIC = b"PK\x03\x04"


def note(info: RunInfo, text: str) -> None:
    """Append ``text`` to ``info.notes`` once (re-iterating a run adds no duplicates)."""
    if text not in info.notes:
        info.notes.append(text)


def detect_format(path: str | os.PathLike[str]) -> str:
    """Name the format of ``path``: ``"npz"``, ``"ros1"``, ``"ros2"`` or ``"carmen"``.

    Raises
    ------
    RecordingError
        The path does not exist, is empty, or is of no known format.
    """
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such file or folder")
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return "ros2"
        raise RecordingError(f"{p}: a folder but not a ROS2 bag (no metadata.yaml)")
    if (p.suffix in (".db3", ".mcap") or p.name == "metadata.yaml") and \
            (p.parent / "metadata.yaml").is_file():
        return "ros2"
    try:
        with open(p, "rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise RecordingError(f"{p}: cannot read: {exc.strerror}") from None
    if not head:
        raise RecordingError(f"{p}: empty file")
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    if head.startswith(ZIP_MAGIC):
        if p.suffix != ".npz":
            raise RecordingError(f"{p}: a zip archive, but only .npz archives are runs")
        return "npz"
    if p.suffix == ".bag":
        raise RecordingError(f"{p}: not a ROS1 bag (does not start with '#ROSBAG V2.0')")
    if p.suffix == ".npz":
        raise RecordingError(f"{p}: not an .npz archive (truncated or corrupt)")
    if p.suffix in (".clf", ".log", ".carmen") or _looks_like_carmen(head):
        return "carmen"
    raise RecordingError(f"{p}: unknown run format (expected .npz, .bag, a ROS2 bag folder, "
                         f"or a CARMEN .clf/.log)")


def _looks_like_carmen(head: bytes) -> bool:
    word = head.split(None, 1)[0] if head.split() else b""
    return word in (b"#", b"FLASER", b"RLASER", b"ROBOTLASER1", b"ODOM", b"PARAM", b"SYNC")


def open_run(path: str | os.PathLike[str], **options: object) -> Run:
    """Open a recorded run for streaming, choosing the reader from the file.

    Parameters
    ----------
    path
        A ``.npz`` run, a ROS1 ``.bag``, a ROS2 bag folder (with ``metadata.yaml``), or a
        CARMEN ``.clf`` / ``.log`` text log.
    **options
        Reader options; every reader accepts ``truth_csv`` (a ground-truth CSV of
        :mod:`recordings.truth` that replaces the run's own truth),
        ``bad_stamps="skip"|"reject"`` and ``scan_topics`` (the lasers to read, the first
        is the frame clock). Bags (:class:`recordings.rosbag.BagRun`) also take
        ``odom_topic``, ``truth_topic``, ``truth_frame``, ``truth_kind``, ``stamps``,
        ``base_frame``, ``odom_frame``, ``angle_increment``, ``check_angles``,
        ``infer_motion``; CARMEN logs (:class:`recordings.carmen.CarmenRun`)
        ``stamps="ipc"|"logger"``, ``odometry``, ``fov_deg``, ``range_max``; ``.npz``
        (:class:`recordings.npz.NpzRun`) ``check``. Unknown options raise
        :class:`RecordingError`.

    Returns
    -------
    Run
        Iterable of :class:`~recordings.model.Frame` (re-iterable), with ``.info``;
        a context manager (``close()`` releases the file).
    """
    fmt = detect_format(path)
    truth_csv = options.pop("truth_csv", None)
    cls: type
    if fmt == "npz":
        from recordings.npz import NpzRun as cls
    elif fmt in ("ros1", "ros2"):
        from recordings.rosbag import BagRun as cls
    else:
        from recordings.carmen import CarmenRun as cls
    accepted = [n for n, prm in inspect.signature(cls.__init__).parameters.items()
                if prm.kind == inspect.Parameter.KEYWORD_ONLY]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise RecordingError(f"{path}: option(s) {', '.join(unknown)} not understood by the "
                             f"{fmt} reader (it takes: {', '.join(accepted + ['truth_csv'])})")
    run: Run = cls(path, **options)
    if truth_csv is not None:
        from recordings.truth import TruthCsvRun

        run = TruthCsvRun(run, truth_csv)  # type: ignore[arg-type]
    return run


def write_run(path: str | os.PathLike[str], frames: Iterable[Frame], *, overwrite: bool = False,
              **options: object) -> int:
    """Write a stream of frames as a run; the format follows from the path.

    ``*.npz`` → the project's own format (:func:`recordings.npz.write_npz`, options
    ``chunk_size``, ``compress``); ``*.bag`` → ROS1 bag; a path without suffix, or ending in
    ``.db3`` / ``.mcap`` → a ROS2 bag folder (sqlite3 or mcap storage) —
    :func:`recordings.rosbag.write_bag`. Frames are written as they arrive (memory stays
    bounded); the output appears under its name only when complete (an interrupted write
    keeps the frames written so far, with a note).

    Returns
    -------
    int
        The number of frames written.
    """
    p = Path(path)
    if p.exists():
        if not overwrite:
            raise RecordingError(f"{p}: exists already (pass overwrite=True to replace it)")
    writer: object
    if p.suffix == ".npz":
        from recordings.npz import write_npz as writer
    elif p.suffix in (".bag", "", ".db3", ".mcap"):
        from recordings.rosbag import write_bag as writer
    else:
        writer = None
    if writer is not None:
        accepted = [n for n, prm in inspect.signature(writer).parameters.items()  # type: ignore[arg-type]
                    if prm.kind == inspect.Parameter.KEYWORD_ONLY and n != "overwrite"]
        unknown = sorted(set(options) - set(accepted))
        if unknown:
            raise RecordingError(f"{p}: option(s) {', '.join(unknown)} not understood by the "
                                 f"writer of {p.suffix or 'ROS2 folders'} (it takes: "
                                 f"{', '.join(accepted + ['overwrite'])})")
        return writer(p, frames, overwrite=overwrite, **options)  # type: ignore[operator, no-any-return]
    raise RecordingError(f"{p}: cannot tell the format to write from the suffix {p.suffix!r} "
                         f"(use .npz, .bag, .db3, .mcap or a folder name without suffix)")


def parse_stamps_option(value: object, path: object, allowed: tuple[str, ...]) -> tuple[str, float | None]:
    """Parse ``stamps=`` (``"header"``, ``"bag"``, ``"nominal:HZ"`` …) into (mode, hz)."""
    if not isinstance(value, str):
        raise RecordingError(f"{where(path, field='stamps')}: expected a string, got {value!r}")
    if value.startswith("nominal:"):
        try:
            hz = float(value.split(":", 1)[1])
        except ValueError:
            hz = float("nan")
        if not (math.isfinite(hz) and hz > 0):
            raise RecordingError(f"{where(path, field='stamps')}: bad rate in {value!r} "
                                 f"(expected e.g. 'nominal:7.5')")
        return "nominal", hz
    if value not in allowed:
        raise RecordingError(f"{where(path, field='stamps')}: {value!r} is not one of "
                             f"{', '.join(allowed)} or 'nominal:HZ'")
    return value, None


def check_scan(path: object, frame: int | None, topic: str, ranges: np.ndarray, angle_min: float,
               angle_max: float | None, angle_increment: float, line: int | None = None) -> None:
    """Check the beam geometry of one scan; raise :class:`RecordingError` naming the field.

    ``frame`` is the message number in its topic (or ``line`` the line of a text log).
    NaN, inf, zero and negative ranges are *not* errors (they mean no return).
    """
    if not (math.isfinite(angle_min) and math.isfinite(angle_increment)) or angle_increment == 0:
        raise RecordingError(f"{where(path, frame=frame, line=line, field='angle_increment')}: topic {topic}: "
                             f"angle_min={angle_min}, angle_increment={angle_increment} "
                             f"do not define beam angles")
    if ranges.ndim != 1 or ranges.shape[0] == 0:
        raise RecordingError(f"{where(path, frame=frame, line=line, field='ranges')}: topic {topic}: empty scan")
    if angle_max is not None:
        if not math.isfinite(angle_max):
            raise RecordingError(f"{where(path, frame=frame, line=line, field='angle_max')}: topic {topic}: "
                                 f"{angle_max}")
        expected = round((angle_max - angle_min) / angle_increment) + 1
        if expected != ranges.shape[0]:
            raise RecordingError(
                f"{where(path, frame=frame, line=line, field='ranges')}: topic {topic}: {ranges.shape[0]} "
                f"values for {expected} angles ({angle_min:.6f}..{angle_max:.6f} "
                f"step {angle_increment:.6g})")


def interpolate_pose(p0: Pose, p1: Pose, a: float) -> Pose:
    """Pose at fraction ``a`` between ``p0`` and ``p1`` (angle along the shorter arc)."""
    if a <= 0.0:
        return p0
    if a >= 1.0:
        return p1
    dth = math.atan2(math.sin(p1[2] - p0[2]), math.cos(p1[2] - p0[2]))
    return (p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1]), p0[2] + a * dth)


@dataclass
class ScanEvent:
    """A laser scan read from a stream; ``t`` is the time used for association."""

    topic: str
    t: float
    scan: LaserScan
    seq: int = 0  # position of the message in its topic
    source_t: float | None = None  # the recorded stamp when frames are stamped nominally


@dataclass
class OdomEvent:
    t: float
    pose: Pose


@dataclass
class TruthEvent:
    """A ground-truth message: ``seq`` its position in its topic, ``t`` its time."""

    t: float
    seq: int
    truth: FrameTruth
    flags: tuple[str, ...] | None = None  # frame flags carried by qftrack's own truth topic
    has_odometry: bool | None = None  # qftrack's truth topic: whether the frame had odometry


@dataclass
class _Pending:
    seq: int
    t: float
    scan: LaserScan
    source_t: float | None = None


@dataclass
class FrameAssembler:
    """Turns a time-ordered stream of scan / odometry / truth events into frames.

    Parameters
    ----------
    path
        The run's path, for error messages.
    info
        The run's :class:`RunInfo`; notes are added to it.
    primary
        The topic whose messages are the frame clock.
    secondaries
        Topics of the other lasers; a scan nearest in time within half a primary period
        is attached to each frame (none when there is none within that window).
    bad_stamps
        ``"skip"`` (drop a frame whose stamp does not increase, with a note) or ``"reject"``.
    truth_pairing
        ``"order"`` (the k-th truth message belongs to the k-th primary scan), ``"time"``
        (a truth message at time t belongs to the frame with ``t_k <= t < t_{k+1}``;
        messages before the first frame go to the first) or ``None`` (no truth).
    nominal_hz
        When given, frame stamps are ``k / nominal_hz`` (k = the primary message number);
        a frame whose recorded stamp (``ScanEvent.source_t``) jumped by more than three
        nominal periods (or went back) gets the flag ``"gap"``.
    has_odometry
        Whether odometry events are expected (frames without a pose get the flag
        ``"no_odometry"``).
    """

    path: object
    info: RunInfo
    primary: str
    secondaries: tuple[str, ...] = ()
    bad_stamps: str = "skip"
    truth_pairing: str | None = None
    nominal_hz: float | None = None
    has_odometry: bool = False
    odometry_tolerance: float = 1.0
    lookahead: int = 2
    _dts: list[float] = field(default_factory=list)

    def frames(self, events: Iterable[ScanEvent | OdomEvent | TruthEvent]) -> Iterator[Frame]:
        pending: deque[_Pending] = deque()
        sec: dict[str, deque[tuple[float, LaserScan]]] = {t: deque() for t in self.secondaries}
        odom_t: list[float] = []
        odom_p: list[Pose] = []
        truth_order: dict[int, TruthEvent] = {}
        truth_time: deque[TruthEvent] = deque()
        state = {"emitted": 0, "last": -math.inf, "skipped": 0, "nprim": 0}
        self._dts = []

        def emit(final: bool) -> Iterator[Frame]:
            while pending and (final or len(pending) > self.lookahead):
                cur = pending.popleft()
                nxt_t = pending[0].t if pending else math.inf
                frame = self._make(cur, nxt_t, sec, odom_t, odom_p, truth_order, truth_time, state)
                if frame is not None:
                    yield frame

        for ev in events:
            if isinstance(ev, ScanEvent):
                if ev.topic == self.primary:
                    if pending and len(self._dts) < 50:
                        dt = ev.t - pending[-1].t
                        if dt > 0:
                            self._dts.append(dt)
                    pending.append(_Pending(state["nprim"], ev.t, ev.scan, ev.source_t))
                    state["nprim"] += 1
                    yield from emit(False)
                elif ev.topic in sec:
                    sec[ev.topic].append((ev.t, ev.scan))
            elif isinstance(ev, OdomEvent):
                if odom_t and ev.t < odom_t[-1]:
                    continue  # odometry going backwards: keep the monotone part
                odom_t.append(ev.t)
                odom_p.append(ev.pose)
            elif isinstance(ev, TruthEvent):
                if self.truth_pairing == "order":
                    truth_order[ev.seq] = ev
                elif self.truth_pairing == "time":
                    truth_time.append(ev)
        yield from emit(True)
        self.info.frames = state["emitted"]
        if state["skipped"]:
            note(self.info, f"{state['skipped']} frame(s) skipped: timestamps went backwards or repeated")
        if self.has_odometry and not odom_t:
            note(self.info, "no odometry messages found")

    def half_period(self) -> float:
        if not self._dts:
            return 0.05
        return 0.5 * float(np.median(self._dts))

    def _make(self, cur: _Pending, nxt_t: float, sec: dict[str, deque[tuple[float, LaserScan]]],
              odom_t: list[float], odom_p: list[Pose], truth_order: dict[int, TruthEvent],
              truth_time: deque[TruthEvent], state: dict[str, float]) -> Frame | None:
        t = cur.t
        k = int(state["emitted"])
        # truth of this primary message (consumed even when the frame is skipped)
        truth_evs: list[TruthEvent] = []
        if self.truth_pairing == "order":
            ev = truth_order.pop(cur.seq, None)
            if ev is not None:
                truth_evs.append(ev)
        elif self.truth_pairing == "time":
            # from this scan until the next (earlier ones only reach here for the first frame)
            while truth_time and truth_time[0].t < nxt_t:
                truth_evs.append(truth_time.popleft())
        if t <= state["last"] and self.nominal_hz is None:  # (nominal: message order is time)
            if self.bad_stamps == "reject":
                raise RecordingError(
                    f"{where(self.path, frame=k, field='stamp')}: timestamp {t:.6f} does not "
                    f"increase (previous {state['last']:.6f}); pass bad_stamps='skip' to skip "
                    f"such frames")
            state["skipped"] += 1
            return None
        state["last"] = t
        stamp = t if self.nominal_hz is None else cur.seq / self.nominal_hz
        shift = stamp - t
        scans = [cur.scan if shift == 0 else replace(cur.scan, stamp=stamp)]
        half = self.half_period()
        for topic, buf in sec.items():
            while buf and buf[0][0] < t - 10 * half - 1.0:
                buf.popleft()
            best = None
            for ts, sc in buf:
                d = abs(ts - t)
                if d <= half + 1e-9 and (best is None or d < best[0]):
                    best = (d, ts, sc)
            if best is not None:
                sc = best[2]
                scans.append(sc if shift == 0 else replace(sc, stamp=best[1] + shift))
        odom = self._odometry(t, odom_t, odom_p)
        if truth_evs and truth_evs[-1].has_odometry is False:
            odom = None  # written without odometry: do not interpolate one
        flags: tuple[str, ...] = ("no_odometry",) if odom is None else ()
        if self.nominal_hz is not None and cur.source_t is not None:
            # nominal stamps hide gaps of the recording: flag the first frame after one
            prev = state.get("last_src")
            if prev is not None and not (0 < cur.source_t - prev <= 3.0 / self.nominal_hz):
                flags += ("gap",)
            state["last_src"] = cur.source_t
        truth = None
        if truth_evs:
            trs = [e.truth for e in truth_evs if e.truth is not None]
            truth = _merge_truth(trs) if trs else None
            if truth_evs[-1].flags is not None:
                flags = truth_evs[-1].flags
        state["emitted"] += 1
        return Frame(index=k, stamp=stamp, scans=tuple(scans), odometry=odom, truth=truth,
                     flags=flags)

    def _odometry(self, t: float, odom_t: list[float], odom_p: list[Pose]) -> Pose | None:
        if not odom_t:
            return None
        i = bisect_left(odom_t, t)
        if i < len(odom_t) and odom_t[i] == t:
            pose = odom_p[i]
        elif 0 < i < len(odom_t):
            t0, t1 = odom_t[i - 1], odom_t[i]
            pose = interpolate_pose(odom_p[i - 1], odom_p[i], (t - t0) / (t1 - t0))
        else:
            j = 0 if i == 0 else len(odom_t) - 1
            if abs(odom_t[j] - t) > self.odometry_tolerance:
                return None
            pose = odom_p[j]
        # drop what can no longer be needed (keep one pose before t)
        if i > 2:
            del odom_t[: i - 2]
            del odom_p[: i - 2]
        return pose


def _merge_truth(truths: list[FrameTruth]) -> FrameTruth:
    """Merge the truth messages of one frame: persons and legs by id, the last one wins."""
    if len(truths) == 1:
        return truths[0]
    persons: dict[int, PersonTruth] = {}
    legs: dict[int, LegTruth] = {}
    robot_pose = None
    beam_class = beam_object = None
    for tr in truths:
        for p in tr.persons:
            persons[p.id] = p
        for leg in tr.legs:
            legs[leg.id] = leg
        robot_pose = tr.robot_pose if tr.robot_pose is not None else robot_pose
        beam_class = tr.beam_class if tr.beam_class is not None else beam_class
        beam_object = tr.beam_object if tr.beam_object is not None else beam_object
    return FrameTruth(frame=truths[-1].frame, persons=tuple(persons.values()),
                      legs=tuple(legs.values()), robot_pose=robot_pose, beam_class=beam_class,
                      beam_object=beam_object)


def frame_differences(a: Frame, b: Frame, *, float32: bool = False, atol: float = 1e-9) -> list[str]:
    """What differs between two frames (empty when they are the same).

    With ``float32=True`` ranges and angles are compared at ``float32`` precision (what a
    ROS ``sensor_msgs/LaserScan`` holds) and headings modulo 2π (a quaternion's).
    """
    out: list[str] = []

    def close(x: float | None, y: float | None, tol: float = atol) -> bool:
        if x is None or y is None:
            return x is y
        return abs(x - y) <= tol * max(1.0, abs(x))

    def pose_close(p: Pose | None, q: Pose | None) -> bool:
        if p is None or q is None:
            return p is q
        dth = p[2] - q[2]
        if float32:
            dth = math.atan2(math.sin(dth), math.cos(dth))
        return close(p[0], q[0]) and close(p[1], q[1]) and abs(dth) <= 1e-9 * max(1.0, abs(p[2]))

    def f32(v: float) -> float:
        return float(np.float32(v)) if float32 else v

    if a.index != b.index:
        out.append(f"index {a.index} != {b.index}")
    if not close(a.stamp, b.stamp):
        out.append(f"stamp {a.stamp!r} != {b.stamp!r}")
    if len(a.scans) != len(b.scans):
        return out + [f"{len(a.scans)} scans != {len(b.scans)}"]
    for k, (s, t) in enumerate(zip(a.scans, b.scans)):
        ra = np.asarray(s.ranges, dtype=np.float32 if float32 else np.float64)
        if not np.array_equal(ra, np.asarray(t.ranges, dtype=ra.dtype), equal_nan=True):
            out.append(f"scan {k}: ranges differ")
        for name in ("angle_min", "angle_increment", "range_min", "range_max"):
            if not close(f32(getattr(s, name)), f32(getattr(t, name)), 1e-7 if float32 else atol):
                out.append(f"scan {k}: {name} {getattr(s, name)!r} != {getattr(t, name)!r}")
        if not close(s.stamp, t.stamp):
            out.append(f"scan {k}: stamp {s.stamp!r} != {t.stamp!r}")
        if not pose_close(s.mount, t.mount):
            out.append(f"scan {k}: mount {s.mount} != {t.mount}")
        if (s.frame_id, s.topic) != (t.frame_id, t.topic):
            out.append(f"scan {k}: frame/topic {(s.frame_id, s.topic)} != {(t.frame_id, t.topic)}")
    if not pose_close(a.odometry, b.odometry):
        out.append(f"odometry {a.odometry} != {b.odometry}")
    if a.flags != b.flags:
        out.append(f"flags {a.flags} != {b.flags}")
    ta, tb = a.truth, b.truth
    if (ta is None) != (tb is None):
        return out + [f"truth {ta is not None} != {tb is not None}"]
    if ta is not None and tb is not None:
        if ta.frame != tb.frame:
            out.append(f"truth frame {ta.frame!r} != {tb.frame!r}")
        if ta.persons != tb.persons:
            out.append("truth persons differ")
        if ta.legs != tb.legs:
            out.append("truth legs differ")
        if not pose_close(ta.robot_pose, tb.robot_pose):
            out.append(f"truth robot_pose {ta.robot_pose} != {tb.robot_pose}")
        for name in ("beam_class", "beam_object"):
            x, y = getattr(ta, name), getattr(tb, name)
            if (x is None) != (y is None) or (x is not None and (
                    len(x) != len(y) or not all(np.array_equal(u, v) for u, v in zip(x, y)))):
                out.append(f"truth {name} differ")
    return out
