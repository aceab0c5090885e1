"""Odometry settings against every accuracy figure of issue 3 and the cost, in one run.

    nice python benchmarks/sweep_odometry.py [--settings "sv03:source_voxel=0.03;sv10:source_voxel=0.1"]
        [--logs mit-csail,intel,fr079] [--sim-seeds 0,1] [--skip-sim] [--skip-real] [--repeat 1]
        [--pipeline-seeds 7,8] [--pipeline-duration 60]

Each setting is ``label:field=value,field=value`` (fields of :class:`odometry.OdometryConfig`;
an empty list of fields is the default config), settings separated by ``;``. For every
setting, printed side by side:

- simulated ``hall`` (walkers beside the robot) and ``corridor``, seeds ``--sim-seeds``:
  ATE (m) of ``kiss`` (and of ``wheel`` once, the bar: kiss < wheel), CPU ms per scan on hall;
- the real SLAM logs (``../shared/data/slam``): Kümmerle relation errors, local
  (t2 − t1 < 10 s) and all, translation m / rotation °, against the wheel odometry and plain
  KISS-ICP (measured here) and the README table (:data:`bench_odometry.TABLE`);
- the cost: process CPU ms per scan of the setting and of plain KISS-ICP on the same frames,
  interleaved setting by setting (each setting's pass is followed by a plain pass, the
  fastest of ``--repeat`` passes counts), and the ratio (target ≤ 1.3 on fr079).

- with ``--pipeline-seeds``: the pipeline's MOTA (``kiss`` odometry, default rules, JPDA;
  :func:`bench_pipeline.pipeline_once` on simulated ``hall`` runs, as ``bench_pipeline.py
  --skip speed,memory`` does) for every setting in the same process, so that the settings
  share the code of the other stages (which other engineers change at the same time).

A final table lists setting → each figure, with the verdict of every issue-3 bar (intel's
local rotation must also stay below the published plain KISS-ICP's 0.94°).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from odometry import OdometryConfig, Pose2D  # noqa: E402
from odometry.metrics import ate  # noqa: E402
from odometry.relations import load_relations  # noqa: E402

DEFAULT_SETTINGS = ("sv030:source_voxel=0.03;sv050:source_voxel=0.05;sv075:source_voxel=0.075;"
                    "sv100:source_voxel=0.1;sv150:source_voxel=0.15")


def parse_value(text: str):
    t = text.strip()
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    if t.lower() == "none":
        return None
    try:
        return int(t)
    except ValueError:
        return float(t)


def parse_settings(text: str) -> list[tuple[str, OdometryConfig]]:
    out = []
    for item in filter(None, (s.strip() for s in text.split(";"))):
        label, _, body = item.partition(":")
        fields = {}
        for kv in filter(None, (s.strip() for s in body.split(","))):
            k, _, v = kv.partition("=")
            fields[k.strip()] = parse_value(v)
        out.append((label.strip(), replace(OdometryConfig(), **fields)))
    return out


def timed(trajectory, frames: list, cfg: OdometryConfig, repeat: int) -> tuple:
    """``repeat`` registrations of ``frames`` with ``cfg``, each followed by plain KISS-ICP:
    (poses, flags, least CPU s per scan of ours, least CPU s per scan of plain KISS-ICP)."""
    costs, plains = [], []
    for _ in range(repeat):
        P, c, flags = trajectory(frames, "kiss", cfg)
        costs.append(c)
        plains.append(trajectory(frames, "plain")[1])
    return P, flags, min(costs), min(plains)


def main() -> int:
    # the issue-3 benchmark's loaders and scorers (a sibling script, on sys.path above)
    from bench_odometry import DATA, LOGS, TABLE, load_frames, rel_scores, trajectory

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--settings", default=DEFAULT_SETTINGS)
    ap.add_argument("--logs", default="mit-csail,intel,fr079")
    ap.add_argument("--sim-seeds", default="0,1")
    ap.add_argument("--skip-sim", action="store_true")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--pipeline-seeds", default="", help="hall seeds of the pipeline MOTA runs (none: skipped)")
    ap.add_argument("--pipeline-duration", type=float, default=60.0)
    a = ap.parse_args()
    settings = parse_settings(a.settings)
    repeat = max(1, a.repeat)
    table: dict[str, dict[str, float]] = {label: {} for label, _ in settings}
    ok: dict[str, bool] = {label: True for label, _ in settings}
    for label, cfg in settings:
        changed = {k: v for k, v in cfg.to_dict().items() if v != OdometryConfig().to_dict()[k]}
        print(f"setting {label}: {changed or 'default'}", flush=True)

    if not a.skip_sim:
        from recordings.simulate import simulate

        print("== simulated: ATE (m) ==", flush=True)
        for scenario in ("hall", "corridor"):
            for seed in (int(s) for s in a.sim_seeds.split(",") if s):
                frames = list(simulate(scenario, seed=seed))
                T = np.array([f.truth.robot_pose for f in frames])
                wheel = ate(trajectory(frames, "wheel")[0], T)
                print(f"{scenario} seed {seed}: wheel ATE {wheel:.4f}", flush=True)
                for label, cfg in settings:
                    P, _f, cost, plain = timed(trajectory, frames, cfg, repeat)
                    e = ate(P, T)
                    key = f"{scenario}{seed}"
                    table[label][f"ATE {key}"] = e
                    ok[label] &= e < wheel
                    if scenario == "hall":
                        table[label].setdefault("hall ms", []).append(1e3 * cost)
                        table[label].setdefault("hall plain ms", []).append(1e3 * plain)
                    print(f"  {label:8s} ATE {e:.4f} (< wheel {'YES' if e < wheel else 'NO'}); CPU ms/scan "
                          f"{1e3 * cost:.3f}, plain {1e3 * plain:.3f}", flush=True)

    if not a.skip_real:
        print("== real logs: relations local (t2 - t1 < 10 s) | all ==", flush=True)
        for name in (n for n in a.logs.split(",") if n):
            frames = load_frames(DATA / LOGS[name])
            rel = load_relations(DATA / f"{name}.relations")
            wl, _ = rel_scores(frames, trajectory(frames, "wheel")[0], rel)
            pP = trajectory(frames, "plain")[0]
            pl, pa = rel_scores(frames, pP, rel)
            print(f"{name}: wheel local {wl.trans_mean_m:.4f} m {wl.rot_mean_deg:.3f}°; plain local "
                  f"{pl.trans_mean_m:.4f} m {pl.rot_mean_deg:.3f}°, all {pa.trans_mean_m:.3f} m "
                  f"{pa.rot_mean_deg:.2f}°", flush=True)
            (tw, rw), (tp, rp) = TABLE[name]
            for label, cfg in settings:
                P, flags, cost, plain = timed(trajectory, frames, cfg, repeat)
                loc, every = rel_scores(frames, P, rel)
                ms, pms = 1e3 * cost, 1e3 * plain
                beats = (loc.trans_mean_m < min(wl.trans_mean_m, pl.trans_mean_m, tw, tp)
                         and loc.rot_mean_deg < min(wl.rot_mean_deg, pl.rot_mean_deg, rw, rp))
                ok[label] &= beats
                row = table[label]
                row[f"{name} loc m"], row[f"{name} loc °"] = loc.trans_mean_m, loc.rot_mean_deg
                row[f"{name} all m"], row[f"{name} all °"] = every.trans_mean_m, every.rot_mean_deg
                row[f"{name} ms"], row[f"{name} ratio"] = ms, ms / pms
                print(f"  {label:8s} local {loc.trans_mean_m:.4f} m {loc.rot_mean_deg:.3f}° | all "
                      f"{every.trans_mean_m:.3f} m {every.rot_mean_deg:.2f}° | CPU ms/scan {ms:.3f} "
                      f"plain {pms:.3f} ratio {ms / pms:.2f} | beats wheel, plain, table "
                      f"{'YES' if beats else 'NO'} | {flags}", flush=True)
    seeds = [int(x) for x in a.pipeline_seeds.split(",") if x]
    if seeds:
        import tempfile

        from bench_pipeline import make_config, pipeline_once, simulated

        print("== pipeline MOTA: hall, kiss / qftr / jpda ==", flush=True)
        with tempfile.TemporaryDirectory(prefix="sweep_odometry_") as tmp:
            for seed in seeds:
                frames, info, path = simulated(seed, a.pipeline_duration)
                for label, cfg in settings:
                    pc = make_config("kiss", "qftr", "jpda")
                    pc.sections["odometry"] = cfg
                    summary, _ = pipeline_once(frames, info, path, pc, Path(tmp), "quality")
                    m = summary.metrics
                    table[label].setdefault("MOTA", []).append(float(m["mota"]))
                    print(f"  seed {seed} {label:8s} MOTA {m['mota']:.3f} IDF1 {m['idf1']:.3f} leg precision "
                          f"{m['precision']:.3f} recall {m['recall']:.3f}", flush=True)
    print("== summary ==")
    for label, _ in settings:
        row = table[label]
        for k in ("hall ms", "hall plain ms", "MOTA"):
            if k in row:
                row[k] = float(np.mean(row[k]))
        if "hall ms" in row:
            row["hall ratio"] = row["hall ms"] / row["hall plain ms"]
        if "intel loc °" in row:
            ok[label] &= row["intel loc °"] < 0.94
        if "fr079 ratio" in row:
            row["fr079 ratio <= 1.3"] = float(row["fr079 ratio"] <= 1.3)
        print(f"{label:8s} " + "  ".join(f"{k} {v:.4f}" for k, v in row.items())
              + f"  | accuracy bars {'YES' if ok[label] else 'NO'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
