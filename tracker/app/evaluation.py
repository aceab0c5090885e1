"""Scoring a pipeline's outputs against ground truth (DESIGN §7): ``qftrack evaluate``.

Two ways in, one set of figures (the keys of ``metrics.json``):

* :class:`StreamingEvaluator` — fed by :func:`tracker.app.pipeline.run_pipeline` frame by frame;
* :func:`evaluate_outputs` — reads an output folder (``tracks.csv``, ``segments.csv``,
  ``poses.csv``) and any ground truth run, optionally restricted to a bearing sector of the
  laser's field of view, scoring only the frames the ground truth spans.

Keys: ``mota``, ``motp_m``, ``idf1``, ``id_switches``, ``precision``, ``recall``,
``percent_correct``, ``state_accuracy`` (plus ``ospa``, ``gospa``, false positives, misses,
mostly tracked / lost, and the detection confusion matrix). Tracking figures compare confirmed
tracks with the true persons (CLEAR MOT at ``match_radius``); detection figures compare segment
classes with the segments' true classes (the paper's %correct, Eq. 27, and leg precision /
recall).

Truth in the simulator's world frame is brought into the estimated world frame by the fixed
transform that aligns the first frame (estimate ∘ truth⁻¹); truth in the robot or a laser frame
is placed with the estimated pose of its frame.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from recordings.errors import QftrackError
from recordings.model import Frame, compose_poses, invert_pose, PersonTruth, transform_points

__all__ = ["EvaluationError", "DetectionScorer", "StreamingEvaluator", "evaluate_outputs",
           "format_metrics", "METRIC_KEYS"]

METRIC_KEYS = ("mota", "motp_m", "idf1", "id_switches", "precision", "recall", "percent_correct",
               "state_accuracy")


class EvaluationError(QftrackError):
    """Outputs or ground truth cannot be evaluated."""


Pose = tuple[float, float, float]


def _truth_to_world(frame: Frame, pose: Pose, align: Pose | None, xy: np.ndarray) -> np.ndarray:
    """Points (k, 2) in the frame of ``frame.truth`` → the estimated world frame."""
    from recordings.truth import frame_pose

    name = frame.truth.frame
    if name == "world":
        return transform_points(align, xy) if align is not None else xy
    # the truth frame's pose in the robot frame, then the estimated robot pose
    local = frame_pose(frame, name, robot_pose=(0.0, 0.0, 0.0))
    return transform_points(pose, transform_points(local, xy))


def _persons_from_legs(legs: Iterable[Any], pairing_distance: float = 0.7) -> list[PersonTruth]:
    """Persons made of annotated legs: the legs of one ``person_id`` are averaged; legs whose
    person is unknown (``person_id < 0``, e.g. leg_tracker's cluster labels) are paired greedily
    by distance (closer than ``pairing_distance``), a lone leg being a person too. Such persons
    get frame-local ids (100000 + k): identity metrics are then not meaningful."""
    groups: dict[int, list[Any]] = defaultdict(list)
    loose = []
    for leg in legs:
        (groups[leg.person_id] if leg.person_id >= 0 else loose).append(leg)
    persons = [PersonTruth(pid, float(np.mean([l.x for l in g])), float(np.mean([l.y for l in g])),
                           g[0].moving) for pid, g in groups.items()]
    free = list(loose)
    k = 0
    while free:
        a = free.pop(0)
        d = [math.hypot(a.x - b.x, a.y - b.y) for b in free]
        mate = free.pop(int(np.argmin(d))) if d and min(d) < pairing_distance else None
        g = [a] if mate is None else [a, mate]
        moving = a.moving if mate is None or a.moving == mate.moving else (a.moving or mate.moving)
        persons.append(PersonTruth(100000 + k, float(np.mean([l.x for l in g])),
                                   float(np.mean([l.y for l in g])), moving))
        k += 1
    return persons


def persons_world(frame: Frame, pose: Pose, align: Pose | None) -> list[PersonTruth]:
    """True persons of ``frame`` in the estimated world frame (made of its legs when only legs
    are annotated, :func:`_persons_from_legs`)."""
    truth = frame.truth
    if truth is None:
        return []
    persons = list(truth.persons) or _persons_from_legs(truth.legs)
    if not persons:
        return []
    xy = _truth_to_world(frame, pose, align, np.array([(p.x, p.y) for p in persons], dtype=np.float64))
    return [PersonTruth(p.id, float(q[0]), float(q[1]), p.moving) for p, q in zip(persons, xy)]


class DetectionScorer:
    """Detection figures over segments: the paper's %correct (Eq. 27) and leg precision/recall.

    A segment whose true class is ``mp``/``sp`` is a positive example (n_ex); it counts a false
    negative when predicted ``so`` and a false positive when predicted the other person class.
    A true ``so`` segment predicted as a person counts a false positive (DESIGN §6).
    Precision / recall are those of "is a person leg" over the segments.
    """

    def __init__(self) -> None:
        self.n_ex = self.fp = self.fn = 0
        self.tp_leg = self.fp_leg = self.fn_leg = 0
        self.confusion = np.zeros((3, 3), dtype=np.int64)  # true × predicted, codes so mp sp

    def add(self, segments: Iterable[Any]) -> None:
        codes = {"so": 0, "mp": 1, "sp": 2, None: 0}
        for s in segments:
            t = s.true_class
            if t is None:
                continue
            pred = s.pred_class if s.pred_class in ("mp", "sp") else "so"
            self.confusion[codes[t], codes[pred]] += 1
            person_t, person_p = t in ("mp", "sp"), pred in ("mp", "sp")
            if person_t:
                self.n_ex += 1
                if pred == "so":
                    self.fn += 1
                elif pred != t:
                    self.fp += 1
            elif person_p:
                self.fp += 1
            self.tp_leg += person_t and person_p
            self.fp_leg += person_p and not person_t
            self.fn_leg += person_t and not person_p

    def as_dict(self) -> dict[str, Any]:
        def ratio(a: int, b: int) -> float:
            return a / b if b else float("nan")
        return {
            "percent_correct": 100.0 * (1.0 - (self.fp + self.fn) / self.n_ex) if self.n_ex else float("nan"),
            "precision": ratio(self.tp_leg, self.tp_leg + self.fp_leg),
            "recall": ratio(self.tp_leg, self.tp_leg + self.fn_leg),
            "n_ex": self.n_ex, "fp": self.fp, "fn": self.fn,
            "confusion_so_mp_sp": self.confusion.tolist(),
        }


class StreamingEvaluator:
    """Tracking + detection figures accumulated frame by frame."""

    def __init__(self, match_radius: float = 0.5, sector: tuple[float, float] | None = None,
                 seen_within: float = 1.0) -> None:
        from tracker.app.metrics import TrackingEvaluator

        self.match_radius = match_radius
        self.sector = sector
        self.seen_within = seen_within
        self._last_seen: dict[int, float] = {}
        self.tracking = TrackingEvaluator(match_radius=match_radius)
        self.detection = DetectionScorer()

    @property
    def frames(self) -> int:
        return self.tracking.frames

    def add(self, result: Any, align: Pose | None) -> None:
        """Add one :class:`tracker.app.pipeline.FrameResult`."""
        truth = persons_world(result.frame, result.pose, align)
        tracks = list(result.tracks)
        segments = result.detections.segments if result.detections is not None else []
        self.add_frame(result.frame, result.pose, truth, tracks, segments)

    def add_frame(self, frame: Frame, pose: Pose, truth: list[PersonTruth], tracks: list[Any],
                  segments: Iterable[Any]) -> None:
        """Add one frame. When the truth says which legs are visible, only the persons seen
        (a visible leg) within the last ``seen_within`` seconds are asked of the tracker: one
        the sensor has not seen for longer cannot be tracked, one hidden for a moment can."""
        legs = frame.truth.legs if frame.truth is not None else ()
        if legs and all(leg.person_id >= 0 for leg in legs):
            for leg in legs:
                if leg.visible:
                    self._last_seen[leg.person_id] = frame.stamp
            truth = [p for p in truth
                     if frame.stamp - self._last_seen.get(p.id, -math.inf) <= self.seen_within + 1e-9]
        if self.sector is not None:
            keep = _sector_filter(frame, pose, self.sector)
            truth = [p for p in truth if keep(p.x, p.y)]
            tracks = [t for t in tracks if keep(t.x, t.y)]
            segments = [s for s in segments if keep(*s.leg_centre_world)]
        self.tracking.add_frame(truth, tracks)
        self.detection.add(segments)

    def metrics(self) -> dict[str, Any]:
        m = self.tracking.summary()
        d = self.detection.as_dict()
        return {
            "mota": m.mota, "motp_m": m.motp, "idf1": m.idf1, "id_switches": m.id_switches,
            "precision": d["precision"], "recall": d["recall"],
            "percent_correct": d["percent_correct"], "state_accuracy": m.state_accuracy,
            "ospa": m.ospa, "gospa": m.gospa, "false_positives": m.false_positives,
            "misses": m.misses, "objects": m.objects, "mostly_tracked": m.mostly_tracked,
            "partially_tracked": m.partially_tracked, "mostly_lost": m.mostly_lost,
            "state_matches": m.state_matches, "match_radius_m": m.match_radius,
            "scored_frames": m.frames, "detection": d,
        }


def _sector_filter(frame: Frame, pose: Pose, sector: tuple[float, float]):
    """A predicate on world points: inside the bearing sector (deg) of the first laser."""
    mount = frame.scans[0].mount if frame.scans else (0.0, 0.0, 0.0)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    lx = pose[0] + c * mount[0] - s * mount[1]
    ly = pose[1] + s * mount[0] + c * mount[1]
    lth = pose[2] + mount[2]
    lo, hi = math.radians(sector[0]), math.radians(sector[1])

    def keep(x: float, y: float) -> bool:
        b = math.atan2(y - ly, x - lx) - lth
        b = math.atan2(math.sin(b), math.cos(b))
        return lo <= b <= hi

    return keep


@dataclass
class _Row:
    """A track or segment read back from an output CSV (duck-types what the scorers read)."""

    id: int
    x: float
    y: float
    moving: bool
    confirmed: bool


@dataclass
class _SegmentRow:
    index: int
    first_beam: int
    last_beam: int
    leg_centre_world: tuple[float, float]  # the x, y of segments.csv
    pred_class: str | None
    true_class: str | None


def _float(v: str) -> float:
    return float(v) if v not in ("", None) else math.nan


def _read_csv(path: Path, required: tuple[str, ...]) -> list[dict[str, str]]:
    if not path.is_file():
        raise EvaluationError(f"{path}: missing (is this a qftrack output folder?)")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in required if c not in (reader.fieldnames or [])]
        if missing:
            raise EvaluationError(f"{path}: line 1, field(s) {', '.join(missing)}: missing columns")
        return list(reader)


def evaluate_outputs(out_dir: str | Path, truth_run: Any, *, match_radius: float = 0.5,
                     sector: tuple[float, float] | None = None, truth_radius: float = 0.15,
                     seen_within: float = 1.0) -> dict[str, Any]:
    """Score the outputs in ``out_dir`` against the ground truth of ``truth_run`` (an open run).

    Frames are matched by index; only frames from the first to the last annotated frame are
    scored. Segment true classes come from the truth run, as the detector labels them (beam truth
    when it has it, else the proximity of the segment's leg centre to a true leg within
    ``truth_radius`` + the leg radius).
    """
    out_dir = Path(out_dir)
    poses = {int(r["frame"]): (float(r["x"]), float(r["y"]), float(r["theta"]))
             for r in _read_csv(out_dir / "poses.csv", ("frame", "x", "y", "theta"))}
    tracks: dict[int, list[_Row]] = defaultdict(list)
    for k, r in enumerate(_read_csv(out_dir / "tracks.csv", ("frame", "track", "x", "y", "state",
                                                             "confirmed")), start=2):
        try:
            tracks[int(r["frame"])].append(_Row(int(r["track"]), float(r["x"]), float(r["y"]),
                                                r["state"] == "moving", r["confirmed"] == "1"))
        except ValueError as exc:
            raise EvaluationError(f"{out_dir / 'tracks.csv'}: line {k}: {exc}") from None
    segments: dict[int, list[_SegmentRow]] = defaultdict(list)
    for k, r in enumerate(_read_csv(out_dir / "segments.csv", ("frame", "segment", "first_beam",
                                                               "last_beam", "x", "y", "pred_class")),
                          start=2):
        try:
            segments[int(r["frame"])].append(_SegmentRow(
                int(r["segment"]), int(r["first_beam"]), int(r["last_beam"]),
                (_float(r["x"]), _float(r["y"])), r["pred_class"] or None, None))
        except ValueError as exc:
            raise EvaluationError(f"{out_dir / 'segments.csv'}: line {k}: {exc}") from None
    if not poses:
        raise EvaluationError(f"{out_dir / 'poses.csv'}: no frame")

    frames = [f for f in truth_run if f.truth is not None and f.index in poses]
    if not frames:
        raise EvaluationError(f"{truth_run.path}: no annotated frame matches a frame of {out_dir} "
                              f"({len(poses)} frames there)")
    first, last = frames[0].index, frames[-1].index
    ev = StreamingEvaluator(match_radius=match_radius, sector=sector, seen_within=seen_within)
    align: Pose | None = None
    by_index = {f.index: f for f in frames}
    for idx in range(first, last + 1):
        frame = by_index.get(idx)
        if frame is None or idx not in poses:
            continue
        pose = poses[idx]
        if align is None and frame.truth.robot_pose is not None and frame.truth.frame == "world":
            align = compose_poses(pose, invert_pose(frame.truth.robot_pose))
        segs = segments.get(idx, [])
        _label_segments(frame, pose, segs, truth_radius)
        ev.add_frame(frame, pose, persons_world(frame, pose, align), tracks.get(idx, []), segs)
    out = ev.metrics()
    out["first_frame"], out["last_frame"] = first, last
    return out


def _label_segments(frame: Frame, pose: Pose, segs: list[_SegmentRow], tolerance: float) -> None:
    """True classes of segments read back from ``segments.csv``, by the same rule the detector
    applies while it runs (:func:`detection.truth.segment_true_classes`: beam truth when the run
    has it, else the proximity of the leg-centre estimate to a true leg)."""
    from detection.segmentation import segments_from_ranges
    from detection.truth import segment_true_classes

    if not segs:
        return
    merged = frame.merged()
    segments = segments_from_ranges(np.array([s.first_beam for s in segs]),
                                    np.array([s.last_beam for s in segs]), len(merged))
    centres = transform_points(invert_pose(pose), np.array([s.leg_centre_world for s in segs], dtype=np.float64))
    for s, cls in zip(segs, segment_true_classes(frame, merged, segments, centres, tolerance=tolerance)):
        s.true_class = cls


def format_metrics(metrics: dict[str, Any]) -> str:
    """The headline figures as an aligned text table."""
    rows = [("MOTA", metrics.get("mota")), ("MOTP (m)", metrics.get("motp_m")),
            ("IDF1", metrics.get("idf1")), ("ID switches", metrics.get("id_switches")),
            ("precision (legs)", metrics.get("precision")), ("recall (legs)", metrics.get("recall")),
            ("%correct (Eq. 27)", metrics.get("percent_correct")),
            ("state accuracy", metrics.get("state_accuracy")),
            ("OSPA (m)", metrics.get("ospa")), ("GOSPA", metrics.get("gospa")),
            ("scored frames", metrics.get("scored_frames"))]
    lines = []
    for name, v in rows:
        if v is None:
            continue
        text = f"{v:.4f}" if isinstance(v, float) and math.isfinite(v) else str(v)
        lines.append(f"{name:<20} {text}")
    return "\n".join(lines)
