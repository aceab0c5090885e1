"""Records exchanged with the tracker: leg measurements in, person candidates, track snapshots out.

All positions are in the world frame (metres); the state vector of a track is
``(x, y, vx, vy)`` and its covariance is 4×4 in that order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["LegMeasurement", "PersonCandidate", "Track", "LEG_CLASSES"]

LEG_CLASSES = ("mp", "sp", None)


@dataclass(frozen=True)
class LegMeasurement:
    """One detected leg in the world frame.

    Parameters
    ----------
    x, y : float
        Leg centre (m, world frame).
    cls : {'mp', 'sp', None}
        The detector's class: leg of a moving person, leg of a static person, or unknown.
    score : float
        Confidence of the class in [0, 1] (the QFTR degree of fulfilment; 1 for the oracle).
    segment : object, optional
        Whatever the detector wants carried along (e.g. its ``Segment``); never read here.
    """

    x: float
    y: float
    cls: str | None = None
    score: float = 1.0
    segment: Any = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, eq=False)
class PersonCandidate:
    """A person hypothesis made of one or two legs (DESIGN §7).

    ``z`` is the measured position (2,), ``R`` its 2×2 covariance; ``legs`` are indices into
    the measurement list of the frame; ``votes_moving`` / ``votes_static`` are the summed
    scores of the legs classified ``mp`` / ``sp``.
    """

    z: np.ndarray
    R: np.ndarray
    legs: tuple[int, ...]
    votes_moving: float = 0.0
    votes_static: float = 0.0

    @property
    def kind(self) -> str:
        return "pair" if len(self.legs) == 2 else "lone"


@dataclass(frozen=True, eq=False)
class Track:
    """The state of one person track after a :meth:`MultiTargetTracker.step`.

    Attributes
    ----------
    id : int
        Identity, never reused by the same tracker.
    stamp : float
        Time of this estimate (s).
    x, y, vx, vy : float
        Position (m) and velocity (m/s), world frame.
    covariance : ndarray (4, 4)
        Covariance of ``(x, y, vx, vy)``.
    moving : bool
        Moving (True) or static person; ``p_moving`` is its probability (IMM mode
        probability fused with the QFTR class votes).
    confirmed : bool
        True once the track had M hits in N frames.
    status : str
        ``'tentative'``, ``'confirmed'`` or ``'coasting'`` (confirmed, missed this frame).
    legs : tuple of LegMeasurement
        The legs of the candidate used to update the track this frame (the most probable
        one under JPDA), empty when coasting.
    mode_probability : float
        Probability of the constant-velocity mode (IMM); NaN with the CV-only model.
    hits, misses, age : int
        Frames with a detection, consecutive misses, frames since initiation.
    flags : tuple of str
        Events of this frame, e.g. ``'covariance_repaired'``, ``'occluded'``.
    """

    id: int
    stamp: float
    x: float
    y: float
    vx: float
    vy: float
    covariance: np.ndarray
    moving: bool
    p_moving: float
    confirmed: bool
    status: str
    legs: tuple[LegMeasurement, ...] = ()
    mode_probability: float = float("nan")
    hits: int = 0
    misses: int = 0
    age: int = 0
    flags: tuple[str, ...] = ()

    @property
    def position(self) -> tuple[float, float]:
        return (self.x, self.y)

    @property
    def speed(self) -> float:
        return float(np.hypot(self.vx, self.vy))
