"""Ground truth: the CSV annotation format, frame conversions, labels by proximity.

CSV annotation format (one row per person or leg per frame; header line required)::

    frame,stamp,kind,id,person_id,x,y,moving,frame_name
    0,0.000,person,1,,2.10,0.35,1,world
    0,0.000,leg,3,1,2.05,0.45,1,world
    1,0.100,none,,,,,,world

``frame`` is the frame index in the run (``Frame.index``, 0-based); ``stamp`` (s) is
informational (checked against the run's stamp when given, a note on mismatch);
``kind`` is ``person``, ``leg`` or ``none`` (the frame is annotated and nobody is in
it); ``id`` an integer; ``person_id`` the person a leg belongs to (empty: -1); ``x``,
``y`` in metres in ``frame_name`` (``world``, ``robot`` or ``laser:<frame_id>``, the
same for all rows of a frame); ``moving`` 1, 0 or empty (unknown: for legs it is then
inferred, see :func:`infer_leg_motion`). Frames with no row have no truth.
:func:`write_truth_csv` writes this form from frames; ``open_run(path, truth_csv=...)``
reads it (:class:`TruthCsvRun`).

Segment classes (DESIGN §2): ``mp`` leg of a moving person, ``sp`` leg of a static
person, ``so`` static object (the default). :func:`segment_true_class` gives the class of
a segment from its beams' class codes (majority vote, ties to the person class);
:func:`label_beams_by_proximity` / :func:`frame_beam_labels` label beams from leg
centres (within ``radius``) for runs such as leg_tracker's positives, whose truth is leg
centroids only; :func:`label_segments_by_proximity` labels segment centres directly.
"""

from __future__ import annotations

import csv
import math
import os
from collections import deque
from dataclasses import replace
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import numpy as np

from recordings.errors import RecordingError, where
from recordings._assemble import note
from recordings.model import (CLASS_CODES, CLASS_NAMES, NO_RETURN, Frame, FrameTruth, LegTruth,
                              compose_poses, invert_pose,
                              PersonTruth, Pose, RunInfo, transform_points)

__all__ = [
    "CSV_COLUMNS",
    "read_truth_csv",
    "write_truth_csv",
    "TruthCsvRun",
    "infer_leg_motion",
    "frame_pose",
    "convert_truth",
    "to_frame",
    "leg_class",
    "label_beams_by_proximity",
    "frame_beam_labels",
    "label_segments_by_proximity",
    "segment_true_class",
]

CSV_COLUMNS = ("frame", "stamp", "kind", "id", "person_id", "x", "y", "moving", "frame_name")


# -- classes -------------------------------------------------------------------------------

def segment_true_class(beam_class_codes: Sequence[int] | np.ndarray) -> str:
    """True class of a segment from the class codes of its beams.

    Majority vote over the beams with a return (``NO_RETURN`` beams are ignored); a tie
    between a person class and ``so`` goes to the person class, a tie between ``mp`` and
    ``sp`` to ``mp``. A segment with no labelled beam is ``so``.
    """
    codes = np.asarray(beam_class_codes, dtype=np.int64).ravel()
    counts = {name: int(np.count_nonzero(codes == code)) for name, code in CLASS_CODES.items()}
    best = max(counts.values())
    if best == 0:
        return "so"
    for name in ("mp", "sp", "so"):  # tie order: person classes first
        if counts[name] == best:
            return name
    return "so"  # pragma: no cover


def leg_class(leg: LegTruth, unknown: str = "mp") -> str:
    """Class name of a leg: ``mp`` if moving, ``sp`` if static, ``unknown`` if not known."""
    if leg.moving is None:
        return unknown
    return "mp" if leg.moving else "sp"


