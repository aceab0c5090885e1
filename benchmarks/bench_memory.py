"""What bounding KISS-ICP's map costs and changes (issue 8, memory bar).

    nice python benchmarks/bench_memory.py [--seed 3] [--duration 300] [--quality-seeds 7,8]

The memory itself is measured by ``benchmarks/bench_pipeline.py --skip speed,quality
--memory-truth no --long-frames 0`` (RSS every 1000 frames of a simulated hour) and diagnosed by
``benchmarks/diag_memory.py`` (glibc heap in use / free, KISS-ICP map points). This script prints,
measured side by side in one run:

1. **Odometry cost and map size** — two :class:`odometry.LaserOdometry` (``map_prune_interval``
   0 = KISS-ICP's map as it was, and the default) register the same frames of a simulated
   ``hall`` run, interleaved frame by frame; CPU time per frame (``time.thread_time``) of each,
   the ratio, the points in each map every 10 % of the run, the mean and largest distance of
   each trajectory from the true one.
2. **Tracking quality** — MOTA / IDF1 / leg recall of the whole pipeline (kiss + qftr + jpda) on
   simulated ``hall`` runs with map pruning off and on.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

PRUNE_INTERVAL = 100  # the "on" setting when the default is off (odometry.OdometryConfig)


def bench_odometry(seed: int, duration: float) -> None:
    from odometry import LaserOdometry, OdometryConfig
    from recordings.simulate import simulate

    run = simulate("hall", seed=seed, duration=duration)
    default = OdometryConfig()
    on = default.map_prune_interval or PRUNE_INTERVAL
    odos = {"off": LaserOdometry("kiss", dataclasses.replace(default, map_prune_interval=0)),
            f"every {on}": LaserOdometry("kiss", dataclasses.replace(default, map_prune_interval=on))}
    cpu = {k: 0.0 for k in odos}
    err: dict[str, list[float]] = {k: [] for k in odos}
    n = run.info.frames
    print(f"== 1. odometry on hall seed {seed}, {duration:g} s ({n} frames), map pruning off vs on, "
          f"interleaved frame by frame")
    print(f"  {'frames':>7s} " + " ".join(f"{'map pts ' + k:>16s}" for k in odos))
    warm = LaserOdometry("kiss", default)  # compile and load everything before timing
    for i, frame in enumerate(run):
        if i == 5:
            break
        warm.register(frame)
    for i, frame in enumerate(run):
        truth = np.asarray(frame.truth.robot_pose[:2])
        order = list(odos.items())
        for k, odo in (order if i % 2 else order[::-1]):  # alternate who goes first
            c = time.thread_time()
            pose = odo.register(frame).pose
            cpu[k] += time.thread_time() - c
            err[k].append(float(np.hypot(*(np.asarray(pose[:2]) - truth))))
        if (i + 1) % max(1, n // 10) == 0 or i + 1 == n:
            print(f"  {i + 1:7d} " + " ".join(f"{len(o._kiss.local_map.point_cloud()):16d}"
                                               for o in odos.values()), flush=True)
    for k, odo in odos.items():
        e = np.asarray(err[k])
        print(f"  pruning {k:>9s}: {1e3 * cpu[k] / n:.3f} ms CPU / frame; points pruned {odo.pruned}; "
              f"distance from the true trajectory mean {100 * e.mean():.2f} cm, max {100 * e.max():.2f} cm")
    a, b = cpu.values()
    print(f"  CPU ratio pruning on / off: {b / a:.3f}")


def bench_quality(seeds: list[int], duration: float) -> None:
    from odometry import OdometryConfig
    from recordings.simulate import simulate
    from tracker.pipeline import run_pipeline
    from tracker.settings import Config

    print(f"== 2. pipeline quality (kiss + qftr + jpda, default rules), hall {duration:g} s, "
          f"map pruning off vs on")
    print(f"  {'seed':>4s} {'pruning':>9s} {'MOTA':>6s} {'IDF1':>6s} {'state':>6s} {'prec':>6s} {'rec':>6s}")
    rows: dict[int, list[float]] = {0: [], OdometryConfig().map_prune_interval or PRUNE_INTERVAL: []}
    with tempfile.TemporaryDirectory(prefix="bench_memory_") as tmp:
        for seed in seeds:
            run = simulate("hall", seed=seed, duration=duration)
            for interval in rows:
                cfg = Config()
                cfg.sections["odometry"] = OdometryConfig(map_prune_interval=interval)
                m = run_pipeline(run, Path(tmp) / f"q{seed}_{interval}", cfg).metrics
                rows[interval].append(m["mota"])
                print(f"  {seed:4d} {interval or 'off':>9} {m['mota']:6.3f} {m['idf1']:6.3f} "
                      f"{m['state_accuracy']:6.3f} {m['precision']:6.3f} {m['recall']:6.3f}", flush=True)
    for interval, v in rows.items():
        print(f"  mean MOTA, pruning {interval or 'off'}: {np.mean(v):.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--quality-seeds", default="7,8")
    ap.add_argument("--quality-duration", type=float, default=60.0)
    ap.add_argument("--skip", default="", help="comma list of odometry, quality")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    if "odometry" not in skip:
        bench_odometry(args.seed, args.duration)
    if "quality" not in skip:
        bench_quality([int(s) for s in args.quality_seeds.split(",")], args.quality_duration)


if __name__ == "__main__":
    main()
