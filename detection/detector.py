"""The per-frame detection front end (paper §3; DESIGN §4): :class:`PeopleDetector`.

``PeopleDetector.detect(frame, pose)`` reads like the method: merge the scans, segment at
range jumps, compute the segment features, add the scan to the occupancy grids (world frame,
robot pose from odometry), pick the candidate segments (coarse size prefilter), compute their
P_new patterns (Eq. 1–3) and summary values (Eq. 16–17), and hand the batch to the classifier
when one is plugged in (``classifier.classify(batch) -> Classification(cls, dof, psi)``).

``PeopleDetector(engine="auto")`` runs the compiled kernels of :mod:`detection._kernels`
(segmentation, gap and centroid sums, grid update, candidate cells, P_new square maxima kept
across frames, compact patterns, Eq. 16–17 summaries) when numba is installed, else the numpy
reference code; both give bit-identical detections (``tests/detection/test_kernels.py``).
Both engines hand out the patterns compactly (:class:`CandidateBatch` ``values``, one row per
candidate point); the padded ``pnew`` of :class:`SegmentBatch` is built when first read.
Set ``detector.stage_times = {}`` to accumulate the CPU seconds of each stage.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from recordings.errors import where
from recordings.model import CLASS_NAMES, Frame, MergedScan, transform_points

from detection.config import DetectionConfig
from detection.errors import DetectionError
from detection.features import SegmentFeatures, segment_features
from detection.grid import OccupancyGrids
from detection.patterns import SegmentBatch, pad_patterns
from detection import _kernels
from detection._kernels import HAVE_NUMBA
from detection.pnew import segment_values, values_summary
from detection.segmentation import Segments, segment_scan
from detection.truth import segment_true_classes

__all__ = ["CandidateBatch", "Detections", "PeopleDetector", "Segment", "SegmentColumns",
           "SegmentPacket"]


class CandidateBatch(SegmentBatch):
    """A :class:`SegmentBatch` of one frame's candidates; row ``k`` is segment
    ``candidate_index[k]`` of :attr:`Detections.segments`.

    The patterns are held compactly, :attr:`values` (sum n_points, W + 1, Λ): the P_new of
    every candidate point, candidates concatenated in order (rows ``offsets[k] ..
    offsets[k + 1] − 1``); the padded :attr:`pnew` (n, W + 1, Λ, H) of :class:`SegmentBatch`
    is built from them when first read (:func:`detection.patterns.pad_patterns`) and kept.
    """

    def __init__(self, gap: np.ndarray, n_points: np.ndarray, width: np.ndarray,
                 values: np.ndarray, candidate_index: np.ndarray | None = None) -> None:
        n = gap.shape[0]
        n_points = np.asarray(n_points, dtype=np.int64)
        if not (n_points.shape == (n,) and width.shape == (n,) and values.ndim == 3
                and values.shape[0] == int(n_points.sum())):
            raise ValueError(
                f"CandidateBatch: inconsistent shapes gap {gap.shape}, n_points "
                f"{n_points.shape}, width {width.shape}, values {values.shape}")
        for name, v in (("gap", gap), ("n_points", n_points), ("width", width),
                        ("values", values),
                        ("candidate_index", np.zeros(0, np.int64) if candidate_index is None
                         else candidate_index)):
            object.__setattr__(self, name, v)

    @classmethod
    def _of(cls, gap: np.ndarray, n_points: np.ndarray, width: np.ndarray, values: np.ndarray,
            candidate_index: np.ndarray) -> "CandidateBatch":
        """The detector's own batch, without the checks of ``__init__`` (its arrays are
        consistent by construction: int64 n_points adding up to the rows of ``values``)."""
        b = cls.__new__(cls)
        b.__dict__.update(gap=gap, n_points=n_points, width=width, values=values,
                          candidate_index=candidate_index)
        return b

    def __getattr__(self, name: str) -> Any:
        # only called when the attribute is missing: the padded view, built once
        if name == "pnew":
            if HAVE_NUMBA:
                pnew = _kernels.pad_patterns(self.values, self.n_points)
            else:
                pnew = pad_patterns(self.values, self.n_points)
            object.__setattr__(self, "pnew", pnew)
            return pnew
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __repr__(self) -> str:
        return (f"CandidateBatch(n={len(self)}, points={self.values.shape[0]}, "
                f"windows={self.windows}, lags={self.lags})")

    @property
    def offsets(self) -> np.ndarray:
        """(n + 1,) int64: candidate k's points are rows ``offsets[k]:offsets[k + 1]`` of
        :attr:`values`."""
        return np.concatenate(([0], np.cumsum(self.n_points)))

    @property
    def windows(self) -> int:
        return int(self.values.shape[1])

    @property
    def lags(self) -> int:
        return int(self.values.shape[2])


@dataclass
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


class _Records:
    """The arrays a frame's :class:`Segment` records are made of (:func:`_records`), kept
    until :attr:`Detections.segments` is first read; :meth:`values` gives the records' fields
    as tuples without making the records."""

    __slots__ = ("args", "codes")

    def __init__(self, *args: Any, codes: np.ndarray | None = None) -> None:
        self.args = args
        self.codes = codes  # the classifier's class codes of ``pred`` (for SegmentPacket)

    def build(self) -> list[Segment]:
        return _records(*self.args)

    def columns(self) -> SegmentColumns:
        return self.packet().columns()

    def packet(self) -> "SegmentPacket":
        segs, feats, pose, cand, cand_idx, avg, lag, pred, dof, true = self.args
        return SegmentPacket(pose, segs.first_beam, segs.last_beam, feats.n_points, feats.width,
                             feats.gap, feats.leg_centre, np.asarray(cand, bool), cand_idx, avg,
                             lag, dof, pred, true, self.codes)

    def values(self) -> list[tuple]:
        segs, feats, pose, cand, cand_idx, avg, lag, pred, dof, true = self.args
        M = len(segs)
        if M == 0:
            return []
        (index, first, last, n_points, width, gap, _, lw, avg_l, lag_l, is_cand, true_l, pred_all,
         dof_l) = _record_fields(segs, feats, pose, cand, cand_idx, avg, lag, pred, dof, true)
        return list(zip(index, first, last, [p[0] for p in lw], [p[1] for p in lw], n_points, width,
                        gap, avg_l, lag_l, is_cand, pred_all, dof_l, true_l))


_CODE = {None: "-", "mp": "m", "sp": "s", "so": "o"}  # a class as one character (pickling)
_NAME = {v: k for k, v in _CODE.items()}


class SegmentPacket:
    """A frame's segments as the detector's own arrays (:meth:`Detections.segment_packet`):
    nothing computed to make it, two arrays and two strings to pickle. :meth:`columns` gives
    :meth:`Detections.segment_columns` (the same values: it is how they are made), and
    :meth:`leg_xy` the world centres of the segments classified ``mp`` / ``sp`` (those of
    ``columns().legs()``, in order) without making the others'. The pipeline's main process
    sends it to the tracking process, which makes the columns."""

    __slots__ = ("pose", "first", "last", "n_points", "width", "gap", "leg_robot", "cand",
                 "cand_idx", "avg", "lag", "dof", "pred", "true", "codes")

    def __init__(self, pose: tuple[float, float, float], first: np.ndarray, last: np.ndarray,
                 n_points: np.ndarray, width: np.ndarray, gap: np.ndarray, leg_robot: np.ndarray,
                 cand: np.ndarray, cand_idx: np.ndarray, avg: np.ndarray, lag: np.ndarray,
                 dof: np.ndarray, pred: list[str | None], true: list[str | None],
                 codes: np.ndarray | None = None) -> None:
        self.pose, self.first, self.last, self.n_points = pose, first, last, n_points
        self.width, self.gap, self.leg_robot, self.cand = width, gap, leg_robot, cand
        self.cand_idx, self.avg, self.lag, self.dof = cand_idx, avg, lag, dof
        self.pred, self.true = pred, true  # candidates' predicted / every segment's true class
        # the classifier's int64 class codes of ``pred`` (CLASS_NAMES), when known: leg_xy in
        # one compiled pass (not pickled)
        self.codes = codes

    def __len__(self) -> int:
        return len(self.true)

    def __getstate__(self) -> tuple:
        code = _CODE.__getitem__  # (map: no Python frame per class)
        ints = np.concatenate((self.first, self.last, self.n_points, self.cand_idx)).astype(np.int64, copy=False)
        floats = np.concatenate((np.asarray(self.leg_robot, np.float64).reshape(-1), self.width,
                                 self.gap, self.avg, self.lag, self.dof))
        # the arrays as raw bytes (pickled as one copy each, not by numpy's reducer)
        true = self.true
        M = len(true)
        # (no truth: every true class None, counted in C)
        true_s = _CODE[None] * M if true.count(None) == M else "".join(map(code, true))
        return (self.pose, ints.tobytes(), floats.tobytes(), self.cand.tobytes(),
                "".join(map(code, self.pred)), true_s)

    def __setstate__(self, state: tuple) -> None:
        self.pose, ints, floats, cand, pred, true = state
        ints = np.frombuffer(ints, np.int64).copy()  # (writable, like the arrays pickled)
        floats = np.frombuffer(floats, np.float64).copy()
        self.codes = None
        M, n = len(true), len(pred)
        self.first, self.last, self.n_points, self.cand_idx = (
            ints[:M], ints[M:2 * M], ints[2 * M:3 * M], ints[3 * M:])
        self.leg_robot = floats[:2 * M].reshape(M, 2)
        self.width, self.gap = floats[2 * M:3 * M], floats[3 * M:4 * M]
        self.avg, self.lag, self.dof = (floats[4 * M:4 * M + n], floats[4 * M + n:4 * M + 2 * n],
                                        floats[4 * M + 2 * n:])
        self.cand = np.frombuffer(cand, np.bool_)
        self.pred = list(map(_NAME.__getitem__, pred))
        self.true = list(map(_NAME.__getitem__, true))

    def columns(self) -> "SegmentColumns":
        """The :class:`SegmentColumns` of these segments."""
        M = len(self.true)
        cand_idx = self.cand_idx
        # the leg centres alone: transform_points is row by row, the same values as _records'
        leg = transform_points(self.pose, self.leg_robot) if M else np.zeros((0, 2))
        cand_vals = np.full((3, M), np.nan)
        cand_vals[0, cand_idx], cand_vals[1, cand_idx], cand_vals[2, cand_idx] = self.avg, self.lag, self.dof
        pred_all: list[str | None] = [None] * M
        for m, c in zip(cand_idx.tolist(), self.pred):
            pred_all[m] = c
        return SegmentColumns(self.first, self.last, self.n_points, self.width, self.gap, leg,
                              cand_vals[0], cand_vals[1], np.asarray(self.cand, bool), pred_all,
                              cand_vals[2], list(self.true))

    def leg_xy(self) -> np.ndarray:
        """(k, 2) world centres of the segments classified ``mp`` / ``sp``, in segment order:
        the (x, y) of ``columns().legs()`` (row by row the same transform)."""
        codes = self.codes
        if (HAVE_NUMBA and type(codes) is np.ndarray and codes.dtype == np.int64
                and codes.shape == self.cand_idx.shape and self.cand_idx.dtype == np.int64
                and self.leg_robot.dtype == np.float64):
            return _kernels.leg_xy(self.pose, self.leg_robot, self.cand_idx, codes)
        idx = [m for m, c in zip(self.cand_idx.tolist(), self.pred) if c == "mp" or c == "sp"]
        if not idx:
            return np.zeros((0, 2))
        return transform_points(self.pose, self.leg_robot[idx])


class SegmentColumns:
    """A frame's segment fields as arrays (:meth:`Detections.segment_columns`): cheap to make
    and to pickle; :meth:`values` makes :meth:`Detections.segment_values` of them (the same
    tuples) and :meth:`legs` the legs the pipeline gives the tracker."""

    __slots__ = ("first", "last", "n_points", "width", "gap", "leg_world", "avg", "lag", "cand",
                 "pred", "dof", "true")

    def __init__(self, first: np.ndarray, last: np.ndarray, n_points: np.ndarray, width: np.ndarray,
                 gap: np.ndarray, leg_world: np.ndarray, avg: np.ndarray, lag: np.ndarray,
                 cand: np.ndarray, pred: list[str | None], dof: np.ndarray,
                 true: list[str | None]) -> None:
        self.first, self.last, self.n_points, self.width, self.gap = first, last, n_points, width, gap
        self.leg_world, self.avg, self.lag, self.cand = leg_world, avg, lag, cand
        self.pred, self.dof, self.true = pred, dof, true

    def __getstate__(self) -> tuple:
        # three arrays and two code strings: a few pickle objects instead of twelve
        floats = np.empty((len(self.pred), 7))
        for j, a in enumerate((self.leg_world[:, 0], self.leg_world[:, 1], self.width, self.gap,
                               self.avg, self.lag, self.dof)):
            floats[:, j] = a
        ints = np.empty((len(self.pred), 3), np.int64)
        for j, a in enumerate((self.first, self.last, self.n_points)):
            ints[:, j] = a
        code = _CODE.__getitem__  # (map: no Python frame per class)
        return (floats, ints, self.cand, "".join(map(code, self.pred)),
                "".join(map(code, self.true)))

    def __setstate__(self, state: tuple) -> None:
        floats, ints, self.cand, pred, true = state
        self.leg_world = floats[:, :2]
        self.width, self.gap, self.avg, self.lag, self.dof = (floats[:, j] for j in range(2, 7))
        self.first, self.last, self.n_points = (ints[:, j] for j in range(3))
        self.pred = list(map(_NAME.__getitem__, pred))
        self.true = list(map(_NAME.__getitem__, true))

    def __len__(self) -> int:
        return len(self.pred)

    def values(self) -> list[tuple]:
        """:meth:`Detections.segment_values`: the same tuples, field for field."""
        return list(zip(range(len(self.pred)), self.first.tolist(), self.last.tolist(),
                        self.leg_world[:, 0].tolist(), self.leg_world[:, 1].tolist(),
                        self.n_points.tolist(), self.width.tolist(), self.gap.tolist(),
                        self.avg.tolist(), self.lag.tolist(), self.cand.tolist(), self.pred,
                        self.dof.tolist(), self.true))

    def legs(self) -> list[tuple[float, float, int, float, int]]:
        """The segments classified ``mp`` (code 1) / ``sp`` (2) as ``(x, y, code, score,
        index)``, score = the DOF (1 when not finite): leg centres in the world."""
        out = []
        for i, c in enumerate(self.pred):
            if c == "mp" or c == "sp":
                d = float(self.dof[i])
                out.append((float(self.leg_world[i, 0]), float(self.leg_world[i, 1]),
                            1 if c == "mp" else 2, d if math.isfinite(d) else 1.0, i))
        return out


class _LazySegments:
    """The descriptor of :attr:`Detections.segments`: given a list, that list; given
    :class:`_Records`, the list they make, made when first read (a frame's ≈ 100 records cost
    ≈ 0.15 ms, and the pipeline's tracking process needs only their values)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self._slot = "_" + name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            raise AttributeError("no default")  # dataclasses: the field has no default
        v = obj.__dict__[self._slot]
        if isinstance(v, _Records):
            v = obj.__dict__[self._slot] = v.build()
        return v

    def __set__(self, obj: Any, value: Any) -> None:
        obj.__dict__[self._slot] = value


@dataclass
class Detections:
    """The output of :meth:`PeopleDetector.detect` for one frame. ``segments`` is made
    when first read (:meth:`segment_values` gives their fields without making them)."""

    frame_index: int
    stamp: float
    pose: tuple[float, float, float]
    segments: list[Segment] = _LazySegments()  # type: ignore[assignment]
    batch: CandidateBatch
    candidate_index: np.ndarray  # (n,) rows of batch -> segment indices
    segmentation: Segments
    flags: tuple[str, ...] = ()

    def segment_values(self) -> list[tuple]:
        """The fields of the segments as plain tuples (``index, first_beam, last_beam, x, y
        (leg centre), n_points, width, gap, average_pnew, t_pnew, is_candidate, pred_class,
        dof, true_class``; :func:`detection.cli.segment_values`), made from the arrays when the
        records are not made yet."""
        v = self.__dict__.get("_segments")
        if isinstance(v, _Records):
            return v.values()
        return [(s.index, s.first_beam, s.last_beam, s.leg_centre_world[0], s.leg_centre_world[1],
                 s.n_points, s.width, s.gap, s.average_pnew, s.t_pnew, s.is_candidate, s.pred_class,
                 s.dof, s.true_class) for s in self.segments]

    def segment_packet(self) -> SegmentPacket | None:
        """The segments as :class:`SegmentPacket` (the detector's arrays, for the pipeline's
        tracking process), or None once the records are made (then use
        :meth:`segment_columns`)."""
        v = self.__dict__.get("_segments")
        return v.packet() if isinstance(v, _Records) else None

    def segment_columns(self) -> SegmentColumns:
        """The fields of the segments as arrays (:class:`SegmentColumns`), made from the
        detector's arrays when the records are not made yet."""
        v = self.__dict__.get("_segments")
        if isinstance(v, _Records):
            return v.columns()
        segs = self.segments
        f64 = np.float64
        return SegmentColumns(
            np.array([s.first_beam for s in segs], np.int64), np.array([s.last_beam for s in segs], np.int64),
            np.array([s.n_points for s in segs], np.int64), np.array([s.width for s in segs], f64),
            np.array([s.gap for s in segs], f64),
            np.array([s.leg_centre_world for s in segs], f64).reshape(-1, 2),
            np.array([s.average_pnew for s in segs], f64), np.array([s.t_pnew for s in segs], f64),
            np.array([s.is_candidate for s in segs], bool), [s.pred_class for s in segs],
            np.array([s.dof for s in segs], f64), [s.true_class for s in segs])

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
    engine
        ``"auto"`` (numba when installed), ``"numba"`` or ``"numpy"`` (the reference code):
        the grid update and P_new kernels (:mod:`detection._kernels`); same results.
    """

    def __init__(self, config: DetectionConfig | None = None, classifier: Classifier | None = None,
                 engine: str = "auto") -> None:
        self.config = config or DetectionConfig()
        self.classifier = classifier
        self.grids = OccupancyGrids(self.config, engine=engine)
        self.engine = self.grids.engine
        self._last_stamp: float | None = None
        self._idmap: np.ndarray | None = None  # numba engine: cell -> row scratch (all -1)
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
        times = self.stage_times
        t0 = time.process_time() if times is not None else 0.0

        def lap(name: str) -> None:
            nonlocal t0
            if times is not None:
                t = time.process_time()
                times[name] = times.get(name, 0.0) + (t - t0)
                t0 = t

        pose = _check_pose(frame, pose)
        scan = frame.merged()
        lap("merge")
        flags: list[str] = []
        if self.engine == "numba":
            # 1.-2. segments, features and the world beams in one compiled pass (the same
            # values as below)
            segs, feats, beams = _scan_front(frame, scan, pose, c)
        else:
            # 1. segmentation of the merged scan at range jumps (paper §3)
            segs = segment_scan(scan.ranges, scan.valid, wraps=scan.wraps,
                                jump_threshold=c.jump_threshold, engine=self.engine)
            # 2. features nPoints, width, gap, centroid, leg centre (robot frame)
            feats = segment_features(segs, scan.xy, scan.ranges, wraps=scan.wraps,
                                     leg_radius=(c.leg_radius_min, c.leg_radius_max),
                                     engine=self.engine)
            beams = None
        # 3. occupancy grids: add this scan in the world frame
        lap("segments")
        if self._last_stamp is not None and frame.stamp < self._last_stamp:
            flags.append("time_backwards")
            self.grids.reset()
        if beams is not None:  # checked by the kernel: finite
            jumped = self.grids._add_scan(pose, *beams)
        else:  # numpy engine, or a non-finite point (the update's checks name it)
            hits_world, origins_world = _beams_world(frame, scan, pose)
            isolated = np.zeros(len(scan), bool)
            isolated[segs.first_beam[segs.n_points == 1]] = True
            jumped = self.grids.update(pose, origins_world, hits_world, isolated[scan.valid])
        if jumped:
            flags.append("grid_reset")
        self._last_stamp = frame.stamp
        if (beams[0].shape[0] == 0) if beams is not None else not scan.valid.any():
            flags.append("no_valid_beam")  # (the kernel's world beams are the valid ones)
        lap("grid")
        # 4. candidates: coarse size prefilter, inside the grid window
        # 5. P_new patterns of the candidates (Eq. 1–3) and their summaries (Eq. 16–17)
        if self.engine == "numba":
            if self._idmap is None:
                self._idmap = np.full(self.grids.n_cells ** 2, -1, np.int32)
            cand, cand_idx, n_cand, gap_c, width_c, values, avg, lag = _kernels.candidate_patterns(
                self.grids, scan.xy, segs.beams, segs.offsets, feats.width, feats.gap, pose,
                c.windows, c.candidate_max_width, c.candidate_min_points,
                c.candidate_max_points, self._idmap, c.windows, c.default_window)
            batch = CandidateBatch._of(gap_c, n_cand, width_c, values, cand_idx)
        else:
            point_world = (transform_points(pose, scan.xy[segs.beams]) if len(segs)
                           else np.zeros((0, 2)))
            point_cells = self.grids.local_cells(point_world)
            inside = self.grids.inside(point_cells, margin=c.windows)
            seg_inside = (np.logical_and.reduceat(inside, segs.offsets[:-1]) if len(segs)
                          else np.zeros(0, bool))
            cand = (seg_inside & (feats.width <= c.candidate_max_width)
                    & (feats.n_points >= c.candidate_min_points)
                    & (feats.n_points <= c.candidate_max_points))
            cand_idx = np.flatnonzero(cand).astype(np.int64)
            owner_cand = np.repeat(cand, feats.n_points)
            values = segment_values(self.grids, point_cells[owner_cand], c.windows)
            avg, lag = values_summary(values, feats.n_points[cand_idx], c.default_window)
            batch = CandidateBatch(feats.gap[cand_idx], feats.n_points[cand_idx].astype(np.int64),
                                   feats.width[cand_idx], values, cand_idx)
        lap("pnew")
        # 6. classification (next issue's QFTR rule base) when plugged in
        pred: list[str | None] = [None] * len(cand_idx)
        kept = None  # the int64 class codes, kept for SegmentPacket.leg_xy
        if self.classifier is not None and len(cand_idx):
            result = self.classifier.classify(batch)
            codes = np.asarray(result.cls).reshape(-1)
            dof = np.asarray(result.dof, dtype=np.float64).reshape(-1)
            if codes.shape[0] != len(cand_idx) or dof.shape[0] != len(cand_idx):
                raise DetectionError(f"classifier returned {codes.shape[0]} classes / "
                                     f"{dof.shape[0]} DOFs for {len(cand_idx)} candidates")
            pred = (list(map(CLASS_NAMES.get, codes.tolist())) if codes.dtype.kind in "iu"
                    else [CLASS_NAMES.get(int(k)) for k in codes])  # ints: one tolist
            if codes.dtype == np.int64:
                kept = codes.copy()  # (the classifier's array may be reused by it)
        else:
            dof = np.full(len(cand_idx), np.nan)
        lap("classify")
        # 7. the records
        true = None
        if self.engine == "numba" and scan.beam_class is not None:
            # the beam-truth majority in one compiled pass (the same names; bad codes: the
            # numpy vote below names them)
            true = _kernels.majority_classes(scan.beam_class, segs.beams, segs.offsets)
        if true is None:
            true = segment_true_classes(frame, scan, segs, feats.leg_centre)
        segments = _Records(segs, feats, pose, cand, cand_idx, avg, lag, pred, dof, true, codes=kept)
        lap("records")
        return Detections(frame.index, frame.stamp, pose, segments, batch, cand_idx, segs, tuple(flags))


def _check_pose(frame: Frame, pose: Any) -> tuple[float, float, float]:
    try:
        x, y, th = (float(v) for v in pose)
    except (TypeError, ValueError) as exc:
        raise DetectionError(f"{where(None, frame=frame.index, field='pose')}: need (x, y, theta), "
                             f"got {pose!r}") from exc
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise DetectionError(f"{where(None, frame=frame.index, field='pose')}: not finite: {pose!r}")
    return (x, y, th)


_MOUNTS: dict[tuple, np.ndarray] = {}  # laser mounts -> the (k, 2) array of _scan_front


def _scan_front(frame: Frame, scan: MergedScan, pose: tuple[float, float, float],
                c: DetectionConfig) -> tuple[Segments, SegmentFeatures,
                                             tuple[np.ndarray, np.ndarray, np.ndarray] | None]:
    """numba engine: segments, features and (origins, hits, weak) of the valid beams in the
    world (None when a point is not finite: the grid update's checks then name it)."""
    try:
        key: Any = tuple([sc.mount for sc in frame.scans])
        mounts = _MOUNTS.get(key)
    except TypeError:  # (a mount that does not hash: made every time)
        key, mounts = None, None
    if mounts is None:  # the lasers' mounts as an array, made once per set of mounts (the
        # kernel only reads it)
        mounts = np.array([sc.mount[:2] for sc in frame.scans], dtype=np.float64).reshape(-1, 2)
        if mounts.shape[0] == 0:
            mounts = np.zeros((1, 2))
        if key is not None:
            if len(_MOUNTS) > 64:
                _MOUNTS.clear()
            _MOUNTS[key] = mounts
    (status, first, last, n_points, beams, offsets, width, gap, centroid, leg, hits, origins,
     weak) = _kernels.scan_front(
        np.ascontiguousarray(scan.ranges, np.float64), np.ascontiguousarray(scan.valid, np.bool_),
        scan.wraps, c.jump_threshold, np.ascontiguousarray(scan.xy, np.float64),
        (c.leg_radius_min, c.leg_radius_max), np.ascontiguousarray(scan.source, np.int64),
        mounts, pose)
    if status == 1:
        raise DetectionError("segment_scan: field 'ranges': a beam marked valid has a "
                             "non-finite range")
    segs = Segments(first, last, n_points, beams, offsets, len(scan))
    feats = SegmentFeatures(n_points.copy(), width, gap, centroid, leg)
    return segs, feats, ((origins, hits, weak) if status == 0 else None)


def _beams_world(frame: Frame, scan: MergedScan, pose: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """World end points and laser origins of the valid beams."""
    v = scan.valid
    hits = transform_points(pose, scan.xy[v])
    mounts = np.array([sc.mount[:2] for sc in frame.scans], dtype=np.float64).reshape(-1, 2)
    if mounts.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    origins = transform_points(pose, mounts)[scan.source[v]]
    return hits, origins


def _record_fields(segs: Segments, feats: SegmentFeatures, pose: tuple[float, float, float],
                   cand: np.ndarray, cand_idx: np.ndarray, avg: np.ndarray, lag: np.ndarray,
                   pred: list[str | None], dof: np.ndarray, true: list[str | None]) -> tuple:
    """The fields of the records of :func:`_records`, one list each (in :class:`Segment` order)."""
    M = len(segs)
    # centroids and leg centres in the world in one transform (row-wise: the same values)
    world = transform_points(pose, np.concatenate((feats.centroid, feats.leg_centre)))
    cw = list(zip(world[:M, 0].tolist(), world[:M, 1].tolist()))
    lw = list(zip(world[M:, 0].tolist(), world[M:, 1].tolist()))
    cand_vals = np.full((3, M), np.nan)
    cand_vals[0, cand_idx], cand_vals[1, cand_idx], cand_vals[2, cand_idx] = avg, lag, dof
    avg_l, lag_l, dof_l = cand_vals.tolist()
    pred_all: list[str | None] = [None] * M
    for k, m in enumerate(cand_idx.tolist()):
        pred_all[m] = pred[k]
    return (range(M), segs.first_beam.tolist(), segs.last_beam.tolist(), feats.n_points.tolist(),
            feats.width.tolist(), feats.gap.tolist(), cw, lw, avg_l, lag_l, cand.tolist(), true,
            pred_all, dof_l)


def _records(segs: Segments, feats: SegmentFeatures, pose: tuple[float, float, float],
             cand: np.ndarray, cand_idx: np.ndarray, avg: np.ndarray, lag: np.ndarray,
             pred: list[str | None], dof: np.ndarray, true: list[str | None]) -> list[Segment]:
    if len(segs) == 0:
        return []
    return [Segment(*row) for row in zip(*_record_fields(segs, feats, pose, cand, cand_idx, avg,
                                                         lag, pred, dof, true))]
