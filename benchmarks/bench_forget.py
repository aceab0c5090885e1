"""Map forgetting's bookkeeping (issue 8): HitClock (compiled) vs HitClockReference (numpy).

Plays /work/lead/fold_cost.py's load (700 wall points a frame, plus 30 junk points, 100 frames
between folds, 0.1 m voxels, one clock for the whole run) and times, interleaved in one run, CPU time per frame of ``hit`` + ``recent`` (the fold
every 100 frames) for both, after a warm-up; checks that both return the same keys, clocks and
``expired``; and times ``voxel_keys`` vs ``voxel_keys_reference`` on a map-sized cloud
(rebuild_map); then runs the odometry on the simulated hall (seed 3, 120 s, ``map_forget_after``
60 s, so the map is rebuilt) twice, frame by frame interleaved, once with the compiled bookkeeping
and once with the references, and prints the CPU time of ``register`` per frame for both and
whether the poses are bit-identical.
Usage: ``python benchmarks/bench_forget.py [rounds] [--no-odometry]``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from odometry.forget import HitClock, HitClockReference, voxel_keys, voxel_keys_reference


def play(hc, frames, t0):
    """CPU seconds of ``hit`` on every frame (clocks ``t0 + 0.1 k``) and of one ``recent``
    (window 60 s) at the end; the keys, clocks and ``expired`` it leaves."""
    t = time.process_time()
    for k, pts in enumerate(frames):
        hc.hit(pts, t0 + k * 0.1)
    t1 = time.process_time()
    keys = hc.recent(t0 + 10.0, 60.0).copy()
    t2 = time.process_time()
    return t1 - t, t2 - t1, keys, hc._last.copy(), hc.expired


def main(rounds: int = 20) -> None:
    rng = np.random.default_rng(0)
    walls = rng.uniform(-10, 10, (700, 3))
    walls[:, 2] = 0
    frames = [walls + rng.normal(0, 0.01, walls.shape) * [1, 1, 0] for _ in range(100)]
    play(HitClock(0.1), frames[:3], 0.0)  # compile / load the kernels
    # one clock of each kind for the whole run (as in the odometry); every round is 10 s of
    # frames: the walls plus 30 junk points a frame somewhere new (so that voxels expire)
    clocks = {"new": HitClock(0.1), "ref": HitClockReference(0.1)}
    times = {"new": [], "ref": []}
    expired = 0
    for r in range(rounds):
        junk = rng.uniform(-10, 10, (len(frames), 30, 3))
        junk[..., 2] = 0
        batch = [np.vstack([f, j]) for f, j in zip(frames, junk)]
        got = {}
        for name in ("new", "ref") if r % 2 else ("ref", "new"):
            th, tr, keys, last, exp = play(clocks[name], batch, 10.0 * r)
            times[name].append((th, tr))
            got[name] = (keys, last, exp)
        assert np.array_equal(got["new"][0], got["ref"][0]) and got["new"][2] == got["ref"][2]
        assert got["new"][1].tobytes() == got["ref"][1].tobytes()
        expired += got["new"][2]
    n = len(frames)
    for name in ("ref", "new"):
        th = np.median([a for a, _ in times[name]]) * 1e3
        tr = np.median([b for _, b in times[name]]) * 1e3
        print(f"{name}: hit {th / n:.4f} ms/frame, fold {tr:.3f} ms per {n} frames, "
              f"total {(th + tr) / n:.4f} ms/frame")
    ratio = (np.median([a + b for a, b in times["new"]]) / np.median([a + b for a, b in times["ref"]]))
    print(f"new/ref total ratio {ratio:.3f}; {rounds} folds, {len(got['new'][0])} keys at the end, "
          f"{expired} expired in all; keys, clocks and expired identical at every fold")
    cloud = np.concatenate(frames[:60])  # a map-sized cloud (42 000 points)
    tk = {"new": [], "ref": []}
    for r in range(rounds):
        for name, f in (("new", voxel_keys), ("ref", voxel_keys_reference)):
            t = time.process_time()
            k = f(cloud, 0.1)
            tk[name].append(time.process_time() - t)
        assert np.array_equal(voxel_keys(cloud, 0.1), voxel_keys_reference(cloud, 0.1))
    print(f"voxel_keys of {len(cloud)} points: ref {np.median(tk['ref']) * 1e3:.3f} ms, "
          f"new {np.median(tk['new']) * 1e3:.3f} ms (identical)")


def odometry(duration: float = 120.0) -> None:
    """Old (references) vs new bookkeeping inside LaserOdometry, interleaved frame by frame."""
    import dataclasses

    import odometry.forget as forget
    from odometry import LaserOdometry, OdometryConfig
    from recordings.simulate import simulate

    frames = [dataclasses.replace(f, truth=None) for f in simulate("hall", seed=3, duration=duration)]
    cfg = OdometryConfig(map_forget_after=60.0)
    new, ref = LaserOdometry("kiss", cfg), LaserOdometry("kiss", cfg)
    ref._hits = HitClockReference(cfg.voxel_size)
    fast_keys = forget.voxel_keys
    t_new = t_ref = 0.0
    same = True
    for i, f in enumerate(frames):
        f.merged()
        for which in ((0, 1) if i % 2 else (1, 0)):  # alternate who goes first
            if which == 0:
                t = time.thread_time()
                a = new.register(f)
                t_new += time.thread_time() - t
                continue
            forget.voxel_keys = voxel_keys_reference  # rebuild_map's keys, as before
            try:
                t = time.thread_time()
                b = ref.register(f)
                t_ref += time.thread_time() - t
            finally:
                forget.voxel_keys = fast_keys
        same &= np.array(a.pose).tobytes() == np.array(b.pose).tobytes() and a.flags == b.flags
    n = len(frames)
    print(f"odometry hall seed 3, {duration:.0f} s ({n} frames), map_forget_after 60: register "
          f"ref {t_ref / n * 1e3:.3f} ms/frame, new {t_new / n * 1e3:.3f} ms/frame "
          f"(difference {(t_ref - t_new) / n * 1e3:.4f}); points forgotten {new.forgotten} / "
          f"{ref.forgotten}; poses and flags bit-identical: {same}")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(int(args[0]) if args else 20)
    if "--no-odometry" not in sys.argv:
        odometry()
