"""Simulated people: walking gait, groups that merge and split, static people with sway.

The crowd is a small social-force simulation (Helbing-style exponential repulsion from
walls, furniture, other people and the robot) stepped at ``dt`` ≤ 0.05 s:

* **Walkers** are organised in groups. A group's *leader* walks towards a waypoint drawn in
  the free space with a clear straight line of sight, and picks a new one on arrival (or
  when stuck). *Followers* hold a formation slot relative to their leader (rows of up to
  three abreast, 0.65 m apart, rows 0.8 m behind each other). Regrouping events (a Poisson
  process of mean interval ``regroup_interval``) either *merge* two groups (both leaders
  meet halfway, then one group joins the other; never above ``max_group`` people, and not
  within 8 s of a group's last change) or *split* a group (its last members leave with a new
  leader and waypoint). A walker's speed is kept
  in [``min_walk_speed``, ``max_walk_speed``].
* **Static people** stand at a fixed spot facing a random direction, feet apart, and sway
  (two slow sinusoids of ~1.5 cm amplitude: speed < 0.06 m/s).
* **Stop and go** (``stop_go_interval`` > 0, a Poisson process): a solo walker slows down to
  ``min_walk_speed`` for 1 s and stops where it is (its legs stay where they are), and at the
  same instant a static person starts walking to a waypoint — the numbers of moving and of
  static people never change, but people switch between the two.

**Moving** (the truth flag): a person is moving when the speed of its body centre is above
:data:`MOVING_SPEED` = 0.1 m/s. By construction walkers never go slower than 0.3 m/s and
static people never faster than 0.06 m/s, so the flag is never ambiguous.

**Legs** (two circles of radius ``leg_radius``): placed at ±``hip`` (≈ 0.1 m) beside the body
centre, perpendicular to the heading, and for walkers offset along the heading by the gait
(:func:`gait_offset`): the legs alternate (half a cycle apart) between stance (the foot
stays planted on the floor while the body passes over it) and swing (the foot overtakes the
body). ``L = v / f`` is the step length (the largest distance between the legs along the
walking direction) and the phase advances as ``dφ/dt = π f``, one step per half cycle, with
the step frequency ``f = step_hz·sqrt(v / 1.2)`` (1.8 steps/s and L ≈ 0.67 m at 1.2 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from recordings.simulate.world import World

__all__ = ["MOVING_SPEED", "CrowdParams", "Crowd", "gait_offset", "simulate_crowd"]

MOVING_SPEED = 0.1  # m/s: a person faster than this is "moving" (mp), else static (sp)

BODY_RADIUS = 0.22  # m, used for avoidance
MIN_CLEARANCE = 0.2  # m, hard limit from the centre of a person to an obstacle surface
ROBOT_RADIUS = 0.35  # m
LEG_REACH = 0.6  # m, farthest a leg surface gets from the body centre (keeps legs off the lasers)
REGROUP_SETTLE = 8.0  # s: a group that just split or merged does not merge again before this
SLOT_LATERAL = 0.65
SLOT_BEHIND = 0.8


@dataclass(frozen=True)
class CrowdParams:
    """Parameters of the crowd (see the module docstring)."""

    group_sizes: tuple[int, ...] = (1, 1, 1)
    n_static: int = 0
    walk_speed: float = 1.0
    walk_speed_sd: float = 0.15
    min_walk_speed: float = 0.3
    max_walk_speed: float = 1.9
    step_hz: float = 1.8
    leg_radius: tuple[float, float] = (0.05, 0.08)
    max_group: int = 6
    regroup_interval: float = 0.0  # s; 0 = groups never change
    stop_go_interval: float = 0.0  # s between swaps of a walker and a static person; 0 = never
    sway: float = 0.015  # m
    static_min_robot_distance: float = 1.0
    static_max_robot_distance: float = math.inf
    min_waypoint_distance: float = 3.0


@dataclass(frozen=True, eq=False)
class Crowd:
    """Trajectories of every person, sampled at the frames (map frame).

    Attributes
    ----------
    pos : (T, P, 2) body centres.
    vel : (T, P, 2) velocities (m/s).
    heading : (T, P) body heading (rad).
    moving : (T, P) bool, speed > MOVING_SPEED.
    legs : (T, P, 2, 2) leg centres (person, leg 0/1, xy).
    leg_radius : (P,) leg radius of each person.
    hip : (P,) lateral half-distance between the legs.
    walking : (T, P) bool, True while walking, False while standing.
    leader : (T, P) int, the leader of each walker's group (itself when leading), -1 static.
    """

    pos: np.ndarray
    vel: np.ndarray
    heading: np.ndarray
    moving: np.ndarray
    legs: np.ndarray
    leg_radius: np.ndarray
    hip: np.ndarray
    walking: np.ndarray
    leader: np.ndarray

    @property
    def persons(self) -> int:
        return int(self.walking.shape[1])

    def group_sizes(self, t: int) -> dict[int, int]:
        """Sizes of the walking groups at frame ``t`` (by leader id)."""
        lead = self.leader[t]
        ids, counts = np.unique(lead[lead >= 0], return_counts=True)
        return {int(i): int(c) for i, c in zip(ids, counts)}


def _slot(rank: int) -> tuple[float, float]:
    """Formation offset (ahead, left) of the member of rank ``rank`` (0 = leader)."""
    row, col = divmod(rank, 3)
    lateral = (0.0, SLOT_LATERAL, -SLOT_LATERAL)[col]
    return -SLOT_BEHIND * row, lateral


class _Crowd:
    """The stepping state of :func:`simulate_crowd`."""

    def __init__(self, world: World, params: CrowdParams, rng: np.random.Generator,
                 robot_xy: np.ndarray, dt: float) -> None:
        self.world = world
        self.p = params
        self.rng = rng
        self.dt = dt
        self.robot_xy = robot_xy
        sizes = [int(s) for s in params.group_sizes if int(s) > 0]
        self.n_walk = sum(sizes)
        self.P = self.n_walk + params.n_static
        P = self.P
        self.walking = np.zeros(P, dtype=bool)
        self.walking[: self.n_walk] = True
        self.leg_radius = rng.uniform(params.leg_radius[0], params.leg_radius[1], P)
        self.hip = rng.uniform(0.08, 0.12, P)
        self.pos = np.zeros((P, 2))
        self.vel = np.zeros((P, 2))
        self.phase = rng.uniform(0, 2 * math.pi, P)
        self.leader = np.full(P, -1, dtype=np.int64)
        self.members: dict[int, list[int]] = {}  # leader -> followers in rank order
        self.target = np.zeros((P, 2))
        self.pref = np.clip(rng.normal(params.walk_speed, params.walk_speed_sd, P),
                            max(params.min_walk_speed, 0.5), params.max_walk_speed)
        self.best_dist = np.full(P, np.inf)
        self.best_time = np.zeros(P)
        self.pending: list[tuple[int, int, np.ndarray, float]] = []
        self.last_change = np.full(P, -math.inf)  # when a group last split or merged (by leader)
        self.next_event = (rng.exponential(params.regroup_interval)
                           if params.regroup_interval > 0 else math.inf)
        # static people
        self.anchor = np.zeros((P, 2))
        self.facing = rng.uniform(-math.pi, math.pi, P)
        stance = rng.uniform(-0.08, 0.08, P)  # one foot slightly ahead
        self.stand_along = np.column_stack((stance, -stance))  # leg offsets along the facing
        self.sway_f = rng.uniform(0.1, 0.35, (P, 2))
        self.sway_ph = rng.uniform(0, 2 * math.pi, (P, 2))
        self.sway_t0 = np.zeros(P)  # time a person started standing
        self.next_swap = (rng.exponential(params.stop_go_interval)
                          if params.stop_go_interval > 0 else math.inf)
        self.slowing: tuple[int, int, float] | None = None  # (walker, stander, switch time)
        self._place(sizes)

    # ---- placement -------------------------------------------------------------------
    def _far_from_people(self, xy: np.ndarray, placed: list[np.ndarray], gap: float) -> np.ndarray:
        if not placed:
            return np.ones(len(xy), dtype=bool)
        q = np.asarray(placed)
        d = np.hypot(xy[:, None, 0] - q[None, :, 0], xy[:, None, 1] - q[None, :, 1])
        return d.min(axis=1) >= gap

    def _robot_dist(self, xy: np.ndarray) -> np.ndarray:
        r = self.robot_xy[:: max(1, len(self.robot_xy) // 200)]
        d = np.hypot(xy[:, None, 0] - r[None, :, 0], xy[:, None, 1] - r[None, :, 1])
        return d.min(axis=1)

    def _sample(self, n: int, clearance: float, placed: list[np.ndarray], gap: float,
                robot_min: float, robot_max: float = math.inf) -> np.ndarray:
        best = None
        for _ in range(60):
            c = self.world.sample_free(self.rng, 64)
            d, _ = self.world.nearest(c)
            rd = self._robot_dist(c)
            ok = (d >= clearance) & self._far_from_people(c, placed, gap) & (rd >= robot_min) & (rd <= robot_max)
            idx = np.flatnonzero(ok)
            if idx.size:
                return c[idx[0]]
            if best is None:
                best = c[int(np.argmax(d))]
        return best  # crowded world: the most open spot seen

    def _place(self, sizes: list[int]) -> None:
        placed: list[np.ndarray] = []
        k = 0
        for size in sizes:
            lead = k
            xy = self._sample(1, 0.9 if size > 1 else 0.5, placed, 1.6, 1.2)
            heading = self.rng.uniform(-math.pi, math.pi)
            c, s = math.cos(heading), math.sin(heading)
            self.members[lead] = []
            for rank in range(size):
                i = lead + rank
                ax, lat = _slot(rank)
                p = xy + np.array([c * ax - s * lat, s * ax + c * lat])
                d, _ = self.world.nearest(p[None, :])
                if d[0] < 0.3 or not self._far_from_people(p[None, :], placed, 0.5)[0]:
                    p = self._sample(1, 0.3, placed, 0.55, 1.0)
                self.pos[i] = p
                self.vel[i] = self.pref[lead] * np.array([c, s])
                self.leader[i] = lead
                if rank:
                    self.members[lead].append(i)
                placed.append(p)
            self.target[lead] = self._waypoint(self.pos[lead])
            k += size
        for i in range(self.n_walk, self.P):
            self.anchor[i] = self._sample(1, 0.45, placed, 0.8, self.p.static_min_robot_distance,
                                          self.p.static_max_robot_distance)
            self.pos[i] = self.anchor[i]
            placed.append(self.anchor[i])

    def _waypoint(self, frm: np.ndarray) -> np.ndarray:
        cand = self.world.sample_free(self.rng, 40)
        d, _ = self.world.nearest(cand)
        far = np.hypot(*(cand - frm).T) >= self.p.min_waypoint_distance
        order = np.argsort(-(d >= 0.6).astype(float) - far.astype(float), kind="stable")
        best, best_c = None, -math.inf
        for j in order[:12]:
            if d[j] < 0.4:
                continue
            lc = self.world.line_clearance(frm, cand[j])
            if lc >= 0.4 and far[j]:
                return cand[j]
            if lc > best_c:
                best, best_c = cand[j], lc
        return best if best is not None else cand[int(np.argmax(d))]

    # ---- regrouping ------------------------------------------------------------------
    def _leaders(self) -> list[int]:
        return sorted(self.members)

    def _busy(self) -> set[int]:
        busy = {a for a, _, _, _ in self.pending} | {b for _, b, _, _ in self.pending}
        if self.slowing is not None:
            busy.add(self.slowing[0])
        return busy

    # ---- stop and go -----------------------------------------------------------------
    def _start_swap(self, t: float) -> None:
        busy = self._busy()
        solo = [g for g in self._leaders() if not self.members[g] and g not in busy]
        standing = np.flatnonzero(~self.walking)
        if not solo or not len(standing):
            return
        w = solo[int(self.rng.integers(len(solo)))]
        st = int(standing[int(self.rng.integers(len(standing)))])
        self.slowing = (w, st, t + 1.0)

    def _finish_swap(self, t: float) -> None:
        assert self.slowing is not None
        w, st, _ = self.slowing
        self.slowing = None
        # the walker stops where it is; its legs stay where the gait left them
        legs, heading = self.legs()
        sp = float(np.hypot(*self.vel[w]))
        f = float(np.clip(self.p.step_hz * math.sqrt(sp / 1.2), 0.8, 2.4))
        L = np.array([sp / f])
        self.stand_along[w] = (float(gait_offset(self.phase[w:w + 1], L)[0]),
                               float(gait_offset(self.phase[w:w + 1] + math.pi, L)[0]))
        self.walking[w] = False
        self.anchor[w] = self.pos[w]
        self.facing[w] = heading[w]
        self.sway_t0[w] = t
        self.vel[w] = 0.0
        self.leader[w] = -1
        del self.members[w]
        # the static person starts walking
        self.walking[st] = True
        self.leader[st] = st
        self.members[st] = []
        # set off roughly the way it faces (of a few waypoints, the best aligned)
        face = np.array([math.cos(self.facing[st]), math.sin(self.facing[st])])
        best, best_cos = None, -2.0
        for _ in range(6):
            cand = self._waypoint(self.pos[st])
            d = cand - self.pos[st]
            cos = float(d @ face) / max(float(np.hypot(*d)), 1e-6)
            if cos > best_cos:
                best, best_cos = cand, cos
        self.target[st] = best
        d = self.target[st] - self.pos[st]
        self.vel[st] = self.p.min_walk_speed * d / max(float(np.hypot(*d)), 1e-6)
        self.phase[st] = math.pi / 2  # mid-stance: both legs beside the body
        self.best_dist[st] = np.inf
        self.best_time[st] = t

    def _regroup(self, t: float) -> None:
        busy = self._busy()
        leaders = [g for g in self._leaders() if g not in busy]
        splits = [g for g in leaders if self.members[g]]
        merges = []
        settled = [g for g in leaders if t - self.last_change[g] >= REGROUP_SETTLE]
        for ia, a in enumerate(settled):
            for b in settled[ia + 1:]:
                if len(self.members[a]) + len(self.members[b]) + 2 <= self.p.max_group:
                    merges.append((float(np.hypot(*(self.pos[a] - self.pos[b]))), a, b))
        do_merge = bool(merges) and (not splits or self.rng.random() < 0.5)
        if do_merge:
            merges.sort()
            _, a, b = merges[0]
            meet = 0.5 * (self.pos[a] + self.pos[b])
            d, _ = self.world.nearest(meet[None, :])
            if d[0] < 0.6 or min(self.world.line_clearance(self.pos[a], meet),
                                 self.world.line_clearance(self.pos[b], meet)) < 0.3:
                meet = self.pos[a].copy()
            self.pending.append((a, b, meet, t))
        elif splits:
            g = splits[int(self.rng.integers(len(splits)))]
            m = self.members[g]
            k = int(self.rng.integers(1, len(m) + 1))
            leaving = m[len(m) - k:]
            self.members[g] = m[: len(m) - k]
            new = leaving[0]
            self.members[new] = leaving[1:]
            for i in leaving:
                self.leader[i] = new
            self.target[new] = self._waypoint(self.pos[new])
            self.target[g] = self._waypoint(self.pos[g])
            self.best_dist[[g, new]] = np.inf
            self.best_time[[g, new]] = t
            self.last_change[[g, new]] = t

    def _merge_progress(self, t: float) -> None:
        keep = []
        for a, b, meet, t0 in self.pending:
            if float(np.hypot(*(self.pos[a] - self.pos[b]))) < 2.5:
                joined = [b] + self.members.pop(b)
                self.members[a].extend(joined)
                for i in joined:
                    self.leader[i] = a
                self.target[a] = self._waypoint(self.pos[a])
                self.best_dist[a] = np.inf
                self.best_time[a] = t
                self.last_change[a] = t
            elif t - t0 < 25.0:
                keep.append((a, b, meet, t0))
        self.pending = keep

    # ---- stepping --------------------------------------------------------------------
    def step(self, t: float, k: int) -> None:
        p, dt = self.p, self.dt
        if t >= self.next_event:
            self._regroup(t)
            self.next_event = t + self.rng.exponential(p.regroup_interval)
        if self.pending:
            self._merge_progress(t)
        if self.slowing is None and t >= self.next_swap:
            self._start_swap(t)
            self.next_swap = t + 1.0 + self.rng.exponential(p.stop_go_interval)
        if self.slowing is not None and t >= self.slowing[2]:
            self._finish_swap(t)
        pos, vel = self.pos, self.vel
        wi = np.flatnonzero(self.walking)
        si = np.flatnonzero(~self.walking)
        W = len(wi)
        # static people: anchor + sway (zero at the moment they started standing)
        if len(si):
            w = 2 * math.pi * self.sway_f[si]
            arg = w * (t - self.sway_t0[si, None]) + self.sway_ph[si]
            pos[si] = self.anchor[si] + p.sway * (np.sin(arg) - np.sin(self.sway_ph[si]))
            vel[si] = p.sway * w * np.cos(arg)
        if W == 0:
            return
        meet_of = {}
        for a, b, meet, _ in self.pending:
            meet_of[a] = meet
            meet_of[b] = meet
        v_des = np.zeros((self.P, 2))
        slow = self.slowing[0] if self.slowing is not None else -1
        for g in self._leaders():
            tgt = meet_of.get(g, self.target[g])
            dvec = tgt - pos[g]
            dist = float(np.hypot(*dvec))
            if g not in meet_of:
                if dist < 0.8 or t - self.best_time[g] > 5.0:
                    self.target[g] = self._waypoint(pos[g])
                    self.best_dist[g] = np.inf
                    self.best_time[g] = t
                    dvec = self.target[g] - pos[g]
                    dist = float(np.hypot(*dvec))
                if dist < self.best_dist[g] - 0.3:
                    self.best_dist[g] = dist
                    self.best_time[g] = t
            v_des[g] = (p.min_walk_speed if g == slow else self.pref[g]) * dvec / max(dist, 1e-6)
            sp = float(np.hypot(*vel[g]))
            h = math.atan2(vel[g][1], vel[g][0]) if sp > 1e-6 else 0.0
            c, s_ = math.cos(h), math.sin(h)
            for rank, i in enumerate(self.members[g], start=1):
                ax, lat = _slot(rank)
                slot = pos[g] + np.array([c * ax - s_ * lat, s_ * ax + c * lat])
                v_des[i] = vel[g] + 1.2 * (slot - pos[i])
        # forces
        pw = pos[wi]
        force = self.world.repulsion(pw, BODY_RADIUS, 1.2, 0.15)
        diff = pw[:, None, :] - pos[None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        dist[np.arange(W), wi] = np.inf
        mag = 1.0 * np.exp(-(dist - 2 * BODY_RADIUS) / 0.12)
        force += np.einsum("ij,ijk->ik", mag / np.maximum(dist, 1e-6), diff)
        r = self.robot_xy[k]
        rv = pw - r
        rd = np.hypot(rv[:, 0], rv[:, 1])
        force += (1.5 * np.exp(-(rd - BODY_RADIUS - ROBOT_RADIUS) / 0.2) / np.maximum(rd, 1e-6))[:, None] * rv
        vw = vel[wi]
        new_v = vw + (v_des[wi] + force - vw) * min(1.0, dt / 0.4)
        sp = np.hypot(new_v[:, 0], new_v[:, 1])
        old_sp = np.hypot(vw[:, 0], vw[:, 1])
        direction = np.where(sp[:, None] > 1e-6, new_v / np.maximum(sp, 1e-9)[:, None],
                             vw / np.maximum(old_sp, 1e-9)[:, None])
        sp = np.clip(sp, p.min_walk_speed, p.max_walk_speed)
        vel[wi] = direction * sp[:, None]
        pos[wi] += vel[wi] * dt
        self._constrain(r, wi)
        f = p.step_hz * np.sqrt(sp / 1.2)
        self.phase[wi] += math.pi * np.clip(f, 0.8, 2.4) * dt

    def _constrain(self, robot: np.ndarray, wi: np.ndarray) -> None:
        """Hard limits for the walkers ``wi``: out of obstacles, off the robot, not inside another person."""
        W = len(wi)
        pos = self.pos
        pw = pos[wi]
        d, n = self.world.nearest(pw)
        bad = d < MIN_CLEARANCE
        if bad.any():
            pw[bad] += n[bad] * (MIN_CLEARANCE - d[bad])[:, None]
        rv = pw - robot
        rd = np.hypot(rv[:, 0], rv[:, 1])
        lim = ROBOT_RADIUS + LEG_REACH
        near = rd < lim
        if near.any():
            pw[near] += (rv[near] / np.maximum(rd[near], 1e-6)[:, None]) * (lim - rd[near])[:, None]
        pos[wi] = pw
        diff = pw[:, None, :] - pos[None, :, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        dist[np.arange(W), wi] = np.inf
        lim_p = 0.4
        i, j = np.nonzero(dist < lim_p)
        for a, b in zip(wi[i], j):
            dv = pos[a] - pos[b]
            dd = max(float(np.hypot(*dv)), 1e-6)
            if dd >= lim_p:
                continue
            share = 0.5 if self.walking[b] else 1.0
            pos[a] += dv / dd * (lim_p - dd) * share

    def legs(self) -> tuple[np.ndarray, np.ndarray]:
        """Leg centres (P, 2, 2) and headings (P,) of the current state."""
        P = self.P
        wi = np.flatnonzero(self.walking)
        si = np.flatnonzero(~self.walking)
        heading = self.facing.copy()
        sp = np.hypot(self.vel[wi, 0], self.vel[wi, 1])
        heading[wi] = np.arctan2(self.vel[wi, 1], self.vel[wi, 0])
        c, s = np.cos(heading), np.sin(heading)
        fwd = np.column_stack((c, s))
        left = np.column_stack((-s, c))
        along0 = np.zeros(P)
        along1 = np.zeros(P)
        f = np.clip(self.p.step_hz * np.sqrt(sp / 1.2), 0.8, 2.4)
        L = sp / f
        along0[wi] = gait_offset(self.phase[wi], L)
        along1[wi] = gait_offset(self.phase[wi] + math.pi, L)
        along0[si] = self.stand_along[si, 0]
        along1[si] = self.stand_along[si, 1]
        legs = np.empty((P, 2, 2))
        legs[:, 0] = self.pos + left * self.hip[:, None] + fwd * along0[:, None]
        legs[:, 1] = self.pos - left * self.hip[:, None] + fwd * along1[:, None]
        # a swinging leg never enters a wall or furniture: push it back out
        flat = legs.reshape(-1, 2)
        for _ in range(3):  # (corners: out of one thing may be into the next)
            d, n = self.world.nearest(flat)
            gap = d - np.repeat(self.leg_radius, 2) - 0.005
            inside = gap < 0
            if not inside.any():
                break
            flat[inside] -= n[inside] * gap[inside, None]
        return flat.reshape(P, 2, 2), heading


def gait_offset(phase: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Offset of a leg along the walking direction, relative to the body centre.

    One step per half cycle of ``phase`` (rad). Stance (``phase mod 2π < π``): the foot is
    planted, so relative to a body moving at ``v = step · f`` the offset goes linearly from
    ``+step/2`` to ``-step/2``. Swing: the foot moves forward at ``2v (1 - cos 2πu)`` (zero at
    lift-off and touch-down, 4v at mid-swing), ``u`` the swing fraction, which brings the
    offset back to ``+step/2``: ``-step/2 + step·u - (step/π)·sin 2πu``.
    """
    psi = np.mod(phase, 2 * math.pi)
    stance = psi < math.pi
    u = np.where(stance, psi / math.pi, (psi - math.pi) / math.pi)
    st = step * (0.5 - u)
    sw = step * (-0.5 + u - np.sin(2 * math.pi * u) / math.pi)
    return np.where(stance, st, sw)


