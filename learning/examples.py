"""Example sets for learning QFTR rule bases (paper Eq. 15–18, DESIGN §6).

An :class:`ExampleSet` holds one row per labelled segment: the positives (``mp``/``sp`` leg
segments, the paper's examples ``e^l``) and the negatives (``so`` segments of the same frames,
which score false positives but do not count in ``n_ex``). Each row has the three cheap
features and the whole pattern ``P[w, λ, h]`` (a :class:`detection.patterns.SegmentBatch`),
the summary values of Eq. 16–18 at the window ``w0`` (DESIGN §6 Decision: w0 = 3), the run
and frame it came from (so that cross-validation folds are contiguous blocks of time) and
the provenance of the set (source runs, frames, detector configuration).

File format (``.npz``, version 1): arrays ``gap, n_points, width, pnew (float32), cls, run,
frame, stamp, average_pnew, t_pnew, q_s`` and ``provenance`` (a JSON string: ``version``,
``sources`` [{path, kind, frames}], ``windows``, ``lags``, ``w0``, ``detection`` config,
``created_by``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from importlib.metadata import version
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from detection.patterns import SegmentBatch
from learning.errors import LearningError

__all__ = ["ExampleSet", "summary_values", "build_examples", "load_examples",
           "save_examples", "load_many", "parse_source", "FORMAT_VERSION"]

FORMAT_VERSION = 1
_CODES = {"so": 0, "mp": 1, "sp": 2}


def summary_values(pnew: np.ndarray, n_points: np.ndarray, cls: np.ndarray,
                   w0: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Summary values of each example at window ``w0`` (Eq. 16–18).

    Parameters
    ----------
    pnew : (n, W+1, Λ, H) patterns, NaN-padded; lags without a reference grid are NaN.
    n_points : (n,) points per segment.
    cls : (n,) class codes (1 mp, 2 sp; other codes are computed like mp).
    w0 : window half-size of the summary values.

    Returns
    -------
    average_pnew : (n,) ``max_λ Σ_h P / nPoints`` (Eq. 16).
    t_pnew : (n,) int, the arg-max lag ``λ`` (1-based, Eq. 17).
    q_s : (n,) fraction of points at ``t_pnew`` over (mp) / under (sp) the average (Eq. 18).
    """
    n = pnew.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0, np.int64), np.zeros(0)
    w = min(w0, pnew.shape[1] - 1)
    P = pnew[:, w]  # (n, Λ, H)
    lag_ok = ~np.all(np.isnan(P), axis=2)  # (n, Λ)
    S = np.where(lag_ok, np.nansum(P, axis=2), -np.inf)
    j = np.argmax(S, axis=1)
    npts = np.maximum(np.asarray(n_points, float), 1.0)
    best = S[np.arange(n), j]
    average = np.where(np.isfinite(best), best, 0.0) / npts
    at = P[np.arange(n), j]  # (n, H)
    valid = ~np.isnan(at)
    over = np.sum(valid & (np.nan_to_num(at, nan=-1.0) >= average[:, None] - 1e-12), axis=1)
    under = np.sum(valid & (np.nan_to_num(at, nan=2.0) <= average[:, None] + 1e-12), axis=1)
    q = np.where(np.asarray(cls) == 2, under, over) / npts
    return average, (j + 1).astype(np.int64), np.clip(q, 0.0, 1.0)


