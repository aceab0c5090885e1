"""Forgetting the voxels of KISS-ICP's map that no scan hit for a while (issue 8, memory)."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from odometry import LaserOdometry, OdometryConfig, Pose2D
from odometry.errors import OdometryError
from odometry.forget import KEY_BITS, HitClock, rebuild_map, voxel_keys
from recordings.model import Frame, FrameTruth, LaserScan

from .conftest import ROOM, raycast


def _key_reference(p, voxel: float) -> int:
    """KISS-ICP's voxel ``floor(p / voxel)`` per axis, packed as :func:`voxel_keys` says."""
    off = 1 << (KEY_BITS - 1)
    cx, cy, cz = (int(math.floor(float(v) / voxel)) + off for v in p)
    return (cx << (2 * KEY_BITS)) | (cy << KEY_BITS) | cz


def _recent_reference(hits, now: float, after: float) -> list[int]:
    """The last hit of every voxel in a plain dict, then those hit at ``>= now - after``."""
    last: dict[int, float] = {}
    for points, clock, voxel in hits:
        for p in points:
            last[_key_reference(p, voxel)] = clock
    return sorted(k for k, c in last.items() if c >= now - after)


def test_voxel_keys_match_the_reference():
    rng = np.random.default_rng(3)
    pts = np.vstack([rng.uniform(-50, 50, (300, 3)),
                     [[0.0, 0.0, 0.0], [-0.1, 0.1, 0.0], [-1e-12, 0.0999999, 0.1], [0.3, -0.3, -0.0]]])
    got = voxel_keys(pts, 0.1)
    assert got.dtype == np.int64
    assert got.tolist() == [_key_reference(p, 0.1) for p in pts]
    # distinct cells give distinct keys, one cell one key
    cells = np.floor(pts / 0.1).astype(np.int64)
    assert len(np.unique(got)) == len(np.unique(cells, axis=0))


def test_voxel_keys_reject_bad_points():
    with pytest.raises(OdometryError, match="field 'points'.*expected \\(n, 3\\)"):
        voxel_keys(np.zeros((4, 2)), 0.1)
    with pytest.raises(OdometryError, match="field 'points'.*not finite"):
        voxel_keys(np.array([[np.nan, 0.0, 0.0]]), 0.1)
    with pytest.raises(OdometryError, match="more than 1048576 voxels"):
        voxel_keys(np.array([[2e5, 0.0, 0.0]]), 0.1)


def test_hit_clock_matches_the_reference():
    rng = np.random.default_rng(5)
    clock, hits, t = HitClock(0.1), [], 0.0
    logged: set[int] = set()
    since = 0
    for step in range(200):
        t += float(rng.choice([0.0, 0.1, 0.25]))  # repeated clocks too
        pts = rng.uniform(-2, 2, (int(rng.integers(0, 30)), 3))
        pts[:, 2] = 0.0
        clock.hit(pts, t)
        hits.append((pts, t, 0.1))
        if step % 17 == 16:
            after = float(rng.uniform(0.5, 4.0))
            got = clock.recent(t, after)
            want = _recent_reference(hits, t, after)
            assert got.tolist() == want
            assert len(clock) == len(want) > 0
            # expired: the voxels of the log (those kept last time and those hit since) not kept now
            known = logged | {_key_reference(q, 0.1) for pts_i, _, _ in hits[since:] for q in pts_i}
            assert clock.expired == len(known) - len(want) > 0
            logged, since = set(want), len(hits)
            assert np.all(np.diff(got) > 0)
    # the clock must not run backwards
    with pytest.raises(OdometryError, match="field 'clock'"):
        clock.hit(np.zeros((1, 3)), t - 1.0)


