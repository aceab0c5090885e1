"""Giving the C heap's free pages back (issue 8)."""

from __future__ import annotations

import numpy as np
import pytest

from odometry import LaserOdometry, OdometryConfig, OdometryError
from odometry import heap
from recordings.simulate import simulate


def _rss_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return -1


def test_trim_gives_freed_small_blocks_back():
    if not heap.HAVE_MALLOC_TRIM:
        assert heap.trim_heap() is False
        return
    heap.trim_heap()
    # 60 MB of 40 KB blocks (below the mmap threshold: they live in the heap), every other one
    # freed and the last kept so that the heap cannot shrink from its top
    rng = np.random.default_rng(0)
    blocks = [np.ones(5000 + int(rng.integers(0, 10))) for _ in range(1500)]
    del blocks[::2]
    before = _rss_kb()
    heap.trim_heap()
    after = _rss_kb()
    assert after < before - 10_000  # more than 10 MB back (about 30 MB were freed)
    assert all(float(b[-1]) == 1.0 for b in blocks)  # the live blocks are intact


def test_trimming_does_not_change_the_poses(monkeypatch):
    calls = []
    real = heap.trim_heap
    monkeypatch.setattr("odometry.laser_odometry.trim_heap", lambda: calls.append(1) or real())
    frames = list(simulate("hall", seed=12, duration=3.0))
    poses = {}
    for interval in (0, 7):
        odo = LaserOdometry("kiss", OdometryConfig(heap_trim_interval=interval))
        poses[interval] = np.array([odo.register(f).pose for f in frames])
    assert len(calls) == len(frames) // 7
    np.testing.assert_allclose(poses[0], poses[7], rtol=0, atol=1e-9)


def _heap_in_use() -> float | None:
    """Bytes glibc's malloc has handed out (all arenas, mmapped blocks included), or None."""
    import ctypes

    class Mallinfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                     "usmblks", "fsmblks", "uordblks", "fordblks",
                                                     "keepcost")]
    try:
        libc = ctypes.CDLL("libc.so.6")
        fn = libc.mallinfo2
    except (OSError, AttributeError):
        return None
    fn.restype = Mallinfo2
    m = fn()
    return float(m.uordblks + m.hblkhd)


def _grid_points(first: int, n: int) -> np.ndarray:
    """n points in distinct 0.1 m voxels (the voxels first .. first + n - 1 of a 300-wide block)."""
    i = np.arange(first, first + n)
    return np.column_stack(((i % 300) * 0.1 + 0.05, (i // 300) * 0.1 + 0.05, np.zeros(n)))


def _largest_step(voxel_map, n: int, batch: int = 500) -> float:
    """The largest rise of the heap in use (bytes) over batches of new voxels up to n."""
    steps, prev = [], _heap_in_use()
    for first in range(0, n, batch):
        voxel_map.add_points(_grid_points(first, batch))
        now = _heap_in_use()
        steps.append(now - prev)
        prev = now
    return max(steps)


def test_reserved_map_does_not_rehash_and_keeps_its_points():
    from kiss_icp.mapping import VoxelHashMap

    plain, reserved = VoxelHashMap(0.1, 30.0, 10), VoxelHashMap(0.1, 30.0, 10)
    assert heap.reserve_map(reserved, 20_000) == 20_000
    assert reserved.empty()
    assert heap.reserve_map(reserved, 0) == 0
    if _heap_in_use() is not None:
        # 500 new voxels cost ≈ 150 KB; the doubling at 16 384 voxels alone costs ≈ 1.5 MB
        assert _largest_step(plain, 20_000) > 1.0e6
        assert _largest_step(reserved, 20_000) < 0.5e6
    else:
        for m in (plain, reserved):
            m.add_points(_grid_points(0, 20_000))
    a, b = plain.point_cloud(), reserved.point_cloud()
    assert a.shape == b.shape == (20_000, 3)
    np.testing.assert_array_equal(np.unique(a, axis=0), np.unique(b, axis=0))
    assert heap.reserve_map(reserved, 100) == 0  # a map with points is left alone


def test_reserving_the_map_does_not_change_the_poses():
    frames = list(simulate("hall", seed=12, duration=3.0))
    poses = {}
    for voxels in (0, 40_000):
        odo = LaserOdometry("kiss", OdometryConfig(map_reserve_voxels=voxels))
        poses[voxels] = np.array([odo.register(f).pose for f in frames])
    np.testing.assert_allclose(poses[0], poses[40_000], rtol=0, atol=1e-9)
    assert OdometryConfig().map_reserve_voxels == 0  # off by default (see OdometryConfig)


def test_map_reserve_voxels_is_checked():
    with pytest.raises(OdometryError, match="map_reserve_voxels"):
        OdometryConfig(map_reserve_voxels=-1)
    with pytest.raises(OdometryError, match="map_reserve_voxels"):
        OdometryConfig(map_reserve_voxels=2.5)
