"""The recorded-run data model (DESIGN §2).

A run is a time-ordered stream of :class:`Frame` objects. A frame holds a timestamp,
one or more :class:`LaserScan` objects (each with its mounting pose in the robot frame),
the wheel-odometry pose when recorded, and optional :class:`FrameTruth`.

Conventions (ROS): metres, radians, x forward, y left, angles counter-clockwise; beam i
of a scan is at ``angle_min + i * angle_increment``; NaN, inf, values ``<= 0`` and values
outside ``[range_min, range_max]`` mean "no return". Ranges are stored as given; the
validity mask is computed, never written back.

Poses are plain ``(x, y, theta)`` tuples here (recordings sits at the bottom of the
import graph); ``odometry.se2`` holds the SE(2) algebra.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator, Protocol

import numpy as np

__all__ = [
    "CLASS_CODES",
    "CLASS_NAMES",
    "NO_RETURN",
    "Pose",
    "LaserScan",
    "PersonTruth",
    "LegTruth",
    "FrameTruth",
    "Frame",
    "MergedScan",
    "LaserInfo",
    "RunInfo",
    "Run",
    "merge_scans",
    "transform_points",
    "compose_poses",
    "invert_pose",
]

Pose = tuple[float, float, float]

# Per-beam truth codes (FrameTruth.beam_class) and segment classes.
NO_RETURN = -1
CLASS_CODES = {"so": 0, "mp": 1, "sp": 2}
CLASS_NAMES = {v: k for k, v in CLASS_CODES.items()}


def transform_points(pose: Pose, xy: np.ndarray) -> np.ndarray:
    """Map points (N×2) from a frame located at ``pose`` into its parent frame."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    out = np.empty_like(xy, dtype=np.float64)
    out[:, 0] = x + c * xy[:, 0] - s * xy[:, 1]
    out[:, 1] = y + s * xy[:, 0] + c * xy[:, 1]
    return out


def compose_poses(a: Pose, b: Pose) -> Pose:
    """``a ∘ b``: the pose ``b``, given in the frame located at ``a``, in ``a``'s parent frame
    (heading wrapped to (−π, π])."""
    c, s = math.cos(a[2]), math.sin(a[2])
    th = a[2] + b[2]
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.atan2(math.sin(th), math.cos(th)))


def invert_pose(a: Pose) -> Pose:
    """``a⁻¹``, so that ``compose_poses(a, invert_pose(a))`` is the identity."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2])


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One laser scan, as a ``sensor_msgs/LaserScan`` holds it, plus its mounting pose."""

    stamp: float
    ranges: np.ndarray  # (n,) float64, metres
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    mount: Pose = (0.0, 0.0, 0.0)  # laser pose in the robot frame
    frame_id: str = "laser"
    topic: str = "/scan"

    @property
    def beams(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def fov(self) -> float:
        """Field of view covered by the beams (rad): ``n * |increment|``, at most 2π."""
        return min(2 * math.pi, abs(self.angle_increment) * self.beams)

    def angles(self) -> np.ndarray:
        """Beam angles in the laser frame (rad)."""
        return self.angle_min + self.angle_increment * np.arange(self.beams, dtype=np.float64)

    def valid(self) -> np.ndarray:
        """Mask of beams with a return (finite, > 0, inside [range_min, range_max])."""
        r = self.ranges
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r > 0) & (r >= self.range_min) & (r <= self.range_max)

    def points_laser(self) -> np.ndarray:
        """(n, 2) end points in the laser frame; NaN where there is no return."""
        a = self.angles()
        r = np.where(self.valid(), self.ranges, np.nan)
        return np.column_stack((r * np.cos(a), r * np.sin(a)))

    def points_robot(self) -> np.ndarray:
        """(n, 2) end points in the robot frame; NaN where there is no return."""
        return transform_points(self.mount, self.points_laser())


@dataclass(frozen=True)
class PersonTruth:
    """A person present in a frame: id, position (in ``FrameTruth.frame``), moving or static."""

    id: int
    x: float
    y: float
    moving: bool | None = None  # None when unknown (e.g. unlabelled real data)


@dataclass(frozen=True)
class LegTruth:
    """A leg centre (in ``FrameTruth.frame``), the person it belongs to, and its state."""

    id: int
    person_id: int
    x: float
    y: float
    moving: bool | None = None
    radius: float | None = None
    visible: bool = True  # False when the simulator knows it is fully occluded


@dataclass(frozen=True, eq=False)
class FrameTruth:
    """Ground truth of one frame.

    ``frame`` names the frame of the positions: ``"world"``, ``"robot"`` or
    ``"laser:<frame_id>"``. ``beam_class`` / ``beam_object`` (one array per scan of the
    frame, aligned with ``Frame.scans``) hold, when known (the simulator), the class code
    of what each beam hit (``CLASS_CODES``; ``NO_RETURN`` for none) and the id of that
    object (leg ids for legs, ``-1`` for static world geometry and no return).
    """

    frame: str = "world"
    persons: tuple[PersonTruth, ...] = ()
    legs: tuple[LegTruth, ...] = ()
    robot_pose: Pose | None = None  # true robot pose in the world frame
    beam_class: tuple[np.ndarray, ...] | None = None
    beam_object: tuple[np.ndarray, ...] | None = None


