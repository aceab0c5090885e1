"""Laser odometry: KISS-ICP registration of merged 2D scans, checked against wheel odometry.

``LaserOdometry.register(frame)`` follows KISS-ICP's ``register_frame`` (Vizzo et al.,
"KISS-ICP", RA-L 2023) step by step, with the prediction taken from the wheel odometry and
two checks before the map update (DESIGN §3):

    points → predict (wheel step; its rotation fused with a constant-angular-velocity
    rotation, inverse-variance weighted by the running errors of both) → align to the
    local map → check / fuse → update map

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
from odometry._glue import (back_gates, front_constants, glue_back, glue_front,
                            matmul_is_fma_chain, transform_keys, transform_reference)
from odometry._kernels import HAVE_NUMBA, down_sample_pair, scan_points_sums
from odometry.registration import (beam_times, correct_step, information_2d, information_eigen,
                                   scan_points, seen_through)
from odometry.se2 import Pose2D, _new
from recordings.errors import where
from recordings.model import Frame, MergedScan

__all__ = ["LaserOdometry", "OdometryResult", "StepDiagnostics", "poses_for_run", "kiss_config", "scan_arrays",
           "scan_arrays_reference"]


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

    #: ``"kiss"`` mode runs its per-frame steps around the registration as two compiled calls
    #: (:mod:`odometry._glue`: the same numbers) when numba is there and ``deskew`` is off;
    #: False: the Python steps (:meth:`_register_kiss_reference`, the tests' oracle)
    fast = True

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
        self._anchor = Pose2D()
        self._last_odom: Pose2D | None = None
        self._odom_now: Pose2D | None = None
        self._odom_stale = False  # the odometry did not change since the previous frame
        self._ref: tuple[Pose2D, Pose2D] | None = None  # (odometry, map pose) at the last fresh reading
        self._last_step = Pose2D()  # last accepted step (constant-velocity prediction)
        self._last_stamp: float | None = None
        self._prev_stamp = math.nan
        self._omega: float | None = None  # angular velocity of the last accepted step (rad/s)
        # running squared rotation errors (rad²) of the wheel and constant-velocity predictions
        self._var = (1e-6, 1e-4)
        self._pred: tuple[float, float] | None = None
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

            from kiss_icp.pybind import kiss_icp_pybind
            from kiss_icp.threshold import FixedThreshold

            self._kiss = KissICP(kiss_config(self.config))
            reserve_map(self._kiss.local_map, self.config.map_reserve_voxels)
            # the pybind calls of KISS-ICP's Python wrappers (voxel_down_sample, registration)
            self._vector = kiss_icp_pybind._Vector3dVector
            self._down_sample = kiss_icp_pybind._voxel_down_sample
            self._fixed_threshold = type(self._kiss.adaptive_threshold) is FixedThreshold
        cfg = self.config
        self._fast = bool(self.fast and HAVE_NUMBA and not cfg.deskew)
        # the map points transformed (and keyed) in one compiled call: numpy's bits, checked
        self._fast_map = self.mode == "kiss" and bool(self.fast) and matmul_is_fma_chain()
        # the configuration as glue_front and glue_back take it
        self._front = front_constants(float(cfg.min_range), float(cfg.max_range),
                                      float(cfg.normal_radius), cfg.min_points,
                                      cfg.voxel_size * 0.5, float(cfg.source_voxel),
                                      float(cfg.velocity_max_dt))
        self._gates = back_gates(cfg.gate_translation, cfg.gate_translation_rel, cfg.gate_rotation,
                                 cfg.gate_lateral, cfg.degeneracy_ratio, cfg.degeneracy_full,
                                 cfg.along_track_weight, cfg.translation_weight)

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
        last_step = None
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
        elif self._fast:
            pose, last_step = self._register_kiss_fast(frame, exclude, step, has_step, flags)
        else:
            pose = self._register_kiss_reference(frame, exclude, step, has_step, flags)
        if self._pose is not None:
            self._last_step = self._pose.between(pose) if last_step is None else last_step
            if self.mode == "kiss":
                self._update_rotation_model(stamp, flags)
        self._prev_stamp = stamp
        self._pose = pose
        self._frames += 1
        if self.config.heap_trim_interval and self._frames % self.config.heap_trim_interval == 0:
            trim_heap()
        return OdometryResult(pose, tuple(flags))

    # -- stages ----------------------------------------------------------------------------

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

    def _wheel_step(self, frame: Frame) -> tuple[Pose2D, bool]:
        """The wheel-odometry step since the previous frame, or the last step when unknown."""
        odom = frame.odometry
        if odom is not None:
            try:
                if type(odom) is tuple and len(odom) == 3:  # (what the readers give)
                    odom_pose = Pose2D(float(odom[0]), float(odom[1]), float(odom[2]))
                else:
                    odom_pose = Pose2D(*(float(v) for v in odom))
            except (TypeError, ValueError) as exc:
                raise OdometryError(f"{where(self.source, frame=frame.index, field='odometry')}: "
                                    f"{odom!r} is not (x, y, theta)") from exc
            if not (math.isfinite(odom_pose[0]) and math.isfinite(odom_pose[1])
                    and math.isfinite(odom_pose[2])):
                odom_pose = None
        else:
            odom_pose = None
        last, self._last_odom = self._last_odom, odom_pose
        self._odom_now = odom_pose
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

    def _check_exclude(self, frame: Frame, merged: MergedScan, exclude) -> np.ndarray:
        exclude = np.asarray(exclude)
        if exclude.dtype != bool or exclude.shape != (len(merged),):
            raise OdometryError(f"{where(self.source, frame=frame.index, field='exclude')}: "
                                f"expected a bool mask of {len(merged)} beams, got "
                                f"{exclude.dtype} {exclude.shape}")
        return exclude

    def _register_kiss_fast(self, frame: Frame, exclude: np.ndarray | None, step: Pose2D,
                            has_step: bool, flags: list[str]) -> tuple[Pose2D, Pose2D | None]:
        """:meth:`_register_kiss_reference` with its arithmetic in two compiled calls
        (:func:`odometry._glue.glue_front` before the registration, :func:`glue_back` after
        it): the same poses, flags, map and KISS-ICP state. Also returns the step from the
        last world pose (None when :meth:`register` is to compute it)."""
        cfg, kiss = self.config, self._kiss
        merged = frame.merged()
        if exclude is not None:
            exclude = self._check_exclude(frame, merged, exclude)
        xy, valid, ranges = merged.xy, merged.valid, merged.ranges
        if not (xy.dtype == np.float64 and xy.ndim == 2 and xy.shape[1] == 2
                and valid.dtype == np.bool_ and ranges.dtype == np.float64):
            return self._register_kiss_reference(frame, exclude, step, has_step, flags), None
        # 1. predict (as the reference: the wheel motion since the last fresh reading, none
        #    for a stale one, else constant velocity), fused with a constant angular velocity
        odom, fresh, pose = self._odom_now, not self._odom_stale, self._pose
        self._pred = None
        if pose is None:
            case = 0
        elif odom is not None and self._ref is not None:
            case = 1
            if not fresh:
                flags.append("odometry_stale")
        else:
            case = 2
        self._pending_ref = odom if odom is not None and (fresh or self._ref is None) else None
        r0, r1 = (_ZERO, _ZERO) if self._ref is None else self._ref
        o = _ZERO if odom is None else odom
        omega = self._omega
        (keep, points, map_points, source, ok, lam_min, lam_max, e0, e1, gx, gy, gt, sx, sy, st,
         has_step, lx, ly, lt, weight, pred_wheel, pred_cv, G) = glue_front(
            xy, valid, ranges, _NO_EXCLUDE if exclude is None else exclude, self._front,
            kiss.last_pose, case, r0[0], r0[1], r0[2], r1[0], r1[1], r1[2], o[0], o[1], o[2], fresh,
            step[0], step[1], step[2], has_step,
            cfg.velocity_fusion and pose is not None and omega is not None,
            0.0 if omega is None else omega, float(frame.stamp) - self._prev_stamp,
            self._var[0], self._var[1])
        n_points = points.shape[0]
        self._last_local = _new(Pose2D, (lx, ly, lt))
        guess = _new(Pose2D, (gx, gy, gt))
        if n_points < cfg.min_points:
            self.diagnostics = StepDiagnostics(n_points=n_points)
            flags.append("few_points")
            return self._accept(guess, guess, None), None
        fused = weight == weight
        if fused:
            self._pred = (pred_wheel, pred_cv)
        else:
            weight = 0.0
        if not ok:  # KISS-ICP's own down-sampling, where the replay of its table gives up
            map_points, source = self._down_sample_pair(points, cfg.voxel_size * 0.5,
                                                        cfg.source_voxel, fast=False)
        if pose is None or kiss.local_map.empty():
            self.diagnostics = StepDiagnostics(n_points=n_points, velocity_weight=weight)
            return self._accept(guess, guess, map_points), None
        # 2. align to the local map from the prediction (the pybind call of KISS-ICP's wrapper:
        #    points, voxel_map, initial_guess, max_correspondance_distance, kernel)
        sigma = kiss.adaptive_threshold.get_threshold()
        T = kiss.registration._registration._align_points_to_map(
            self._vector(source), kiss.local_map._internal_map, G, 3 * sigma, sigma)
        # 3. check against the wheel step and the corridor test, fuse; 4. the poses
        a = self._anchor
        cx, cy, ct, flag, qx, qy, qt, Tq, D, wx, wy, wt, dx, dy, dt = glue_back(
            T, gx, gy, gt, sx, sy, st, has_step, lam_min, lam_max, e0, e1, self._gates,
            lx, ly, lt, a[0], a[1], a[2], pose[0], pose[1], pose[2])
        if flag:
            flags.append("fallback_wheel" if flag == 1 else "degenerate")
        self.diagnostics = StepDiagnostics(n_points, _new(Pose2D, (cx, cy, ct)), lam_min, lam_max,
                                           weight)
        # 4. update KISS-ICP's threshold, map and last pose (as _accept)
        pose_local = _new(Pose2D, (qx, qy, qt))
        if not self._fixed_threshold:
            kiss.adaptive_threshold.update_model_deviation(guess.between(pose_local).to_se3())
        self._update_map(map_points, Tq)
        self._map_updates += 1
        kiss.last_delta = D
        kiss.last_pose = Tq
        if self._pending_ref is not None:
            self._ref = (self._pending_ref, pose_local)
        if cfg.map_prune_interval and self._map_updates % cfg.map_prune_interval == 0:
            self._prune_map(merged)
        return _new(Pose2D, (wx, wy, wt)), _new(Pose2D, (dx, dy, dt))

    def _register_kiss_reference(self, frame: Frame, exclude: np.ndarray | None, step: Pose2D,
                                 has_step: bool, flags: list[str]) -> Pose2D:
        """The registration of one frame step by step in Python (what :meth:`_register_kiss_fast`
        computes in two compiled calls; its oracle, and the path with ``deskew``)."""
        cfg, kiss = self.config, self._kiss
        merged = frame.merged()
        if exclude is not None:
            exclude = self._check_exclude(frame, merged, exclude)
        keep, points, info = scan_arrays(merged, exclude, cfg.min_range, cfg.max_range,
                                         cfg.normal_radius)
        n_points = points.shape[0]
        self.diagnostics = StepDiagnostics(n_points=n_points)
        # 1. predict, in the map frame of KISS-ICP (the first frame's robot pose): the wheel
        #    motion since the last frame whose odometry changed, from that frame's pose (a
        #    stale reading, repeated for several scans and then catching up, is not counted
        #    twice); a repeated reading predicts no motion; no odometry: constant velocity
        last_local = self._last_local = Pose2D.from_se3(kiss.last_pose)
        odom, fresh = self._odom_now, not self._odom_stale
        stamp = float(frame.stamp)
        self._pred = None
        if self._pose is None:
            guess = Pose2D()
        elif odom is not None and self._ref is not None:
            guess = self._ref[1] @ self._ref[0].between(odom) if fresh else last_local
            step, has_step = last_local.between(guess), True
            if not fresh:
                flags.append("odometry_stale")
        else:
            guess = last_local @ step
        if odom is not None and (fresh or self._ref is None):
            self._pending_ref = odom
        else:
            self._pending_ref = None
        if n_points < cfg.min_points:
            flags.append("few_points")
            return self._accept(guess, guess, None)
        # 1b. fuse the wheel rotation with a constant-angular-velocity rotation, each weighted
        #     by the inverse of its running squared error against the accepted steps (wheel
        #     odometry that lags the scans or slips in turns gets a small weight)
        if cfg.velocity_fusion and self._pose is not None and has_step and self._omega is not None:
            dtn = stamp - self._prev_stamp
            if 0.0 < dtn <= cfg.velocity_max_dt:
                sg = last_local.between(guess)
                th_cv = self._omega * dtn
                a = self._var[0] / (self._var[0] + self._var[1])
                self.diagnostics.velocity_weight = a
                self._pred = (sg.theta, th_cv)
                guess = last_local @ Pose2D(sg.x, sg.y, (1.0 - a) * sg.theta + a * th_cv)
                step = last_local.between(guess)
        if cfg.deskew:
            counts = np.array([sc.beams for sc in frame.scans])
            times = beam_times(merged.source[keep], merged.beam[keep], counts)
            points = kiss.preprocessor.preprocess(points, times, step.to_se3())
        # KISS-ICP's voxel_down_sample: the map points (half a map voxel) and the source
        map_points, source = self._down_sample_pair(points, cfg.voxel_size * 0.5, cfg.source_voxel)
        if self._pose is None or kiss.local_map.empty():
            return self._accept(guess, guess, map_points)
        # 2. align to the local map from the prediction (the pybind call of KISS-ICP's wrapper)
        sigma = kiss.adaptive_threshold.get_threshold()
        T = kiss.registration._registration._align_points_to_map(
            points=self._vector(source), voxel_map=kiss.local_map._internal_map,
            initial_guess=guess.to_se3(), max_correspondance_distance=3 * sigma, kernel=sigma)
        correction = guess.between(Pose2D.from_se3(T))
        # 3. check against the wheel step and the corridor test, fuse
        if has_step:
            check = correct_step(correction, step, info, gate_translation=cfg.gate_translation,
                                 gate_translation_rel=cfg.gate_translation_rel,
                                 gate_rotation=cfg.gate_rotation,
                                 degeneracy_ratio=cfg.degeneracy_ratio,
                                 degeneracy_full=cfg.degeneracy_full,
                                 gate_lateral=cfg.gate_lateral,
                                 along_track_weight=cfg.along_track_weight,
                                 translation_weight=cfg.translation_weight)
            correction = check.correction
            flags.extend(check.flags)
        self.diagnostics.correction = correction
        self.diagnostics.lambda_min, self.diagnostics.lambda_max = info[0], info[1]
        pose = self._accept(guess, guess @ correction, map_points)
        if cfg.map_prune_interval and self._map_updates % cfg.map_prune_interval == 0:
            self._prune_map(merged)
        return pose

    def _down_sample_pair(self, points: np.ndarray, voxel: float, source_voxel: float,
                          fast: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """KISS-ICP's ``voxel_down_sample`` of ``points`` at ``voxel`` and at ``source_voxel``
        (0: all the points): the same rows in the same order. ``fast``: one compiled call
        (:func:`odometry._kernels.down_sample_pair`, KISS-ICP's hash table replayed), KISS-ICP
        itself where that call gives up (and without numba)."""
        if fast and HAVE_NUMBA and points.dtype == np.float64 and points.ndim == 2 \
                and points.shape[1] == 3 and points.flags.c_contiguous:
            down, ok, down_s, ok_s = down_sample_pair(points, float(voxel), float(source_voxel))
            if ok and ok_s:
                return down, points if source_voxel <= 0 else down_s
        vector = self._vector(points)
        return (np.asarray(self._down_sample(vector, voxel)),
                points if source_voxel <= 0 else np.asarray(self._down_sample(vector, source_voxel)))

    def _accept(self, guess: Pose2D, pose_local: Pose2D, map_points: np.ndarray | None) -> Pose2D:
        """4. update KISS-ICP's threshold, map and last pose; return the world pose."""
        kiss = self._kiss
        T = pose_local.to_se3()
        if map_points is not None:
            if not self._fixed_threshold:  # (a fixed threshold ignores it)
                kiss.adaptive_threshold.update_model_deviation(guess.between(pose_local).to_se3())
            self._update_map(map_points, T)
            self._map_updates += 1
        # KISS-ICP's last_delta (read only by its own register_frame, never called here): the
        # planar step from the last pose, as a 4x4
        kiss.last_delta = self._last_local.between(pose_local).to_se3()
        kiss.last_pose = T
        if self._pending_ref is not None:
            self._ref = (self._pending_ref, pose_local)
        return self._anchor @ pose_local

    def _update_map(self, points: np.ndarray, T: np.ndarray) -> None:
        """KISS-ICP's ``VoxelHashMap.update`` (add the scan's points at pose ``T``, drop the
        voxels farther than ``max_range``), the second half only once the robot has moved
        ``map_remove_distance`` since it last ran. The points are transformed by numpy's
        matmul (:func:`odometry._glue.transform_reference`), or by one compiled call that
        gives its bits and the forgetting's voxel keys with them (``_fast_map``)."""
        local_map, x, y = self._kiss.local_map, float(T[0, 3]), float(T[1, 3])
        d = self.config.map_remove_distance
        far = d <= 0.0 or self._removed_at is None or \
            math.hypot(x - self._removed_at[0], y - self._removed_at[1]) >= d
        hits = self._hits
        if self._fast_map and points.dtype == np.float64 and points.ndim == 2 \
                and points.shape[1] == 3 and points.shape[0] >= 2 and T.dtype == np.float64 \
                and T.shape == (4, 4) and (hits is None or type(hits) is HitClock):
            # (numpy's matmul of one row is another BLAS call; a clock swapped in, such as
            # HitClockReference, is given the points as before)
            world = None
            now = -math.inf if self._last_stamp is None else self._last_stamp
            if hits is not None:
                world = hits.hit_transformed(points, T, now)
            elif not far:
                world = transform_keys(points, T, 0.0, _NO_KEYS)[0]
            if far:
                local_map.update(points, T)
                self._removed_at = (x, y)
            else:
                local_map.add_points(world)
            del local_map  # the map may be replaced (and the old one freed) below
            if hits is not None:
                self._forget_rebuild(now)
            return
        world = None
        if far:
            local_map.update(points, T)
            self._removed_at = (x, y)
        else:
            world = transform_reference(points, T)
            local_map.add_points(world)
        del local_map  # the map may be replaced (and the old one freed) below
        if self._hits is not None:
            self._forget(transform_reference(points, T) if world is None else world)

    def _forget(self, world: np.ndarray) -> None:
        """Record the voxels hit by the map points ``world`` just added; every
        ``map_forget_interval`` s of the run's clock, rebuild KISS-ICP's map from the voxels
        hit in the last ``map_forget_after`` s (:mod:`odometry.forget`)."""
        now = -math.inf if self._last_stamp is None else self._last_stamp
        self._hits.hit(world, now)
        self._forget_rebuild(now)

    def _forget_rebuild(self, now: float) -> None:
        """The second half of :meth:`_forget`: the rebuild, when one is due at ``now``."""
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
        The map is rebuilt from the points kept, in the map's own order (KISS-ICP's voxel
        insertion accepts the same points again, so the static voxels are unchanged)."""
        cfg, kiss = self.config, self._kiss
        pts = kiss.local_map.point_cloud()
        if pts.shape[0] == 0:
            return
        T = kiss.last_pose  # robot pose in the map frame
        R, t = T[:2, :2], T[:2, 3]
        local = (pts[:, :2] - t) @ R  # map → robot frame: Rᵀ (p − t)
        drop = seen_through(local, merged.bearing, merged.ranges, merged.valid,
                            cfg.map_prune_margin, merged.wraps)
        if cfg.map_prune_range > 0.0:
            drop &= np.hypot(local[:, 0], local[:, 1]) <= cfg.map_prune_range
        if cfg.map_prune_hits > 1:
            idx = np.flatnonzero(drop)
            rows = np.ascontiguousarray(pts[idx])
            seen, old = {}, self._seen
            for j, i in enumerate(idx):
                key = rows[j].tobytes()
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


def scan_arrays(merged: MergedScan, exclude: np.ndarray | None, min_range: float, max_range: float,
                normal_radius: float, fast: bool = True,
                ) -> tuple[np.ndarray, np.ndarray, tuple[float, float, np.ndarray]]:
    """``(keep, points, info)`` of a merged scan: the beams to register
    (:func:`odometry.registration.scan_points`), their points ``(m, 3)`` with z = 0 as KISS-ICP
    takes them, and :func:`odometry.registration.information_2d` of their ``xy``. ``fast``
    does it in one compiled call (:func:`odometry._kernels.scan_points_sums`, the same bits)
    when numba is there and the arrays are those of :func:`recordings.model.merge_scans`."""
    xy, valid, ranges = merged.xy, merged.valid, merged.ranges
    if fast and HAVE_NUMBA and xy.dtype == np.float64 and xy.ndim == 2 and xy.shape[1] == 2 \
            and valid.dtype == np.bool_ and ranges.dtype == np.float64:
        keep, points, a, b, c, count = scan_points_sums(
            xy, valid, ranges, _NO_EXCLUDE if exclude is None else exclude, float(min_range),
            float(max_range), float(normal_radius), 0.1)
        if points.shape[0] < 3:
            return keep, points, (0.0, 0.0, np.array([1.0, 0.0]))
        return keep, points, information_eigen(a, b, c, count)
    return scan_arrays_reference(merged, exclude, min_range, max_range, normal_radius)


def scan_arrays_reference(merged: MergedScan, exclude: np.ndarray | None, min_range: float,
                          max_range: float, normal_radius: float,
                          ) -> tuple[np.ndarray, np.ndarray, tuple[float, float, np.ndarray]]:
    """:func:`scan_arrays` in numpy, step by step (the reference of the compiled call)."""
    keep = scan_points(merged.xy, merged.valid, merged.ranges, exclude, min_range, max_range)
    xy = merged.xy[keep]
    points = np.column_stack((xy, np.zeros(xy.shape[0])))
    return keep, points, information_2d(xy, normal_radius)


_NO_EXCLUDE = np.zeros(0, dtype=bool)
_ZERO = (0.0, 0.0, 0.0)
_NO_KEYS = np.empty(0, dtype=np.int64)


def poses_for_run(run: Iterable[Frame], mode: str = "kiss", config: OdometryConfig | None = None,
                  ) -> Iterator[tuple[Frame, OdometryResult]]:
    """Register every frame of a run: yields ``(frame, result)`` in order."""
    odo = LaserOdometry(mode, config, source=getattr(run, "path", None))
    for frame in run:
        yield frame, odo.register(frame)