@dataclass(eq=False)
class ExampleSet:
    """Labelled segments: positives (mp/sp) and negatives (so), struct of arrays."""

    batch: SegmentBatch
    cls: np.ndarray  # (n,) int: 0 so (negative), 1 mp, 2 sp
    run: np.ndarray  # (n,) int: index into provenance["sources"]
    frame: np.ndarray  # (n,) int: frame index inside its run
    stamp: np.ndarray  # (n,) float s
    average_pnew: np.ndarray  # (n,) Eq. 16
    t_pnew: np.ndarray  # (n,) int lag, Eq. 17
    q_s: np.ndarray  # (n,) Eq. 18
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.batch)
        for name in ("cls", "run", "frame", "stamp", "average_pnew", "t_pnew", "q_s"):
            if np.shape(getattr(self, name)) != (n,):
                raise LearningError(f"ExampleSet: field {name!r} has shape "
                                    f"{np.shape(getattr(self, name))}, expected ({n},)")
        bad = ~np.isin(self.cls, (0, 1, 2))
        if bad.any():
            raise LearningError(f"ExampleSet: field 'cls' has codes "
                                f"{sorted(set(self.cls[bad].tolist()))} (expected 0 so, 1 mp, 2 sp)")

    def __len__(self) -> int:
        return len(self.batch)

    @property
    def positive(self) -> np.ndarray:
        """Mask of the examples proper (mp/sp)."""
        return self.cls > 0

    @property
    def n_ex(self) -> int:
        """Number of examples (positives); negatives do not count (paper §6)."""
        return int(np.count_nonzero(self.cls > 0))

    def class_counts(self) -> dict[str, int]:
        return {name: int(np.count_nonzero(self.cls == c)) for name, c in _CODES.items()}

    @property
    def shape_key(self) -> tuple[int, int]:
        """(W+1, Λ): the window and lag settings of the patterns."""
        return (self.batch.windows, self.batch.lags)

    def take(self, index: np.ndarray) -> "ExampleSet":
        idx = np.asarray(index)
        return ExampleSet(self.batch.take(idx), self.cls[idx], self.run[idx], self.frame[idx],
                          self.stamp[idx], self.average_pnew[idx], self.t_pnew[idx],
                          self.q_s[idx], dict(self.provenance))

    def time_order(self) -> np.ndarray:
        """Indices sorted by (run, frame): the time order used to cut folds."""
        return np.lexsort((self.frame, self.run))

    def folds(self, k: int) -> np.ndarray:
        """Fold number (0..k-1) of every row: k contiguous blocks of time (DESIGN §6).

        Blocks hold about n_ex/k positives each and are cut at frame boundaries, so a
        frame's negatives go with its positives. A run without any positive (a recording of
        negatives only) is cut into k time blocks of its own frames, one per fold.
        """
        if k < 2:
            raise LearningError(f"folds: k must be at least 2, got {k}")
        order = self.time_order()
        key = self.run[order].astype(np.int64) * (1 << 32) + self.frame[order]
        uniq, start = np.unique(key, return_index=True)  # frames in time order
        frame_of = np.searchsorted(uniq, key)
        pos_per_frame = np.bincount(frame_of, weights=(self.cls[order] > 0), minlength=len(uniq))
        if np.count_nonzero(pos_per_frame) < k:
            raise LearningError(f"folds: {self.n_ex} examples in "
                                f"{np.count_nonzero(pos_per_frame)} frames cannot make {k} folds")
        cum = np.cumsum(pos_per_frame) - pos_per_frame / 2.0  # centre of each frame
        fold_of_frame = np.minimum((cum / max(self.n_ex, 1) * k).astype(np.int64), k - 1)
        frame_run = self.run[order][start]
        for r in np.unique(frame_run):
            in_run = frame_run == r
            if pos_per_frame[in_run].sum() == 0:
                m = int(np.count_nonzero(in_run))
                fold_of_frame[in_run] = np.minimum(np.arange(m) * k // m, k - 1)
        out = np.empty(len(self), np.int64)
        out[order] = fold_of_frame[frame_of]
        return out

    def validate_for_learning(self, source: str = "examples") -> None:
        """Raise :class:`LearningError` unless the set can train a rule base."""
        if len(self) == 0:
            raise LearningError(f"{source}: the example set is empty")
        if self.n_ex == 0:
            raise LearningError(f"{source}: no examples of class mp or sp (only "
                                f"{len(self)} negatives): a class with no examples cannot "
                                f"be learned")

    @staticmethod
    def concatenate(sets: Sequence["ExampleSet"], names: Sequence[str] | None = None) -> "ExampleSet":
        """Join example sets made with the same lag/window settings."""
        if not sets:
            raise LearningError("no example sets given")
        names = list(names) if names is not None else [f"set {i}" for i in range(len(sets))]
        keys = {s.shape_key for s in sets}
        if len(keys) != 1:
            detail = ", ".join(f"{nm}: W+1={s.shape_key[0]}, Λ={s.shape_key[1]}"
                               for nm, s in zip(names, sets))
            raise LearningError(f"examples from runs with different lag/window settings "
                                f"cannot be combined ({detail})")
        w0s = {s.provenance.get("w0", 3) for s in sets}
        if len(w0s) != 1:
            raise LearningError(f"example sets use different summary windows w0 {sorted(w0s)}")
        if len(sets) == 1:
            return sets[0]
        sources: list[Any] = []
        runs = []
        for s in sets:
            runs.append(s.run + len(sources))
            sources.extend(s.provenance.get("sources", [{"path": "?"}] * (int(s.run.max(initial=-1)) + 1)))
        prov = dict(sets[0].provenance)
        prov["sources"] = sources
        prov["combined_from"] = list(names)
        return ExampleSet(SegmentBatch.concatenate([s.batch for s in sets]),
                          np.concatenate([s.cls for s in sets]), np.concatenate(runs),
                          np.concatenate([s.frame for s in sets]),
                          np.concatenate([s.stamp for s in sets]),
                          np.concatenate([s.average_pnew for s in sets]),
                          np.concatenate([s.t_pnew for s in sets]),
                          np.concatenate([s.q_s for s in sets]), prov)


def save_examples(path: str | Path, examples: ExampleSet) -> Path:
    """Write an example set to ``path`` (.npz, written atomically)."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
    prov = dict(examples.provenance)
    prov.setdefault("version", FORMAT_VERSION)
    prov["windows"], prov["lags"] = examples.batch.windows, examples.batch.lags
    tmp = path.with_name(path.name + ".tmp.npz")
    b = examples.batch
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _write(tmp, b, examples, prov)
        os.replace(tmp, path)
    except OSError as exc:
        raise LearningError(f"{path}: cannot write example set: {exc}") from exc
    return path


def _write(tmp: Path, b: SegmentBatch, examples: ExampleSet, prov: dict[str, Any]) -> None:
    np.savez_compressed(tmp, gap=b.gap, n_points=b.n_points, width=b.width,
                        pnew=b.pnew.astype(np.float32), cls=examples.cls.astype(np.int8),
                        run=examples.run.astype(np.int32), frame=examples.frame.astype(np.int64),
                        stamp=examples.stamp, average_pnew=examples.average_pnew,
                        t_pnew=examples.t_pnew.astype(np.int16), q_s=examples.q_s,
                        provenance=np.array(json.dumps(prov, default=str)))


_FIELDS = ("gap", "n_points", "width", "pnew", "cls", "run", "frame", "stamp",
           "average_pnew", "t_pnew", "q_s", "provenance")


def load_examples(path: str | Path) -> ExampleSet:
    """Read an example set written by :func:`save_examples`."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [f for f in _FIELDS if f not in z.files]
            if missing:
                raise LearningError(f"{path}: not a qftrack example set (missing field(s) {missing})")
            d = {f: z[f] for f in _FIELDS}
    except (OSError, ValueError, EOFError) as exc:
        raise LearningError(f"{path}: cannot read example set: {exc}") from exc
    try:
        prov = json.loads(str(d["provenance"]))
    except json.JSONDecodeError as exc:
        raise LearningError(f"{path}: field 'provenance': bad JSON: {exc}") from exc
    if prov.get("version", FORMAT_VERSION) > FORMAT_VERSION:
        raise LearningError(f"{path}: field 'version': example-set format {prov['version']} "
                            f"is newer than this qftrack ({FORMAT_VERSION})")
    pnew = d["pnew"].astype(np.float64)
    if pnew.ndim != 4:
        raise LearningError(f"{path}: field 'pnew': expected 4 axes (n, W+1, Λ, H), got {pnew.shape}")
    try:
        batch = SegmentBatch.from_padded(d["gap"].astype(np.float64),
                                         d["n_points"].astype(np.int64),
                                         d["width"].astype(np.float64), pnew)
        return ExampleSet(batch, d["cls"].astype(np.int64), d["run"].astype(np.int64),
                          d["frame"].astype(np.int64), d["stamp"].astype(np.float64),
                          d["average_pnew"].astype(np.float64), d["t_pnew"].astype(np.int64),
                          d["q_s"].astype(np.float64), prov)
    except ValueError as exc:
        raise LearningError(f"{path}: inconsistent arrays: {exc}") from exc
    except LearningError as exc:
        raise LearningError(f"{path}: {exc}") from exc


def load_many(paths: Sequence[str | Path]) -> ExampleSet:
    """Load and join several example files (same lag/window settings required)."""
    if not paths:
        raise LearningError("no example files given")
    sets = [load_examples(p) for p in paths]
    return ExampleSet.concatenate(sets, [str(p) for p in paths])


# ----------------------------------------------------------------------------------------
# building example sets from labelled runs

@dataclass(frozen=True)
class Source:
    """A run to take examples from: a file, or a simulated scenario."""

    kind: str  # "file" | "sim"
    path: str  # file path, or scenario name
    seed: int = 0
    duration: float | None = None
    negatives_only: bool = False  # every segment of the run is a static object
    positives_only: bool = False  # keep the labelled legs only (unlabelled segments may be legs)

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": self.kind, "path": self.path}
        if self.kind == "sim":
            d.update(seed=self.seed, duration=self.duration)
        if self.negatives_only:
            d["negatives_only"] = True
        if self.positives_only:
            d["positives_only"] = True
        return d


def parse_source(text: str) -> Source:
    """Parse a RUN argument.

    ``path`` (a labelled recorded run), ``neg:path`` (a run without people: every segment
    is a negative), ``pos:path`` (a run whose labels cover only some legs, like the
    leg_tracker positives: its legs are examples, its other segments are left out),
    ``sim:SCENARIO[:SEED[:DURATION]]`` (a simulated run).
    """
    if text.startswith("sim:"):
        parts = text.split(":")
        try:
            seed = int(parts[2]) if len(parts) > 2 and parts[2] else 0
            duration = float(parts[3]) if len(parts) > 3 and parts[3] else None
        except ValueError as exc:
            raise LearningError(f"run {text!r}: expected sim:SCENARIO[:SEED[:DURATION]]") from exc
        if len(parts) > 4 or not parts[1]:
            raise LearningError(f"run {text!r}: expected sim:SCENARIO[:SEED[:DURATION]]")
        return Source("sim", parts[1], seed, duration)
    if text.startswith("neg:"):
        return Source("file", text[4:], negatives_only=True)
    if text.startswith("pos:"):
        return Source("file", text[4:], positives_only=True)
    return Source("file", text)


def _open_source(src: Source) -> Any:
    if src.kind == "sim":
        from recordings.simulate import simulate
        kw = {} if src.duration is None else {"duration": src.duration}
        return simulate(src.path, seed=src.seed, **kw)
    from recordings import open_run
    if not Path(src.path).exists():
        raise LearningError(f"{src.path}: no such run")
    return open_run(src.path)


def _pose_source(mode: str) -> Any:
    """A function frame -> robot pose (x, y, θ) in the world for the detector.

    ``truth``: the ground-truth pose; ``wheel``: the recorded odometry; ``kiss``: KISS-ICP
    (:class:`odometry.LaserOdometry`); ``none``: the origin (a stationary robot); ``auto``:
    truth when the frame has it, else wheel odometry, else the origin.
    """
    if mode == "kiss":
        from odometry import LaserOdometry
        odo = LaserOdometry(mode="kiss")
        return lambda frame: tuple(odo.register(frame).pose)
    if mode not in ("auto", "truth", "wheel", "none"):
        raise LearningError(f"odometry mode {mode!r}: expected auto, kiss, wheel, truth or none")

    def pose(frame: Any) -> tuple[float, float, float]:
        truth = frame.truth.robot_pose if frame.truth is not None else None
        if mode in ("auto", "truth") and truth is not None:
            return tuple(float(v) for v in truth)  # type: ignore[return-value]
        if mode == "truth":
            raise LearningError(f"frame {frame.index}: field 'truth.robot_pose': no "
                                f"ground-truth pose (use --odometry wheel, kiss or none)")
        if mode in ("auto", "wheel") and frame.odometry is not None:
            return tuple(float(v) for v in frame.odometry)  # type: ignore[return-value]
        if mode == "wheel":
            raise LearningError(f"frame {frame.index}: field 'odometry': no wheel odometry")
        return (0.0, 0.0, 0.0)
    return pose


def _candidate_rows(det: Any) -> list[int]:
    idx = getattr(det, "candidate_index", None)
    if idx is None:
        idx = getattr(det.batch, "candidate_index", None)
    if idx is None:
        idx = [i for i, s in enumerate(det.segments) if getattr(s, "is_candidate", False)]
    return [int(i) for i in np.asarray(idx).ravel()]


def build_examples(sources: Iterable[Source | str], *, detection_config: Any = None,
                   odometry: str = "auto", w0: int = 0, max_frames: int | None = None,
                   stride: int = 1, min_points: int = 3, full_lags: bool = True,
                   progress: Any = None) -> ExampleSet:
    """Run the detector over labelled runs and collect the example set (Eq. 15–18).

    Every candidate segment whose true class is ``mp``/``sp`` becomes an example, every
    ``so`` candidate a negative (all of them for ``negatives_only`` sources); segments
    without a known class and segments whose pattern has no lag at all (the first frame of
    a run) are skipped. ``stride`` keeps the examples of every stride-th frame only (the
    detector still sees every frame, so the patterns are unchanged): consecutive frames are
    near-duplicates, and a stride makes a set of a given size span more time.

    **Decision** (``min_points``, default 3): segments with fewer points are neither examples
    nor negatives. One or two returns carry no spatial pattern ("P_new is high in most of the
    points") and no shape: a far leg seen by one beam is the same datum as a chair leg or a
    wall fragment, so such rows only add an error floor (on the simulated office about a
    third of the static-leg segments have one or two points). Learned rules then never cover
    them (the nPoints domain starts at ``min_points``) and the detector calls them ``so``.

    **Decision** (``full_lags``, on by default; DESIGN §6, ``docs/decisions.md`` §6): keep
    only rows whose pattern has every lag λ = 1..Λ (a reference grid for each), i.e. leave
    out the first Λ frames of a run and of every restart. The paper's pattern (Eq. 8–12) and
    summary values (Eq. 16–18) are defined over all λ = 1..Λ, so a segment seen before the
    run has Λ frames of history has no complete example; there Eq. 16–17's maximum over t'
    would run over fewer lags than the rules are learned for. ``full_lags=False`` keeps rows
    with at least one lag (the sets of earlier sessions); the provenance records the choice.
    """
    if stride < 1:
        raise LearningError(f"stride must be at least 1, got {stride}")
    from detection import DetectionConfig, PeopleDetector

    config = detection_config if detection_config is not None else DetectionConfig()
    batches: list[SegmentBatch] = []
    cols: dict[str, list[Any]] = {k: [] for k in ("cls", "run", "frame", "stamp")}
    described: list[dict[str, Any]] = []
    skipped = 0
    for r, src in enumerate(parse_source(s) if isinstance(s, str) else s for s in sources):
        detector = PeopleDetector(config)
        pose_of = _pose_source(odometry)
        n_frames = 0
        run = _open_source(src)
        try:
            for frame in run:
                if max_frames is not None and n_frames >= max_frames:
                    break
                n_frames += 1
                det = detector.detect(frame, pose_of(frame))
                if progress is not None:
                    progress(1)
                if (n_frames - 1) % stride:
                    continue
                rows = _candidate_rows(det)
                if not rows:
                    continue
                keep, codes = [], []
                for b, i in enumerate(rows):
                    if det.segments[i].n_points < min_points:
                        continue
                    tc = "so" if src.negatives_only else det.segments[i].true_class
                    if tc not in _CODES or (src.positives_only and tc == "so"):
                        continue
                    keep.append(b)
                    codes.append(_CODES[tc])
                if not keep:
                    continue
                sub = det.batch.take(np.asarray(keep))
                # (n, Λ): a value at any window of any point
                lag_ok = np.logical_or.reduceat(~np.isnan(sub.values).all(axis=1),
                                                sub.offsets[:-1], axis=0)
                has_lag = lag_ok.all(axis=1) if full_lags else lag_ok.any(axis=1)
                skipped += int(np.count_nonzero(~has_lag))
                if not has_lag.any():
                    continue
                sub = sub.take(has_lag)
                batches.append(sub)
                m = len(sub)
                cols["cls"].extend(np.asarray(codes)[has_lag].tolist())
                cols["run"].extend([r] * m)
                cols["frame"].extend([frame.index] * m)
                cols["stamp"].extend([frame.stamp] * m)
        finally:
            run.close()
        d = src.describe()
        d["frames"] = n_frames
        d["stride"] = stride
        described.append(d)
    if not batches:
        raise LearningError("the runs gave no labelled candidate segments: the example set "
                            "would be empty")
    batch = SegmentBatch.concatenate(batches)
    cls = np.asarray(cols["cls"], np.int64)
    avg, tp, qs = summary_values(batch.pnew, batch.n_points, cls, w0)
    try:
        import dataclasses as _dc
        cfg = _dc.asdict(config)
    except TypeError:
        cfg = repr(config)
    prov = {"version": FORMAT_VERSION, "sources": described, "w0": w0,
            "windows": batch.windows, "lags": batch.lags, "detection": cfg,
            "odometry": odometry, "skipped_no_lag": skipped, "min_points": min_points,
            "full_lags": full_lags,
            "created_by": f"qftrack {version('qftrack')}"}
    return ExampleSet(batch, cls, np.asarray(cols["run"], np.int64),
                      np.asarray(cols["frame"], np.int64), np.asarray(cols["stamp"], float),
                      avg, tp, qs, prov)
