"""The multi-target person tracker (DESIGN §7).

:meth:`MultiTargetTracker.step` reads like Stone Soup's ``MultiTargetTracker.__next__``:
predict → associate → update or coast → delete → initiate. By default the legs are
associated at the level of legs (``leg_association=True``, :mod:`tracker.leg_association`:
each track takes 0, 1 or 2 legs of the frame in a joint event); with
``leg_association=False`` they are first paired into person candidates
(:mod:`tracker.legs`), which are then gated and associated. Given the frame's scan
(``step(..., scan=ScanView)``, :mod:`tracker.visibility`), missed tracks take the scan's
negative information and its occlusions.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from tracker._kernels import option_rows
from tracker.association import association_weights, gnn, jpda
from tracker.config import TrackerConfig
from tracker.errors import TrackerError
from tracker.gating import Gate, gate, gate_threshold
from tracker.leg_association import leg_gnn, leg_jpda, leg_options
from tracker.legs import leg_covariances, person_candidates
from tracker.motion import (IMMMotion, blend_velocity_many, miss_update_many, predict_many,
                            repair_motions, update_pda_many)
from tracker.management import (TrackState, deletion_reason, duplicates, fuse_votes, initiate,
                                occluded, record_frame)
from tracker.types import LEG_CLASSES, LegMeasurement, PersonCandidate, Track
from tracker.visibility import ScanView, hidden_fraction, whitened_samples

__all__ = ["MultiTargetTracker"]


class MultiTargetTracker:
    """Tracks people from leg measurements, frame by frame, in the world frame.

    Parameters
    ----------
    config : TrackerConfig, optional
        All parameters (defaults work for people walking in laser scans at ~10 Hz).

    Attributes
    ----------
    events : list of str
        What happened in the last step beyond the tracks themselves: dropped
        measurements, deleted tracks and why, a reset.
    """

    def __init__(self, config: TrackerConfig | None = None):
        self.config = config or TrackerConfig()
        self._threshold = gate_threshold(self.config.gate_probability)
        self._guide_threshold = gate_threshold(0.99)
        self._leg_threshold = gate_threshold(self.config.leg_gate_probability)
        self._tracks: list[TrackState] = []
        self._next_id = 1
        self._stamp: float | None = None
        self._scan: ScanView | None = None
        self._samples: np.ndarray | None = None
        self.events: list[str] = []

    # -- the method ---------------------------------------------------------------------------
    def step(self, measurements: Sequence[LegMeasurement], stamp: float, *,
             sensor: tuple[float, float] | None = None,
             scan: ScanView | None = None) -> list[Track]:
        """Advance to ``stamp`` with this frame's legs; return every live track.

        ``sensor`` (optional) is the laser position in the world frame: with it a missed
        track shadowed by a closer person coasts longer (occlusion-aware coasting).
        ``scan`` (optional, :class:`tracker.visibility.ScanView`: the frame's beams in the
        world frame; its origin is the sensor when ``sensor`` is not given): a missed track
        is then occluded when the beams through it return short of it, and its prediction
        takes the negative information of the beams that pass beyond it
        (:func:`tracker.motion.miss_update_many`).
        """
        self.events = []
        legs, dt = self._check(measurements, stamp)      # validate at the boundary
        if scan is not None and not isinstance(scan, ScanView):
            raise TrackerError(f"tracker: stamp {stamp}: field 'scan': "
                               f"{type(scan).__name__} is not a ScanView")
        if scan is not None and sensor is None:
            sensor = (float(scan.origin[0]), float(scan.origin[1]))
        self._scan = scan
        predict_many([t.motion for t in self._tracks], dt)  # predict to this stamp
        repair_motions([t.motion for t in self._tracks])  # one batched SPD test
        if self.config.leg_association:                  # tracks take 0, 1 or 2 legs
            self._step_legs(legs, dt, stamp, sensor)
            self._stamp = stamp
            return self.tracks()
        candidates = self._candidates(legs)              # legs -> person candidates
        g = self._gate(candidates)                       # Mahalanobis χ² gate
        beta, beta0, assigned = self._associate(g)       # JPDA marginals or GNN pairs
        self._update_all(candidates, legs, g, beta, beta0, assigned, dt, stamp)  # or coast
        self._delete(candidates, sensor)                 # misses, covariance, duplicates
        self._initiate(candidates, legs, beta, assigned, stamp)  # unexplained candidates
        self._stamp = stamp
        return self.tracks()

    # -- stages -------------------------------------------------------------------------------
    def _check(self, measurements: Sequence[LegMeasurement], stamp: float) -> tuple[list[LegMeasurement], float]:
        try:
            stamp = float(stamp)
        except (TypeError, ValueError):
            raise TrackerError(f"tracker: field 'stamp': {stamp!r} is not a number") from None
        if not math.isfinite(stamp):
            raise TrackerError(f"tracker: field 'stamp': {stamp!r} is not finite")
        legs = []
        isfinite = math.isfinite
        for i, m in enumerate(measurements):
            # the common case in one test: a LegMeasurement of plain finite floats, a known
            # class and a non-negative score (anything else takes the checks below)
            if type(m) is LegMeasurement:
                x, y, s = m.x, m.y, m.score
                if (type(x) is float and type(y) is float and type(s) is float
                        and isfinite(x) and isfinite(y) and isfinite(s) and s >= 0
                        and (m.cls == "mp" or m.cls == "sp" or m.cls is None)):
                    legs.append(m)
                    continue
            if not isinstance(m, LegMeasurement):
                raise TrackerError(f"tracker: stamp {stamp}: measurement {i}: "
                                   f"{type(m).__name__} is not a LegMeasurement")
            if m.cls not in LEG_CLASSES:
                raise TrackerError(f"tracker: stamp {stamp}: measurement {i}, field 'cls': "
                                   f"{m.cls!r} is not 'mp', 'sp' or None")
            bad = [name for name in ("x", "y", "score")
                   if not isinstance(getattr(m, name), (int, float, np.floating, np.integer))
                   or not math.isfinite(getattr(m, name))]
            if not bad and m.score < 0:
                bad = ["score"]
            if bad:
                msg = (f"tracker: stamp {stamp}: measurement {i}, field {bad[0]!r}: "
                       f"{getattr(m, bad[0])!r} is not a finite (non-negative) number")
                if self.config.on_invalid_measurement == "raise":
                    raise TrackerError(msg)
                self.events.append("dropped " + msg)
                continue
            legs.append(m)
        dt = 0.0
        if self._stamp is not None:
            dt = stamp - self._stamp
            if dt <= 0:
                msg = (f"tracker: field 'stamp': {stamp} does not come after the previous "
                       f"stamp {self._stamp}")
                if self.config.on_time_reversal == "refuse":
                    raise TrackerError(msg + " (tracks left unchanged)")
                self.reset()
                self.events.append("reset: " + msg)
                dt = 0.0
        return legs, dt

    def _candidates(self, legs: list[LegMeasurement]) -> list[PersonCandidate]:
        c = self.config
        centres = covs = spread = penalty = None
        if c.track_guided_pairing and self._tracks:
            X = np.array([t.motion.x for t in self._tracks])
            centres = X[:, :2]
            covs = np.array([t.motion.P[:2, :2] for t in self._tracks])
            spread = leg_covariances(X[:, 2:], c.leg_sigma_along, c.leg_sigma_across)
            penalty = np.array([0.0 if t.confirmed else 2.0 for t in self._tracks])
        return person_candidates(legs, c.pairing_distance, c.pair_sigma, c.lone_sigma,
                                 centres=centres, covariances=covs, leg_spread=spread,
                                 penalty=penalty,
                                 guide_threshold=self._guide_threshold,
                                 max_separation=c.max_leg_separation)

    def _gate(self, candidates: list[PersonCandidate]) -> Gate:
        T = len(self._tracks)
        x = np.array([t.motion.x for t in self._tracks]).reshape(T, 4)
        P = np.array([t.motion.P for t in self._tracks]).reshape(T, 4, 4)
        z = np.array([c.z for c in candidates]).reshape(-1, 2)
        R = np.array([c.R for c in candidates]).reshape(-1, 2, 2)
        return gate(x, P, z, R, self._threshold)

    def _associate(self, g: Gate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self.config
        w, w0 = association_weights(g.loglik, g.inside, c.p_detect, c.gate_probability,
                                    c.clutter_density)
        T, M = w.shape
        if c.association == "gnn":
            assigned = gnn(w, w0)
            beta = np.zeros((T, M))
            hit = assigned >= 0
            beta[np.flatnonzero(hit), assigned[hit]] = 1.0
            return beta, 1.0 - hit.astype(float), assigned
        result = jpda(w, w0, c.max_cluster_events)
        if result.approximate_clusters:
            self.events.append(f"jpda: {result.approximate_clusters} cluster(s) approximated "
                               "by belief propagation")
        return result.beta, result.beta0, np.full(T, -1, dtype=np.intp)

    def _update_all(self, candidates: list[PersonCandidate], legs: list[LegMeasurement], g: Gate,
                    beta: np.ndarray, beta0: np.ndarray, assigned: np.ndarray, dt: float,
                    stamp: float) -> None:
        """Update every track (GNN: filterpy's own update; JPDA: one vectorised PDA pass over
        all tracks, :func:`tracker.motion.update_pda_many`), then count hits and votes."""
        c = self.config
        T = len(self._tracks)
        if T == 0:
            return
        used_all: list[list[int]] = []
        hits: list[bool] = []
        votes: list[tuple[float, float]] = []
        if c.association == "gnn":
            self._vote_prior(np.array([candidates[j].votes_moving if j >= 0 else 0.0
                                       for j in assigned]),
                             np.array([candidates[j].votes_static if j >= 0 else 0.0
                                       for j in assigned]))
            for t, track in enumerate(self._tracks):
                j = int(assigned[t])
                if j >= 0:
                    track.motion.update(candidates[j].z, candidates[j].R, repair=False)
                    used_all.append([j])
                    votes.append((candidates[j].votes_moving, candidates[j].votes_static))
                else:  # coast: no measurement (holds the modes)
                    track.motion.update_pda(np.empty((0, 2)), np.empty((0, 2, 2)), 1.0,
                                            np.empty(0), repair=False)
                    used_all.append([])
                    votes.append((0.0, 0.0))
                hits.append(j >= 0)
        else:
            mask = beta > 1e-9  # (T, M): the candidates each track is updated with
            counts = mask.sum(axis=1)
            m = int(counts.max()) if mask.size else 0
            idx = np.argsort(~mask, axis=1, kind="stable")[:, :m]  # selected first, in order
            valid = np.arange(m)[None, :] < counts[:, None]
            M_ = len(candidates)
            Z = np.array([cd.z for cd in candidates]).reshape(M_, 2)
            R = np.array([cd.R for cd in candidates]).reshape(M_, 2, 2)
            zs = np.where(valid[..., None], Z[idx] if M_ else 0.0, 0.0)
            Rs = np.where(valid[..., None, None], R[idx] if M_ else 0.0, np.eye(2))
            rows = np.arange(T)[:, None]
            b = np.where(valid, beta[rows, idx], 0.0)
            ll = np.where(valid, g.loglik[rows, idx], 0.0)
            b0 = np.where(counts > 0, beta0, 1.0)
            vm_all = (np.where(mask, beta, 0.0) @ np.array([cd.votes_moving for cd in candidates])
                      if M_ else np.zeros(T))
            vs_all = (np.where(mask, beta, 0.0) @ np.array([cd.votes_static for cd in candidates])
                      if M_ else np.zeros(T))
            self._vote_prior(vm_all, vs_all)
            self._update_pda(zs, Rs, b0, b, ll)
            hit_all = 1.0 - beta0 >= c.hit_probability
            best = np.argmax(np.where(mask, beta, -1.0), axis=1) if M_ else np.zeros(T, np.intp)
            hits = [bool(h) for h in hit_all]
            used_all = [[int(best[t])] if hit_all[t] else [] for t in range(T)]
            votes = [(float(vm_all[t]), float(vs_all[t])) for t in range(T)]
        repair_motions([t.motion for t in self._tracks])
        for track, used, hit, (vm, vs) in zip(self._tracks, used_all, hits, votes):
            track.stamp = stamp
            track.flags = []
            track.legs = tuple(legs[i] for j in used for i in candidates[j].legs)
            record_frame(track, hit, c)
            fuse_votes(track, dt, vm, vs, c)

    def _group_velocity(self, hit: np.ndarray) -> None:
        """A missed track walks with its group: its velocity moves ``group_velocity_blend``
        of the way to the mean velocity of the confirmed tracks detected in this frame
        within ``group_radius`` (m) of it (:func:`tracker.motion.blend_velocity_many`;
        radius 0: off)."""
        c = self.config
        if c.group_radius <= 0 or hit.all():
            return
        X = np.array([t.motion.x for t in self._tracks])
        ok = hit & np.array([t.confirmed for t in self._tracks])
        if not ok.any():
            return
        miss = (~hit).nonzero()[0]
        d = np.hypot(X[miss, None, 0] - X[None, :, 0], X[miss, None, 1] - X[None, :, 1])
        near = (d <= c.group_radius) & ok[None, :]
        rows = near.any(axis=1).nonzero()[0]
        if not len(rows):
            return
        v = (near[rows] @ X[:, 2:]) / near[rows].sum(axis=1, keepdims=True)
        blend_velocity_many([self._tracks[miss[k]].motion for k in rows], v,
                            c.group_velocity_blend)

    def _vote_prior(self, votes_moving: np.ndarray, votes_static: np.ndarray) -> None:
        """The legs' class votes as a likelihood of the IMM modes, multiplied into the
        predicted mode probabilities c̄ before the update (which takes μ ∝ c̄·Λ): with
        vote accuracy a = ``mode_vote_accuracy``, P(mp | walking) = P(sp | static) = a, so
        each expected vote (summed score, weighted by the association probabilities)
        multiplies the walking/static odds by (a / (1 − a))^±1. Off at a = 0.5; CV-only
        tracks are left alone."""
        a = self.config.mode_vote_accuracy
        if a <= 0.5:
            return
        k = math.log(a / (1.0 - a))
        odds = np.exp(np.clip(k * (np.asarray(votes_moving, dtype=np.float64)
                                   - np.asarray(votes_static, dtype=np.float64)), -30.0, 30.0))
        rows = [t for t in (odds != 1.0).nonzero()[0].tolist()
                if isinstance(self._tracks[t].motion, IMMMotion)]
        if not rows:
            return
        imms = [self._tracks[t].motion for t in rows]
        cbar = np.array([mo.imm.cbar for mo in imms])  # (k, 2): c̄ ← (c̄₀·odds, c̄₁) / sum
        walk = cbar[:, 0] * odds[rows]
        new = np.empty_like(cbar)
        new[:, 0], new[:, 1] = walk, cbar[:, 1]
        new /= (walk + cbar[:, 1])[:, None]
        for mo, row in zip(imms, new):
            mo.imm.cbar = row

    def _update_pda(self, zs: np.ndarray, Rs: np.ndarray, b0: np.ndarray, b: np.ndarray,
                    ll: np.ndarray) -> None:
        """PDA update of every track (row t of each array), batched per motion-model type."""
        groups: dict[type, list[int]] = {}
        for t, track in enumerate(self._tracks):
            groups.setdefault(type(track.motion), []).append(t)
        if len(groups) == 1:  # one motion model for all (the usual case): no row selection
            update_pda_many([t.motion for t in self._tracks], zs, Rs, b0, b, ll)
            return
        for members in groups.values():
            update_pda_many([self._tracks[t].motion for t in members], zs[members],
                            Rs[members], b0[members], b[members], ll[members])

    def _sample_set(self) -> np.ndarray:
        if self._samples is None:
            self._samples = whitened_samples(self.config.scan_samples)
        return self._samples

    def _scan_update(self) -> None:
        """Negative information of the scan for the tracks missed in this frame: their
        predictions move out of the beams that pass beyond them, and ``hidden`` is the
        posterior fraction of the rays through them that return short of them."""
        c = self.config
        for t in self._tracks:
            t.hidden = -1.0
            t.seen_empty = False
        if self._scan is None:
            return
        missed = [t for t in self._tracks if t.misses > 0 and t.confirmed]
        if not missed:
            return
        like, hidden = miss_update_many([t.motion for t in missed], self._scan, self._sample_set(),
                                     c.scan_p_detect if c.negative_information else 0.0,
                                     c.scan_margin, c.scan_half_width)
        repair_motions([t.motion for t in missed])
        for t, h, li in zip(missed, hidden, like):
            t.hidden = float(h)
            t.seen_empty = li < 1.0 - 0.5 * c.scan_p_detect

    def _delete(self, candidates: list[PersonCandidate], sensor: tuple[float, float] | None,
                occluders: np.ndarray | None = None) -> None:
        c = self.config
        self._scan_update()
        if self._scan is not None and self._tracks:
            for t in self._tracks:
                t.occluded = t.hidden >= c.scan_hidden
        elif sensor is not None and self._tracks:
            pos = np.array([t.motion.x[:2] for t in self._tracks])
            extra = ([occluders.reshape(-1, 2)] if occluders is not None else
                     [c_.z.reshape(1, 2) for c_ in candidates])
            others = np.concatenate([pos.reshape(-1, 2)] + extra)
            shadow = occluded(pos, others, sensor, c.occluder_radius)
            for t, s in zip(self._tracks, shadow):
                t.occluded = bool(s) and t.misses > 0
        else:
            for t in self._tracks:
                t.occluded = False
        keep = []
        finite = [True] * len(self._tracks)
        xs = None
        if self._tracks:  # every state and covariance finite? (one test for all)
            xs = np.array([t.motion.x for t in self._tracks])
            Ps = np.array([t.motion.P for t in self._tracks])
            finite = (np.isfinite(xs).all(axis=1) & np.isfinite(Ps).all(axis=(1, 2))).tolist()
        dup = duplicates(self._tracks, c, states=xs)
        for i, (track, ok) in enumerate(zip(self._tracks, finite)):
            reason = ("duplicate of an older track" if i in dup
                      else deletion_reason(track, c, finite=ok))
            if reason is None:
                keep.append(track)
            else:
                self.events.append(f"deleted track {track.id}: {reason}")
        self._tracks = keep

    def _initiate(self, candidates: list[PersonCandidate], legs: list[LegMeasurement],
                  beta: np.ndarray, assigned: np.ndarray, stamp: float) -> None:
        c = self.config
        if not candidates:
            return
        if c.association == "gnn":
            explained = np.zeros(len(candidates))
            taken = assigned[assigned >= 0]
            explained[taken] = 1.0
        else:
            explained = beta.sum(axis=0) if beta.size else np.zeros(len(candidates))
        for j, cand in enumerate(candidates):
            if explained[j] < c.initiation_threshold:
                self._start_track(cand, tuple(legs[i] for i in cand.legs), stamp)

    def _start_track(self, cand: PersonCandidate, cand_legs: tuple[LegMeasurement, ...],
                     stamp: float) -> None:
        """A new (tentative) track from ``cand``, unless a track is within the initiation
        distance of it."""
        c = self.config
        if self._tracks:
            d = np.array([t.motion.x[:2] for t in self._tracks]) - cand.z  # the same hypot, batched
            if (np.hypot(d[:, 0], d[:, 1]) < c.initiation_distance).any():
                return
        self._tracks.append(initiate(cand, cand_legs, stamp, self._next_id, c))
        self._next_id += 1

    # -- leg-level association ----------------------------------------------------------------
    def _step_legs(self, legs: list[LegMeasurement], dt: float, stamp: float,
                   sensor: tuple[float, float] | None) -> None:
        """Associate legs, not candidates (:mod:`tracker.leg_association`), update, delete and
        start tracks from the legs no track explains."""
        c = self.config
        T, n = len(self._tracks), len(legs)
        xy = np.array([(m.x, m.y) for m in legs], dtype=np.float64).reshape(n, 2)
        X = np.array([t.motion.x for t in self._tracks]).reshape(T, 4)
        P = np.array([t.motion.P[:2, :2] for t in self._tracks]).reshape(T, 2, 2)
        spread = leg_covariances(X[:, 2:], c.leg_spread_along, c.leg_spread_across)
        p_leg: float | np.ndarray = c.p_leg
        if self._scan is not None and T and n and c.p_leg_hidden < c.p_leg:
            # only a track with a leg in its gate has options: a bound on the gate radius
            # (χ² threshold × trace of the innovation covariance, with 1 m² for the leg noise)
            # plus half the widest pair for the two-leg midpoints
            radius = np.sqrt(self._leg_threshold * ((P[:, 0, 0] + P[:, 1, 1])  # the traces
                                                    + (spread[:, 0, 0] + spread[:, 1, 1]) + 1.0)) \
                + 0.5 * c.max_leg_separation
            d = np.hypot(X[:, None, 0] - xy[None, :, 0], X[:, None, 1] - xy[None, :, 1])
            near = (d <= radius[:, None]).any(axis=1).nonzero()[0]
            h = np.zeros(T)
            h[near] = hidden_fraction(self._scan, X[near, :2], P[near], self._sample_set(),
                                      c.scan_occluder_margin, c.scan_half_width)
            p_leg = c.p_leg - (c.p_leg - c.p_leg_hidden) * h
        opt = leg_options(xy, X[:, :2], P, spread, c.pair_sigma, p_leg, c.clutter_density,
                          self._leg_threshold, c.max_leg_separation, c.option_pruning,
                          log_prior=np.array([0.0 if t.confirmed else -c.tentative_penalty
                                              for t in self._tracks]),
                          stride_scale=c.stride_scale)
        if c.association == "gnn":
            choice = leg_gnn(opt, T, n, c.max_cluster_events)
            beta = np.zeros(opt.size)
            beta[choice[choice >= 0]] = 1.0
            beta0 = (choice < 0).astype(float)
        else:
            beta, beta0, approx = leg_jpda(opt, T, n, c.max_cluster_events)
            if approx:
                self.events.append(f"jpda: {approx} leg cluster(s) approximated by their most "
                                   "likely options")
        explained = np.zeros(n)
        if T:
            mp = np.array([m_.score if m_.cls == "mp" else 0.0 for m_ in legs] + [0.0])
            sp = np.array([m_.score if m_.cls == "sp" else 0.0 for m_ in legs] + [0.0])
            # the options per track (padded), the expected votes, the legs' explained mass
            # and each track's likeliest option, in one compiled pass
            zs, Rs, b, ll, b0, vm, vs, explained, best, _ = option_rows(
                opt.track.astype(np.int64), opt.legs.astype(np.int64), opt.z, opt.R,
                np.ascontiguousarray(beta, dtype=np.float64), np.asarray(beta0, dtype=np.float64),
                opt.loglik, mp, sp, T, n)
            self._vote_prior(vm, vs)
            self._update_pda(zs, Rs, b0, b, ll)
            repair_motions([t.motion for t in self._tracks])
            hit_all = 1.0 - b0 >= c.hit_probability
            self._group_velocity(hit_all)
            option_legs = opt.legs.tolist()
            for track, hit, k, vm_t, vs_t in zip(self._tracks, hit_all.tolist(), best.tolist(),
                                                 vm.tolist(), vs.tolist()):
                track.stamp = stamp
                track.flags = []
                used = option_legs[k] if hit and k >= 0 else ()
                track.legs = tuple(legs[i] for i in used if i >= 0)
                record_frame(track, hit, c)
                fuse_votes(track, dt, vm_t, vs_t, c)
        free = [i for i in range(n) if explained[i] < c.initiation_threshold]
        candidates = person_candidates([legs[i] for i in free], c.pairing_distance,
                                       c.pair_sigma, c.lone_sigma)
        self._delete(candidates, sensor, occluders=xy)
        for cand in candidates:
            self._start_track(cand, tuple(legs[free[i]] for i in cand.legs), stamp)

    # -- state --------------------------------------------------------------------------------
    def tracks(self) -> list[Track]:
        """Snapshots of every live track (tentative ones included; see ``Track.confirmed``)."""
        out = [t.snapshot() for t in self._tracks]
        for t in self._tracks:
            t.motion.repaired = False
        return out

    def reset(self) -> None:
        """Forget every track and the last stamp; identities keep counting (never reused)."""
        self._tracks = []
        self._stamp = None

    @property
    def stamp(self) -> float | None:
        return self._stamp