def test_rebuild_keeps_the_voxels_asked_for_with_their_points_in_order():
    from kiss_icp.mapping import VoxelHashMap

    def make():
        return VoxelHashMap(0.1, 30.0, 10)

    rng = np.random.default_rng(9)
    m = make()
    m.add_points(np.column_stack((rng.uniform(-3, 3, (2000, 2)), np.zeros(2000))))
    pts = m.point_cloud()
    keys = voxel_keys(pts, 0.1)
    keep_keys = np.unique(keys)[::3]
    new, dropped = rebuild_map(m, keep_keys, 0.1, make)
    assert new is not m
    want = pts[np.isin(keys, keep_keys)]
    assert dropped == len(pts) - len(want) > 0
    got = new.point_cloud()
    assert sorted(map(tuple, got)) == sorted(map(tuple, want))
    # each voxel keeps its points in the order they were added
    for k in keep_keys[:50]:
        assert np.array_equal(got[voxel_keys(got, 0.1) == k], want[voxel_keys(want, 0.1) == k])
    # nothing to drop: the same map object
    same, none = rebuild_map(m, np.unique(keys), 0.1, make)
    assert same is m and none == 0


def _frames(walls_of, n: int, dt: float = 0.1) -> list[Frame]:
    """A 720-beam laser standing still in ROOM; frame i sees ``walls_of(i)``. It stands off the
    origin, so that the room's walls (at whole metres) do not lie on voxel borders in its map."""
    inc = 2 * math.pi / 720
    angles = -math.pi + inc * np.arange(720)
    out = []
    for i in range(n):
        scan = LaserScan(i * dt, raycast(walls_of(i), (0.043, 0.027, 0.0), angles), -math.pi, inc, 0.05, 30.0)
        truth = FrameTruth("world", robot_pose=(0.0, 0.0, 0.0))
        out.append(Frame(i, i * dt, (scan,), (0.0, 0.0, 0.0), truth))
    return out


def _key_centre(key: int, voxel: float) -> tuple[float, float]:
    off, mask = 1 << (KEY_BITS - 1), (1 << KEY_BITS) - 1
    cx, cy = ((key >> (2 * KEY_BITS)) & mask) - off, ((key >> KEY_BITS) & mask) - off
    return (cx + 0.5) * voxel, (cy + 0.5) * voxel


def _map_keys(odo: LaserOdometry) -> set[int]:
    return set(voxel_keys(odo._kiss.local_map.point_cloud(), odo.config.voxel_size).tolist())


def test_a_voxel_hit_once_is_forgotten_and_the_walls_stay():
    box = np.array([[2.0, 1.0, 2.4, 1.0], [2.4, 1.0, 2.4, 1.4],
                    [2.4, 1.4, 2.0, 1.4], [2.0, 1.4, 2.0, 1.0]])
    with_box = np.vstack((ROOM, box))
    # the box is there for the first 5 frames (clock 0.0-0.4 s), then gone
    frames = _frames(lambda i: with_box if i < 5 else ROOM, 60)
    cfg = OdometryConfig(map_forget_after=2.0, map_forget_interval=0.5)
    odo = LaserOdometry("kiss", cfg)
    first_map = odo._kiss.local_map
    walls: set[int] = set()
    box_keys: set[int] = set()
    for f in frames:
        odo.register(f)
        if f.index == 4:
            # the box's voxels: centres within a voxel of the box's square
            for k in _map_keys(odo):
                c = _key_centre(k, cfg.voxel_size)
                (box_keys if 1.9 <= c[0] <= 2.5 and 0.9 <= c[1] <= 1.5 else walls).add(k)
            assert len(box_keys) >= 4 and len(walls) > 100
        if f.index == 24:  # clock 2.4 s: the box was hit 2.0 s ago, not yet forgotten
            assert box_keys <= _map_keys(odo)
        # (KISS-ICP settles 5 mm off, forgetting or not)
        assert np.allclose(odo.pose, (0.0, 0.0, 0.0), atol=1e-2)
    end = _map_keys(odo)
    assert walls <= end  # hit by every scan: kept
    assert not (box_keys & end)  # hit last at 0.4 s: gone by 0.4 + 2.0 + 0.5 s
    assert odo._kiss.local_map is not first_map and odo.forgotten > 0


