"""Tracker configuration (DESIGN §7): one dataclass, validated in ``__post_init__``."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from tracker.errors import TrackerError

__all__ = ["TrackerConfig"]

_CHOICES = {
    "association": ("jpda", "gnn"),
    "motion_model": ("imm", "cv"),
    "on_time_reversal": ("refuse", "reset"),
    "on_invalid_measurement": ("drop", "raise"),
}


@dataclass(frozen=True)
class TrackerConfig:
    """Every parameter of :class:`tracker.MultiTargetTracker` (SI units, world frame).

    The defaults are the pipeline's (``qftrack track``, QFTR legs, leg association, the scan):
    the issue bars guard its quality. Each entry below documents one field (or a group).

    Legs → person candidates
    ------------------------
    pairing_distance
        Legs closer than this (m) are paired into a person candidate (optimal pairing).
    pair_sigma, lone_sigma
        Standard deviation (m) of the person position measured by a pair of legs (with leg
        association: the hip noise of a pair's midpoint) / by a lone leg.
    track_guided_pairing
        Candidate level: first give the legs to the predicted tracks (two slots each).
    leg_sigma_along, leg_sigma_across
        Candidate level: spread (m) of a walking person's legs along / across its heading.
    max_leg_separation
        Two legs farther apart than this (m) are not one person.

    Leg-level association (:mod:`tracker.leg_association`)
    ------------------------------------------------------
    leg_association
        Every track takes 0, 1 or 2 legs in the joint events (false: pre-paired person
        candidates). Better MOTA on every full hall run (oracle 0.831 → 0.855).
    p_leg
        Detection probability of one leg.
    option_pruning
        Options weighing less than this times the miss weight are dropped.
    leg_gate_probability
        χ² gate of a leg.
    tentative_penalty
        Log-weight taken off every option of a tentative track.
    leg_spread_along, leg_spread_across
        Spread (m) of a leg around its person's centre along / across a walker's heading
        (the simulator's legs: ±0.1 m across, half a step ≈ ±0.33 m along).
    stride_scale
        Covariance of the vector between the two legs over the leg spread (4: legs at c ± s/2).

    Motion
    ------
    motion_model
        ``imm`` (constant velocity + near-constant position) or ``cv``.
    accel_sigma
        White-noise acceleration (m/s²) of the CV model (``Q_discrete_white_noise``); 2.0 since
        the votes enter the IMM (hall oracle, vote accuracy 0.75: 1.5 / 1.75 / 2.25 / 2.5 gave
        MOTA 0.898 / 0.895 / 0.899 / 0.894 against 0.903 at 2.0); it also follows walkers
        through the frames in which the rules miss both legs.
    static_sigma
        Position random walk (m/√s) of the static model.
    mode_switch_rate
        IMM mode switches per second.
    initial_speed_sigma
        Velocity standard deviation (m/s) of a new track.
    group_radius, group_velocity_blend
        Leg level: a missed track's velocity moves ``group_velocity_blend`` of the way to the
        mean velocity of the confirmed tracks detected within ``group_radius`` (m) of it (a
        person hidden in a group walks with it; covariances unchanged; radius 0: off; hall
        oracle seeds 1–5: MOTA 0.881 → 0.890).

    Association
    -----------
    association
        ``jpda`` or ``gnn``.
    gate_probability
        Candidate level: P_G, the χ² gate is its quantile with 2 degrees of freedom.
    p_detect
        Candidate level: P_D.
    clutter_density
        False legs (candidates) per m². 0.002 for the QFTR rules, which rarely call a static
        object a leg (leg precision ≈ 0.99), not the generic 0.01 (hall, 60 s, seeds 1–6:
        MOTA 0.686 → 0.704 with accel_sigma 2 and max_misses 3; with leg association, hall
        seeds 1–3, 0.0005 / 0.005 move the mean MOTA 0.756 by ≤ 0.005).
    max_cluster_events
        Joint events (states of a cluster's dynamic programme) enumerated exactly, beyond which
        the marginals are approximated (belief propagation; leg level: each track's likeliest
        options).

    Management
    ----------
    confirm_hits, confirm_window
        M of N: ``confirm_hits`` hits in the last ``confirm_window`` frames confirm a track.
    max_misses
        Consecutive misses that delete a confirmed track: 3 (with the track-aided legs a
        followed person is rarely missed 3 times, and a lost track coasts less; hall seeds
        1–3, 4 / 5 move the mean MOTA by ≤ 0.005).
    max_misses_occluded
        The same for an occluded track (a little over a second at 10 Hz: a hidden walker's
        prediction is rarely within half a metre of it much longer; 15 cost MOTA on hall).
    max_misses_seen_empty
        The same for a track whose miss is unlikely (most of it seen empty by the scan).
    tentative_max_misses
        Misses that delete a tentative track.
    max_position_sigma
        A track whose position standard deviation (m) grows past this is deleted.
    hit_probability
        A JPDA frame counts as a hit when 1 − β₀ reaches this.
    initiation_threshold
        A leg (candidate) starts a track when the association probabilities of the tracks to
        it sum below this.
    duplicate_distance
        A confirmed track this close (m) to an older one moving with it dies.
    initiation_distance
        No track starts this close (m) to an existing one, and a tentative track this close to
        an older one dies (a lone leg is within half a stride of its person).
    occluder_radius
        Half-width (m) of the shadow a person casts (occlusion reasoning without a scan).

    Scan-based occlusion reasoning (:mod:`tracker.visibility`; when ``step`` gets ``scan=``)
    ------------------------------------------------------------------------------------
    negative_information
        A missed track's prediction takes the miss likelihood ℓ = 1 − ``scan_p_detect`` × (the
        fraction of the rays across it that pass beyond it): it moves into the shadows that can
        hide it.
    scan_p_detect
        Detection probability of a person the beams reach.
    scan_margin
        A ray passes beyond / stops short of a track when it returns this much (m) farther /
        nearer.
    scan_half_width
        Half-width (m) of the rays across a track.
    scan_hidden
        A missed track is occluded when at least this fraction of the rays through its
        posterior stop short of it.
    scan_samples
        Fixed whitened samples per mode of the negative-information update.
    p_leg_hidden
        Leg level: the leg detection probability falls from ``p_leg`` towards this with the
        fraction of a track's prediction hidden behind nearer returns.
    scan_occluder_margin
        Returns this much (m) nearer than a track hide it (wider than a stride, so that its own
        front leg does not).

    Moving / static
    ---------------
    static_speed
        CV-only model: the speed (m/s) at which the motion evidence is even.
    vote_weight
        Log-odds per unit of leg class vote.
    vote_memory
        Time constant (s) of the vote log-odds.
    vote_clip
        Bound of the vote log-odds.
    imm_weight
        Weight of the IMM mode log-odds.
    mode_vote_accuracy
        The votes also enter the IMM: with accuracy a, P(mp | walking) = P(sp | static) = a,
        each expected vote multiplies the predicted walking/static odds by (a / (1 − a))^±1
        (0.5: off; 0.9: hall oracle seeds 1–3 MOTA 0.888 → 0.904, pipeline seeds 7–8
        0.766 → 0.789).

    Bad input
    ---------
    on_time_reversal
        ``refuse`` (raise, tracks untouched) or ``reset`` (drop all tracks, ids keep counting).
    on_invalid_measurement
        ``drop`` (flag and skip) or ``raise``.
    """

    pairing_distance: float = 0.7
    pair_sigma: float = 0.1
    lone_sigma: float = 0.25
    track_guided_pairing: bool = True
    leg_sigma_along: float = 0.25
    leg_sigma_across: float = 0.25
    max_leg_separation: float = 0.9
    leg_association: bool = True
    p_leg: float = 0.8
    option_pruning: float = 1.0
    leg_gate_probability: float = 0.999
    tentative_penalty: float = 0.0
    leg_spread_along: float = 0.3
    leg_spread_across: float = 0.15
    stride_scale: float = 4.0
    motion_model: str = "imm"
    accel_sigma: float = 2.0
    static_sigma: float = 0.05
    mode_switch_rate: float = 0.1
    initial_speed_sigma: float = 1.0
    group_radius: float = 0.8
    group_velocity_blend: float = 0.7
    association: str = "jpda"
    gate_probability: float = 0.999
    p_detect: float = 0.9
    clutter_density: float = 0.002
    max_cluster_events: int = 20000
    confirm_hits: int = 3
    confirm_window: int = 5
    max_misses: int = 3
    max_misses_occluded: int = 11
    max_misses_seen_empty: int = 5
    tentative_max_misses: int = 2
    max_position_sigma: float = 1.5
    hit_probability: float = 0.5
    initiation_threshold: float = 0.5
    duplicate_distance: float = 0.3
    initiation_distance: float = 0.45
    occluder_radius: float = 0.3
    negative_information: bool = True
    scan_p_detect: float = 0.9
    scan_margin: float = 0.25
    scan_half_width: float = 0.15
    scan_hidden: float = 0.5
    scan_samples: int = 64
    p_leg_hidden: float = 0.1
    scan_occluder_margin: float = 0.5
    static_speed: float = 0.25
    vote_weight: float = 1.0
    vote_memory: float = 0.5
    vote_clip: float = 4.0
    imm_weight: float = 1.0
    mode_vote_accuracy: float = 0.9
    on_time_reversal: str = "refuse"
    on_invalid_measurement: str = "drop"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("track_guided_pairing", "leg_association", "negative_information"):
                if not isinstance(value, bool):
                    raise TrackerError(f"tracker config: field {f.name!r}: {value!r} is not a bool")
                continue
            if f.name in _CHOICES:
                if value not in _CHOICES[f.name]:
                    raise TrackerError(f"tracker config: field {f.name!r}: {value!r} is not one "
                                       f"of {', '.join(_CHOICES[f.name])}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise TrackerError(f"tracker config: field {f.name!r}: {value!r} is not a "
                                   "finite number")
        positive = ("pairing_distance", "pair_sigma", "lone_sigma", "accel_sigma", "static_sigma",
                    "initial_speed_sigma", "clutter_density", "max_position_sigma",
                    "vote_memory", "duplicate_distance", "occluder_radius", "static_speed",
                    "leg_sigma_along", "leg_sigma_across", "max_leg_separation",
                    "initiation_distance", "leg_spread_along", "leg_spread_across",
                    "stride_scale", "scan_margin", "scan_half_width",
                    "scan_occluder_margin")
        for name in positive:
            if getattr(self, name) <= 0:
                raise TrackerError(f"tracker config: field {name!r}: must be > 0, "
                                   f"got {getattr(self, name)!r}")
        if not 0.5 <= self.mode_vote_accuracy < 1:
            raise TrackerError("tracker config: field 'mode_vote_accuracy': must be in "
                               f"[0.5, 1), got {self.mode_vote_accuracy!r}")
        for name in ("scan_p_detect", "scan_hidden", "p_leg_hidden", "group_velocity_blend"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise TrackerError(f"tracker config: field {name!r}: must be in [0, 1], got {v!r}")
        for name in ("gate_probability", "p_detect", "hit_probability", "p_leg",
                     "leg_gate_probability"):
            v = getattr(self, name)  # p_leg = 1 would make a lone leg impossible: (0, 1) too
            if not 0 < v < 1 and not (name in ("p_detect", "hit_probability") and v == 1):
                raise TrackerError(f"tracker config: field {name!r}: must be in (0, 1), got {v!r}")
        for name in ("confirm_hits", "confirm_window", "max_misses", "max_misses_occluded",
                     "max_misses_seen_empty", "tentative_max_misses", "max_cluster_events", "scan_samples"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise TrackerError(f"tracker config: field {name!r}: must be an integer >= 1, "
                                   f"got {v!r}")
        if self.scan_samples < 8:
            raise TrackerError("tracker config: field 'scan_samples': must be >= 8 (whitened "
                               f"4-d samples), got {self.scan_samples!r}")
        if self.confirm_hits > self.confirm_window:
            raise TrackerError("tracker config: field 'confirm_hits': more hits "
                               f"({self.confirm_hits}) than frames in the window "
                               f"({self.confirm_window})")
        for name in ("mode_switch_rate", "vote_weight", "vote_clip", "imm_weight",
                     "initiation_threshold", "option_pruning", "tentative_penalty",
                     "group_radius"):
            if getattr(self, name) < 0:
                raise TrackerError(f"tracker config: field {name!r}: must be >= 0")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
