"""``simulate(scenario, seed=..., **params) -> SimRun``: a seeded, re-iterable simulated run.

Construction simulates the motion (robot, odometry, people) once; the scans are
ray-cast lazily, frame by frame, each frame with its own random stream derived from
``(seed, frame index)``, so iterating again (or asking for one frame with
:meth:`SimRun.frame`) gives identical frames.

Frames: the run's "world" frame is the robot's true pose at the first frame, so the
truth, the wheel odometry (which starts at (0, 0, 0)) and a scan-registration odometry
that starts at the first frame all share one frame at the start.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Iterator

import numpy as np

from recordings.model import CLASS_CODES, Frame, FrameTruth, LaserInfo, LaserScan, LegTruth, PersonTruth, RunInfo
from recordings.simulate.laser import LaserSpec, ScanRender, default_lasers, render_scan
from recordings.simulate.people import Crowd, CrowdParams, simulate_crowd
from recordings.simulate.robot import RobotParams, compose, robot_trajectory, stop_go_schedule, wheel_odometry
from recordings.simulate.scenarios import Scenario, SimParams, resolve_params
from recordings.simulate.world import World

__all__ = ["SimRun", "SimFrame", "simulate"]

MAX_STEP = 0.05  # s, largest step of the motion simulation


def _inverse(p: tuple[float, float, float]) -> tuple[float, float, float]:
    c, s = math.cos(p[2]), math.sin(p[2])
    return (-c * p[0] - s * p[1], s * p[0] - c * p[1], -p[2])


def _apply(pose: tuple[float, float, float], xy: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x, y = xy[..., 0], xy[..., 1]
    return np.stack((pose[0] + c * x - s * y, pose[1] + s * x + c * y), axis=-1)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


@dataclass(frozen=True, eq=False)
class SimFrame:
    """One simulated frame with the renderer's details (for tests and diagnostics)."""

    frame: Frame
    renders: tuple[ScanRender, ...]  # per scan: exact ranges, mixed-pixel and dropout masks


