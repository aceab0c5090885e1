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

    Parameters
    ----------
    match_radius : float
        Largest truth–track distance (m) of a match (CLEAR MOT threshold).
    cutoff, order : float
        OSPA/GOSPA cutoff c (m) and order p.
    confirmed_only : bool
        Evaluate confirmed tracks only (the tracker's output); tentative ones are ignored.
    """

    def __init__(self, match_radius: float = 0.5, cutoff: float = 1.0, order: float = 1.0,
                 confirmed_only: bool = True):
        if not match_radius > 0 or not cutoff > 0 or not order >= 1:
            raise TrackerError("metrics: field 'match_radius'/'cutoff'/'order': need "
                               "match_radius > 0, cutoff > 0, order >= 1")
        import motmetrics as mm  # heavy (pandas): only when evaluating

        self._mm = mm
        self.match_radius = float(match_radius)
        self.cutoff = float(cutoff)
        self.order = float(order)
        self.confirmed_only = confirmed_only
        self._acc = mm.MOTAccumulator(auto_id=True)
        self._ospa: list[float] = []
        self._gospa: list[float] = []
        self._states: list[tuple[dict[int, bool | None], dict[int, bool]]] = []

    def add_frame(self, truth: Iterable[Any], tracks: Sequence[Any]) -> None:
        """Add one frame: ``truth`` persons (objects with ``id, x, y, moving`` such as
        :class:`recordings.model.PersonTruth`, or tuples ``(id, x, y[, moving])``) and the
        tracker's :class:`tracker.Track` list, both in the same (world) frame."""
        rows = _truth_rows(truth)
        hyps = [t for t in tracks if t.confirmed or not self.confirmed_only]
        X = np.array([(r[1], r[2]) for r in rows], dtype=np.float64).reshape(-1, 2)
        Y = np.array([(t.x, t.y) for t in hyps], dtype=np.float64).reshape(-1, 2)
        D = _dist(X, Y)
        D = np.where(D <= self.match_radius, D, np.nan)
        self._acc.update([r[0] for r in rows], [t.id for t in hyps], D)
        self._ospa.append(ospa(X, Y, self.cutoff, self.order))
        self._gospa.append(gospa(X, Y, self.cutoff, self.order))
        self._states.append(({r[0]: r[3] for r in rows}, {t.id: bool(t.moving) for t in hyps}))

    @property
    def frames(self) -> int:
        return len(self._states)

    def summary(self) -> TrackingMetrics:
        """The metrics of every frame added so far."""
        if not self._states:
            raise TrackerError("metrics: no frame was added")
        names = ["num_frames", "num_unique_objects", "mota", "motp", "idf1", "num_switches",
                 "num_false_positives", "num_misses", "mostly_tracked", "partially_tracked",
                 "mostly_lost"]
        s = self._mm.metrics.create().compute(self._acc, metrics=names, name="run").iloc[0]
        good = total = 0
        ev = self._acc.mot_events
        if len(ev):
            matched = ev[ev["Type"].isin(["MATCH", "SWITCH"])]
            frames = matched.index.get_level_values(0)
            for f, oid, hid in zip(frames, matched["OId"], matched["HId"]):
                truth_state = self._states[int(f)][0].get(int(oid))
                if truth_state is None:
                    continue
                total += 1
                good += int(self._states[int(f)][1][int(hid)] == bool(truth_state))
        return TrackingMetrics(
            frames=int(s["num_frames"]), objects=int(s["num_unique_objects"]),
            mota=float(s["mota"]), motp=float(s["motp"]), idf1=float(s["idf1"]),
            id_switches=int(s["num_switches"]), false_positives=int(s["num_false_positives"]),
            misses=int(s["num_misses"]), mostly_tracked=int(s["mostly_tracked"]),
            partially_tracked=int(s["partially_tracked"]), mostly_lost=int(s["mostly_lost"]),
            ospa=float(np.mean(self._ospa)), gospa=float(np.mean(self._gospa)),
            state_accuracy=good / total if total else float("nan"), state_matches=total,
            match_radius=self.match_radius)
