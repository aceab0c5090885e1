"""Giving the C heap's free pages back (issue 8)."""

from __future__ import annotations

import numpy as np

from odometry import LaserOdometry, OdometryConfig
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
    np.testing.assert_array_equal(poses[0], poses[7])
