"""The multi-target person tracker (DESIGN §7).

:meth:`MultiTargetTracker.step` reads like Stone Soup's ``MultiTargetTracker.__next__``:
predict → gate and associate → update or coast → delete → initiate. The associator
(:mod:`tracker.associators`: legs or person candidates, JPDA or GNN) is chosen once, when the
tracker is made; by default every track takes 0, 1 or 2 legs of the frame in a joint event.
Given the frame's scan (``step(..., scan=ScanView)``, :mod:`tracker.visibility`), missed
tracks take the scan's negative information and its occlusions.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from tracker.associators import Association, make_associator
from tracker.config import TrackerConfig
from tracker.errors import TrackerError
from tracker.management import (TrackState, deletion_reason, duplicates, fuse_votes, initiate,
                                occluded, record_frame)
from tracker.motion import IMMMotion, repair_motions
from tracker.motion_batch import blend_velocity_many, miss_update_many, predict_many, update_pda_many
from tracker.types import LEG_CLASSES, LegMeasurement, PersonCandidate, Track
from tracker.visibility import ScanView, whitened_samples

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
        self._associate = make_associator(self.config)  # legs or candidates, JPDA or GNN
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
        (:func:`tracker.motion_batch.miss_update_many`).
        """
        self.events = []
        legs, dt = self._check(measurements, stamp)          # validate at the boundary
        sensor = self._take_scan(scan, sensor, stamp)
        motions = [t.motion for t in self._tracks]
        predict_many(motions, dt)                            # predict to this stamp
        repair_motions(motions)                              # (one batched SPD test)
        a = self._associate(self._tracks, legs, self._scan, self._sample_set)  # gate, associate
        self.events += a.events
        self._update(a, legs, dt, stamp)                     # update, or coast
        self._delete(a.occluders, sensor)                    # misses, covariance, duplicates
        for cand in a.newborn:                               # legs no track explains
            self._start_track(cand, legs, stamp)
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
        for i, m in enumerate(measurements):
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

    def _take_scan(self, scan: ScanView | None, sensor: tuple[float, float] | None,
                   stamp: float) -> tuple[float, float] | None:
        """Keep the frame's scan; the sensor position (the scan's origin when not given)."""
        if scan is not None and not isinstance(scan, ScanView):
            raise TrackerError(f"tracker: stamp {stamp}: field 'scan': "
                               f"{type(scan).__name__} is not a ScanView")
        self._scan = scan
        if scan is not None and sensor is None:
            sensor = (float(scan.origin[0]), float(scan.origin[1]))
        return sensor

    def _update(self, a: Association, legs: list[LegMeasurement], dt: float, stamp: float) -> None:
        """The PDA update of every track with its pseudo-measurements (GNN: probability 1 for
        the one chosen; none: it coasts), the class votes inside the IMM first; then count
        hits and misses and fuse the votes into the moving/static state."""
        c = self.config
        if not self._tracks:
            return
        self._vote_prior(a.votes_moving, a.votes_static)
        update_pda_many([t.motion for t in self._tracks], a.zs, a.Rs, a.b0, a.b, a.ll)  # one model
        repair_motions([t.motion for t in self._tracks])
        hit = 1.0 - a.b0 >= c.hit_probability
        if a.walk_with_group:
            self._group_velocity(hit)
        for track, h, used, vm, vs in zip(self._tracks, hit.tolist(), a.used,
                                          a.votes_moving.tolist(), a.votes_static.tolist()):
            track.stamp = stamp
            track.flags = []
            track.legs = tuple(legs[i] for i in used) if h else ()
            record_frame(track, h, c)
            fuse_votes(track, dt, vm, vs, c)

    def _group_velocity(self, hit: np.ndarray) -> None:
        """A missed track walks with its group: its velocity moves ``group_velocity_blend``
        of the way to the mean velocity of the confirmed tracks detected in this frame
        within ``group_radius`` (m) of it (:func:`tracker.motion_batch.blend_velocity_many`;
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

    def _delete(self, occluders: np.ndarray, sensor: tuple[float, float] | None) -> None:
        """Delete the tracks missed too often (more often when occluded: by the scan, or
        without it by a closer track or ``occluders`` (k, 2) in front of them), too
        uncertain, not finite, or duplicating an older one."""
        c = self.config
        self._scan_update()
        if self._scan is not None and self._tracks:
            for t in self._tracks:
                t.occluded = t.hidden >= c.scan_hidden
        elif sensor is not None and self._tracks:
            pos = np.array([t.motion.x[:2] for t in self._tracks])
            others = np.concatenate([pos.reshape(-1, 2), occluders.reshape(-1, 2)])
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

    def _start_track(self, cand: PersonCandidate, legs: list[LegMeasurement], stamp: float) -> None:
        """A new (tentative) track from ``cand`` (its ``legs`` index ``legs``), unless a track
        is within the initiation distance of it."""
        c = self.config
        if self._tracks:
            d = np.array([t.motion.x[:2] for t in self._tracks]) - cand.z  # the same hypot, batched
            if (np.hypot(d[:, 0], d[:, 1]) < c.initiation_distance).any():
                return
        self._tracks.append(initiate(cand, tuple(legs[i] for i in cand.legs), stamp, self._next_id, c))
        self._next_id += 1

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
