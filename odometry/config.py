"""Configuration of the laser odometry (DESIGN §3), tuned for planar indoor 2D scans."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Mapping

from recordings.configs import dataclass_from_mapping

from odometry.errors import OdometryError

__all__ = ["OdometryConfig", "MODES"]

MODES = ("kiss", "wheel", "truth")


@dataclass(frozen=True)
class OdometryConfig:
    """Parameters of :class:`odometry.LaserOdometry`.

    KISS-ICP (Vizzo et al. 2023) parameters
    ---------------------------------------
    voxel_size : float
        Voxel of KISS-ICP's local map (m). The map keeps ``max_points_per_voxel`` points per voxel.
    max_range, min_range : float
        Points farther / nearer than this from the robot are not registered (m).
    fixed_threshold : float or None
        Correspondence kernel σ (m); correspondences up to 3σ. None = KISS-ICP's adaptive
        threshold (``initial_threshold``, ``min_motion_th``).
    source_voxel : float
        Down-sampling voxel of the registered scan points (m); 0 registers every point (a 2D
        scan has only a few hundred, and KISS-ICP's own 1.5 × voxel down-sampling throws away
        most of the geometry).
    max_iterations, convergence : ICP stopping rule.
    deskew : bool
        Motion-compensate the beams (increasing per-beam times are synthesised from the beam
        order; never all equal, which aborts KISS-ICP).
    threads : int
        ICP threads (1 is fastest for a few hundred points).

    Checks and fusion
    -----------------
    min_points : int
        Fewer valid points than this: keep the prediction, flag ``few_points``.
    gate_translation, gate_lateral, gate_translation_rel, gate_rotation : float
        A registration whose correction of the wheel prediction exceeds
        ``gate_translation + gate_translation_rel · |wheel step|`` (m), or sideways (robot y)
        ``gate_lateral + gate_translation_rel · |wheel step|`` (m), or ``gate_rotation``
        (rad) is rejected in favour of the wheel step (``fallback_wheel``).
    degeneracy_ratio, degeneracy_full : float
        Corridor test on the ratio ``λ_min / λ_max`` of the eigenvalues of the point-to-line
        information ``Σ n nᵀ`` of the scan's normals: below ``degeneracy_ratio`` the
        translation along the weak direction comes from the wheel step; between the two it
        is blended linearly; above ``degeneracy_full`` the registration is kept (flag
        ``degenerate`` below ``degeneracy_full``).
    translation_weight : float
        Weight of the registration's translation correction (1 = take the registration,
        0 = keep the wheel translation); rotation always comes from the registration.
    along_track_weight : float
        Extra weight of the registration's translation correction along the direction of
        travel (the wheel step's direction); 0 keeps the distance the wheels measured.
    velocity_fusion : bool
        Predict the rotation of a step as a blend of the wheel rotation and the rotation of a
        constant angular velocity (that of the last accepted step), weighted by the inverse of
        their running squared errors against the accepted steps (wheel odometry that lags the
        scans or slips in turns is trusted less; good wheel odometry keeps most of the weight).
    velocity_max_dt, velocity_min_dt : float
        Steps longer than ``velocity_max_dt`` (s) keep the wheel prediction; steps shorter than
        ``velocity_min_dt`` (s) do not update the angular velocity.
    velocity_ema : float
        Smoothing factor (0, 1] of the running squared errors.
    normal_radius : float
        Neighbouring beams farther apart than this (m) do not define a normal.
    map_prune_interval : int
        Every this many map updates, remove the points of KISS-ICP's local map that the
        current scan sees through (:func:`odometry.registration.seen_through`: people who
        walked away, whose legs were not masked; 0 = never, the default: it raised intel's
        local rotation error, ``docs/decisions.md`` §3).
    map_prune_margin : float
        Metres the current returns must lie beyond a map point for it to be pruned.
    map_prune_hits : int
        A map point is pruned once it has been seen through at this many consecutive prune
        checks (1: at the first; a check where it is not seen through starts its count again).
    map_prune_range : float
        Only map points within this distance of the robot are pruned (m; 0 = any distance).
    map_remove_distance : float
        KISS-ICP's map update drops the voxels farther than ``max_range`` from the robot by
        walking the whole map, every frame (0.3 ms a frame on fr079, 0.7 ms on intel). Here
        the walk runs only once the robot has moved this far (m) since the last one, so every
        map point farther than ``max_range + map_remove_distance`` is gone (0 = every frame,
        as KISS-ICP). A map inside ``max_range`` (the simulated hall) gives the same poses.
    map_reserve_voxels : int
        Size KISS-ICP's voxel hash table for this many voxels when the map is created
        (:func:`odometry.heap.reserve_map`; 0 = grow as needed, the default). The table
        doubles its bucket array each time the map passes half its bucket count and never
        shrinks it (a step in the RSS of a long run); reserving removes the steps, but costs
        the memory from the start and 8-11 % more odometry CPU on the real SLAM logs. The
        poses do not change.
    map_forget_after : float
        Forget the voxels of KISS-ICP's map that no map update has hit for this many seconds
        of the run's clock (the frame stamps; 0 = never, as KISS-ICP; :mod:`odometry.forget`).
        Junk on the floor (mixed pixels at the legs' depth edges, legs the people mask
        misses) is hit once, a wall in view by every scan; without forgetting the map of a
        room smaller than ``max_range`` grows for the whole run (the hall's RSS grew
        ≈ 12 MB an hour; with 60 s it is flat; ``docs/decisions.md`` §3).
    map_forget_interval : float
        Seconds of the run's clock between two rebuilds of the map from the voxels hit in the
        last ``map_forget_after`` s (a voxel goes between ``map_forget_after`` and
        ``map_forget_after + map_forget_interval`` s after its last hit). When nothing is to
        go the map is kept as it is.
    heap_trim_interval : int
        Every this many frames, give the C heap's free pages back to the OS
        (:func:`odometry.heap.trim_heap`, glibc's ``malloc_trim``; 0 = never). Freed memory
        that glibc keeps between live blocks otherwise makes the RSS creep up over a long run
        (one trim costs 0.1-0.3 ms). The poses do not change.
    anchor : str
        ``"auto"``: the world frame is the first frame's true robot pose when the run has
        truth (so all modes share the truth world frame), otherwise the first frame's robot
        pose; ``"first"``: always the first frame's robot pose.
    """

    voxel_size: float = 0.1
    max_points_per_voxel: int = 10
    max_range: float = 30.0
    min_range: float = 0.05
    fixed_threshold: float | None = 0.2
    initial_threshold: float = 2.0
    min_motion_th: float = 0.1
    source_voxel: float = 0.03
    max_iterations: int = 100
    convergence: float = 5e-4
    deskew: bool = False
    threads: int = 1
    min_points: int = 20
    gate_translation: float = 0.25
    gate_translation_rel: float = 0.5
    gate_lateral: float = 0.12
    gate_rotation: float = math.radians(20.0)
    degeneracy_ratio: float = 0.05
    degeneracy_full: float = 0.3
    translation_weight: float = 1.0
    along_track_weight: float = 1.0
    velocity_fusion: bool = True
    velocity_max_dt: float = 0.3
    velocity_min_dt: float = 0.05
    velocity_ema: float = 0.05
    normal_radius: float = 0.3
    map_remove_distance: float = 1.0
    map_prune_interval: int = 0
    map_prune_margin: float = 0.3
    map_prune_hits: int = 3
    map_prune_range: float = 0.0
    map_reserve_voxels: int = 0
    map_forget_after: float = 60.0
    map_forget_interval: float = 10.0
    heap_trim_interval: int = 500
    anchor: str = "auto"

    def __post_init__(self) -> None:
        positive = ("voxel_size", "max_range", "convergence", "normal_radius", "velocity_max_dt",
                    "map_forget_interval")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OdometryError(f"odometry config: field {name!r}: {v!r} must be a positive number")
        nonneg = ("min_range", "source_voxel", "gate_translation", "gate_translation_rel", "gate_lateral",
                  "gate_rotation", "degeneracy_ratio", "degeneracy_full", "initial_threshold",
                  "min_motion_th", "velocity_min_dt", "map_remove_distance", "map_forget_after",
                  "map_prune_margin", "map_prune_range")
        for name in nonneg:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise OdometryError(f"odometry config: field {name!r}: {v!r} must be a number >= 0")
        if self.min_range >= self.max_range:
            raise OdometryError(f"odometry config: field 'min_range': {self.min_range} must be "
                                f"below max_range {self.max_range}")
        if self.fixed_threshold is not None and not (
                math.isfinite(self.fixed_threshold) and self.fixed_threshold > 0):
            raise OdometryError(f"odometry config: field 'fixed_threshold': "
                                f"{self.fixed_threshold!r} must be positive or None")
        for name in ("max_points_per_voxel", "max_iterations", "min_points", "map_prune_hits"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise OdometryError(f"odometry config: field {name!r}: {v!r} must be an integer >= 1")
        for name in ("map_prune_interval", "heap_trim_interval", "map_reserve_voxels"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
                raise OdometryError(f"odometry config: field {name!r}: {v!r} must be an integer >= 0")
        if not (isinstance(self.threads, int) and self.threads >= 0):
            raise OdometryError(f"odometry config: field 'threads': {self.threads!r} must be an integer >= 0")
        if not (isinstance(self.velocity_ema, (int, float)) and 0.0 < self.velocity_ema <= 1.0):
            raise OdometryError(f"odometry config: field 'velocity_ema': {self.velocity_ema!r} "
                                f"must be in (0, 1]")
        if not isinstance(self.velocity_fusion, bool):
            raise OdometryError(f"odometry config: field 'velocity_fusion': "
                                f"{self.velocity_fusion!r} must be true or false")
        if not 0.0 <= self.along_track_weight <= 1.0:
            raise OdometryError(f"odometry config: field 'along_track_weight': "
                                f"{self.along_track_weight!r} must be in [0, 1]")
        if not 0.0 <= self.translation_weight <= 1.0:
            raise OdometryError(f"odometry config: field 'translation_weight': "
                                f"{self.translation_weight!r} must be in [0, 1]")
        if not 0.0 <= self.degeneracy_ratio < 1.0:
            raise OdometryError(f"odometry config: field 'degeneracy_ratio': "
                                f"{self.degeneracy_ratio!r} must be in [0, 1)")
        if not self.degeneracy_ratio <= self.degeneracy_full <= 1.0:
            raise OdometryError(f"odometry config: field 'degeneracy_full': {self.degeneracy_full!r} "
                                f"must be in [degeneracy_ratio, 1]")
        if self.anchor not in ("auto", "first"):
            raise OdometryError(f"odometry config: field 'anchor': {self.anchor!r} is not 'auto' or 'first'")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "OdometryConfig":
        """Build from a mapping (e.g. the ``[odometry]`` table of a TOML file); unknown keys are errors."""
        return dataclass_from_mapping(cls, values, OdometryError, "odometry config")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