def simulate_crowd(world: World, params: CrowdParams, rng: np.random.Generator,
                   robot_xy: np.ndarray, dt: float, substeps: int) -> Crowd:
    """Run the crowd for ``len(robot_xy)`` steps of ``dt``, sampling every ``substeps``.

    ``robot_xy`` (S, 2) is the robot position at every step (people avoid it); the frames
    are the steps ``0, substeps, 2·substeps, …`` (S must be ``(T - 1)·substeps + 1``).
    """
    sim = _Crowd(world, params, rng, robot_xy, dt)
    S = robot_xy.shape[0]
    T = (S - 1) // substeps + 1
    P = sim.P
    pos = np.empty((T, P, 2))
    vel = np.empty((T, P, 2))
    heading = np.empty((T, P))
    legs = np.empty((T, P, 2, 2))
    leader = np.empty((T, P), dtype=np.int64)
    walking = np.empty((T, P), dtype=bool)
    sim.step(0.0, 0)
    for k in range(S):
        if k:
            sim.step(k * dt, k)
        if k % substeps == 0:
            t = k // substeps
            pos[t] = sim.pos
            vel[t] = sim.vel
            legs[t], heading[t] = sim.legs()
            leader[t] = sim.leader
            walking[t] = sim.walking
    speed = np.hypot(vel[..., 0], vel[..., 1])
    return Crowd(pos, vel, heading, speed > MOVING_SPEED, legs, sim.leg_radius, sim.hip,
                 walking, leader)