def label_beams_by_proximity(xy: np.ndarray, legs: Sequence[LegTruth], radius: float = 0.15,
                             unknown: str = "mp") -> np.ndarray:
    """Class code of each beam end point: the class of the nearest leg centre within
    ``radius`` (m), else ``so``; ``NO_RETURN`` where the point is NaN (no return).

    ``xy`` (n, 2) and the legs must be in the same frame.
    """
    xy = np.asarray(xy, dtype=np.float64)
    out = np.full(xy.shape[0], CLASS_CODES["so"], dtype=np.int8)
    valid = np.isfinite(xy).all(axis=1)
    out[~valid] = NO_RETURN
    if legs and valid.any():
        centres = np.array([(g.x, g.y) for g in legs], dtype=np.float64)
        codes = np.array([CLASS_CODES[leg_class(g, unknown)] for g in legs], dtype=np.int8)
        d = np.hypot(xy[valid, None, 0] - centres[None, :, 0], xy[valid, None, 1] - centres[None, :, 1])
        j = np.argmin(d, axis=1)
        near = d[np.arange(d.shape[0]), j] <= radius
        lab = np.where(near, codes[j], CLASS_CODES["so"])
        out[valid] = lab
    return out


def label_segments_by_proximity(centres: np.ndarray, legs: Sequence[LegTruth], radius: float = 0.3,
                                unknown: str = "mp") -> list[str]:
    """Class of each segment centre (k, 2): the class of the nearest leg within ``radius``
    (m), else ``so``. Centres and legs must be in the same frame."""
    codes = label_beams_by_proximity(np.asarray(centres, dtype=np.float64).reshape(-1, 2), legs,
                                     radius, unknown)
    return [CLASS_NAMES.get(int(c), "so") for c in codes]


def frame_beam_labels(frame: Frame, radius: float = 0.15, unknown: str = "mp",
                      robot_pose: Pose | None = None) -> tuple[np.ndarray, ...]:
    """Per-scan beam class codes of a frame from its legs' positions (by proximity).

    The legs are converted into each scan's laser frame (:func:`to_frame`); returns one
    int8 array per scan of ``frame.scans``. A frame without truth gets all ``so``
    (``NO_RETURN`` for beams without a return).
    """
    out = []
    for sc in frame.scans:
        pts = sc.points_laser()
        legs: Sequence[LegTruth] = ()
        if frame.truth is not None and frame.truth.legs:
            legs = convert_truth(frame, f"laser:{sc.frame_id}", robot_pose).legs
        out.append(label_beams_by_proximity(pts, legs, radius, unknown))
    return tuple(out)


# -- frame conversions ---------------------------------------------------------------------

def frame_pose(frame: Frame, name: str, robot_pose: Pose | None = None) -> Pose:
    """Pose of the frame ``name`` (``world``, ``robot``, ``laser:<id>``) in the world frame.

    The robot pose is ``robot_pose`` when given, else the truth's ``robot_pose``, else the
    wheel odometry (then "world" is the odometry frame).
    """
    if name == "world":
        return (0.0, 0.0, 0.0)
    rp = robot_pose
    if rp is None and frame.truth is not None:
        rp = frame.truth.robot_pose
    if rp is None:
        rp = frame.odometry
    if rp is None:
        raise RecordingError(f"{where(None, frame=frame.index, field='robot_pose')}: converting "
                             f"truth from/to {name!r} needs a robot pose (none in truth or odometry)")
    if name == "robot":
        return rp
    if name.startswith("laser:"):
        fid = name.split(":", 1)[1]
        for sc in frame.scans:
            if sc.frame_id == fid:
                return compose_poses(rp, sc.mount)
        raise RecordingError(f"{where(None, frame=frame.index, field='frame')}: no laser "
                             f"{fid!r} in the frame (lasers: {[s.frame_id for s in frame.scans]})")
    raise RecordingError(f"{where(None, frame=frame.index, field='frame')}: unknown frame "
                         f"{name!r} (world, robot or laser:<id>)")






