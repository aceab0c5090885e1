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

    Legs → person candidates
        ``pairing_distance``: legs closer than this are paired (optimal pairing);
        ``track_guided_pairing``: first give legs to predicted tracks (two slots each,
        legs spread ``leg_sigma_along`` along a walking person's heading and
        ``leg_sigma_across`` across it, pairs at most ``max_leg_separation`` apart);
        ``pair_sigma`` / ``lone_sigma``: standard deviation (m) of the person position
        measured by a pair of legs / by a lone leg.
    Leg-level association (:mod:`tracker.leg_association`; on by default)
        ``leg_association``: every track takes 0, 1 or 2 legs in the joint events (no
        pre-pairing; False: pre-paired person candidates, the pairing options above);
        ``p_leg``: detection probability of one leg; ``leg_spread_along`` /
        ``leg_spread_across`` (m): spread of a leg around its person's centre along /
        across a walker's heading (the legs of the simulator: ±0.1 m across, half a step
        ≈ ±0.33 m along); ``stride_scale``: covariance of the vector between the two legs
        over the leg spread (4: legs at c ± s/2); ``leg_gate_probability``: χ² gate of a
        leg; ``option_pruning``: options weighing less than this times the miss weight are
        dropped; ``tentative_penalty``: log-weight taken off every option of a tentative
        track. ``pair_sigma`` is the hip noise of a pair's midpoint,
        ``max_leg_separation`` the farthest two legs of one person; ``max_cluster_events``
        bounds the states of a cluster's dynamic programme (2 to the number of open legs).
    Motion
        ``motion_model``: ``'imm'`` (constant velocity + near-constant position) or
        ``'cv'``; ``accel_sigma``: white-noise acceleration (m/s²) of the CV model
        (``Q_discrete_white_noise``; 2.0 since the votes enter the IMM: with vote accuracy
        0.75, 1.5 / 1.75 / 2.25 / 2.5 gave hall MOTA 0.898 / 0.895 / 0.899 / 0.894 against
        0.903 at 2.0; without the votes 2.0 gives 0.889); ``static_sigma``: position random walk (m/√s) of
        the static model; ``mode_switch_rate``: IMM mode switches per second;
        ``initial_speed_sigma``: velocity standard deviation (m/s) of a new track.
        ``group_radius`` (m) / ``group_velocity_blend``: with leg association, a missed
        track's velocity moves ``group_velocity_blend`` of the way to the mean velocity of
        the confirmed tracks detected within ``group_radius`` of it (a person hidden in a
        group walks with it; covariances unchanged; radius 0: off; hall, oracle legs, seeds
        1–5: MOTA 0.881 → 0.890).
    Association
        ``association``: ``'jpda'`` or ``'gnn'``; ``gate_probability``: P_G, the χ² gate
        is its quantile with 2 degrees of freedom; ``p_detect``: P_D;
        ``clutter_density``: false candidates (legs) per m²; ``max_cluster_events``: joint events
        enumerated exactly inside a cluster, beyond which loopy belief propagation
        approximates the marginals.
    Management
        ``confirm_hits`` of ``confirm_window`` frames confirm a track (M of N);
        ``max_misses`` consecutive misses delete a confirmed track,
        ``max_misses_occluded`` when it is occluded by a closer track (needs the sensor
        position; default 11 frames, a little over a second at 10 Hz: a hidden walker's
        constant-velocity prediction is rarely within half a metre of it much longer, and
        15 cost MOTA on hall), ``tentative_max_misses`` a tentative one; ``max_position_sigma``
        (m): deleted when the position standard deviation grows past it;
        ``hit_probability``: a JPDA frame counts as a hit when 1 − β₀ reaches it;
        ``initiation_threshold``: a candidate starts a track when the association
        probabilities of existing tracks to it sum below this;
        ``initiation_distance``: no track starts this close to an existing one, and a
        tentative track this close to an older one dies (a lone leg is within half a
        stride of its person); ``duplicate_distance``: a confirmed track this close to an
        older one moving with it dies;
        ``occluder_radius`` (m): half-width of the shadow a person or candidate casts
        (occlusion-aware coasting; used when no scan is given).
    Scan-based occlusion reasoning (:mod:`tracker.visibility`; only when ``step`` gets
    ``scan=``)
        A missed track is *occluded* when at least ``scan_hidden`` of the rays through its
        posterior return more than ``scan_margin`` (m) short of it, and it then coasts up to
        ``max_misses_occluded`` frames; with ``negative_information`` its prediction takes
        the miss likelihood ℓ = 1 − ``scan_p_detect`` × (fraction of the rays across ±
        ``scan_half_width`` (m) that pass more than ``scan_margin`` beyond it), over
        ``scan_samples`` fixed whitened samples per mode (it moves into the shadows that can
        hide it); a missed track whose miss is unlikely (most of it seen empty) is deleted
        after ``max_misses_seen_empty`` misses. With leg association a track's leg detection
        probability falls from ``p_leg`` towards ``p_leg_hidden`` with the fraction of its
        prediction hidden behind returns more than ``scan_occluder_margin`` (m) closer (a
        margin wider than a stride, so that its own front leg does not hide it).
    Moving / static
        ``vote_weight``: log-odds per unit of leg class vote; ``vote_memory``: time
        constant (s) of the vote log-odds; ``vote_clip``: bound of the vote log-odds;
        ``imm_weight``: weight of the IMM mode log-odds; ``static_speed`` (m/s): with the
        CV-only model, the speed at which the motion evidence is even.
        ``mode_vote_accuracy``: the votes also enter the IMM itself (the mode probability
        "fused with the QFTR votes over time"): with accuracy a, P(mp | walking) = P(sp |
        static) = a, each expected vote multiplies the predicted walking/static odds c̄ by
        (a / (1 − a))^±1 before the update, so a walker voted ``mp`` keeps little static
        weight and its prediction and gate are the constant-velocity ones (0.5: off; 0.9,
        with ``accel_sigma`` 2.0: hall oracle seeds 1–3 MOTA 0.888 → 0.904, seeds 4–5
        0.894 → 0.909; pipeline, QFTR votes ≈ 95 % right, seeds 7–8 0.766 → 0.789).
    Bad input
        ``on_time_reversal``: ``'refuse'`` (raise, tracks untouched) or ``'reset'``
        (drop all tracks, ids keep counting); ``on_invalid_measurement``: ``'drop'``
        (flag and skip) or ``'raise'``.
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
    clutter_density: float = 0.01
    max_cluster_events: int = 20000
    confirm_hits: int = 3
    confirm_window: int = 5
    max_misses: int = 5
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
