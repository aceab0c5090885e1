"""Gate and associate one frame: which tracks take which legs, with what probability (DESIGN §7).

An associator turns the predicted tracks and the frame's legs into an :class:`Association`:
each track's pseudo-measurements with their association probabilities, laid out for the PDA
update (GNN gives probabilities 0 or 1), the class votes they carry, the legs each track is
said to use, and the person candidates no track explains (the new tracks). Two levels, each
with JPDA or GNN, chosen once by :func:`make_associator`:

* :class:`LegAssociator` (``leg_association = true``, the default): every track explains 0,
  1 or 2 legs in the joint events (:mod:`tracker.leg_association`); a track whose prediction
  the scan hides has a lower leg detection probability;
* :class:`CandidateAssociator`: legs are first paired into person candidates (track-guided,
  :mod:`tracker.legs`), which are gated (:mod:`tracker.gating`) and associated
  (:mod:`tracker.association`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from tracker._leg_kernels import option_rows
from tracker.association import association_weights, gnn, jpda
from tracker.config import TrackerConfig
from tracker.gating import gate, gate_threshold
from tracker.leg_association import LegOptions, leg_gnn, leg_jpda, leg_options
from tracker.legs import leg_covariances, person_candidates
from tracker.types import LegMeasurement, PersonCandidate
from tracker.visibility import ScanView, hidden_fraction

__all__ = ["Association", "LegAssociator", "CandidateAssociator", "make_associator"]


@dataclass(eq=False)
class Association:
    """One frame's association of T tracks.

    ``zs`` (T, m, 2), ``Rs`` (T, m, 2, 2) each track's pseudo-measurements (padded: identity
    covariance, probability 0), ``b`` (T, m) their probabilities, ``ll`` (T, m) their
    log-likelihoods under the track's combined prediction, ``b0`` (T,) the probability that
    none is the track's; ``votes_moving`` / ``votes_static`` (T,) the expected class votes;
    ``used`` the legs (indices into the frame's legs) of each track's likeliest option
    (empty without options);
    ``newborn`` the candidates no track explains (their ``legs`` index the frame's legs);
    ``occluders`` (k, 2) what casts shadows when no scan is given; ``walk_with_group``: a
    missed track's velocity follows its group's (leg level only).
    """

    zs: np.ndarray
    Rs: np.ndarray
    b: np.ndarray
    ll: np.ndarray
    b0: np.ndarray
    votes_moving: np.ndarray
    votes_static: np.ndarray
    used: list[tuple[int, ...]]
    newborn: list[PersonCandidate]
    occluders: np.ndarray
    walk_with_group: bool = False
    events: list[str] = field(default_factory=list)


def _stack(tracks: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    """The predicted states (T, 4) and covariances (T, 4, 4) of the tracks."""
    T = len(tracks)
    return (np.array([t.motion.x for t in tracks]).reshape(T, 4),
            np.array([t.motion.P for t in tracks]).reshape(T, 4, 4))


class LegAssociator:
    """Leg-level JPDA or GNN: a track takes 0, 1 or 2 legs (:mod:`tracker.leg_association`).

    ``marginals(options, T, n, max_events) -> (β (K,), β₀ (T,), approximated clusters)``.
    """

    def __init__(self, config: TrackerConfig, marginals: Callable[..., tuple]) -> None:
        self.config = config
        self.marginals = marginals
        self.threshold = gate_threshold(config.leg_gate_probability)

    def __call__(self, tracks: Sequence[Any], legs: list[LegMeasurement], scan: ScanView | None,
                 samples: Callable[[], np.ndarray]) -> Association:
        c = self.config
        T, n = len(tracks), len(legs)
        xy = np.array([(m.x, m.y) for m in legs], dtype=np.float64).reshape(n, 2)
        X, P4 = _stack(tracks)
        P = P4[:, :2, :2]
        spread = leg_covariances(X[:, 2:], c.leg_spread_along, c.leg_spread_across)
        opt = leg_options(xy, X[:, :2], P, spread, c.pair_sigma,
                          self._p_leg(X, P, spread, xy, scan, samples), c.clutter_density,
                          self.threshold, c.max_leg_separation, c.option_pruning,
                          log_prior=np.array([0.0 if t.confirmed else -c.tentative_penalty
                                              for t in tracks]),
                          stride_scale=c.stride_scale)
        beta, beta0, approx = self.marginals(opt, T, n, c.max_cluster_events)
        events = ([f"jpda: {approx} leg cluster(s) approximated by their most likely options"]
                  if approx else [])
        mp = np.array([m.score if m.cls == "mp" else 0.0 for m in legs] + [0.0])
        sp = np.array([m.score if m.cls == "sp" else 0.0 for m in legs] + [0.0])
        # the options per track (padded), the expected votes, the legs' explained mass and
        # each track's likeliest option, in one compiled pass
        zs, Rs, b, ll, b0, vm, vs, explained, best, _ = option_rows(
            opt.track.astype(np.int64), opt.legs.astype(np.int64), opt.z, opt.R,
            np.ascontiguousarray(beta, dtype=np.float64), np.asarray(beta0, dtype=np.float64),
            opt.loglik, mp, sp, T, n)
        option_legs = opt.legs.tolist()
        used = [tuple(i for i in option_legs[k] if i >= 0) if k >= 0 else () for k in best.tolist()]
        free = [i for i in range(n) if explained[i] < c.initiation_threshold]
        newborn = [PersonCandidate(z=p.z, R=p.R, legs=tuple(free[i] for i in p.legs),
                                   votes_moving=p.votes_moving, votes_static=p.votes_static)
                   for p in person_candidates([legs[i] for i in free], c.pairing_distance,
                                              c.pair_sigma, c.lone_sigma)]
        return Association(zs, Rs, b, ll, b0, vm, vs, used, newborn, xy, True, events)

    def _p_leg(self, X: np.ndarray, P: np.ndarray, spread: np.ndarray, xy: np.ndarray,
               scan: ScanView | None, samples: Callable[[], np.ndarray]) -> float | np.ndarray:
        """The leg detection probability of each track: ``p_leg``, falling towards
        ``p_leg_hidden`` with the fraction of its prediction the scan hides behind nearer
        returns (only for the tracks with a leg near enough to have options)."""
        c = self.config
        T, n = len(X), len(xy)
        if scan is None or not T or not n or c.p_leg_hidden >= c.p_leg:
            return c.p_leg
        # a bound on the gate radius (χ² threshold × trace of the innovation covariance,
        # with 1 m² for the leg noise) plus half the widest pair for the two-leg midpoints
        radius = np.sqrt(self.threshold * (P[:, 0, 0] + P[:, 1, 1] + spread[:, 0, 0]
                                           + spread[:, 1, 1] + 1.0)) + 0.5 * c.max_leg_separation
        d = np.hypot(X[:, None, 0] - xy[None, :, 0], X[:, None, 1] - xy[None, :, 1])
        near = (d <= radius[:, None]).any(axis=1).nonzero()[0]
        h = np.zeros(T)
        h[near] = hidden_fraction(scan, X[near, :2], P[near], samples(), c.scan_occluder_margin,
                                  c.scan_half_width)
        return c.p_leg - (c.p_leg - c.p_leg_hidden) * h


def _leg_gnn_marginals(opt: LegOptions, n_tracks: int, n_legs: int,
                       max_events: int) -> tuple[np.ndarray, np.ndarray, int]:
    """:func:`tracker.leg_association.leg_gnn`'s choice as probabilities 0 / 1."""
    choice = leg_gnn(opt, n_tracks, n_legs, max_events)
    beta = np.zeros(opt.size)
    beta[choice[choice >= 0]] = 1.0
    return beta, (choice < 0).astype(float), 0


class CandidateAssociator:
    """Candidate-level JPDA or GNN: legs paired into person candidates first (track-guided
    pairing), gated by the χ² bound and associated (:mod:`tracker.association`).

    ``marginals(w, w0, max_events) -> (β (T, M), β₀ (T,), approximated clusters)``.
    """

    def __init__(self, config: TrackerConfig, marginals: Callable[..., tuple]) -> None:
        self.config = config
        self.marginals = marginals
        self.threshold = gate_threshold(config.gate_probability)
        self.guide_threshold = gate_threshold(0.99)

    def __call__(self, tracks: Sequence[Any], legs: list[LegMeasurement], scan: ScanView | None,
                 samples: Callable[[], np.ndarray]) -> Association:
        c = self.config
        T = len(tracks)
        X, P = _stack(tracks)
        candidates = self._candidates(tracks, legs, X, P)
        M = len(candidates)
        Z = np.array([cd.z for cd in candidates]).reshape(M, 2)
        R = np.array([cd.R for cd in candidates]).reshape(M, 2, 2)
        g = gate(X, P, Z, R, self.threshold)
        w, w0 = association_weights(g.loglik, g.inside, c.p_detect, c.gate_probability,
                                    c.clutter_density)
        beta, beta0, approx = self.marginals(w, w0, c.max_cluster_events)
        events = ([f"jpda: {approx} cluster(s) approximated by belief propagation"]
                  if approx else [])
        # each track's candidates with a probability, in candidate order, padded
        mask = beta > 1e-9
        counts = mask.sum(axis=1)
        m = int(counts.max()) if mask.size else 0
        idx = np.argsort(~mask, axis=1, kind="stable")[:, :m]
        valid = np.arange(m)[None, :] < counts[:, None]
        rows = np.arange(T)[:, None]
        zs = np.where(valid[..., None], Z[idx] if M else 0.0, 0.0)
        Rs = np.where(valid[..., None, None], R[idx] if M else 0.0, np.eye(2))
        b = np.where(valid, beta[rows, idx], 0.0)
        ll = np.where(valid, g.loglik[rows, idx], 0.0)
        b0 = np.where(counts > 0, beta0, 1.0)
        weights = np.where(mask, beta, 0.0)
        vm = weights @ np.array([cd.votes_moving for cd in candidates]) if M else np.zeros(T)
        vs = weights @ np.array([cd.votes_static for cd in candidates]) if M else np.zeros(T)
        best = np.argmax(np.where(mask, beta, -1.0), axis=1) if M else np.zeros(T, np.intp)
        used = [candidates[k].legs if n else () for k, n in zip(best.tolist(), counts.tolist())]
        explained = beta.sum(axis=0) if beta.size else np.zeros(M)
        newborn = [cd for cd, e in zip(candidates, explained) if e < c.initiation_threshold]
        return Association(zs, Rs, b, ll, b0, vm, vs, used, newborn, Z, False, events)

    def _candidates(self, tracks: Sequence[Any], legs: list[LegMeasurement], X: np.ndarray,
                    P: np.ndarray) -> list[PersonCandidate]:
        c = self.config
        centres = covs = spread = penalty = None
        if c.track_guided_pairing and len(tracks):
            centres, covs = X[:, :2], P[:, :2, :2]
            spread = leg_covariances(X[:, 2:], c.leg_sigma_along, c.leg_sigma_across)
            penalty = np.array([0.0 if t.confirmed else 2.0 for t in tracks])
        return person_candidates(legs, c.pairing_distance, c.pair_sigma, c.lone_sigma,
                                 centres=centres, covariances=covs, leg_spread=spread,
                                 penalty=penalty, guide_threshold=self.guide_threshold,
                                 max_separation=c.max_leg_separation)


def _jpda_marginals(w: np.ndarray, w0: np.ndarray, max_events: int) -> tuple[np.ndarray, np.ndarray, int]:
    """:func:`tracker.association.jpda`'s marginals."""
    r = jpda(w, w0, max_events)
    return r.beta, r.beta0, r.approximate_clusters


def _gnn_marginals(w: np.ndarray, w0: np.ndarray, max_events: int) -> tuple[np.ndarray, np.ndarray, int]:
    """:func:`tracker.association.gnn`'s assignment as probabilities 0 / 1."""
    assigned = gnn(w, w0)
    beta = np.zeros(w.shape)
    hit = assigned >= 0
    beta[np.flatnonzero(hit), assigned[hit]] = 1.0
    return beta, 1.0 - hit.astype(float), 0


def make_associator(config: TrackerConfig) -> LegAssociator | CandidateAssociator:
    """The associator ``config`` asks for: legs or candidates (``leg_association``), JPDA or
    GNN (``association``)."""
    if config.leg_association:
        return LegAssociator(config, leg_jpda if config.association == "jpda" else _leg_gnn_marginals)
    return CandidateAssociator(config, _jpda_marginals if config.association == "jpda"
                               else _gnn_marginals)
