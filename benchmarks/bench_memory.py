"""What bounding KISS-ICP's map (forgetting, pruning) costs and changes, side by side in one run.

    nice python benchmarks/bench_memory.py [--seed 3] [--duration 300] [--quality-seeds 7,8]
        [--settings "label:field=value,...;..."] [--logs mit-csail,fr079] [--skip odometry,quality,real]

Map settings are fields of :class:`odometry.OdometryConfig` (``label:field=value,field=value``,
separated by ``;``); the default config is always the first, and the default list adds
``no-forget`` (``map_forget_after=0``: KISS-ICP's map, bounded by ``max_range`` only) and
``prune`` (``map_prune_interval=100``). The process's RSS over a simulated hour is measured by
``benchmarks/bench_pipeline.py``; this script prints what drives it and what it costs:

1. **Map size and odometry cost**: one :class:`odometry.LaserOdometry` per setting registers the
   same frames of a simulated ``hall`` run, interleaved frame by frame (who goes first
   rotates): the points and voxels of each map every 10 % of the run (≈ 256 bytes a voxel,
   24 a point), the points forgotten / pruned, the CPU time per frame and its ratio to the
   default, the mean and largest distance of each trajectory from the true one.
2. **Tracking quality**: MOTA / IDF1 / state accuracy / precision / recall of the whole pipeline
   (kiss + qftr + jpda) on simulated ``hall`` runs, per setting.
3. **Real logs**: the Kümmerle relation errors of the odometry on the real SLAM logs, per
   setting (``bench_odometry.py``'s table).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.bench_odometry import bench_real, parse_settings  # noqa: E402

DEFAULT_SETTINGS = "no-forget:map_forget_after=0;prune:map_prune_interval=100"


def map_size(odo) -> tuple[int, int]:
    """(points, voxels) of an odometry's KISS-ICP map."""
    from odometry.forget import voxel_keys

    pts = odo._kiss.local_map.point_cloud()
    return len(pts), len(np.unique(voxel_keys(pts, odo.config.voxel_size)))


def bench_map(seed: int, duration: float, settings: dict) -> None:
    from odometry import LaserOdometry
    from recordings.simulate import simulate

    run = simulate("hall", seed=seed, duration=duration)
    odos = {label: LaserOdometry("kiss", cfg) for label, cfg in settings.items()}
    cpu = {k: 0.0 for k in odos}
    err: dict[str, list[float]] = {k: [] for k in odos}
    n = run.info.frames
    print(f"== 1. map size and odometry cost, hall seed {seed}, {duration:g} s ({n} frames), "
          f"interleaved frame by frame: points / voxels of each map")
    print(f"  {'frames':>7s} " + " ".join(f"{k:>20s}" for k in odos))
    order = list(odos.items())
    for i, frame in enumerate(run):
        truth = np.asarray(frame.truth.robot_pose[:2])
        frame.merged()
        r = i % len(order)
        for k, odo in order[r:] + order[:r]:  # rotate who goes first
            c = time.thread_time()
            pose = odo.register(frame).pose
            cpu[k] += time.thread_time() - c
            err[k].append(float(np.hypot(*(np.asarray(pose[:2]) - truth))))
        if (i + 1) % max(1, n // 10) == 0 or i + 1 == n:
            sizes = [map_size(o) for o in odos.values()]
            print(f"  {i + 1:7d} " + " ".join(f"{p:>11d} / {v:>6d}" for p, v in sizes), flush=True)
    first = cpu["default"]
    for k, odo in odos.items():
        e = np.asarray(err[k])
        print(f"  {k:>12s}: {1e3 * cpu[k] / n:.3f} ms CPU / frame (x{cpu[k] / first:.3f} of the "
              f"default); points forgotten {odo.forgotten}, pruned {odo.pruned}; distance from the "
              f"true trajectory mean {100 * e.mean():.2f} cm, max {100 * e.max():.2f} cm")


def bench_quality(seeds: list[int], duration: float, settings: dict) -> None:
    from recordings.simulate import simulate
    from tracker.app.pipeline import run_pipeline
    from tracker.app.settings import Config

    print(f"== 2. pipeline quality (kiss + qftr + jpda, default rules), hall {duration:g} s")
    print(f"  {'seed':>4s} {'setting':>12s} {'MOTA':>6s} {'IDF1':>6s} {'state':>6s} {'prec':>6s} {'rec':>6s}")
    rows: dict[str, list[float]] = {t: [] for t in settings}
    with tempfile.TemporaryDirectory(prefix="bench_memory_") as tmp:
        for seed in seeds:
            run = simulate("hall", seed=seed, duration=duration)
            for label, cfg in settings.items():
                config = Config()
                config.sections["odometry"] = cfg
                m = run_pipeline(run, Path(tmp) / f"q{seed}_{label}", config).metrics
                rows[label].append(m["mota"])
                print(f"  {seed:4d} {label:>12s} {m['mota']:6.3f} {m['idf1']:6.3f} "
                      f"{m['state_accuracy']:6.3f} {m['precision']:6.3f} {m['recall']:6.3f}", flush=True)
    for label, v in rows.items():
        print(f"  mean MOTA, {label}: {np.mean(v):.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--quality-seeds", default="7,8")
    ap.add_argument("--quality-duration", type=float, default=60.0)
    ap.add_argument("--settings", default=DEFAULT_SETTINGS,
                    help='map settings beside the default, "label:field=value,...;..."')
    ap.add_argument("--logs", default="mit-csail,fr079", help="real logs of section 3")
    ap.add_argument("--skip", default="", help="comma list of odometry, quality, real")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    settings = parse_settings(args.settings)
    if "odometry" not in skip:
        bench_map(args.seed, args.duration, settings)
    if "quality" not in skip:
        bench_quality([int(s) for s in args.quality_seeds.split(",")], args.quality_duration, settings)
    if "real" not in skip:
        print("== 3. real logs per map setting")
        bench_real([t for t in args.logs.split(",") if t], settings, 1)


if __name__ == "__main__":
    main()
