"""Track management: initiation, M-of-N confirmation, moving/static state, deletion (DESIGN §7).

A track starts *tentative* from a candidate no existing track explains, is *confirmed*
after ``confirm_hits`` hits in the last ``confirm_window`` frames, *coasts* (predicts
without update) when missed, and is deleted after ``max_misses`` consecutive misses
(``max_misses_occluded`` while a closer person or candidate shadows it from the sensor),
when its position standard deviation exceeds ``max_position_sigma``, or when its state
stops being finite. Identities come from a counter and are never reused.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from tracker.config import TrackerConfig
from tracker.motion import CVMotion, IMMMotion, make_motion
from tracker.types import LegMeasurement, PersonCandidate, Track

__all__ = ["TrackState", "initiate", "record_frame", "fuse_votes", "moving_probability",
           "deletion_reason", "occluded", "duplicates"]


@dataclass(eq=False)
class TrackState:
    """The mutable state the tracker keeps for one track (snapshot with :meth:`snapshot`)."""

    id: int
    motion: CVMotion | IMMMotion
    stamp: float
    history: deque = field(default_factory=deque)  # hit (True) / miss of the last N frames
    hits: int = 1
    misses: int = 0
    age: int = 1
    confirmed: bool = False
    vote_logodds: float = 0.0
    p_moving: float = 0.5
    legs: tuple[LegMeasurement, ...] = ()
    flags: list[str] = field(default_factory=list)
    occluded: bool = False
    hidden: float = -1.0  # scan: posterior fraction of rays blocked short of it (-1: unknown)
    seen_empty: bool = False  # scan: most of it in plain view, nobody there

    def snapshot(self) -> Track:
        x, P = self.motion.x, self.motion.P
        flags = list(self.flags)
        if self.motion.repaired:
            flags.append("covariance_repaired")
        if self.occluded:
            flags.append("occluded")
        status = "tentative" if not self.confirmed else ("coasting" if self.misses else "confirmed")
        px, py, vx, vy = x.tolist()  # (the floats of float(x[i]))
        return Track(id=self.id, stamp=self.stamp, x=px, y=py, vx=vx, vy=vy,
                         covariance=P.copy(), moving=self.p_moving >= 0.5,
                         p_moving=float(self.p_moving), confirmed=self.confirmed, status=status,
                         legs=self.legs, mode_probability=self.motion.p_cv, hits=self.hits,
                         misses=self.misses, age=self.age, flags=tuple(flags))


def initiate(candidate: PersonCandidate, legs: tuple[LegMeasurement, ...], stamp: float,
             track_id: int, config: TrackerConfig) -> TrackState:
    """A new tentative track at a candidate (velocity 0 ± ``initial_speed_sigma``)."""
    motion = make_motion(candidate.z, candidate.R, motion_model=config.motion_model,
                         accel_sigma=config.accel_sigma, static_sigma=config.static_sigma,
                         mode_switch_rate=config.mode_switch_rate,
                         initial_speed_sigma=config.initial_speed_sigma)
    track = TrackState(id=track_id, motion=motion, stamp=stamp,
                       history=deque([True], maxlen=config.confirm_window), legs=legs)
    track.confirmed = config.confirm_hits <= 1
    fuse_votes(track, 0.0, candidate.votes_moving, candidate.votes_static, config)
    return track


def record_frame(track: TrackState, hit: bool, config: TrackerConfig) -> None:
    """Count a hit or a miss and confirm after M hits in the last N frames."""
    track.age += 1
    track.history.append(hit)
    if hit:
        track.hits += 1
        track.misses = 0
    else:
        track.misses += 1
    if not track.confirmed and sum(track.history) >= config.confirm_hits:
        track.confirmed = True


def fuse_votes(track: TrackState, dt: float, votes_moving: float, votes_static: float,
               config: TrackerConfig) -> None:
    """Fuse the class votes of this frame's legs into the track's moving/static log-odds.

    ``L ← clip(exp(−dt/τ)·L + w·(votes_mp − votes_sp), ±L_max)`` — old votes fade with
    time constant τ = ``vote_memory`` — and ``p_moving = σ(w_imm·logit(μ_CV) + L)`` with
    μ_CV the IMM constant-velocity mode probability (with the CV-only model, a logistic
    of the speed around ``static_speed``).
    """
    decay = math.exp(-dt / config.vote_memory) if dt > 0 else 1.0
    L = decay * track.vote_logodds + config.vote_weight * (votes_moving - votes_static)
    track.vote_logodds = float(min(max(L, -config.vote_clip), config.vote_clip))
    track.p_moving = moving_probability(track, config)


def moving_probability(track: TrackState, config: TrackerConfig) -> float:
    p_cv = track.motion.p_cv
    if math.isnan(p_cv):
        speed = float(np.hypot(*track.motion.x[2:]))
        motion_logodds = (speed - config.static_speed) / (0.4 * config.static_speed)
    else:
        p = min(max(p_cv, 1e-6), 1 - 1e-6)
        motion_logodds = math.log(p / (1 - p))
    a = config.imm_weight * motion_logodds + track.vote_logodds
    return 1.0 / (1.0 + math.exp(-max(min(a, 50.0), -50.0)))


def deletion_reason(track: TrackState, config: TrackerConfig,
                    finite: bool | None = None) -> str | None:
    """Why the track must go now, or None (``finite``: whether its state and covariance are
    finite, when the caller tested that already, for many tracks at once)."""
    P = track.motion.P
    if finite is None:
        finite = bool(np.isfinite(track.motion.x).all() and np.isfinite(P).all())
    if not finite:
        return "state not finite"
    if not track.confirmed:
        if track.misses >= config.tentative_max_misses:
            return "tentative track missed"
        if track.age >= config.confirm_window:
            return f"fewer than {config.confirm_hits} hits in {config.confirm_window} frames"
    limit = config.max_misses_occluded if track.occluded else config.max_misses
    if track.seen_empty:
        limit = min(limit, config.max_misses_seen_empty)
    if track.misses >= limit:
        return f"{track.misses} misses" + (" (occluded)" if track.occluded else "")
    (a, b01), (b10, d) = P[:2, :2].tolist()
    b = 0.5 * (b01 + b10)
    top = 0.5 * (a + d) + math.sqrt(0.25 * (a - d) ** 2 + b * b)  # largest eigenvalue (2×2)
    sigma = math.sqrt(max(top, 0.0))
    if sigma > config.max_position_sigma:
        return f"position sigma {sigma:.2f} m"
    return None


def occluded(positions: np.ndarray, others: np.ndarray, sensor: tuple[float, float],
             occluder_radius: float) -> np.ndarray:
    """For each position (n, 2), whether one of ``others`` (k, 2) is closer to the sensor and
    covers its bearing within the angular half-width ``atan(radius / range)`` of both."""
    if len(positions) == 0 or len(others) == 0:
        return np.zeros(len(positions), bool)
    s = np.asarray(sensor, dtype=np.float64)
    a, b = positions - s, others - s
    ra, rb = np.hypot(a[:, 0], a[:, 1]), np.hypot(b[:, 0], b[:, 1])
    ba, bb = np.arctan2(a[:, 1], a[:, 0]), np.arctan2(b[:, 1], b[:, 0])
    dbear = np.abs(np.angle(np.exp(1j * (ba[:, None] - bb[None, :]))))
    width = np.arctan2(occluder_radius, np.maximum(rb, 1e-6))[None, :] \
        + np.arctan2(0.5 * occluder_radius, np.maximum(ra, 1e-6))[:, None]
    closer = rb[None, :] < ra[:, None] - 0.2
    return np.any(closer & (dbear < width), axis=1)


def duplicates(tracks: list[TrackState], config: TrackerConfig,
               states: np.ndarray | None = None) -> set[int]:
    """Indices of tracks that duplicate an older one: still tentative and closer than
    ``initiation_distance``, or confirmed, closer than ``duplicate_distance`` and moving
    with it (velocity difference below 0.5 m/s). ``states`` (n, 4): the tracks' states,
    when the caller stacked them already."""
    out: set[int] = set()
    n = len(tracks)
    if n < 2:
        return out
    X = np.array([t.motion.x for t in tracks]) if states is None else states
    d = np.hypot(X[:, None, 0] - X[None, :, 0], X[:, None, 1] - X[None, :, 1])
    dv = np.hypot(X[:, None, 2] - X[None, :, 2], X[:, None, 3] - X[None, :, 3])
    tentative = np.array([not t.confirmed for t in tracks])
    close = (tentative[None, :] & (d < config.initiation_distance)) | \
        ((d < config.duplicate_distance) & (dv < 0.5))  # close[i, j]: j would duplicate i
    if not close.any():
        return out
    order = sorted(range(n), key=lambda i: tracks[i].id)
    rows = close.any(axis=1).tolist()
    for a_pos, i in enumerate(order):
        if not rows[i] or i in out:
            continue
        row = close[i].tolist()
        for j in order[a_pos + 1:]:  # j younger than i
            if row[j] and j not in out:
                out.add(j)
    return out
