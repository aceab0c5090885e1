"""What bounding KISS-ICP's map costs and changes (issue 8, memory bar).

    nice python benchmarks/bench_memory.py [--seed 3] [--duration 300] [--quality-seeds 7,8]
        [--settings off,i100,i100h3,i100h3r10] [--logs mit-csail,fr079] [--skip odometry,quality,real]

The memory itself is measured by ``benchmarks/bench_pipeline.py --skip speed,quality
--memory-truth no --long-frames 0`` (RSS every 1000 frames of a simulated hour) and diagnosed by
``benchmarks/diag_memory.py`` (glibc heap in use / free, KISS-ICP map points). This script prints,
measured side by side in one run, for each map setting (``off``: no pruning; ``default``: the
default :class:`odometry.OdometryConfig`; ``i<N>[h<k>][r<m>]``: prune every N map updates the
points seen through at k consecutive checks, within m metres of the robot):

1. **Odometry cost and map size** — one :class:`odometry.LaserOdometry` per setting registers the
   same frames of a simulated ``hall`` run, interleaved frame by frame (who goes first rotates);
   CPU time per frame (``time.thread_time``) of each, the ratio to the first setting, the points
   in each map every 10 % of the run, the mean and largest distance of each trajectory from the
   true one.
2. **Tracking quality** — MOTA / IDF1 / leg recall of the whole pipeline (kiss + qftr + jpda) on
   simulated ``hall`` runs, per setting.
3. **Real logs** — the Kümmerle relation errors (local and all) of the odometry on the real SLAM
   logs, per setting (the figures of ``bench_odometry.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DEFAULT_SETTINGS = "off,default,i100,i100h3,i100h3r10"


def parse_setting(text: str):
    """The :class:`odometry.OdometryConfig` of a setting name (see the module docstring)."""
    from odometry import OdometryConfig

    base = OdometryConfig()
    if text == "default":
        return base
    if text == "off":
        return dataclasses.replace(base, map_prune_interval=0)
    m = re.fullmatch(r"i(\d+)(?:h(\d+))?(?:r([\d.]+))?", text)
    if m is None:
        raise SystemExit(f"bench_memory: setting {text!r} is not off, default or i<N>[h<k>][r<m>]")
    return dataclasses.replace(base, map_prune_interval=int(m[1]), map_prune_hits=int(m[2] or 1),
                               map_prune_range=float(m[3] or 0.0))


def bench_odometry(seed: int, duration: float, settings: list[str]) -> None:
    from odometry import LaserOdometry, OdometryConfig
    from recordings.simulate import simulate

    run = simulate("hall", seed=seed, duration=duration)
    odos = {text: LaserOdometry("kiss", parse_setting(text)) for text in settings}
    cpu = {k: 0.0 for k in odos}
    err: dict[str, list[float]] = {k: [] for k in odos}
    n = run.info.frames
    print(f"== 1. odometry on hall seed {seed}, {duration:g} s ({n} frames), map settings "
          f"{', '.join(settings)}, interleaved frame by frame")
    print(f"  {'frames':>7s} " + " ".join(f"{'pts ' + k:>14s}" for k in odos))
    warm = LaserOdometry("kiss", OdometryConfig())  # compile and load everything before timing
    for i, frame in enumerate(run):
        if i == 5:
            break
        warm.register(frame)
    order = list(odos.items())
    for i, frame in enumerate(run):
        truth = np.asarray(frame.truth.robot_pose[:2])
        r = i % len(order)
        for k, odo in order[r:] + order[:r]:  # rotate who goes first
            c = time.thread_time()
            pose = odo.register(frame).pose
            cpu[k] += time.thread_time() - c
            err[k].append(float(np.hypot(*(np.asarray(pose[:2]) - truth))))
        if (i + 1) % max(1, n // 10) == 0 or i + 1 == n:
            print(f"  {i + 1:7d} " + " ".join(f"{len(o._kiss.local_map.point_cloud()):14d}"
                                               for o in odos.values()), flush=True)
    first = cpu[settings[0]]
    for k, odo in odos.items():
        e = np.asarray(err[k])
        print(f"  {k:>12s}: {1e3 * cpu[k] / n:.3f} ms CPU / frame (x{cpu[k] / first:.3f} of {settings[0]}); "
              f"points pruned {odo.pruned}; distance from the true trajectory mean "
              f"{100 * e.mean():.2f} cm, max {100 * e.max():.2f} cm")


def bench_quality(seeds: list[int], duration: float, settings: list[str]) -> None:
    from recordings.simulate import simulate
    from tracker.app.pipeline import run_pipeline
    from tracker.app.settings import Config

    print(f"== 2. pipeline quality (kiss + qftr + jpda, default rules), hall {duration:g} s, "
          f"map settings {', '.join(settings)}")
    print(f"  {'seed':>4s} {'setting':>12s} {'MOTA':>6s} {'IDF1':>6s} {'state':>6s} {'prec':>6s} {'rec':>6s}")
    rows: dict[str, list[float]] = {t: [] for t in settings}
    with tempfile.TemporaryDirectory(prefix="bench_memory_") as tmp:
        for seed in seeds:
            run = simulate("hall", seed=seed, duration=duration)
            for text in rows:
                cfg = Config()
                cfg.sections["odometry"] = parse_setting(text)
                m = run_pipeline(run, Path(tmp) / f"q{seed}_{text}", cfg).metrics
                rows[text].append(m["mota"])
                print(f"  {seed:4d} {text:>12s} {m['mota']:6.3f} {m['idf1']:6.3f} "
                      f"{m['state_accuracy']:6.3f} {m['precision']:6.3f} {m['recall']:6.3f}", flush=True)
    for text, v in rows.items():
        print(f"  mean MOTA, {text}: {np.mean(v):.3f}")


def bench_real(names: list[str], settings: list[str]) -> None:
    """Kümmerle relations of ``LaserOdometry("kiss")`` on the real SLAM logs, per setting."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_odometry import DATA, LOGS, load_frames, load_relations, rel_scores, trajectory

    print("== 3. real logs: Kümmerle relations per map setting (local t2 - t1 < 10 s | all)")
    print(f"  {'log':10s} {'setting':>12s} {'local m':>8s} {'local °':>8s} | {'all m':>7s} {'all °':>7s} | "
          f"{'CPU ms':>7s}")
    for name in names:
        frames = load_frames(DATA / LOGS[name])
        rel = load_relations(DATA / f"{name}.relations")
        for text in settings:
            P, dt, _ = trajectory(frames, "kiss", parse_setting(text))
            loc, every = rel_scores(frames, P, rel)
            print(f"  {name:10s} {text:>12s} {loc.trans_mean_m:8.4f} {loc.rot_mean_deg:8.3f} | "
                  f"{every.trans_mean_m:7.3f} {every.rot_mean_deg:7.2f} | {1e3 * dt:7.2f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--quality-seeds", default="7,8")
    ap.add_argument("--quality-duration", type=float, default=60.0)
    ap.add_argument("--settings", default=DEFAULT_SETTINGS,
                    help="comma list of map settings: off, default, i<interval>[h<hits>][r<range m>]")
    ap.add_argument("--logs", default="mit-csail,fr079", help="real logs of section 3")
    ap.add_argument("--skip", default="", help="comma list of odometry, quality, real")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    settings = [t for t in args.settings.split(",") if t]
    for t in settings:
        parse_setting(t)
    if "odometry" not in skip:
        bench_odometry(args.seed, args.duration, settings)
    if "quality" not in skip:
        bench_quality([int(s) for s in args.quality_seeds.split(",")], args.quality_duration, settings)
    if "real" not in skip:
        bench_real([t for t in args.logs.split(",") if t], settings)


if __name__ == "__main__":
    main()
