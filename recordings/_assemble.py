"""What the readers of timestamped streams share: assembling frames, checking scans, notes.

Readers of timestamped message streams (bags, CARMEN logs) share :class:`FrameAssembler`:
one frame per message of the *primary* laser (the frame clock); scans of the other lasers
nearest in time within half a primary period are attached; wheel odometry is
interpolated at the frame time; ground-truth messages are paired with frames by message
order or by time ("from this scan until the next"). Timestamps that go backwards or
repeat are skipped with a note in ``info.notes`` or rejected (``bad_stamps=``).
Every reader checks a scan's beam geometry with :func:`check_scan` and adds what it had to
assume to ``info.notes`` with :func:`note`.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Iterable, Iterator

import numpy as np

from recordings.errors import RecordingError, where
from recordings.model import Frame, FrameTruth, LaserScan, LegTruth, PersonTruth, Pose, RunInfo

__all__ = ["FrameAssembler", "ScanEvent", "OdomEvent", "TruthEvent", "parse_stamps_option",
           "interpolate_pose", "check_scan", "note"]


def note(info: RunInfo, text: str) -> None:
    """Append ``text`` to ``info.notes`` once (re-iterating a run adds no duplicates)."""
    if text not in info.notes:
        info.notes.append(text)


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