def to_frame(frame: Frame, xy: np.ndarray, source: str, target: str,
             robot_pose: Pose | None = None) -> np.ndarray:
    """Map points (n, 2) from frame ``source`` to frame ``target`` of this ``frame``."""
    if source == target:
        return np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    rel = compose_poses(invert_pose(frame_pose(frame, target, robot_pose)),
                   frame_pose(frame, source, robot_pose))
    return transform_points(rel, np.asarray(xy, dtype=np.float64).reshape(-1, 2))


def convert_truth(frame: Frame, target: str, robot_pose: Pose | None = None) -> FrameTruth:
    """The frame's truth with persons and legs expressed in ``target``."""
    tr = frame.truth
    if tr is None:
        raise RecordingError(f"{where(None, frame=frame.index, field='truth')}: frame has no truth")
    if tr.frame == target:
        return tr
    pxy = to_frame(frame, np.array([(p.x, p.y) for p in tr.persons]).reshape(-1, 2), tr.frame,
                   target, robot_pose)
    lxy = to_frame(frame, np.array([(g.x, g.y) for g in tr.legs]).reshape(-1, 2), tr.frame,
                   target, robot_pose)
    persons = tuple(replace(p, x=float(q[0]), y=float(q[1])) for p, q in zip(tr.persons, pxy))
    legs = tuple(replace(g, x=float(q[0]), y=float(q[1])) for g, q in zip(tr.legs, lxy))
    return replace(tr, frame=target, persons=persons, legs=legs)


# -- moving / static from displacement -----------------------------------------------------

def _leg_xy(frame: Frame) -> np.ndarray:
    """Leg positions of a frame in the world (odometry) frame when a pose is known, else
    in the truth's own frame."""
    tr = frame.truth
    assert tr is not None
    xy = np.array([(g.x, g.y) for g in tr.legs], dtype=np.float64).reshape(-1, 2)
    if tr.frame != "world":
        try:
            return to_frame(frame, xy, tr.frame, "world")
        except RecordingError:
            return xy  # no pose: a static robot is assumed
    return xy


def infer_leg_motion(frames: Iterable[Frame], window_s: float = 0.5, speed: float = 0.25,
                     gate: float = 1.0) -> Iterator[Frame]:
    """Set ``moving`` of legs that lack it, from their displacement (streaming).

    For a leg in frame i, the nearest leg (within ``gate`` m) is looked up in the frames
    nearest to ``t_i - window_s`` and ``t_i + window_s``; the leg is moving when its speed
    over either interval exceeds ``speed`` (m/s). Over ±0.5 s both legs of a walking
    person move (a stance leg alone would look static frame to frame), while the sway of
    a standing person stays well below 0.25 m/s. Positions are compared in the world
    (odometry) frame when the robot pose is known, else in the truth's frame (a static
    robot assumed). Frames are not compared across a frame flagged ``"gap"`` (a jump in
    the recording hidden by nominal stamps). Legs with no neighbour on either side keep
    ``moving=None``.
    """
    buf: deque[tuple[Frame, np.ndarray | None, int]] = deque()
    head = 0  # index in buf of the next frame to emit
    piece = 0  # pieces of the recording between frames flagged "gap"

    def needs(f: Frame) -> bool:
        return f.truth is not None and any(g.moving is None for g in f.truth.legs)

    def finish(i: int) -> Frame:
        f, xy, own = buf[i]
        if xy is None or f.truth is None:
            return f
        t = f.stamp
        sides = []
        for target in (t - window_s, t + window_s):
            best = None
            for j, (g, gxy, pc) in enumerate(buf):
                if j == i or gxy is None or not len(gxy) or pc != own:
                    continue
                d = abs(g.stamp - target)
                if best is None or d < best[0]:
                    best = (d, j)
            if best is not None and buf[best[1]][0].stamp != t:
                sides.append(best[1])
        legs = []
        for k, leg in enumerate(f.truth.legs):
            if leg.moving is not None:
                legs.append(leg)
                continue
            moving = None
            for j in sides:
                g, gxy, _ = buf[j]
                assert gxy is not None
                dist = np.hypot(gxy[:, 0] - xy[k, 0], gxy[:, 1] - xy[k, 1])
                m = int(np.argmin(dist))
                if dist[m] <= gate:
                    v = float(dist[m]) / abs(g.stamp - t)
                    moving = bool(moving) or bool(v > speed)
            legs.append(replace(leg, moving=moving))
        return replace(f, truth=replace(f.truth, legs=tuple(legs)))

    for frame in frames:
        xy = _leg_xy(frame) if frame.truth is not None and frame.truth.legs else None
        if "gap" in frame.flags:
            piece += 1
        buf.append((frame, xy, piece))
        while head < len(buf) and buf[-1][0].stamp >= buf[head][0].stamp + window_s:
            f = buf[head][0]
            yield finish(head) if needs(f) else f
            head += 1
            while head > 0 and buf[0][0].stamp < buf[head - 1][0].stamp - 2 * window_s:
                buf.popleft()
                head -= 1
    while head < len(buf):
        f = buf[head][0]
        yield finish(head) if needs(f) else f
        head += 1


