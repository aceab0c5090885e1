"""The per-frame detection front end (paper §3; DESIGN §4): :class:`PeopleDetector`.

``PeopleDetector.detect(frame, pose)`` reads like the method: merge the scans, segment at
range jumps, compute the segment features, add the scan to the occupancy grids (world frame,
robot pose from odometry), pick the candidate segments (coarse size prefilter), compute their
P_new patterns (Eq. 1–3) and summary values (Eq. 16–17), and hand the batch to the classifier
when one is plugged in (``classifier.classify(batch) -> Classification(cls, dof, psi)``).
Set ``detector.stage_times = {}`` to accumulate the CPU seconds of each stage.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from recordings.errors import where
from recordings.model import CLASS_NAMES, Frame, transform_points

from detection.config import DetectionConfig
from detection.errors import DetectionError
from detection.features import SegmentFeatures, segment_features
from detection.grid import OccupancyGrids
from detection.patterns import SegmentBatch
from detection.pnew import candidates, pnew_at_cells, pnew_summary
from detection.segmentation import Segments, segment_scan
from detection.truth import segment_true_classes

__all__ = ["Detections", "PeopleDetector", "Segment"]


@dataclass(slots=True)
class Segment:
    """One segment of a frame with its features, P_new summary and classes."""

    index: int
    first_beam: int  # index into frame.merged(); > last_beam when the segment wraps
    last_beam: int
    n_points: int
    width: float  # m
    gap: float  # m
    centroid_world: tuple[float, float]
    leg_centre_world: tuple[float, float]
    average_pnew: float  # Eq. 16 at the default window; NaN when not a candidate / no lag yet
    t_pnew: float  # Eq. 17 (lag λ in 1..Λ); NaN likewise
    is_candidate: bool
    true_class: str | None = None  # 'mp' / 'sp' / 'so' from ground truth
    pred_class: str | None = None  # from the classifier; None without one
    dof: float = math.nan  # the winning rule's degree of fulfilment


@dataclass
class Detections:
    """The output of :meth:`PeopleDetector.detect` for one frame."""

    frame_index: int
    stamp: float
    pose: tuple[float, float, float]
    segments: list[Segment]
    batch: SegmentBatch  # the candidates' features and patterns
    candidate_index: np.ndarray  # (n,) rows of batch -> segment indices
    segmentation: Segments
    flags: tuple[str, ...] = ()

    def legs(self) -> list[Segment]:
        """The segments classified as legs (pred_class ``mp`` or ``sp``)."""
        return [s for s in self.segments if s.pred_class in ("mp", "sp")]

    def beam_mask(self, classes: tuple[str, ...] = ("mp", "sp"), *, truth: bool = False) -> np.ndarray:
        """Bool mask over the merged scan's beams of the segments of the given classes
        (predicted, or true with ``truth=True``): e.g. the ``exclude`` of odometry."""
        mask = np.zeros(self.segmentation.n_beams, bool)
        for s in self.segments:
            if (s.true_class if truth else s.pred_class) in classes:
                mask[self.segmentation.beams_of(s.index)] = True
        return mask


class Classifier(Protocol):
    def classify(self, batch: SegmentBatch) -> Any: ...


class PeopleDetector:
    """Segments, features, occupancy grids and P_new patterns, frame by frame (paper §3).

    Parameters
    ----------
    config
        :class:`DetectionConfig` (defaults when None).
    classifier
        Anything with ``classify(batch) -> Classification(cls, dof, psi)`` (e.g.
        ``detection.qftr.QFTRClassifier``); None leaves ``pred_class`` None.
    """

    def __init__(self, config: DetectionConfig | None = None,
                 classifier: Classifier | None = None) -> None:
        self.config = config or DetectionConfig()
        self.classifier = classifier
        self.grids = OccupancyGrids(self.config)
        self._last_stamp: float | None = None
        #: set to a dict to accumulate the CPU seconds of each stage of :meth:`detect`
        #: (``merge``, ``segments``, ``grid``, ``pnew``, ``classify``, ``records``; benchmarks)
        self.stage_times: dict[str, float] | None = None

    def reset(self) -> None:
        """Forget the grids (start of a new run)."""
        self.grids.reset()
        self._last_stamp = None

    def detect(self, frame: Frame, pose: tuple[float, float, float]) -> Detections:
        """Detect the candidate leg segments of one frame; ``pose`` = robot pose in the world.

        Raises
        ------
        DetectionError
            Bad pose or scan, with the frame number in the message.
        """
        try:
            return self._detect(frame, pose)
        except DetectionError as exc:
            msg = str(exc)
            if f"frame {frame.index}" in msg:
                raise
            raise DetectionError(f"{where(None, frame=frame.index)}: {msg}") from exc

    def _detect(self, frame: Frame, pose: tuple[float, float, float]) -> Detections:
        c = self.config
        lap = _Laps(self.stage_times)
        pose = _check_pose(frame, pose)
        scan = frame.merged()
        lap("merge")
        # 1. segmentation of the merged scan at range jumps (paper §3)
        segs = segment_scan(scan.ranges, scan.valid, wraps=scan.wraps,
                            jump_threshold=c.jump_threshold)
        # 2. features nPoints, width, gap, centroid, leg centre (robot frame)
        feats = segment_features(segs, scan.xy, scan.ranges, wraps=scan.wraps,
                                 leg_radius=(c.leg_radius_min, c.leg_radius_max))
        lap("segments")
        # 3. occupancy grids: add this scan in the world frame
        flags: list[str] = []
        if self._last_stamp is not None and frame.stamp < self._last_stamp:
            flags.append("time_backwards")
            self.grids.reset()
        self._last_stamp = frame.stamp
        isolated = np.zeros(len(scan), bool)  # single-beam segments: likely mixed pixels
        isolated[segs.first_beam[segs.n_points == 1]] = True
        valid = scan.valid
        if self.grids.update(pose, scan.xy[valid], _lasers(frame)[scan.source[valid]],
                             isolated[valid]):
            flags.append("grid_reset")
        if not scan.valid.any():
            flags.append("no_valid_beam")
        lap("grid")
        # 4. candidates: coarse size prefilter, inside the grid window
        cand, cells = candidates(self.grids, scan.xy, segs, feats.width, pose, c)
        cand_idx = np.flatnonzero(cand)
        n_points = feats.n_points[cand_idx]
        # 5. P_new patterns of the candidates (Eq. 1–3) and their summaries (Eq. 16–17)
        values = pnew_at_cells(self.grids, cells)
        avg, lag = pnew_summary(values, n_points, c.default_window)
        batch = SegmentBatch(feats.gap[cand_idx], n_points, feats.width[cand_idx], values)
        lap("pnew")
        # 6. classification with the QFTR rule base, when plugged in
        pred, dof = self._classify(batch)
        lap("classify")
        # 7. the records
        true = segment_true_classes(frame, scan, segs, feats.leg_centre)
        segments = _records(segs, feats, pose, cand, cand_idx, avg, lag, pred, dof, true)
        lap("records")
        return Detections(frame.index, frame.stamp, pose, segments, batch, cand_idx, segs,
                          tuple(flags))

    def _classify(self, batch: SegmentBatch) -> tuple[list[str | None], np.ndarray]:
        """(predicted class names, DOFs) of the candidates; None / NaN without a classifier."""
        n = len(batch)
        if self.classifier is None or n == 0:
            return [None] * n, np.full(n, np.nan)
        result = self.classifier.classify(batch)
        codes = np.asarray(result.cls).reshape(-1)
        dof = np.asarray(result.dof, dtype=np.float64).reshape(-1)
        if codes.shape[0] != n or dof.shape[0] != n:
            raise DetectionError(f"classifier returned {codes.shape[0]} classes / "
                                 f"{dof.shape[0]} DOFs for {n} candidates")
        return list(map(CLASS_NAMES.get, codes.tolist())), dof


class _Laps:
    """Adds the CPU seconds since the previous lap to ``times[name]`` (nothing when None)."""

    def __init__(self, times: dict[str, float] | None) -> None:
        self.times = times
        self.t0 = time.process_time() if times is not None else 0.0

    def __call__(self, name: str) -> None:
        if self.times is not None:
            t = time.process_time()
            self.times[name] = self.times.get(name, 0.0) + (t - self.t0)
            self.t0 = t


def _check_pose(frame: Frame, pose: Any) -> tuple[float, float, float]:
    try:
        x, y, th = (float(v) for v in pose)
    except (TypeError, ValueError) as exc:
        raise DetectionError(f"{where(None, frame=frame.index, field='pose')}: need (x, y, theta), "
                             f"got {pose!r}") from exc
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise DetectionError(f"{where(None, frame=frame.index, field='pose')}: not finite: {pose!r}")
    return (x, y, th)


def _lasers(frame: Frame) -> np.ndarray:
    """(k, 2) the positions of the frame's lasers in the robot frame (one row at least)."""
    mounts = np.array([sc.mount[:2] for sc in frame.scans], dtype=np.float64).reshape(-1, 2)
    return mounts if mounts.shape[0] else np.zeros((1, 2))


