"""The simulator (DESIGN §8): scenario leg counts (paper Table 2), beam truth, noise, seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from recordings.model import CLASS_CODES, NO_RETURN, Frame
from recordings.simulate import SCENARIOS, SimulationError, raycast, simulate
from recordings.simulate.laser import LaserSpec, raycast_uniform

CLEAN = dict(range_noise=0.0, mixed_pixel_prob=0.0, dropout_prob=0.0)


def _runs(mask: np.ndarray) -> int:
    """Number of circular runs of True in a 1-D mask."""
    if mask.all():
        return 1
    starts = mask & ~np.roll(mask, 1)
    return int(starts.sum())


# ---- Table 2 of the paper ----------------------------------------------------------------
def test_office_leg_counts_match_usccoie():
    run = simulate("office", seed=3)
    assert abs(run.info.duration_s - 13.7) < 0.11
    legs_moving = 2 * run.crowd.moving.sum(axis=1)
    legs_static = 2 * (~run.crowd.moving).sum(axis=1)
    assert legs_moving.max() == 6
    assert legs_static.max() == 14
    assert not run.robot_moving().any()
    # the frames' truth agrees with the trajectories
    f = run.frame(40)
    assert sum(l.moving for l in f.truth.legs) == legs_moving[40]
    assert sum(not l.moving for l in f.truth.legs) == legs_static[40]


def test_hall_leg_counts_groups_and_robot_time_match_ufrei():
    run = simulate("hall", seed=5)
    assert abs(run.info.duration_s - 60.0) < 0.11
    legs_moving = 2 * run.crowd.moving.sum(axis=1)
    assert legs_moving.max() == 20
    assert run.crowd.moving.all(), "nobody stands still in the hall"
    sizes = [run.crowd.group_sizes(t) for t in range(len(run))]
    assert max(max(s.values()) for s in sizes) == 6
    assert all(sum(s.values()) == 10 for s in sizes)
    # groups merge and split: the partition into groups changes several times
    partitions = [tuple(sorted(s.values())) for s in sizes]
    changes = sum(a != b for a, b in zip(partitions[:-1], partitions[1:]))
    assert changes >= 3
    assert any(len(s) < len(sizes[0]) for s in sizes), "some merge happened"
    assert any(len(s) > len(sizes[0]) for s in sizes), "some split happened"
    frac = run.robot_moving().mean()
    assert 0.28 <= frac <= 0.42
    # a group walks together: members stay near their leader once formed (median distance)
    t = len(run) - 1
    lead = run.crowd.leader[t]
    d = np.hypot(*(run.crowd.pos[t] - run.crowd.pos[t, lead]).T)
    assert np.median(d[lead != np.arange(10)]) < 2.5 if (lead != np.arange(10)).any() else True


def test_moving_flag_is_speed_above_threshold():
    run = simulate("office", seed=2, duration=4)
    speed = np.hypot(run.crowd.vel[..., 0], run.crowd.vel[..., 1])
    assert np.array_equal(run.crowd.moving, speed > 0.1)
    assert speed[run.crowd.moving].min() >= 0.3 - 1e-9
    assert speed[~run.crowd.moving].max() < 0.06
    # the finite-difference speed of the body centre agrees
    fd = np.hypot(*np.diff(run.crowd.pos, axis=0).transpose(2, 0, 1)) * run.params.rate_hz
    walking = run.crowd.walking[1:] & run.crowd.walking[:-1]
    standing = ~run.crowd.walking[1:] & ~run.crowd.walking[:-1]
    assert np.median(fd[walking]) > 0.3
    assert fd[standing].max() < 0.1
    assert np.array_equal(run.crowd.walking, run.crowd.moving)


def test_corridor_is_long_straight_and_robot_drives_along_it():
    run = simulate("corridor", seed=1, duration=10)
    segs = run.world.segments
    assert len(run.world.circles) == 0
    lengths = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    assert lengths.max() >= 40.0 - 1e-9
    assert run.robot_moving().mean() > 0.7
    # the robot drives along the corridor axis (x in the world frame)
    assert run.robot_poses[-1, 0] > 3.0
    assert abs(run.robot_poses[:, 1]).max() < 0.05


# ---- beams ---------------------------------------------------------------------------------
def test_legs_appear_as_runs_of_beams_of_leg_width_at_the_leg():
    run = simulate("office", seed=4, duration=3, **CLEAN)
    checked = 0
    for i in (0, 10, 20, 30):
        f = run.frame(i)
        scan = f.scans[0]
        pts = scan.points_robot()
        rx, ry, rth = f.truth.robot_pose
        c, s = math.cos(rth), math.sin(rth)
        world = np.column_stack((rx + c * pts[:, 0] - s * pts[:, 1], ry + s * pts[:, 0] + c * pts[:, 1]))
        obj = f.truth.beam_object[0]
        for leg in f.truth.legs:
            hits = obj == leg.id
            assert hits.any() == leg.visible
            if not hits.any():
                continue
            assert _runs(hits) <= 2
            d = np.hypot(world[hits, 0] - leg.x, world[hits, 1] - leg.y)
            assert np.allclose(d, leg.radius, atol=1e-6)
            rng_leg = math.hypot(leg.x - rx, leg.y - ry)
            expected = 2 * math.asin(min(1.0, leg.radius / rng_leg)) / scan.angle_increment
            n = int(hits.sum())
            assert n <= expected + 1
            if _runs(hits) == 1 and n >= expected - 1:  # not occluded: spans the diameter
                p = world[hits]
                width = math.hypot(*(p[-1] - p[0])) if not hits[0] else None
                if width is not None:
                    assert width >= 2 * leg.radius - 3 * rng_leg * scan.angle_increment - 1e-6
                    checked += 1
    assert checked >= 10


def test_every_beam_has_a_consistent_truth():
    for name in SCENARIOS:
        run = simulate(name, seed=6, duration=1.0, lasers="dual" if name == "hall" else "360")
        for f in (run.frame(0), run.frame(-1)):
            moving = {l.id: l.moving for l in f.truth.legs}
            assert len(f.truth.beam_class) == len(f.scans) == len(f.truth.beam_object)
            for scan, cls, obj in zip(f.scans, f.truth.beam_class, f.truth.beam_object):
                assert cls.shape == obj.shape == scan.ranges.shape
                assert set(np.unique(cls)) <= {NO_RETURN, 0, 1, 2}
                assert np.array_equal(cls == NO_RETURN, ~scan.valid())
                assert np.array_equal(obj >= 0, cls >= 1)
                for o, c in zip(obj[obj >= 0], cls[obj >= 0]):
                    assert c == (CLASS_CODES["mp"] if moving[int(o)] else CLASS_CODES["sp"])
            m = f.merged()
            assert m.beam_class is not None and len(m.beam_class) == len(m)


def test_truth_is_in_the_world_frame_starting_at_the_robot():
    run = simulate("hall", seed=2, duration=20, **CLEAN)
    f0 = run.frame(0)
    assert f0.truth.frame == "world"
    assert f0.truth.robot_pose == (0.0, 0.0, 0.0)
    assert f0.odometry == (0.0, 0.0, 0.0)
    # a beam that hits a leg ends on that leg wherever the robot is
    f = run.frame(len(run) - 1)
    assert math.hypot(*f.truth.robot_pose[:2]) > 1.0
    m = f.merged()
    x, y, th = f.truth.robot_pose
    legs = {l.id: l for l in f.truth.legs}
    hit = np.flatnonzero(m.beam_object >= 0)
    assert hit.size > 10
    for j in hit:
        px = x + math.cos(th) * m.xy[j, 0] - math.sin(th) * m.xy[j, 1]
        py = y + math.sin(th) * m.xy[j, 0] + math.cos(th) * m.xy[j, 1]
        leg = legs[int(m.beam_object[j])]
        assert abs(math.hypot(px - leg.x, py - leg.y) - leg.radius) < 1e-6


def test_dual_lasers_front_and_rear_cover_the_circle():
    run = simulate("office", seed=1, duration=0.5, lasers="dual")
    f = run.frame(0)
    assert len(f.scans) == 2
    front, rear = f.scans
    assert front.beams == rear.beams == 381
    assert front.mount[0] > 0 > rear.mount[0]
    assert abs(rear.mount[2] - math.pi) < 1e-12
    m = f.merged()
    assert m.wraps
    assert np.ptp(m.bearing[m.valid]) > 2 * math.pi - 0.1
    assert [l.topic for l in run.info.lasers] == ["/scan_front", "/scan_rear"]


def test_default_laser_is_720_beams_over_360_degrees_at_10_hz():
    run = simulate("office", seed=1, duration=2)
    assert len(run) == 21
    f = run.frame(5)
    assert isinstance(f, Frame)
    assert f.scans[0].beams == 720
    assert abs(f.scans[0].angle_increment - math.radians(0.5)) < 1e-8
    assert f.merged().wraps
    assert abs(run.info.rate_hz - 10.0) < 1e-9
    assert run.info.lasers[0].beams == 720 and abs(run.info.lasers[0].fov_deg - 360) < 1e-9


# ---- sensor effects --------------------------------------------------------------------------
def test_range_noise_has_the_configured_sigma():
    run = simulate("office", seed=8, duration=1, range_noise=0.02, mixed_pixel_prob=0.0,
                   dropout_prob=0.0)
    err = []
    for i in range(len(run)):
        r = run.render(i).renders[0]
        ok = np.isfinite(r.exact)
        err.append(r.ranges[ok] - r.exact[ok])
    e = np.concatenate(err)
    assert abs(e.std() - 0.02) < 0.002
    assert abs(e.mean()) < 0.002


def test_mixed_pixels_and_dropouts_at_the_configured_rates():
    run = simulate("office", seed=9, duration=2, range_noise=0.0, mixed_pixel_prob=0.3,
                   dropout_prob=0.05)
    edges = mixed = drops = returned = 0
    for i in range(len(run)):
        r = run.render(i).renders[0]
        edges += r.edges
        mixed += int(r.mixed.sum())
        drops += int(r.dropout.sum())
        returned += int(np.isfinite(r.exact).sum())
        # a mixed pixel lies between the foreground and background ranges of its edge
        for j in np.flatnonzero(r.mixed & ~r.dropout):
            lo = min(r.exact[j - 1], r.exact[j], r.exact[(j + 1) % len(r.exact)])
            hi = max(r.exact[j - 1], r.exact[j], r.exact[(j + 1) % len(r.exact)])
            assert lo < r.ranges[j] < hi
        assert np.all(np.isnan(r.ranges[r.dropout]))
    assert edges > 500
    p_mixed = mixed / edges
    sd = math.sqrt(0.3 * 0.7 / edges)
    assert 0.3 - 0.05 - 4 * sd < p_mixed < 0.3 + 4 * sd  # adjacent edges share a beam: a bit fewer
    p_drop = drops / returned
    assert abs(p_drop - 0.05) < 4 * math.sqrt(0.05 * 0.95 / returned)


def test_no_return_beyond_range_max():
    run = simulate("corridor", seed=1, duration=0.5, range_max=8.0, **CLEAN)
    r = run.render(0).renders[0]
    scan = run.frame(0).scans[0]
    assert np.isinf(scan.ranges).sum() > 10
    assert np.all(scan.ranges[np.isfinite(scan.ranges)] <= 8.0)
    assert np.array_equal(np.isinf(r.exact), np.isinf(scan.ranges))


def test_raycast_matches_a_loop_reference():
    rng = np.random.default_rng(0)
    circles = np.column_stack((rng.uniform(-5, 5, (30, 2)), rng.uniform(0.02, 0.3, 30)))
    segs = rng.uniform(-6, 6, (20, 4))
    origin = np.array([0.1, -0.2])
    circles = circles[np.hypot(*(circles[:, :2] - origin).T) > circles[:, 2] + 0.05]
    angles = np.linspace(-math.pi, math.pi, 361)
    got, hit = raycast(origin, angles, circles, segs, 7.0)

    def ref(a: float) -> tuple[float, int]:
        dx, dy = math.cos(a), math.sin(a)
        best, who = math.inf, -1
        for k, (cx, cy, r) in enumerate(circles):
            fx, fy = origin[0] - cx, origin[1] - cy
            b = fx * dx + fy * dy
            disc = b * b - (fx * fx + fy * fy - r * r)
            if disc >= 0:
                t = -b - math.sqrt(disc)
                if 0 < t < best:
                    best, who = t, k
        for m, (x0, y0, x1, y1) in enumerate(segs):
            ex, ey = x1 - x0, y1 - y0
            den = dx * ey - dy * ex
            if abs(den) < 1e-12:
                continue
            px, py = x0 - origin[0], y0 - origin[1]
            t = (px * ey - py * ex) / den
            u = (px * dy - py * dx) / den
            if t > 0 and 0 <= u <= 1 and t < best:
                best, who = t, len(circles) + m
        if best > 7.0:
            return math.inf, -1
        return best, who

    for a, g, h in zip(angles, got, hit):
        r, w = ref(float(a))
        assert (math.isinf(r) and math.isinf(g)) or abs(r - g) < 1e-9
        assert w == h
    # the beam-culling version used for rendering agrees, full circle or not, wrapping or not
    for a0, inc, n in ((-math.pi, 2 * math.pi / 720, 720), (2.5, math.radians(0.5), 381),
                       (-1.0, math.radians(1.0), 400), (0.3, math.radians(0.25), 1440)):
        angles = a0 + inc * np.arange(n)
        r_u, h_u = raycast_uniform(origin, a0, inc, n, circles, segs, 7.0)
        for a, g, h in zip(angles, r_u, h_u):
            r, w = ref(float(a))
            assert (math.isinf(r) and math.isinf(g)) or abs(r - g) < 1e-9
            assert w == h


# ---- odometry --------------------------------------------------------------------------------
def test_wheel_odometry_drifts_while_moving_and_not_while_still():
    run = simulate("hall", seed=11, duration=30)
    moving = run.robot_moving()
    err = np.hypot(*(run.odometry[:, :2] - run.robot_poses[:, :2]).T)
    assert err[0] == 0.0
    still = np.flatnonzero(np.all(run.robot_poses[1:] == run.robot_poses[:-1], axis=1)) + 1
    assert len(still) > 0.4 * len(run)
    # standing still, the odometry does not change
    assert np.all(run.odometry[still] == run.odometry[still - 1])
    assert moving.any()
    first_move = int(np.flatnonzero(moving)[0])
    assert err[:first_move].max() == 0.0
    assert err[-1] > 0.02
    # the heading drifts as well
    dth = np.angle(np.exp(1j * (run.odometry[-1, 2] - run.robot_poses[-1, 2])))
    assert abs(dth) > 1e-3


def test_office_robot_odometry_stays_at_origin():
    run = simulate("office", seed=1, duration=3)
    assert np.all(run.odometry == 0.0)


# ---- seeding and the Run protocol ---------------------------------------------------------------
def test_same_seed_same_run_different_seed_different_run():
    a = simulate("hall", seed=7, duration=2)
    b = simulate("hall", seed=7, duration=2)
    c = simulate("hall", seed=8, duration=2)
    fa, fb, fc = a.frame(15), b.frame(15), c.frame(15)
    assert np.array_equal(fa.scans[0].ranges, fb.scans[0].ranges, equal_nan=True)
    assert fa.truth.legs == fb.truth.legs
    assert not np.array_equal(fa.scans[0].ranges, fc.scans[0].ranges, equal_nan=True)
    # iterating again gives the same frames
    first = [f.scans[0].ranges for f in a]
    second = [f.scans[0].ranges for f in a]
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(first, second))
    assert len(first) == len(a) == a.info.frames


def test_run_protocol():
    with simulate("office", seed=0, duration=1) as run:
        frames = list(run)
        assert [f.index for f in frames] == list(range(len(run)))
        stamps = [f.stamp for f in frames]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))
        assert run.info.has_truth and run.info.has_odometry
        assert run.path.startswith("sim:office")
    with pytest.raises(IndexError, match="out of range"):
        run.frame(len(run))


def test_scenario_parameters_are_options():
    run = simulate("office", seed=1, duration=1, n_static=2, group_sizes=(2, 1), max_group=2,
                   leg_radius=(0.06, 0.06))
    assert run.crowd.persons == 5
    assert np.all(run.crowd.leg_radius == 0.06)
    assert 2 * (~run.crowd.moving).sum(axis=1).max() == 4
    run = simulate("hall", seed=1, duration=1, n_moving=9)
    assert run.crowd.persons == 9 and max(run.crowd.group_sizes(0).values()) == 6
    for name, sc in SCENARIOS.items():
        params = sc.params()
        assert "duration" in params and "group_sizes" in params and sc.description


@pytest.mark.parametrize("kwargs, match", [
    (dict(scenario="mall"), "unknown scenario 'mall'"),
    (dict(scenario="office", people=3), "unknown simulation parameter.*'people'"),
    (dict(scenario="office", duration=-1.0), "'duration'=-1.0: must be a positive number"),
    (dict(scenario="office", dropout_prob=1.5), "'dropout_prob'=1.5: must be a probability"),
    (dict(scenario="office", lasers="triple"), "'lasers'='triple'"),
    (dict(scenario="hall", group_sizes=(7,)), "larger than max_group=6"),
    (dict(scenario="office", leg_radius=(0.08, 0.05)), "'leg_radius'"),
    (dict(scenario="office", seed=-1), "seed must be an integer >= 0"),
    (dict(scenario="office", rate_hz=float("nan")), "'rate_hz'=nan"),
])
def test_bad_parameters_are_clear_errors(kwargs, match):
    scenario = kwargs.pop("scenario")
    with pytest.raises(SimulationError, match=match):
        simulate(scenario, **kwargs)


def test_laser_spec_wraps():
    assert LaserSpec().wraps
    assert not LaserSpec(381, -math.radians(95), math.radians(0.5)).wraps


# ---- gait ---------------------------------------------------------------------------------------
def test_gait_stance_foot_is_planted_and_never_moves_backwards():
    from recordings.simulate.people import gait_offset

    v, f = 1.2, 1.8
    L = v / f
    t = np.linspace(0.0, 3 * 2 / f, 30001)  # three whole cycles
    for shift in (0.0, math.pi):
        foot = v * t + gait_offset(math.pi * f * t + shift, np.full_like(t, L))
        speed = np.diff(foot) / np.diff(t)
        assert speed.min() > -1e-6
        assert abs(np.mean(speed) - v) < 0.02
        assert (speed < 1e-6).mean() > 0.45  # planted about half of the time
    # the two legs are half a cycle apart: largest distance along the walk = the step length
    sep = np.abs(gait_offset(math.pi * f * t, np.full_like(t, L)) - gait_offset(math.pi * f * t + math.pi,
                                                                             np.full_like(t, L)))
    assert abs(sep.max() - L) < 0.05 * L


def test_simulated_walkers_plant_one_leg_at_a_time():
    run = simulate("hall", seed=3, duration=5, rate_hz=50)
    legs = run.crowd.legs
    leg_speed = np.hypot(*np.diff(legs, axis=0).transpose(3, 0, 1, 2)) * 50
    body = np.hypot(*np.diff(run.crowd.pos, axis=0).transpose(2, 0, 1)) * 50
    slow = leg_speed.min(axis=-1) / body
    assert (slow < 0.3).mean() > 0.7
    assert np.median(leg_speed.max(axis=-1) / body) > 1.5


def test_office_people_stop_and_go_keeping_the_counts():
    run = simulate("office", seed=1)
    w = run.crowd.walking
    stops = np.argwhere(w[:-1] & ~w[1:])
    starts = np.argwhere(~w[:-1] & w[1:])
    assert len(stops) >= 1 and len(stops) == len(starts)
    # a stop and a start happen at the same frame: the counts never change
    assert sorted(t for t, _ in stops) == sorted(t for t, _ in starts)
    assert np.all(2 * run.crowd.moving.sum(axis=1) == 6)
    assert np.all(2 * (~run.crowd.moving).sum(axis=1) == 14)
    # once stopped, the legs stay where they are (sway only)
    for t, p in stops:
        t1 = min(len(run) - 1, t + 6)
        if np.all(~w[t + 1:t1 + 1, p]):
            assert np.hypot(*(run.crowd.legs[t1, p] - run.crowd.legs[t + 1, p]).T).max() < 0.05
    # the truth follows: the person who stopped has static legs afterwards
    t, p = stops[0]
    f = run.frame(int(t) + 1)
    assert not f.truth.persons[p].moving
    assert all(not l.moving for l in f.truth.legs if l.person_id == p)
    assert not simulate("office", seed=1, duration=5, stop_go_interval=0.0).crowd.walking[:, 3:].any()


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_people_keep_out_of_walls_furniture_and_each_other(name):
    run = simulate(name, seed=2, duration=20)
    T, P, _ = run.crowd.pos.shape
    body, _ = run.world.nearest(run.crowd.pos.reshape(-1, 2))
    assert body.min() > 0.1
    assert not run.world.is_blocked(run.crowd.pos.reshape(-1, 2)).any()
    legs, _ = run.world.nearest(run.crowd.legs.reshape(-1, 2))
    assert (legs - np.tile(np.repeat(run.crowd.leg_radius, 2), T)).min() > -0.002
    d = np.hypot(*(run.crowd.pos[:, :, None] - run.crowd.pos[:, None]).transpose(3, 0, 1, 2))
    d[:, np.arange(P), np.arange(P)] = np.inf
    assert d.min() > 0.3
    # nobody's legs come near the lasers
    to_robot = np.hypot(*(run.crowd.legs - run.robot_poses[:, None, None, :2]).transpose(3, 0, 1, 2))
    assert to_robot.min() > 0.35


def test_a_run_pickles_for_worker_processes():
    import pickle

    run = simulate("hall", seed=1, duration=1)
    again = pickle.loads(pickle.dumps(run))
    assert np.array_equal(run.frame(7).scans[0].ranges, again.frame(7).scans[0].ranges, equal_nan=True)
    assert again.frame(7).truth.legs == run.frame(7).truth.legs


def test_world_clearance_matches_a_loop_reference():
    from recordings.simulate.world import WorldBuilder

    rng = np.random.default_rng(4)
    b = WorldBuilder("t")
    for x0, y0, x1, y1 in rng.uniform(-5, 5, (8, 4)):
        b.polyline([(x0, y0), (x1, y1)])
    for x, y in rng.uniform(-5, 5, (6, 2)):
        b.circle(float(x), float(y), float(rng.uniform(0.02, 0.3)), "bin")
    world = b.build()
    pts = rng.uniform(-6, 6, (50, 2))
    dist, normal = world.nearest(pts)
    for p, d, n in zip(pts, dist, normal):
        best, best_n = math.inf, None
        for x0, y0, x1, y1 in world.segments:
            ex, ey = x1 - x0, y1 - y0
            u = min(1.0, max(0.0, ((p[0] - x0) * ex + (p[1] - y0) * ey) / (ex * ex + ey * ey)))
            cx, cy = x0 + u * ex, y0 + u * ey
            dd = math.hypot(p[0] - cx, p[1] - cy)
            if dd < best:
                best, best_n = dd, ((p[0] - cx) / dd, (p[1] - cy) / dd)
        for cx, cy, r in world.circles:
            dd = math.hypot(p[0] - cx, p[1] - cy)
            if dd - r < best:
                best, best_n = dd - r, ((p[0] - cx) / dd, (p[1] - cy) / dd)
        assert abs(d - best) < 1e-12
        assert np.allclose(n, best_n, atol=1e-9)


def test_odometry_drift_does_not_depend_on_the_frame_rate():
    from recordings.simulate.robot import RobotParams, wheel_odometry

    def path(rate: float) -> np.ndarray:
        t = np.arange(0, 4.0 + 1e-9, 1 / rate)  # 2 s straight at 0.5 m/s, then a 90° arc
        s = np.minimum(t, 2.0) * 0.5
        th = np.clip(t - 2.0, 0, 2.0) * (math.pi / 4)
        x = s + np.where(t > 2, np.sin(th) * 0.5, 0.0)
        y = np.where(t > 2, (1 - np.cos(th)) * 0.5, 0.0)
        return np.column_stack((x, y, th))

    params = RobotParams()
    ends = {}
    for rate in (10.0, 100.0):
        truth = path(rate)
        errs = [wheel_odometry(truth, params, np.random.default_rng(k))[-1] - truth[-1] for k in range(300)]
        ends[rate] = np.array(errs)
    for rate, e in ends.items():
        pos = np.hypot(e[:, 0], e[:, 1])
        assert 0.005 < pos.mean() < 0.08, (rate, pos.mean())  # cm over ~1.8 m, as real odometry
    sd10 = ends[10.0].std(axis=0)
    sd100 = ends[100.0].std(axis=0)
    assert np.all(sd100 / sd10 > 0.75) and np.all(sd100 / sd10 < 1.33)


@pytest.mark.parametrize("lasers", ["360", "dual"])
def test_every_return_lies_on_the_world_or_a_leg(lasers):
    from recordings.model import transform_points

    run = simulate("hall", seed=4, duration=25, lasers=lasers, **CLEAN)
    moving = np.flatnonzero(run.robot_moving())
    for i in (int(moving[len(moving) // 2]), len(run) - 1):
        f = run.frame(i)
        m = f.merged()
        xy = transform_points(f.truth.robot_pose, m.xy[m.valid])
        d_world, _ = run.world.nearest(xy)
        legs = np.array([(l.x, l.y, l.radius) for l in f.truth.legs])
        d_legs = (np.hypot(xy[:, None, 0] - legs[None, :, 0], xy[:, None, 1] - legs[None, :, 1])
                  - legs[None, :, 2]).min(axis=1)
        assert np.all(np.minimum(np.abs(d_world), np.abs(d_legs)) < 1e-5)
        on_leg = m.beam_object[m.valid] >= 0
        assert np.all(np.abs(d_legs[on_leg]) < 1e-5)
