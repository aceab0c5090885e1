"""Laser odometry: KISS-ICP registration of merged 2D scans, checked against wheel odometry.

``LaserOdometry.register(frame)`` follows KISS-ICP's ``register_frame`` (Vizzo et al.,
"KISS-ICP", RA-L 2023) step by step, on KISS-ICP's public Python API, with the prediction
taken from the wheel odometry and two checks before the map update (DESIGN §3):

    predict (wheel step) → mask (people's legs out) → fuse the predicted rotation with a
    constant angular velocity → down-sample → align to the local map → check against the
    wheel step and the corridor test → update the map → forget the voxels no scan hit lately

Modes: ``"kiss"`` (registration, default), ``"wheel"`` (integrated wheel odometry) and
``"truth"`` (the simulator's true robot poses), so that the effect of registration on
detection can be measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Iterator

import numpy as np

from odometry.config import MODES, OdometryConfig
from odometry.errors import OdometryError
from odometry.forget import HitClock, rebuild_map
from odometry.heap import reserve_map, trim_heap
from odometry.registration import beam_times, correct_step, information_2d, scan_points, seen_through
from odometry.se2 import Pose2D
from recordings.errors import where
from recordings.model import Frame, MergedScan

__all__ = ["LaserOdometry", "OdometryResult", "StepDiagnostics", "poses_for_run", "kiss_config"]


@dataclass(frozen=True)
class OdometryResult:
    """The robot pose in the world frame after a frame, and what happened (``flags``).

    Flags: ``first_frame``, ``few_points`` (prediction kept), ``fallback_wheel`` (registration
    rejected), ``degenerate`` (translation along a corridor from the wheel step),
    ``no_odometry`` (no wheel step: constant-velocity prediction), ``odometry_stale`` (the
    same odometry reading as the previous frame: no motion predicted, and the next fresh
    reading is taken relative to the last frame it changed at), ``stamp_not_increasing``.
    """

    pose: Pose2D
    flags: tuple[str, ...] = ()


@dataclass
class StepDiagnostics:
    """Numbers of the last registration (for benchmarks and debugging)."""

    n_points: int = 0
    correction: Pose2D = field(default_factory=Pose2D)
    lambda_min: float = 0.0
    lambda_max: float = 0.0
    velocity_weight: float = 0.0  # weight of the constant-velocity rotation in the prediction


def kiss_config(config: OdometryConfig):
    """The ``kiss_icp.config.KISSConfig`` matching an :class:`OdometryConfig`."""
    from kiss_icp.config import KISSConfig

    kc = KISSConfig()
    kc.data.max_range = float(config.max_range)
    kc.data.min_range = float(config.min_range)
    kc.data.deskew = bool(config.deskew)
    kc.mapping.voxel_size = float(config.voxel_size)
    kc.mapping.max_points_per_voxel = int(config.max_points_per_voxel)
    kc.registration.max_num_iterations = int(config.max_iterations)
    kc.registration.convergence_criterion = float(config.convergence)
    kc.registration.max_num_threads = int(config.threads)
    kc.adaptive_threshold.fixed_threshold = config.fixed_threshold
    kc.adaptive_threshold.initial_threshold = float(config.initial_threshold)
    kc.adaptive_threshold.min_motion_th = float(config.min_motion_th)
    return kc


class LaserOdometry:
    """Per-frame robot pose from the scans of a run.

    Parameters
    ----------
    mode : {"kiss", "wheel", "truth"}
    config : OdometryConfig, optional
    source : str, optional
        Name of the run, used in error messages.
    """

    def __init__(self, mode: str = "kiss", config: OdometryConfig | None = None,
                 source: str | None = None) -> None:
        if mode not in MODES:
            raise OdometryError(f"odometry: mode {mode!r} is not one of {', '.join(MODES)}")
        if config is not None and not isinstance(config, OdometryConfig):
            raise OdometryError(f"odometry: config must be an OdometryConfig, not {type(config).__name__}")
        self.mode = mode
        self.config = config or OdometryConfig()
        self.source = source
        self.diagnostics = StepDiagnostics()
        self.reset()

    def reset(self) -> None:
        """Forget the trajectory and the map (start a new run)."""
        self._pose: Pose2D | None = None  # robot pose in the world frame
        self._anchor = Pose2D()  # the world pose of KISS-ICP's map frame
        self._local = Pose2D()  # robot pose in KISS-ICP's map frame (the first frame's robot pose)
        self._last_odom: Pose2D | None = None
        self._odom_stale = False  # the odometry did not change since the previous frame
        self._ref: tuple[Pose2D, Pose2D] | None = None  # (odometry, map pose) at the last fresh reading
        self._pending_ref: Pose2D | None = None
        self._last_step = Pose2D()  # last accepted step (constant-velocity prediction)
        self._last_stamp: float | None = None  # the run's clock: the largest stamp so far
        self._prev_stamp = math.nan
        self._omega: float | None = None  # angular velocity of the last accepted step (rad/s)
        # running squared rotation errors (rad²) of the wheel and constant-velocity predictions
        self._var = (1e-6, 1e-4)
        self._pred: tuple[float, float] | None = None  # (wheel, constant-velocity) rotations
        self._map_updates = 0
        self._removed_at: tuple[float, float] | None = None  # robot xy at the last far-voxel removal
        self.pruned = 0  # map points removed by the pruning so far
        self._seen: dict[bytes, int] = {}  # map point -> consecutive prune checks it was seen through
        self._frames = 0  # frames registered (for heap_trim_interval)
        # map_forget_after: the voxels' last hits, the clock of the last rebuild, points dropped
        self._hits = HitClock(self.config.voxel_size) if self.config.map_forget_after > 0 else None
        self._forgot_at: float | None = None
        self.forgotten = 0
        self._kiss = None
        if self.mode == "kiss":
            from kiss_icp.kiss_icp import KissICP

            self._kiss = KissICP(kiss_config(self.config))
            reserve_map(self._kiss.local_map, self.config.map_reserve_voxels)

    @property
    def pose(self) -> Pose2D | None:
        """The last pose returned (None before the first frame)."""
        return self._pose

    def register(self, frame: Frame, exclude: np.ndarray | None = None) -> OdometryResult:
        """Register one frame and return the robot pose in the world frame.

        Parameters
        ----------
        frame : Frame
        exclude : (n,) bool array, optional
            Beams of ``frame.merged()`` to leave out of the registration (e.g. people's legs).
        """
        flags: list[str] = []
        stamp = float(frame.stamp)
        if self._last_stamp is not None and not (math.isfinite(stamp) and stamp > self._last_stamp):
            flags.append("stamp_not_increasing")
        if math.isfinite(stamp):
            self._last_stamp = stamp if self._last_stamp is None else max(stamp, self._last_stamp)
        step, has_step = self._wheel_step(frame)
        if not has_step:
            flags.append("no_odometry")
        if self._pose is None:
            self._anchor = self._anchor_pose(frame)
            flags.insert(0, "first_frame")
        if self.mode == "truth":
            pose = self._truth_pose(frame)
        elif self.mode == "wheel":
            pose = self._anchor if self._pose is None else self._pose @ (step if has_step else Pose2D())
        else:
            pose = self._anchor @ self._register_kiss(frame, exclude, step, has_step, flags)
        if self._pose is not None:
            self._last_step = self._pose.between(pose)
            if self.mode == "kiss":
                self._update_rotation_model(stamp, flags)
        self._prev_stamp = stamp
        self._pose = pose
        self._frames += 1
        if self.config.heap_trim_interval and self._frames % self.config.heap_trim_interval == 0:
            trim_heap()
        return OdometryResult(pose, tuple(flags))

    def _register_kiss(self, frame: Frame, exclude: np.ndarray | None, step: Pose2D,
                       has_step: bool, flags: list[str]) -> Pose2D:
        """KISS-ICP's steps for one frame; returns the robot pose in the map frame."""
        cfg, kiss = self.config, self._kiss
        merged = frame.merged()
        # 1. predict: the wheel motion since the last fresh odometry reading
        guess, step, has_step = self._predict(step, has_step, flags)
        # 2. mask: the valid beams in range, people's legs left out, as KISS-ICP's (n, 3) points
        keep = scan_points(merged.xy, merged.valid, merged.ranges,
                           self._check_exclude(frame, merged, exclude), cfg.min_range, cfg.max_range)
        xy = merged.xy.take(np.flatnonzero(keep), axis=0)
        points = np.zeros((len(xy), 3))
        points[:, :2] = xy
        info = information_2d(xy, cfg.normal_radius)  # how well the scan fixes the translation
        self.diagnostics = StepDiagnostics(n_points=len(points))
        if len(points) < cfg.min_points:
            flags.append("few_points")
            return self._accept(guess, guess, None)
        # 3. fuse the predicted rotation with a constant-angular-velocity rotation
        guess, step = self._fuse_rotation(guess, float(frame.stamp), has_step)
        if cfg.deskew:
            times = beam_times(merged.source[keep], merged.beam[keep],
                               np.array([sc.beams for sc in frame.scans]))
            points = kiss.preprocessor.preprocess(points, times, step.to_se3())
        # 4. down-sample: the map's points at half a map voxel, the source at source_voxel
        map_points, source = self._down_sample(points)
        if self._pose is None or kiss.local_map.empty():
            return self._accept(guess, guess, map_points)
        # 5. align the source to the local map from the prediction
        sigma = kiss.adaptive_threshold.get_threshold()
        T = kiss.registration.align_points_to_map(
            points=source, voxel_map=kiss.local_map, initial_guess=guess.to_se3(),
            max_correspondance_distance=3 * sigma, kernel=sigma)
        correction = guess.between(Pose2D.from_se3(T))
        # 6. check against the wheel step and the corridor test
        if has_step:
            check = correct_step(correction, step, info, gate_translation=cfg.gate_translation,
                                 gate_translation_rel=cfg.gate_translation_rel,
                                 gate_rotation=cfg.gate_rotation, gate_lateral=cfg.gate_lateral,
                                 degeneracy_ratio=cfg.degeneracy_ratio,
                                 degeneracy_full=cfg.degeneracy_full,
                                 along_track_weight=cfg.along_track_weight,
                                 translation_weight=cfg.translation_weight)
            correction = check.correction
            flags.extend(check.flags)
        self.diagnostics.correction = correction
        self.diagnostics.lambda_min, self.diagnostics.lambda_max = info[0], info[1]
        # 7. update the threshold and the map (then forget, prune)
        pose = self._accept(guess, guess @ correction, map_points)
        if cfg.map_prune_interval and self._map_updates % cfg.map_prune_interval == 0:
            self._prune_map(merged)
        return pose

    # -- stages ----------------------------------------------------------------------------

    def _predict(self, step: Pose2D, has_step: bool, flags: list[str]) -> tuple[Pose2D, Pose2D, bool]:
        """``(guess, step, has_step)``: the predicted pose in the map frame and the step to it.

        The wheel motion since the last frame whose odometry changed, from that frame's pose
        (a stale reading, repeated for several scans and then catching up, is not counted
        twice); a repeated reading predicts no motion; no odometry: constant velocity."""
        odom, last = self._last_odom, self._local
        if self._pose is None:
            guess = Pose2D()
        elif odom is not None and self._ref is not None:
            guess = self._ref[1] @ self._ref[0].between(odom) if not self._odom_stale else last
            step, has_step = last.between(guess), True
            if self._odom_stale:
                flags.append("odometry_stale")
        else:
            guess = last @ step
        fresh = odom is not None and (not self._odom_stale or self._ref is None)
        self._pending_ref = odom if fresh else None
        self._pred = None
        return guess, step, has_step

    def _fuse_rotation(self, guess: Pose2D, stamp: float, has_step: bool) -> tuple[Pose2D, Pose2D]:
        """The wheel rotation blended with a constant-angular-velocity rotation, each weighted
        by the inverse of its running squared error against the accepted steps (wheel
        odometry that lags the scans or slips in turns gets a small weight)."""
        cfg, last = self.config, self._local
        step = last.between(guess)
        dt = stamp - self._prev_stamp
        if not (cfg.velocity_fusion and self._pose is not None and has_step
                and self._omega is not None and 0.0 < dt <= cfg.velocity_max_dt):
            return guess, step
        th_cv = self._omega * dt
        a = self._var[0] / (self._var[0] + self._var[1])
        self.diagnostics.velocity_weight = a
        self._pred = (step.theta, th_cv)
        guess = last @ Pose2D(step.x, step.y, (1.0 - a) * step.theta + a * th_cv)
        return guess, last.between(guess)

    def _update_rotation_model(self, stamp: float, flags: list[str]) -> None:
        """Angular velocity of the last accepted step and the running squared errors of the
        wheel and constant-velocity rotation predictions against it."""
        cfg = self.config
        dt = stamp - self._prev_stamp
        if not math.isfinite(dt) or dt <= 0.0:
            return
        th = self._last_step.theta
        if self._pred is not None and "fallback_wheel" not in flags and "few_points" not in flags:
            g = cfg.velocity_ema
            self._var = ((1.0 - g) * self._var[0] + g * (self._pred[0] - th) ** 2,
                         (1.0 - g) * self._var[1] + g * (self._pred[1] - th) ** 2)
        if dt >= cfg.velocity_min_dt:
            self._omega = th / dt

    def _down_sample(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """KISS-ICP's ``voxel_down_sample`` of the points: at half a map voxel (what goes into
        the map) and at ``source_voxel`` (what is registered; 0: every point)."""
        from kiss_icp.voxelization import voxel_down_sample

        cfg = self.config
        map_points = voxel_down_sample(points, cfg.voxel_size * 0.5)
        return map_points, points if cfg.source_voxel <= 0 else voxel_down_sample(points, cfg.source_voxel)

    def _accept(self, guess: Pose2D, pose_local: Pose2D, map_points: np.ndarray | None) -> Pose2D:
        """Update KISS-ICP's threshold and map with the accepted pose; returns it."""
        if map_points is not None:
            self._kiss.adaptive_threshold.update_model_deviation(guess.between(pose_local).to_se3())
            self._update_map(map_points, pose_local)
            self._map_updates += 1
        self._local = pose_local
        if self._pending_ref is not None:
            self._ref = (self._pending_ref, pose_local)
        return pose_local

    def _update_map(self, points: np.ndarray, pose: Pose2D) -> None:
        """Add the scan's map points at ``pose`` (KISS-ICP's ``VoxelHashMap.update``); drop the
        voxels farther than ``max_range`` only once the robot has moved ``map_remove_distance``
        since the last drop (KISS-ICP walks the whole map every frame); record the voxels hit
        and forget the old ones (:mod:`odometry.forget`)."""
        T = pose.to_se3()
        world = points @ T[:3, :3].T + T[:3, 3]
        local_map = self._kiss.local_map
        local_map.add_points(world)
        d = self.config.map_remove_distance
        if d <= 0.0 or self._removed_at is None or \
                math.hypot(pose.x - self._removed_at[0], pose.y - self._removed_at[1]) >= d:
            local_map.remove_far_away_points(T[:3, 3])
            self._removed_at = (pose.x, pose.y)
        del local_map  # the map may be replaced (and the old one freed) below
        if self._hits is not None:
            now = -math.inf if self._last_stamp is None else self._last_stamp
            self._hits.hit(world, now)
            self._forget(now)

    def _forget(self, now: float) -> None:
        """Every ``map_forget_interval`` s of the run's clock, rebuild KISS-ICP's map from the
        voxels hit in the last ``map_forget_after`` s."""
        cfg, kiss = self.config, self._kiss
        if not math.isfinite(now):
            return
        if self._forgot_at is None:
            self._forgot_at = now
        if now - self._forgot_at < cfg.map_forget_interval:
            return
        self._forgot_at = now
        keep = self._hits.recent(now, cfg.map_forget_after)
        if not self._hits.expired:  # no voxel's last hit left the window: nothing to drop
            return
        from kiss_icp.mapping import get_voxel_hash_map

        new, dropped = rebuild_map(kiss.local_map, keep, cfg.voxel_size,
                                   lambda: get_voxel_hash_map(kiss.config))
        if dropped:
            kiss.local_map = new
            self.forgotten += dropped
            del new
            trim_heap()  # the old map's blocks were freed: give their pages back

    def _prune_map(self, merged: MergedScan) -> None:
        """Remove the map points the current scan sees through (``map_prune_interval``).

        A point goes once it has been seen through at ``map_prune_hits`` consecutive prune
        checks (a point seen through once and not the next time is kept and its count starts
        again), and only when it lies within ``map_prune_range`` of the robot (0: anywhere).
        The map is rebuilt from the points kept, in the map's own order."""
        cfg, kiss = self.config, self._kiss
        pts = kiss.local_map.point_cloud()
        if pts.shape[0] == 0:
            return
        local = self._local.inverse().transform(pts[:, :2])  # map → robot frame
        drop = seen_through(local, merged.bearing, merged.ranges, merged.valid,
                            cfg.map_prune_margin, merged.wraps)
        if cfg.map_prune_range > 0.0:
            drop &= np.hypot(local[:, 0], local[:, 1]) <= cfg.map_prune_range
        if cfg.map_prune_hits > 1:
            seen, old = {}, self._seen
            for i in np.flatnonzero(drop):
                key = pts[i].tobytes()  # (a map point is the same until it goes)
                c = old.get(key, 0) + 1
                if c < cfg.map_prune_hits:
                    seen[key] = c
                    drop[i] = False
            self._seen = seen
        if not drop.any():
            return
        kiss.local_map.clear()
        kiss.local_map.add_points(np.ascontiguousarray(pts[~drop]))
        self.pruned += int(drop.sum())

    # -- the frame's inputs ------------------------------------------------------------------

    def _wheel_step(self, frame: Frame) -> tuple[Pose2D, bool]:
        """The wheel-odometry step since the previous frame, or the last step when unknown."""
        odom = frame.odometry
        odom_pose = None
        if odom is not None:
            try:
                if len(odom) != 3:
                    raise ValueError
                odom_pose = Pose2D(*(float(v) for v in odom))
            except (TypeError, ValueError) as exc:
                raise OdometryError(f"{where(self.source, frame=frame.index, field='odometry')}: "
                                    f"{odom!r} is not (x, y, theta)") from exc
            if not all(math.isfinite(v) for v in odom_pose):
                odom_pose = None
        last, self._last_odom = self._last_odom, odom_pose
        self._odom_stale = odom_pose is not None and odom_pose == last
        if odom_pose is None or last is None:
            # no wheel step: constant velocity (the first frame has a zero step)
            return self._last_step, self._pose is None and odom_pose is not None
        return last.between(odom_pose), True

    def _anchor_pose(self, frame: Frame) -> Pose2D:
        if self.config.anchor == "auto" and frame.truth is not None \
                and frame.truth.robot_pose is not None and frame.truth.frame == "world":
            return Pose2D(*frame.truth.robot_pose)
        return Pose2D()

    def _truth_pose(self, frame: Frame) -> Pose2D:
        truth = frame.truth
        if truth is None or truth.robot_pose is None:
            raise OdometryError(f"{where(self.source, frame=frame.index, field='truth.robot_pose')}: "
                                f"mode 'truth' needs the true robot pose (a simulated run)")
        if truth.frame != "world":
            raise OdometryError(f"{where(self.source, frame=frame.index, field='truth.frame')}: "
                                f"true robot pose given in {truth.frame!r}, expected 'world'")
        return Pose2D(*truth.robot_pose)

    def _check_exclude(self, frame: Frame, merged: MergedScan, exclude) -> np.ndarray | None:
        if exclude is None:
            return None
        exclude = np.asarray(exclude)
        if exclude.dtype != bool or exclude.shape != (len(merged),):
            raise OdometryError(f"{where(self.source, frame=frame.index, field='exclude')}: "
                                f"expected a bool mask of {len(merged)} beams, got "
                                f"{exclude.dtype} {exclude.shape}")
        return exclude


def poses_for_run(run: Iterable[Frame], mode: str = "kiss", config: OdometryConfig | None = None,
                  ) -> Iterator[tuple[Frame, OdometryResult]]:
    """Register every frame of a run: yields ``(frame, result)`` in order."""
    odo = LaserOdometry(mode, config, source=getattr(run, "path", None))
    for frame in run:
        yield frame, odo.register(frame)
