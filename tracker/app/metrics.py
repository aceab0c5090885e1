"""Tracking metrics (DESIGN §7): CLEAR MOT with motmetrics, OSPA, GOSPA, moving/static accuracy.

:class:`TrackingEvaluator` is an accumulator: feed it, frame by frame, the truth persons
and the tracks (``add_frame``), then read :meth:`TrackingEvaluator.summary`. Distances are
Euclidean in metres, so MOTP is in metres; a truth person and a track can match when they
are closer than the match radius (default 0.5 m).

* CLEAR MOT (Bernardin & Stiefelhagen 2008) and IDF1 (Ristani et al. 2016) by
  ``motmetrics``: MOTA, MOTP, IDF1, ID switches, false positives, misses, mostly tracked /
  partially tracked / mostly lost.
* OSPA (Schuhmacher, Vo & Vo 2008) of order p, cutoff c:
  ``d = ((min_π Σ_{i≤m} d_c(x_i, y_π(i))^p + c^p (n − m)) / n)^{1/p}`` for m ≤ n.
* GOSPA (Rahmathullah, García-Fernández & Svensson 2017) with α = 2:
  ``d = (min_assignment Σ d(x, y)^p + c^p/2 · #unassigned)^{1/p}``.
* State accuracy: among the CLEAR MOT matches (the truth–track pairs motmetrics made),
  the fraction where the track's moving/static state equals the truth's.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass
from typing import Any, Iterable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from tracker.errors import TrackerError

__all__ = ["TrackingMetrics", "TrackingEvaluator", "ospa", "gospa"]


def _dist(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    return np.hypot(X[:, None, 0] - Y[None, :, 0], X[:, None, 1] - Y[None, :, 1])


def ospa(X: np.ndarray, Y: np.ndarray, cutoff: float = 1.0, order: float = 1.0) -> float:
    """OSPA distance between point sets ``X`` (m, 2) and ``Y`` (n, 2)."""
    X, Y = np.asarray(X, float).reshape(-1, 2), np.asarray(Y, float).reshape(-1, 2)
    m, n = len(X), len(Y)
    if m == 0 and n == 0:
        return 0.0
    if m == 0 or n == 0:
        return float(cutoff)
    if m > n:
        X, Y, m, n = Y, X, n, m
    D = np.minimum(_dist(X, Y), cutoff) ** order
    r, c = linear_sum_assignment(D)
    return float(((D[r, c].sum() + cutoff ** order * (n - m)) / n) ** (1.0 / order))


def gospa(X: np.ndarray, Y: np.ndarray, cutoff: float = 1.0, order: float = 1.0) -> float:
    """GOSPA distance (α = 2) between point sets ``X`` (m, 2) and ``Y`` (n, 2)."""
    X, Y = np.asarray(X, float).reshape(-1, 2), np.asarray(Y, float).reshape(-1, 2)
    m, n = len(X), len(Y)
    if m == 0 or n == 0:
        return float((cutoff ** order / 2 * (m + n)) ** (1.0 / order))
    D = np.minimum(_dist(X, Y), cutoff) ** order  # a pair at ≥ c costs as two unassigned
    r, c = linear_sum_assignment(D)
    return float((D[r, c].sum() + cutoff ** order / 2 * abs(m - n)) ** (1.0 / order))


@dataclass(frozen=True)
class TrackingMetrics:
    """Figures of a tracked run against its ground truth (see the module docstring)."""

    frames: int
    objects: int
    mota: float
    motp: float  # metres
    idf1: float
    id_switches: int
    false_positives: int
    misses: int
    mostly_tracked: int
    partially_tracked: int
    mostly_lost: int
    ospa: float  # mean over frames
    gospa: float  # mean over frames
    state_accuracy: float  # NaN when no match had a known state
    state_matches: int
    match_radius: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _truth_rows(truth: Iterable[Any]) -> list[tuple[int, float, float, bool | None]]:
    rows = []
    for k, p in enumerate(truth):
        if isinstance(p, tuple):
            pid, x, y, moving = (p + (None,))[:4] if len(p) == 3 else p
        else:
            pid, x, y, moving = p.id, p.x, p.y, getattr(p, "moving", None)
        if not (np.isfinite(x) and np.isfinite(y)):
            raise TrackerError(f"metrics: truth person {k}, field 'x'/'y': not finite")
        rows.append((int(pid), float(x), float(y), moving))
    return rows


class TrackingEvaluator:
    """Accumulates per-frame (truth persons, tracks) and computes :class:`TrackingMetrics`.

    Memory stays bounded on long runs: every ``compact_every`` frames the motmetrics events are
    folded into counts that add up exactly over disjoint blocks of frames (matches, switches,
    false positives, misses, distance sums, per-id frequencies, the (truth, track) co-occurrence
    counts of IDF1's global assignment, the state matches), and the accumulator is emptied while
    its matching state (the current pairings, last matches) carries over, so ID switches across
    a block boundary are still counted. The figures are those motmetrics gives on the whole run.

    Parameters
    ----------
    match_radius : float
        Largest truth–track distance (m) of a match (CLEAR MOT threshold).
    cutoff, order : float
        OSPA/GOSPA cutoff c (m) and order p.
    confirmed_only : bool
        Evaluate confirmed tracks only (the tracker's output); tentative ones are ignored.
    compact_every : int
        Frames between two foldings of the motmetrics events into counts.
    """

    _CARRY = ("m", "res_m", "last_occurrence", "last_match", "hypHistory")

    def __init__(self, match_radius: float = 0.5, cutoff: float = 1.0, order: float = 1.0,
                 confirmed_only: bool = True, compact_every: int = 500):
        if not match_radius > 0 or not cutoff > 0 or not order >= 1:
            raise TrackerError("metrics: field 'match_radius'/'cutoff'/'order': need "
                               "match_radius > 0, cutoff > 0, order >= 1")
        if compact_every < 1:
            raise TrackerError(f"metrics: field 'compact_every': must be >= 1, got {compact_every}")
        import motmetrics as mm  # heavy (pandas): only when evaluating

        self._mm = mm
        self.match_radius = float(match_radius)
        self.cutoff = float(cutoff)
        self.order = float(order)
        self.confirmed_only = confirmed_only
        self.compact_every = int(compact_every)
        self._acc = mm.MOTAccumulator(auto_id=False)
        self._frames = 0  # frames added
        self._block_start = 0  # first frame id of the events still in the accumulator
        self._ospa_sum = self._gospa_sum = 0.0
        self._states: list[tuple[dict[int, bool | None], dict[int, bool]]] = []  # this block
        self._counts = {"MATCH": 0, "SWITCH": 0, "FP": 0, "MISS": 0}
        self._dist_sum = 0.0
        self._obj_freq: Counter = Counter()
        self._pred_freq: Counter = Counter()
        self._tracked: Counter = Counter()
        self._ocs: Counter = Counter()
        self._hcs: Counter = Counter()
        self._tps: Counter = Counter()
        self._state_good = self._state_total = 0

    def add_frame(self, truth: Iterable[Any], tracks: Sequence[Any],
                  dont_care: Iterable[Any] = ()) -> None:
        """Add one frame: ``truth`` persons (objects with ``id, x, y, moving`` such as
        :class:`recordings.model.PersonTruth`, or tuples ``(id, x, y[, moving])``) and the
        tracker's :class:`tracker.Track` list, both in the same (world) frame.

        ``dont_care`` persons (same forms; e.g. persons the sensor cannot see in this frame)
        are ignored the MOTChallenge way: they are never a miss, and a track that the
        optimal assignment of the tracks to ``truth`` and ``dont_care`` together (within the
        match radius) gives to one of them is neither a match nor a false positive — it is
        left out of this frame.
        """
        rows = _truth_rows(truth)
        hyps = [t for t in tracks if t.confirmed or not self.confirmed_only]
        ignore = _truth_rows(dont_care)
        if ignore and hyps:
            hyps = self._without_dont_care(rows, ignore, hyps)
        X = np.array([(r[1], r[2]) for r in rows], dtype=np.float64).reshape(-1, 2)
        Y = np.array([(t.x, t.y) for t in hyps], dtype=np.float64).reshape(-1, 2)
        D = _dist(X, Y)
        D = np.where(D <= self.match_radius, D, np.nan)
        self._acc.update([r[0] for r in rows], [t.id for t in hyps], D, frameid=self._frames)
        self._ospa_sum += ospa(X, Y, self.cutoff, self.order)
        self._gospa_sum += gospa(X, Y, self.cutoff, self.order)
        self._states.append(({r[0]: r[3] for r in rows}, {t.id: bool(t.moving) for t in hyps}))
        self._frames += 1
        if self._frames - self._block_start >= self.compact_every:
            self._compact()

    def _without_dont_care(self, rows: list, ignore: list, hyps: list) -> list:
        X = np.array([(r[1], r[2]) for r in rows + ignore], dtype=np.float64).reshape(-1, 2)
        Y = np.array([(t.x, t.y) for t in hyps], dtype=np.float64).reshape(-1, 2)
        D = _dist(X, Y)
        big = 1e6
        r, c = linear_sum_assignment(np.where(D <= self.match_radius, D, big))
        drop = {int(j) for i, j in zip(r, c) if i >= len(rows) and D[i, j] <= self.match_radius}
        return [t for k, t in enumerate(hyps) if k not in drop]

    @property
    def frames(self) -> int:
        return self._frames

    def _compact(self) -> None:
        """Fold the accumulator's events into the running counts and empty it."""
        if self._frames == self._block_start:
            return
        mm = self._mm
        dfm = mm.metrics.events_to_df_map(self._acc.events)
        noraw = dfm.noraw
        for kind in self._counts:
            self._counts[kind] += int((noraw["Type"] == kind).sum())
        self._dist_sum += float(noraw["D"].sum())
        self._obj_freq.update(noraw["OId"].value_counts().to_dict())
        self._pred_freq.update(noraw["HId"].value_counts().to_dict())
        self._tracked.update(noraw[noraw["Type"] != "MISS"]["OId"].value_counts().to_dict())
        ocs, hcs, tps = mm.metrics.extract_counts_from_df_map(dfm)
        self._ocs.update(ocs)
        self._hcs.update(hcs)
        self._tps.update(tps)
        matched = noraw[noraw["Type"].isin(["MATCH", "SWITCH"])]
        frames = matched.index.get_level_values(0)
        for f, oid, hid in zip(frames, matched["OId"], matched["HId"]):
            truth_state, hyp_state = self._states[int(f) - self._block_start]
            if truth_state.get(int(oid)) is None:
                continue
            self._state_total += 1
            self._state_good += int(hyp_state[int(hid)] == bool(truth_state[int(oid)]))
        carry = {name: getattr(self._acc, name) for name in self._CARRY}
        self._acc.reset()
        for name, value in carry.items():
            setattr(self._acc, name, value)
        self._states = []
        self._block_start = self._frames

    def _idf1(self, num_objects: int, num_predictions: int) -> float:
        """IDF1 from the global min-cost identity assignment (motmetrics' definition)."""
        oids, hids = sorted(self._ocs), sorted(self._hcs)
        no, nh = len(oids), len(hids)
        if num_objects + num_predictions == 0:
            return float("nan")
        fp = np.zeros((no + nh, no + nh))
        fn = np.zeros((no + nh, no + nh))
        fp[no:, :nh] = np.nan
        fn[:no, nh:] = np.nan
        oi = {o: i for i, o in enumerate(oids)}
        hi = {h: i for i, h in enumerate(hids)}
        for o, c in self._ocs.items():
            fn[oi[o], :nh] = c
            fn[oi[o], nh + oi[o]] = c
        for h, c in self._hcs.items():
            fp[:no, hi[h]] = c
            fp[hi[h] + no, hi[h]] = c
        for (o, h), c in self._tps.items():
            fp[oi[o], hi[h]] -= c
            fn[oi[o], hi[h]] -= c
        costs = fp + fn
        costs = np.where(np.isnan(costs), np.inf, costs) if no + nh else costs
        r, c = linear_sum_assignment(np.where(np.isinf(costs), 1e18, costs))
        idfn = float(np.nansum(fn[r, c]))
        idtp = num_objects - idfn
        return 2 * idtp / (num_objects + num_predictions)

    def summary(self) -> TrackingMetrics:
        """The metrics of every frame added so far."""
        if not self._frames:
            raise TrackerError("metrics: no frame was added")
        self._compact()
        n = self._counts
        num_objects = int(sum(self._obj_freq.values()))
        num_predictions = int(sum(self._pred_freq.values()))
        detections = n["MATCH"] + n["SWITCH"]
        mota = 1.0 - (n["MISS"] + n["SWITCH"] + n["FP"]) / num_objects if num_objects else float("nan")
        motp = self._dist_sum / detections if detections else float("nan")
        ratios = [self._tracked.get(o, 0) / f for o, f in self._obj_freq.items()]
        return TrackingMetrics(
            frames=self._frames, objects=len(self._obj_freq),
            mota=float(mota), motp=float(motp), idf1=float(self._idf1(num_objects, num_predictions)),
            id_switches=n["SWITCH"], false_positives=n["FP"], misses=n["MISS"],
            mostly_tracked=sum(r >= 0.8 for r in ratios),
            partially_tracked=sum(0.2 <= r < 0.8 for r in ratios),
            mostly_lost=sum(r < 0.2 for r in ratios),
            ospa=self._ospa_sum / self._frames, gospa=self._gospa_sum / self._frames,
            state_accuracy=self._state_good / self._state_total if self._state_total else float("nan"),
            state_matches=self._state_total, match_radius=self.match_radius)