def test_a_window_longer_than_the_run_changes_nothing(room_frames):
    poses = [(0.05 * i, 0.02 * i, 0.01 * i) for i in range(40)]
    frames = room_frames(poses, odometry=poses, noise=0.01, seed=2)
    out = []
    for cfg in (OdometryConfig(map_forget_after=0.0),
                OdometryConfig(map_forget_after=1e6, map_forget_interval=0.5)):
        odo = LaserOdometry("kiss", cfg)
        out.append((np.array([tuple(odo.register(f).pose) for f in frames]),
                    odo._kiss.local_map.point_cloud()))
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=0, atol=1e-9)


def _heap_in_use() -> int | None:
    class Mallinfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                    "fsmblks", "uordblks", "fordblks", "keepcost")]
    try:
        fn = ctypes.CDLL("libc.so.6").mallinfo2
    except (OSError, AttributeError):
        return None
    fn.restype = Mallinfo2
    return int(fn().uordblks) + int(fn().hblkhd)


def test_forgetting_frees_the_map_and_its_hash_table():
    if _heap_in_use() is None:
        pytest.skip("no glibc mallinfo2")
    odo = LaserOdometry("kiss", OdometryConfig(map_forget_after=5.0, map_forget_interval=1.0))
    i = np.arange(60000)
    # 60 000 voxels within max_range of the origin
    junk = np.column_stack(((i % 245) * 0.1 - 12.25, (i // 245) * 0.1 - 12.25, np.zeros(len(i))))
    wall = np.column_stack((0.05 + 0.1 * np.arange(20), np.full(20, -13.05), np.zeros(20)))  # 20 voxels
    odo._last_stamp = 0.0
    odo._update_map(np.vstack((junk, wall)), Pose2D())  # 60 020 voxels, hit at 0 s
    assert len(_map_keys(odo)) == 60020
    before = _heap_in_use()
    for t in (2.0, 4.0, 6.0):  # the wall is hit again; the last rebuild (6 s) forgets the junk
        odo._last_stamp = t
        odo._update_map(wall, Pose2D())
    after = _heap_in_use()
    assert len(_map_keys(odo)) == 20 and odo.forgotten == 60000
    # ≈ 256 B a voxel and a 131 072-bucket table: the heap in use falls by well over 10 MB
    assert before - after > 10e6


def test_forget_config_is_checked():
    with pytest.raises(OdometryError, match="map_forget_after"):
        OdometryConfig(map_forget_after=-1.0)
    with pytest.raises(OdometryError, match="map_forget_interval"):
        OdometryConfig(map_forget_interval=0.0)
    assert OdometryConfig.from_mapping({"map_forget_after": 60}).map_forget_after == 60


def test_stamps_out_of_order_or_missing_do_not_break_the_clock():
    """The clock is the largest stamp so far: a stamp going back or NaN does not run it back."""
    from dataclasses import replace

    frames = _frames(lambda i: ROOM, 40)
    stamps = [0.1 * i for i in range(40)]
    stamps[0] = math.nan  # no clock yet: the first map update is hit at -inf
    stamps[10], stamps[20] = 0.2, math.nan
    frames = [replace(f, stamp=s) for f, s in zip(frames, stamps)]
    odo = LaserOdometry("kiss", OdometryConfig(map_forget_after=1.0, map_forget_interval=0.5))
    flags = [odo.register(f).flags for f in frames]
    assert "stamp_not_increasing" in flags[10] and "stamp_not_increasing" in flags[20]
    assert odo._hits._clock == pytest.approx(3.9)
    assert len(_map_keys(odo)) > 100  # the room, hit by every scan, is kept
    assert np.allclose(odo.pose, (0.0, 0.0, 0.0), atol=1e-2)


def _awkward_points(rng, n: int, voxel: float) -> np.ndarray:
    """Random points with negative coordinates, points on exact voxel boundaries (and one ulp
    either side), -0.0, and points near the edge of the 21-bit key range."""
    pts = rng.uniform(-30, 30, (n, 3))
    cells = rng.integers(-300, 300, (n // 3, 3)).astype(float) * voxel  # k * voxel: a boundary or not, as rounding has it
    near = np.nextafter(cells, rng.choice([-np.inf, np.inf], cells.shape))
    edge = np.array([[-(2.0 ** 20) * voxel, (2.0 ** 20 - 1) * voxel, -0.0],
                     [np.nextafter(-(2.0 ** 20) * voxel, 0), 0.0, 1e-300], [-1e-300, -0.0, 0.0]])
    return np.vstack([pts, cells, near, edge])


@pytest.mark.parametrize("voxel", [0.1, 0.05, 0.3, 1.0 / 3.0])
def test_voxel_keys_of_awkward_points_match_the_definition(voxel):
    rng = np.random.default_rng(11)
    pts = _awkward_points(rng, 600, voxel)
    assert voxel_keys(pts, voxel).tolist() == [_key_reference(p, voxel) for p in pts]
    # float32, non-contiguous and empty input
    p32 = pts[:-3:2].astype(np.float32)
    assert voxel_keys(p32, voxel).tolist() == [_key_reference(p, voxel) for p in p32.astype(np.float64)]
    assert voxel_keys(np.asfortranarray(pts), voxel).tolist() == voxel_keys(pts, voxel).tolist()
    assert voxel_keys(np.empty((0, 3)), voxel).shape == (0,)


@pytest.mark.parametrize("bad", [[np.inf, 0.0, 0.0], [0.0, -np.inf, 0.0], [0.0, 0.0, np.nan],
                                 [2.0 ** 20 * 0.1 + 1e-6, 0.0, 0.0], [0.0, -(2.0 ** 20 + 1) * 0.1, 0.0]])
def test_voxel_keys_reject_points_off_the_key_range(bad):
    pts = np.vstack([np.zeros((5, 3)), [bad], np.ones((3, 3))])
    with pytest.raises(OdometryError, match="field 'points'.*not finite or lies more than 1048576"):
        voxel_keys(pts, 0.1)


@pytest.mark.parametrize("after", [0.5, 2.5, 6.0])
def test_hit_clock_over_many_folds_matches_the_reference(after):
    """Repeated keys across frames, repeated clocks, empty frames, many folds, voxels
    expiring and coming back (one window for the whole run, as in the odometry: a voxel
    dropped from the log stays dropped until it is hit again)."""
    rng = np.random.default_rng(17)
    clock, hits = HitClock(0.1), []
    walls = rng.uniform(-20, 20, (400, 3))
    walls[:, 2] = 0.0
    t, folds, expired = 0.0, 0, 0
    for step in range(600):
        t += float(rng.choice([0.0, 0.1, 0.1, 0.35]))
        kind = rng.integers(0, 4)
        if kind == 0:
            pts = np.empty((0, 3))
        elif kind == 1:  # the same walls, jittered: mostly repeated keys
            pts = walls + rng.normal(0, 0.02, walls.shape) * [1, 1, 0]
        else:  # junk on the floor, new keys, some exact boundaries
            pts = _awkward_points(rng, int(rng.integers(1, 30)), 0.1)[:-3]
        clock.hit(pts, t)
        hits.append((pts, t, 0.1))
        if step % 37 == 36 or step == 599:
            got = clock.recent(t, after)
            assert got.dtype == np.int64 and got.tolist() == _recent_reference(hits, t, after)
            folds, expired = folds + 1, expired + clock.expired
    assert folds > 10 and expired > 0 and len(clock) > 300
    assert clock.recent(t + 100.0, 1.0).size == 0 and clock.expired > 0  # a fold with nothing new


def test_hit_clock_reports_bad_points_when_folding():
    hc = HitClock(0.1)
    hc.hit(np.zeros((2, 3)), 0.0)
    hc.hit(np.array([[0.0, np.nan, 0.0]]), 1.0)  # accepted here ...
    hc.hit(np.ones((2, 3)), 2.0)
    for _ in range(2):  # ... and reported by every fold
        with pytest.raises(OdometryError, match="field 'points'.*not finite"):
            hc.recent(2.0, 10.0)
    with pytest.raises(OdometryError, match="field 'points'.*expected \\(n, 3\\)"):
        hc.hit(np.zeros((3, 2)), 3.0)