# -- CSV -----------------------------------------------------------------------------------

def write_truth_csv(path: str | os.PathLike[str], frames: Iterable[Frame]) -> int:
    """Write the persons and legs of each frame with truth as CSV rows; returns rows."""
    rows = 0
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)

        def mv(v: bool | None) -> str:
            return "" if v is None else str(int(v))

        for frame in frames:
            tr = frame.truth
            if tr is None:
                continue
            if not tr.persons and not tr.legs:
                w.writerow((frame.index, repr(frame.stamp), "none", "", "", "", "", "", tr.frame))
                rows += 1
            for p in tr.persons:
                w.writerow((frame.index, repr(frame.stamp), "person", p.id, "", repr(p.x), repr(p.y),
                            mv(p.moving), tr.frame))
                rows += 1
            for g in tr.legs:
                w.writerow((frame.index, repr(frame.stamp), "leg", g.id, g.person_id, repr(g.x),
                            repr(g.y), mv(g.moving), tr.frame))
                rows += 1
    return rows


def read_truth_csv(path: str | os.PathLike[str]) -> dict[int, tuple[float | None, FrameTruth]]:
    """Read a truth CSV: frame index → (stamp or None, FrameTruth).

    Raises
    ------
    RecordingError
        Missing file or columns, or a bad value (naming the line and the column).
    """
    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"{p}: no such truth CSV file")
    acc: dict[int, dict[str, object]] = {}
    with open(p, newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise RecordingError(f"{p}: empty truth CSV (expected a header "
                                 f"{','.join(CSV_COLUMNS)})") from None
        header = [h.strip() for h in header]
        missing = [c for c in CSV_COLUMNS if c not in header and c not in ("stamp", "person_id")]
        if missing:
            raise RecordingError(f"{where(p, line=1)}: missing column(s) {', '.join(missing)} "
                                 f"(expected {','.join(CSV_COLUMNS)})")
        col = {name: header.index(name) for name in CSV_COLUMNS if name in header}
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) < len(header):
                raise RecordingError(f"{where(p, line=lineno)}: {len(row)} columns, expected "
                                     f"{len(header)}")

            def get(name: str) -> str:
                return row[col[name]].strip() if name in col else ""

            def num(name: str, kind: type = float, required: bool = True) -> float | int | None:
                s = get(name)
                if not s:
                    if required:
                        raise RecordingError(f"{where(p, line=lineno, field=name)}: empty")
                    return None
                try:
                    v = kind(s)
                except ValueError:
                    raise RecordingError(f"{where(p, line=lineno, field=name)}: {s!r} is not "
                                         f"{'an integer' if kind is int else 'a number'}") from None
                if kind is float and not math.isfinite(v):
                    raise RecordingError(f"{where(p, line=lineno, field=name)}: {s!r} is not finite")
                return v

            idx = int(num("frame", int))  # type: ignore[arg-type]
            if idx < 0:
                raise RecordingError(f"{where(p, line=lineno, field='frame')}: negative index {idx}")
            kind = get("kind")
            if kind not in ("person", "leg", "none"):
                raise RecordingError(f"{where(p, line=lineno, field='kind')}: {kind!r} is not "
                                     f"person, leg or none")
            fname = get("frame_name") or "world"
            if not (fname in ("world", "robot") or (fname.startswith("laser:") and len(fname) > 6)):
                raise RecordingError(f"{where(p, line=lineno, field='frame_name')}: {fname!r} is "
                                     f"not world, robot or laser:<frame_id>")
            entry = acc.setdefault(idx, {"stamp": num("stamp", float, False), "frame": fname,
                                         "persons": [], "legs": []})
            if entry["frame"] != fname:
                raise RecordingError(f"{where(p, line=lineno, field='frame_name')}: {fname!r} "
                                     f"differs from {entry['frame']!r} of earlier rows of frame {idx}")
            if kind == "none":
                continue
            mv_s = get("moving")
            if mv_s not in ("", "0", "1", "true", "false", "True", "False"):
                raise RecordingError(f"{where(p, line=lineno, field='moving')}: {mv_s!r} is not "
                                     f"1, 0 or empty")
            moving = None if mv_s == "" else mv_s in ("1", "true", "True")
            ident = int(num("id", int))  # type: ignore[arg-type]
            x, y = float(num("x")), float(num("y"))  # type: ignore[arg-type]
            if kind == "person":
                entry["persons"].append(PersonTruth(ident, x, y, moving))  # type: ignore[union-attr]
            else:
                pid = num("person_id", int, False)
                entry["legs"].append(LegTruth(ident, -1 if pid is None else int(pid), x, y,  # type: ignore[union-attr]
                                              moving))
    return {i: (e["stamp"], FrameTruth(frame=e["frame"], persons=tuple(e["persons"]),  # type: ignore[arg-type]
                                       legs=tuple(e["legs"])))  # type: ignore[arg-type]
            for i, e in acc.items()}