class SimRun:
    """A simulated run: a :class:`recordings.model.Run` with full ground truth.

    Attributes
    ----------
    scenario : str
    seed : int
    params : SimParams
        The full parameter set used.
    world : World
        The static geometry in the run's world frame.
    lasers : tuple of LaserSpec
    crowd : Crowd
        People trajectories at the frames, world frame (``crowd.leader`` gives the groups).
    robot_poses : (T, 3) true robot poses (world frame).
    odometry : (T, 3) drifting wheel-odometry poses.
    stamps : (T,) frame times (s).
    """

    def __init__(self, scenario: Scenario, params: SimParams, seed: int) -> None:
        self.scenario = scenario.name
        self.seed = int(seed)
        self.params = params
        p = params
        ss = np.random.SeedSequence([self.seed, 0x51A])
        rng_world, rng_crowd, rng_robot, rng_odom = (np.random.default_rng(s) for s in ss.spawn(4))
        world_map, path, closed = scenario.build(p, rng_world)
        n_frames = int(round(p.duration * p.rate_hz)) + 1
        frame_dt = 1.0 / p.rate_hz
        sub = max(1, int(math.ceil(frame_dt / MAX_STEP - 1e-9)))
        dt = frame_dt / sub
        steps = (n_frames - 1) * sub + 1
        times = np.arange(steps) * dt
        rparams = RobotParams(speed=p.robot_speed, moving_fraction=p.moving_fraction, bouts=p.bouts,
                              scale_bias=p.odom_scale_bias, trans_noise=p.odom_trans_noise,
                              rot_noise=p.odom_rot_noise, rot_bias=p.odom_rot_bias,
                              rot_per_m=p.odom_rot_per_m)
        duration = (n_frames - 1) * frame_dt
        self.schedule = stop_go_schedule(duration, rparams, rng_robot)
        robot_map = robot_trajectory(path, closed, times, self.schedule, rparams)
        cparams = CrowdParams(group_sizes=p.walkers(scenario.largest_group), n_static=p.n_static,
                              walk_speed=p.walk_speed, walk_speed_sd=p.walk_speed_sd,
                              step_hz=p.step_hz, leg_radius=p.leg_radius, max_group=p.max_group,
                              regroup_interval=p.regroup_interval, sway=p.sway,
                              stop_go_interval=p.stop_go_interval,
                              static_max_robot_distance=scenario.static_max_robot_distance)
        crowd = simulate_crowd(world_map, cparams, rng_crowd, robot_map[:, :2], dt, sub)
        # the run's world frame: the robot's first pose
        T_wm = _inverse(tuple(robot_map[0]))
        self.world: World = world_map.transformed(T_wm)
        rp = robot_map[::sub]
        xy = _apply(T_wm, rp[:, :2])
        self.robot_poses = np.column_stack((xy, _wrap(rp[:, 2] + T_wm[2])))
        self.robot_poses[0] = (0.0, 0.0, 0.0)
        c, s = math.cos(T_wm[2]), math.sin(T_wm[2])
        vel = crowd.vel
        self.crowd = Crowd(_apply(T_wm, crowd.pos),
                           np.stack((c * vel[..., 0] - s * vel[..., 1], s * vel[..., 0] + c * vel[..., 1]), -1),
                           _wrap(crowd.heading + T_wm[2]), crowd.moving, _apply(T_wm, crowd.legs),
                           crowd.leg_radius, crowd.hip, crowd.walking, crowd.leader)
        self.odometry = wheel_odometry(self.robot_poses, rparams, rng_odom)
        # stamps on whole nanoseconds, as sec + nanosec * 1e-9 (what a ROS bag reads back)
        ns = int(round(p.start_stamp * 1e9)) + np.round(np.arange(n_frames) * (1e9 / p.rate_hz)).astype(np.int64)
        self.stamps = (ns // 1_000_000_000).astype(np.float64) + (ns % 1_000_000_000) * 1e-9
        self.lasers: tuple[LaserSpec, ...] = default_lasers(p.lasers, p.resolution_deg, p.range_max)
        # the same notation as ``qftrack examples sim:SCENARIO:SEED:DURATION``
        self.path = f"sim:{self.scenario}:{self.seed}:{(n_frames - 1) * frame_dt:g}"
        changed = {k: v for k, v in dataclasses.asdict(p).items()
                   if k != "duration" and v != scenario.params().get(k)}
        self.info = RunInfo(
            path=self.path, format="simulated",
            lasers=[LaserInfo(l.topic, l.frame_id, l.beams, round(math.degrees(abs(l.angle_increment) * l.beams), 4))
                    for l in self.lasers],
            frames=n_frames, start=float(self.stamps[0]), end=float(self.stamps[-1]),
            has_odometry=True, has_truth=True, truth_kind="beams",
            notes=[f"simulated scenario {self.scenario}, seed {self.seed}"
                   + (", " + ", ".join(f"{k}={v!r}" for k, v in changed.items()) if changed else "")])
        P = self.crowd.persons
        self._leg_ids = np.arange(2 * P, dtype=np.int32)
        self._leg_radius = np.repeat(self.crowd.leg_radius, 2)

    # ---- Run protocol ------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self.frame(i)

    def close(self) -> None:
        """Nothing to release (kept for the Run protocol)."""

    def __enter__(self) -> "SimRun":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"SimRun({self.scenario!r}, seed={self.seed}, frames={len(self)})"

    # ---- frames ------------------------------------------------------------------------
    def frame(self, i: int) -> Frame:
        """Frame ``i`` (0-based; negative counts from the end)."""
        return self.render(i).frame

    def render(self, i: int) -> SimFrame:
        """Frame ``i`` with the renderer's details (exact ranges, mixed pixels, dropouts)."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"{self.path}: frame {i} out of range (run has {n} frames)")
        i %= n
        p = self.params
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0xF4A, i]))
        pose = tuple(float(v) for v in self.robot_poses[i])
        legs = self.crowd.legs[i].reshape(-1, 2)
        moving = np.repeat(self.crowd.moving[i], 2)
        leg_cls = np.where(moving, CLASS_CODES["mp"], CLASS_CODES["sp"]).astype(np.int8)
        world = self.world
        circles = np.concatenate([np.column_stack((legs, self._leg_radius)), world.circles])
        obj = np.concatenate([self._leg_ids, np.full(len(world.circles), -1, np.int32)])
        cls = np.concatenate([leg_cls, np.full(len(world.circles), CLASS_CODES["so"], np.int8)])
        scans, renders = [], []
        for spec in self.lasers:
            lp = compose(pose, spec.mount)
            r = render_scan(spec, lp, circles, obj, cls, world.segments, rng, p.range_noise,
                            p.mixed_pixel_prob, p.mixed_min_jump, p.dropout_prob)
            renders.append(r)
            scans.append(LaserScan(float(self.stamps[i]), r.ranges, spec.angle_min, spec.angle_increment,
                                   spec.range_min, spec.range_max, spec.mount, spec.frame_id, spec.topic))
        seen = np.zeros(2 * self.crowd.persons, dtype=bool)
        for r in renders:
            o = r.beam_object[r.beam_object >= 0]
            seen[o] = True
        pos = self.crowd.pos[i]
        persons = tuple(PersonTruth(k, float(pos[k, 0]), float(pos[k, 1]), bool(self.crowd.moving[i, k]))
                        for k in range(self.crowd.persons))
        leg_truth = tuple(LegTruth(int(j), int(j // 2), float(legs[j, 0]), float(legs[j, 1]),
                                   bool(moving[j]), float(self._leg_radius[j]), bool(seen[j]))
                          for j in range(legs.shape[0]))
        truth = FrameTruth("world", persons, leg_truth, pose,
                           tuple(r.beam_class for r in renders), tuple(r.beam_object for r in renders))
        frame = Frame(i, float(self.stamps[i]), tuple(scans), tuple(float(v) for v in self.odometry[i]),
                      truth)
        return SimFrame(frame, tuple(renders))

    # ---- summaries ---------------------------------------------------------------------
    def robot_moving(self, threshold: float = 0.02) -> np.ndarray:
        """(T,) bool: the robot's true speed before each frame is above ``threshold`` m/s."""
        d = np.hypot(*np.diff(self.robot_poses[:, :2], axis=0).T) * self.params.rate_hz
        return np.concatenate([[False], d > threshold])


def simulate(scenario: str, *, seed: int = 0, duration: float | None = None, **params: Any) -> SimRun:
    """Simulate a run of ``scenario`` (``"office"``, ``"hall"``, ``"corridor"``).

    Parameters
    ----------
    scenario : name from :data:`recordings.simulate.SCENARIOS`.
    seed : everything (world clutter, people, robot, odometry, sensor noise) derives from it.
    duration : run length in seconds (default: the scenario's).
    **params : any field of :class:`recordings.simulate.SimParams` (e.g. ``n_static=3``,
        ``group_sizes=(3, 2)``, ``lasers="dual"``, ``range_noise=0.0``).

    Returns
    -------
    SimRun
        A re-iterable run of :class:`recordings.model.Frame` with full ground truth in the
        "world" frame (the robot's first pose).

    Raises
    ------
    SimulationError
        Unknown scenario or parameter, or an invalid value.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        from recordings.simulate.scenarios import SimulationError

        raise SimulationError(f"simulation seed must be an integer >= 0, got {seed!r}")
    sc, p = resolve_params(scenario, duration, params)
    return SimRun(sc, p, int(seed))
