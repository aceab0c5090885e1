"""The scenarios: worlds, people and robot set-ups mirroring the paper's datasets (Table 2).

* ``office`` — like uscCoie: a 10 × 7 m information office with a counter, tables, chairs
  and bins; the robot stands still; crowded: 3 walkers (6 moving legs) and 7 people standing
  (14 static legs) at every instant, people switching between walking and standing every
  ~4 s (one stops as another starts); 13.7 s.
* ``hall`` — like uFrei: a 24 × 16 m hall with pillars, benches, bins and plant pots; 60 s,
  the robot drives a loop about a third of the time (3 bouts, ≈ 22 s); 10 walkers (20 moving
  legs) in groups of 6, 2, 1, 1 that merge and split (never more than 6 together); nobody
  stands still.
* ``corridor`` — a 40 m × 2.4 m corridor with straight, featureless parallel walls (hard for
  scan registration); the robot drives along it most of the 30 s, stopping once; 4 walkers.

Every parameter of :class:`SimParams` is an option of :func:`recordings.simulate.simulate`
and of ``qftrack simulate``; each scenario only changes some defaults.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from recordings.errors import RecordingError
from recordings.simulate.world import World, WorldBuilder

__all__ = ["SimulationError", "SimParams", "Scenario", "SCENARIOS", "resolve_params"]


class SimulationError(RecordingError):
    """A simulation was asked for with an unknown scenario or an invalid parameter."""


@dataclass(frozen=True)
class SimParams:
    """Every simulation parameter (units: s, m, m/s, Hz, probabilities in [0, 1]).

    Attributes
    ----------
    duration : run length (s); the run has ``round(duration * rate_hz) + 1`` frames.
    rate_hz : frame rate (Hz).
    lasers : ``"360"`` (one laser covering the circle) or ``"dual"`` (front + rear).
    resolution_deg : angle between beams (degrees); 0.5 → 720 beams for ``"360"``.
    range_max : beyond this a beam returns nothing (``inf``).
    range_noise : standard deviation of the Gaussian range noise (m).
    mixed_pixel_prob : probability of a mixed pixel at each depth edge.
    mixed_min_jump : smallest range jump between neighbouring beams that is a depth edge (m).
    dropout_prob : probability that a return is lost (NaN).
    group_sizes : sizes of the walking groups at the start (a solo walker is a group of 1).
    n_moving : when set, replaces ``group_sizes`` by that many walkers (scenario's grouping).
    n_static : people standing still.
    walk_speed, walk_speed_sd : preferred walking speed of group leaders, mean and sd (m/s).
    leg_radius : (min, max) of the uniform leg radius (m).
    max_group : the largest group allowed when groups merge.
    regroup_interval : mean time between merge/split events (s); 0 = never.
    stop_go_interval : mean time between stop-and-go swaps (s; a solo walker stops and, at the
        same instant, a static person starts walking); 0 = never.
    step_hz : step frequency at 1.2 m/s (steps per second).
    sway : amplitude of the sway of static people (m).
    robot_speed : robot speed while driving (m/s).
    moving_fraction : fraction of the run the robot drives.
    bouts : number of driving intervals.
    odom_scale_bias, odom_trans_noise, odom_rot_noise, odom_rot_bias, odom_rot_per_m :
        wheel-odometry drift model (see ``recordings.simulate.robot``): relative scale
        bias; m/√m; rad/√rad; rad/m; rad/√m.
    clutter : scale of the number of furniture items and bins (0 = none).
    start_stamp : time stamp of the first frame (s).
    """

    duration: float = 10.0
    rate_hz: float = 10.0
    lasers: str = "360"
    resolution_deg: float = 0.5
    range_max: float = 30.0
    range_noise: float = 0.01
    mixed_pixel_prob: float = 0.2
    mixed_min_jump: float = 0.1
    dropout_prob: float = 0.002
    group_sizes: tuple[int, ...] = (1, 1, 1)
    n_moving: int | None = None
    n_static: int = 0
    walk_speed: float = 1.0
    walk_speed_sd: float = 0.15
    leg_radius: tuple[float, float] = (0.05, 0.08)
    max_group: int = 6
    regroup_interval: float = 0.0
    stop_go_interval: float = 0.0
    step_hz: float = 1.8
    sway: float = 0.015
    robot_speed: float = 0.4
    moving_fraction: float = 0.0
    bouts: int = 3
    odom_scale_bias: float = 0.02
    odom_trans_noise: float = 0.02
    odom_rot_noise: float = 0.03
    odom_rot_bias: float = 0.01
    odom_rot_per_m: float = 0.02
    clutter: float = 1.0
    start_stamp: float = 0.0

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> SimulationError:
            return SimulationError(f"simulation parameter {name!r}={getattr(self, name)!r}: {why}")

        for name in ("duration", "rate_hz", "resolution_deg", "range_max", "step_hz", "walk_speed"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise bad(name, "must be a positive number")
        for name in ("range_noise", "mixed_min_jump", "walk_speed_sd", "regroup_interval",
                     "stop_go_interval", "sway",
                     "robot_speed", "odom_scale_bias", "odom_trans_noise", "odom_rot_noise",
                     "odom_rot_per_m", "clutter"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise bad(name, "must be a number >= 0")
        if not (isinstance(self.odom_rot_bias, (int, float)) and math.isfinite(self.odom_rot_bias)):
            raise bad("odom_rot_bias", "must be a finite number")
        if not (isinstance(self.start_stamp, (int, float)) and math.isfinite(self.start_stamp)):
            raise bad("start_stamp", "must be a finite number")
        for name in ("mixed_pixel_prob", "dropout_prob", "moving_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise bad(name, "must be a probability in [0, 1]")
        if self.lasers not in ("360", "dual"):
            raise bad("lasers", "must be '360' or 'dual'")
        if 360.0 / self.resolution_deg > 100000:
            raise bad("resolution_deg", "too fine (more than 100000 beams)")
        if self.duration * self.rate_hz > 1e6:
            raise bad("duration", "more than a million frames")
        if not isinstance(self.max_group, int) or self.max_group < 1:
            raise bad("max_group", "must be an integer >= 1")
        if not isinstance(self.bouts, int) or self.bouts < 0:
            raise bad("bouts", "must be an integer >= 0")
        if not isinstance(self.n_static, int) or not 0 <= self.n_static <= 200:
            raise bad("n_static", "must be an integer in [0, 200]")
        if self.n_moving is not None and (not isinstance(self.n_moving, int)
                                          or not 0 <= self.n_moving <= 200):
            raise bad("n_moving", "must be an integer in [0, 200]")
        gs = self.group_sizes
        if (not isinstance(gs, tuple) or not all(isinstance(g, int) and g >= 1 for g in gs)
                or sum(gs) > 200):
            raise bad("group_sizes", "must be a tuple of integers >= 1 (at most 200 people)")
        if any(g > self.max_group for g in gs):
            raise bad("group_sizes", f"a group is larger than max_group={self.max_group}")
        lr = self.leg_radius
        if (not isinstance(lr, tuple) or len(lr) != 2
                or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in lr)
                or not 0 < lr[0] <= lr[1] <= 0.2):
            raise bad("leg_radius", "must be (min, max) with 0 < min <= max <= 0.2 m")

    def walkers(self, largest: int) -> tuple[int, ...]:
        """The initial group sizes: ``group_sizes``, or ``n_moving`` split into groups."""
        if self.n_moving is None:
            return self.group_sizes
        out, left = [], self.n_moving
        first = True
        while left > 0:
            g = min(left, largest if first else min(2, largest))
            out.append(g)
            left -= g
            first = False
        return tuple(out)


PARAM_NAMES = tuple(f.name for f in dataclasses.fields(SimParams))


@dataclass(frozen=True)
class Scenario:
    """A named scenario: its default parameters and how to build its world and robot path."""

    name: str
    description: str
    defaults: Mapping[str, Any]
    build: Callable[[SimParams, np.random.Generator], tuple[World, np.ndarray, bool]] = field(repr=False)
    largest_group: int = 1  # grouping of n_moving walkers
    static_max_robot_distance: float = math.inf

    def params(self) -> dict[str, Any]:
        """Every parameter with this scenario's default."""
        base = dataclasses.asdict(SimParams())
        base.update(self.defaults)
        return base


def _count(n: float, clutter: float, rng: np.random.Generator) -> int:
    x = n * clutter
    return int(math.floor(x) + (rng.random() < x - math.floor(x)))


def _scatter(b: WorldBuilder, rng: np.random.Generator, n: int, box: tuple[float, float, float, float],
             place: Callable[[float, float], None], taken: list[tuple[float, float, float]],
             radius: float) -> None:
    """Place ``n`` items in ``box`` at least ``radius`` apart from items already taken."""
    x0, y0, x1, y1 = box
    for _ in range(n):
        for _try in range(50):
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
            if all(math.hypot(x - tx, y - ty) >= radius + tr for tx, ty, tr in taken):
                taken.append((x, y, radius))
                place(x, y)
                break


def _office(p: SimParams, rng: np.random.Generator) -> tuple[World, np.ndarray, bool]:
    b = WorldBuilder("office")
    W, H = 10.0, 7.0
    b.polyline([(0, 0), (W, 0), (W, H), (6.0, H), (6.0, H + 0.3), (4.8, H + 0.3), (4.8, H), (0, H)],
               closed=True)
    b.rect(8.2, 4.2, 9.99, 5.0, kind="counter", solid=True)  # information counter
    b.rect(0.01, 2.5, 0.6, 4.5, kind="cabinet", solid=True)
    robot = (3.0, 3.5)
    taken: list[tuple[float, float, float]] = [(robot[0], robot[1], 1.0), (9.1, 4.6, 1.0), (0.3, 3.5, 0.8)]
    _scatter(b, rng, _count(2, p.clutter, rng), (1.5, 1.0, 8.5, 6.0),
             lambda x, y: b.table(rng, x, y, 1.2, 0.7, angle=float(rng.choice([0.0, math.pi / 2]))),
             taken, 1.1)
    _scatter(b, rng, _count(6, p.clutter, rng), (0.8, 0.8, 9.2, 6.2),
             lambda x, y: b.table(rng, x, y, 0.42, 0.42, leg=(0.02, 0.03),
                                  angle=float(rng.uniform(0, math.pi)), kind="chair_leg"),
             taken, 0.45)
    _scatter(b, rng, _count(3, p.clutter, rng), (0.3, 0.3, 9.7, 6.7),
             lambda x, y: b.circle(x, y, float(rng.uniform(0.075, 0.125)), "bin"), taken, 0.3)
    _scatter(b, rng, _count(1, p.clutter, rng), (0.3, 0.3, 9.7, 6.7),
             lambda x, y: b.circle(x, y, 0.025, "coat_stand"), taken, 0.3)
    b.free_rect(0.5, 0.5, W - 0.5, H - 0.5)
    return b.build(), np.array([robot, (robot[0] + 1.0, robot[1])]), False


def _hall(p: SimParams, rng: np.random.Generator) -> tuple[World, np.ndarray, bool]:
    b = WorldBuilder("hall")
    W, H = 24.0, 16.0
    b.polyline([(0, 0), (10, 0), (10, -0.4), (12, -0.4), (12, 0), (W, 0), (W, H), (0, H)], closed=True)
    for x in (8.0, 16.0):
        for y in (5.0, 11.0):
            b.rect(x - 0.25, y - 0.25, x + 0.25, y + 0.25, kind="pillar", solid=True)
    b.rect(20.5, 13.5, 23.99, 15.99, kind="reception", solid=True)
    path = np.array([(4.0, 8.0), (12.0, 8.0), (20.0, 8.0), (20.0, 13.0 - 0.5), (12.0, 13.5),
                     (4.0, 13.0)])
    taken: list[tuple[float, float, float]] = [(8.0, 5.0, 0.6), (16.0, 5.0, 0.6), (8.0, 11.0, 0.6),
                                               (16.0, 11.0, 0.6), (22.2, 14.7, 1.8)]
    for x, y in path:
        taken.append((float(x), float(y), 1.2))
    for x, y in zip(np.linspace(4, 20, 9), np.full(9, 8.0)):
        taken.append((float(x), float(y), 1.0))
    _scatter(b, rng, _count(3, p.clutter, rng), (1.0, 0.6, 23.0, 1.0),
             lambda x, y: b.table(rng, x, y, 1.8, 0.45, leg=(0.03, 0.05), kind="bench_leg"), taken, 1.2)
    _scatter(b, rng, _count(4, p.clutter, rng), (0.3, 0.3, 23.7, 15.7),
             lambda x, y: b.circle(x, y, float(rng.uniform(0.075, 0.125)), "bin"), taken, 0.4)
    _scatter(b, rng, _count(3, p.clutter, rng), (0.5, 0.5, 23.5, 15.5),
             lambda x, y: b.circle(x, y, float(rng.uniform(0.15, 0.25)), "plant_pot"), taken, 0.6)
    _scatter(b, rng, _count(2, p.clutter, rng), (2.0, 14.5, 19.0, 15.3),
             lambda x, y: b.table(rng, x, y, 0.8, 0.8, leg=(0.03, 0.05)), taken, 0.8)
    b.free_rect(0.6, 0.6, W - 0.6, H - 0.6)
    return b.build(), path, True


def _corridor(p: SimParams, rng: np.random.Generator) -> tuple[World, np.ndarray, bool]:
    b = WorldBuilder("corridor")
    L, h = 40.0, 1.2
    b.rect(0.0, -h, L, h)
    b.free_rect(0.8, -0.75, L - 0.8, 0.75)
    return b.build(), np.array([(2.0, 0.0), (L - 2.0, 0.0)]), False


SCENARIOS: dict[str, Scenario] = {
    "office": Scenario(
        "office", "information office like uscCoie: static robot, 3 walkers and 7 people standing",
        {"duration": 13.7, "group_sizes": (1, 1, 1), "n_static": 7, "walk_speed": 0.9,
         "moving_fraction": 0.0, "regroup_interval": 0.0, "stop_go_interval": 4.0},
        _office, largest_group=1, static_max_robot_distance=6.5),
    "hall": Scenario(
        "hall", "hall like uFrei: robot drives a third of 60 s, 10 walkers in groups that merge and split",
        {"duration": 60.0, "group_sizes": (6, 2, 1, 1), "n_static": 0, "walk_speed": 1.1,
         "moving_fraction": 22.0 / 60.0, "bouts": 3, "regroup_interval": 6.0, "robot_speed": 0.4},
        _hall, largest_group=6),
    "corridor": Scenario(
        "corridor", "long featureless corridor: robot drives along it, 4 walkers",
        {"duration": 30.0, "group_sizes": (1, 2, 1), "n_static": 0, "walk_speed": 1.1,
         "moving_fraction": 0.85, "bouts": 2, "regroup_interval": 0.0, "robot_speed": 0.6,
         "clutter": 0.0},
        _corridor, largest_group=2),
}


def resolve_params(scenario: str, duration: float | None, params: Mapping[str, Any]) -> tuple[Scenario, SimParams]:
    """The scenario and its full parameter set, defaults overridden by ``params``."""
    if scenario not in SCENARIOS:
        raise SimulationError(f"unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)})")
    sc = SCENARIOS[scenario]
    unknown = sorted(set(params) - set(PARAM_NAMES))
    if unknown:
        raise SimulationError(f"unknown simulation parameter(s) {', '.join(map(repr, unknown))} "
                              f"(known: {', '.join(PARAM_NAMES)})")
    values = dict(sc.defaults)
    values.update(params)
    if duration is not None:
        values["duration"] = duration
    for key in ("group_sizes", "leg_radius"):
        if isinstance(values.get(key), list):
            values[key] = tuple(values[key])
    if isinstance(values.get("lasers"), int):
        values["lasers"] = str(values["lasers"])
    for key in ("max_group", "bouts", "n_static", "n_moving"):
        v = values.get(key)
        if isinstance(v, float) and v.is_integer():
            values[key] = int(v)
    try:
        return sc, SimParams(**values)
    except TypeError as exc:  # a value of the wrong type for a comparison
        raise SimulationError(f"invalid simulation parameters: {exc}") from None