class TruthCsvRun:
    """A run whose ground truth comes from a CSV file (:func:`read_truth_csv`).

    The CSV's truth replaces the run's own (frames without rows get ``truth=None``; the
    run's per-beam truth is dropped). Legs without a moving flag get one inferred
    (:func:`infer_leg_motion`).
    """

    def __init__(self, run: object, truth_csv: str | os.PathLike[str]) -> None:
        self._run = run
        self.path = getattr(run, "path", "")
        self.truth_path = str(truth_csv)
        try:
            self._truth = read_truth_csv(truth_csv)
        except RecordingError:
            run.close()  # type: ignore[attr-defined]
            raise
        self.info: RunInfo = run.info  # type: ignore[attr-defined]
        self.info.has_truth = bool(self._truth)
        kinds = {("legs" if t.legs else "persons") for _, t in self._truth.values() if t.legs or t.persons}
        self.info.truth_kind = "legs" if "legs" in kinds else ("persons" if kinds else None)
        note(self.info, f"ground truth from {self.truth_path} ({len(self._truth)} frames annotated)")

    def __iter__(self) -> Iterator[Frame]:
        def frames() -> Iterator[Frame]:
            bad = 0
            for f in self._run:  # type: ignore[attr-defined]
                got = self._truth.get(f.index)
                if got is None:
                    yield replace(f, truth=None)
                    continue
                stamp, tr = got
                if stamp is not None and abs(stamp - f.stamp) > 1e-3:
                    bad += 1
                yield replace(f, truth=tr)
            if bad:
                note(self.info, f"{bad} frame(s) of {self.truth_path} have a stamp that differs "
                                f"from the run's by more than 1 ms")

        yield from infer_leg_motion(frames())

    def close(self) -> None:
        self._run.close()  # type: ignore[attr-defined]

    def __enter__(self) -> "TruthCsvRun":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