@dataclass(frozen=True, eq=False)
class Frame:
    """One time step of a run."""

    index: int
    stamp: float
    scans: tuple[LaserScan, ...]
    odometry: Pose | None = None  # wheel-odometry pose (odom frame)
    truth: FrameTruth | None = None
    flags: tuple[str, ...] = ()  # e.g. ("no_odometry",)

    def merged(self) -> "MergedScan":
        """The frame's scans merged into one virtual scan (:func:`merge_scans`).

        Computed once per frame and kept: odometry, detection, tracking and the evaluation all
        read the same merged scan. Its arrays are read-only, so no caller can change what the
        others see.
        """
        cached = self.__dict__.get("_merged")
        if cached is None:
            cached = merge_scans(self.scans, self.truth)
            for value in vars(cached).values():
                if isinstance(value, np.ndarray):
                    value.setflags(write=False)
            self.__dict__["_merged"] = cached  # frozen dataclass: bypass __setattr__
        return cached

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_merged", None)  # pickles (worker processes) carry the scans, not the cache
        return state


@dataclass(frozen=True, eq=False)
class MergedScan:
    """All beams of a frame as one virtual scan in the robot frame, in bearing order.

    With one laser the beams keep the laser's own order; with several they are sorted by
    their bearing around the robot origin (invalid beams at their nominal bearing), so that
    segmentation can walk consecutive beams. ``ranges`` are distances from the robot origin.
    ``wraps`` is True when the beams cover the whole circle (the last and first beam are
    neighbours).
    """

    bearing: np.ndarray  # (n,) rad, robot frame
    ranges: np.ndarray  # (n,) m from the robot origin; NaN = no return
    xy: np.ndarray  # (n, 2) robot frame; NaN = no return
    valid: np.ndarray  # (n,) bool
    source: np.ndarray  # (n,) int: index of the scan in Frame.scans
    beam: np.ndarray  # (n,) int: beam index inside that scan
    wraps: bool
    beam_class: np.ndarray | None = None  # (n,) truth codes when known
    beam_object: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.bearing.shape[0])


def merge_scans(scans: tuple[LaserScan, ...] | list[LaserScan],
                truth: FrameTruth | None = None) -> MergedScan:
    """Merge the scans of one frame into a :class:`MergedScan` (DESIGN §2).

    Every beam's end point in the robot frame (NaN without a return), its bearing around the
    robot origin (the nominal bearing of the beam when it has no return) and its range from
    the robot origin. One laser keeps its own beam order; several are sorted by bearing in
    [−π, π). The beams wrap around when they cover the whole circle."""
    xs, bs, vs, srcs, beams, bcls, bobj = [], [], [], [], [], [], []
    fov = 0.0
    for k, sc in enumerate(scans):
        xy = sc.points_robot()
        valid = sc.valid()
        # nominal bearing of every beam: the beam direction from the laser, seen from the
        # robot origin at the hit point when valid, else at the laser's direction
        mx, my, mth = sc.mount
        nominal = mth + sc.angles()
        bearing = np.where(valid, np.arctan2(xy[:, 1], xy[:, 0]), nominal)
        xs.append(xy)
        bs.append(bearing)
        vs.append(valid)
        srcs.append(np.full(sc.beams, k, dtype=np.int32))
        beams.append(np.arange(sc.beams, dtype=np.int32))
        fov += sc.fov
        if truth is not None and truth.beam_class is not None:
            bcls.append(np.asarray(truth.beam_class[k]))
        if truth is not None and truth.beam_object is not None:
            bobj.append(np.asarray(truth.beam_object[k]))
    if not xs:
        empty = np.empty(0)
        return MergedScan(empty, empty, np.empty((0, 2)), np.empty(0, bool),
                          np.empty(0, np.int32), np.empty(0, np.int32), False)
    xy = np.concatenate(xs)
    bearing = np.concatenate(bs)
    valid = np.concatenate(vs)
    source = np.concatenate(srcs)
    beam = np.concatenate(beams)
    beam_class = np.concatenate(bcls) if len(bcls) == len(xs) else None
    beam_object = np.concatenate(bobj) if len(bobj) == len(xs) else None
    if len(scans) > 1:
        bearing = np.mod(bearing + math.pi, 2 * math.pi) - math.pi
        order = np.argsort(bearing, kind="stable")
        xy, bearing, valid, source, beam = (xy[order], bearing[order], valid[order],
                                            source[order], beam[order])
        if beam_class is not None:
            beam_class = beam_class[order]
        if beam_object is not None:
            beam_object = beam_object[order]
    ranges = np.hypot(xy[:, 0], xy[:, 1])
    wraps = fov >= 2 * math.pi - 1e-6 or (
        len(scans) == 1 and abs(scans[0].angle_increment) * (scans[0].beams + 1) >= 2 * math.pi - 1e-6)
    return MergedScan(bearing, ranges, xy, valid, source, beam, bool(wraps), beam_class, beam_object)


@dataclass(frozen=True)
class LaserInfo:
    """What ``qftrack info`` shows of one laser."""

    topic: str
    frame: str
    beams: int
    fov_deg: float


@dataclass
class RunInfo:
    """Summary of a run, known after opening it (``frames`` may be counted by a pass)."""

    path: str
    format: str
    lasers: list[LaserInfo] = field(default_factory=list)
    frames: int | None = None
    start: float | None = None
    end: float | None = None
    has_odometry: bool = False
    has_truth: bool = False
    truth_kind: str | None = None  # "persons", "legs", "beams"
    notes: list[str] = field(default_factory=list)

    @property
    def duration_s(self) -> float | None:
        if self.start is None or self.end is None:
            return None
        return self.end - self.start

    @property
    def rate_hz(self) -> float | None:
        d = self.duration_s
        if not self.frames or not d:
            return None
        return (self.frames - 1) / d


class Run(Protocol):
    """A recorded run, opened by :func:`recordings.open_run`: iterate to stream frames."""

    path: str
    info: RunInfo

    def __iter__(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...

    def __enter__(self) -> "Run": ...

    def __exit__(self, *exc: object) -> None: ...