def _records(segs: Segments, feats: SegmentFeatures, pose: tuple[float, float, float],
             cand: np.ndarray, cand_idx: np.ndarray, avg: np.ndarray, lag: np.ndarray,
             pred: list[str | None], dof: np.ndarray, true: list[str | None]) -> list[Segment]:
    """The :class:`Segment` records of a frame (world positions, the candidates' values)."""
    M = len(segs)
    if M == 0:
        return []
    # centroids and leg centres in the world in one transform
    world = transform_points(pose, np.concatenate((feats.centroid, feats.leg_centre)))
    cw = list(zip(world[:M, 0].tolist(), world[:M, 1].tolist()))
    lw = list(zip(world[M:, 0].tolist(), world[M:, 1].tolist()))
    per_segment = np.full((3, M), np.nan)
    per_segment[:, cand_idx] = avg, lag, dof
    pred_all: list[str | None] = [None] * M
    for k, m in enumerate(cand_idx.tolist()):
        pred_all[m] = pred[k]
    return [Segment(*row) for row in zip(
        range(M), segs.first_beam.tolist(), segs.last_beam.tolist(), feats.n_points.tolist(),
        feats.width.tolist(), feats.gap.tolist(), cw, lw, *per_segment[:2].tolist(),
        cand.tolist(), true, pred_all, per_segment[2].tolist())]
