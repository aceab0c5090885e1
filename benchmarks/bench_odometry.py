"""Odometry benchmark: wheel odometry, plain KISS-ICP and ours, measured side by side in one run.

    nice python benchmarks/bench_odometry.py [--logs mit-csail,intel,fr079] [--sim-seeds 0,1]
        [--skip-real] [--skip-sim] [--repeat N] [--settings "label:field=value,...;..."]
        [--against TREE] [--passes N] [--intel-increment]

1. Simulated ``hall`` (walkers in groups of up to 6 around the robot) and ``corridor``: ATE
   (m, SE(2)-aligned) of the wheel odometry, plain KISS-ICP, ours, and ours with the beams the
   truth says hit legs masked out (what the pipeline does with the detected legs).
2. Real SLAM logs (``../shared/data/slam``, Kümmerle relations, local = t2 − t1 < 10 s): the
   relation errors (local and all, translation m / rotation °) of the wheel odometry, plain
   KISS-ICP (voxel 0.1 m, the wheel step as its prediction, KISS-ICP's defaults otherwise) and
   ours on the same frames, the cost per scan (CPU time, the fastest of ``--repeat``
   interleaved passes) and the ratio ours / plain. With ``--settings`` every setting (fields
   of :class:`odometry.OdometryConfig`; the default config is always the first) gets its own
   row and its cost ratio to the default.
3. ``--against TREE``: ours against the odometry of another source tree (a git worktree of an
   older revision, say), each in a fresh process on the same frames (``PYTHONPATH=TREE``,
   only ``recordings.open_run`` / ``recordings.simulate`` / ``odometry.LaserOdometry`` are
   used, so any revision since issue 3 works), interleaved ``--repeat`` times: the figures of
   both and the cost ratio this tree / TREE.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from odometry import LaserOdometry, OdometryConfig, Pose2D  # noqa: E402
from odometry.metrics import LOCAL_SPAN_S, ate, relation_error  # noqa: E402
from odometry.relations import load_relations  # noqa: E402
from recordings.model import Frame, LaserScan  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "slam"
LOGS = {"mit-csail": "mit-csail.clf", "intel": "intel.sort.bag", "fr079": "fr079.sort.bag"}
# data README: local relations, translation (m) / rotation (deg)
TABLE = {"mit-csail": ((0.033, 2.88), (0.053, 1.67)), "intel": ((0.032, 1.70), (0.036, 0.94)),
         "fr079": ((0.065, 2.57), (0.060, 1.71))}


class PlainKiss:
    """KISS-ICP as it comes: ``KissICP.register_frame`` with the wheel step in ``last_delta``."""

    def __init__(self, voxel: float = 0.1) -> None:
        from kiss_icp.config import KISSConfig
        from kiss_icp.kiss_icp import KissICP

        cfg = KISSConfig()
        cfg.mapping.voxel_size = voxel
        self.kiss = KissICP(cfg)
        self.last_odom: Pose2D | None = None
        self.no_times = np.empty(0)

    def register(self, frame: Frame) -> Pose2D:
        m = frame.merged()
        xy = m.xy[m.valid]
        odom = Pose2D(*frame.odometry) if frame.odometry is not None else None
        if odom is not None and self.last_odom is not None:
            self.kiss.last_delta = self.last_odom.between(odom).to_se3()
        self.last_odom = odom
        if xy.shape[0] >= 10:
            self.kiss.register_frame(np.column_stack((xy, np.zeros(len(xy)))), self.no_times)
        else:
            self.kiss.last_pose = self.kiss.last_pose @ self.kiss.last_delta
        return Pose2D.from_se3(self.kiss.last_pose)


def parse_settings(text: str) -> dict[str, OdometryConfig]:
    """``"label:field=value,field=value;label2:..."`` → configs, the default first."""
    out = {"default": OdometryConfig()}
    for item in filter(None, (s.strip() for s in text.split(";"))):
        label, _, fields = item.partition(":")
        values = {}
        for pair in filter(None, (f.strip() for f in fields.split(","))):
            key, _, value = pair.partition("=")
            try:
                values[key.strip()] = ast.literal_eval(value.strip())
            except (ValueError, SyntaxError):
                values[key.strip()] = value.strip()
        out[label.strip()] = dataclasses.replace(OdometryConfig(), **values)
    return out


def trajectory(frames: list[Frame], method: str, config: OdometryConfig | None = None):
    """Poses (n, 3), CPU seconds per scan, flag counts of ``method``: ``wheel``, ``plain``,
    ``kiss`` or ``kiss+mask`` (the beams the truth says hit people's legs left out)."""
    if method == "plain":
        step = PlainKiss().register
    else:
        odo = LaserOdometry("wheel" if method == "wheel" else "kiss", config)
        if method == "kiss+mask":
            def step(f):
                cls = f.merged().beam_class
                return odo.register(f, exclude=None if cls is None else (cls == 1) | (cls == 2))
        else:
            step = odo.register
    # CPU time: of the process for plain KISS-ICP (its ICP runs on every core), of this thread
    # for ours (one ICP thread: KISS-ICP's idle worker threads, still spinning after a plain
    # pass, are not charged to it)
    clock = time.thread_time if method != "plain" and (config or OdometryConfig()).threads == 1 \
        else time.process_time
    poses, flags = [], {}
    c0 = clock()
    for f in frames:
        r = step(f)
        if method == "plain":
            poses.append(tuple(r))
        else:
            poses.append(tuple(r.pose))
            for k in r.flags:
                flags[k] = flags.get(k, 0) + 1
    return np.array(poses), (clock() - c0) / max(len(frames), 1), flags


def load_frames(path: Path) -> list[Frame]:
    import recordings

    with recordings.open_run(path) as run:
        frames = list(run)
    for f in frames:
        f.merged()  # (merged once, outside the timed passes, as in the pipeline)
    return frames


def rel_scores(frames, P, rel):
    S = np.array([f.stamp for f in frames])
    return relation_error(S, P, rel, max_span=LOCAL_SPAN_S), relation_error(S, P, rel)


def interleaved(frames, methods: dict[str, tuple[str, OdometryConfig | None]], repeat: int):
    """``name -> (poses, fastest CPU s per scan, flags)``, the passes interleaved."""
    res: dict[str, tuple] = {}
    for r in range(repeat):
        order = list(methods.items())
        for name, (method, cfg) in (order if r % 2 == 0 else order[::-1]):
            P, dt, flags = trajectory(frames, method, cfg)
            res[name] = (P, min(dt, res[name][1]) if name in res else dt, flags)
    return {name: res[name] for name in methods}


def bench_sim(seeds: list[int], settings: dict[str, OdometryConfig]) -> None:
    from recordings.simulate import simulate

    print("== 1. simulated runs: ATE (m, SE(2)-aligned); CPU ms / scan", flush=True)
    for scenario in ("hall", "corridor"):
        for seed in seeds:
            frames = list(simulate(scenario, seed=seed))
            for f in frames:
                f.merged()
            T = np.array([f.truth.robot_pose for f in frames])
            methods = {"wheel": ("wheel", None), "plain": ("plain", None)}
            methods.update({k: ("kiss", c) for k, c in settings.items()})
            methods["default+mask"] = ("kiss+mask", settings["default"])
            res = interleaved(frames, methods, 1)
            row = []
            for name, (P, dt, _) in res.items():
                if name == "plain":  # (plain KISS-ICP starts at the origin)
                    P = np.array([tuple(Pose2D(*T[0]) @ Pose2D(*p)) for p in P])
                row.append(f"{name} {ate(P, T):.4f}" + ("" if name == "wheel" else f" ({1e3 * dt:.2f} ms)"))
            print(f"  {scenario:8s} seed {seed}: " + "  ".join(row), flush=True)


def bench_real(names: list[str], settings: dict[str, OdometryConfig], repeat: int) -> None:
    print("== 2. real logs: Kümmerle relations, local (t2 - t1 < 10 s) | all; CPU ms / scan", flush=True)
    print(f"  {'log':10s} {'method':12s} {'local m':>8s} {'local °':>8s} {'n':>5s} | {'all m':>7s} "
          f"{'all °':>7s} {'n':>5s} | {'ms/scan':>7s} {'/plain':>6s} {'/default':>8s}  flags", flush=True)
    for name in names:
        frames = load_frames(DATA / LOGS[name])
        rel = load_relations(DATA / f"{name}.relations")
        methods = {"wheel": ("wheel", None), "plain": ("plain", None)}
        methods.update({k: ("kiss", c) for k, c in settings.items()})
        res = interleaved(frames, methods, repeat)
        plain, default = res["plain"][1], res["default"][1]
        for method, (P, dt, flags) in res.items():
            loc, every = rel_scores(frames, P, rel)
            ratios = "" if method in ("wheel", "plain") else f"{dt / plain:6.2f} {dt / default:8.2f}"
            print(f"  {name:10s} {method:12s} {loc.trans_mean_m:8.4f} {loc.rot_mean_deg:8.3f} "
                  f"{loc.count:5d} | {every.trans_mean_m:7.3f} {every.rot_mean_deg:7.2f} "
                  f"{every.count:5d} | {1e3 * dt:7.2f} {ratios:15s}  {flags}", flush=True)
        (tw, rw), (tp, rp) = TABLE[name]
        print(f"  {name:10s} data README (local): wheel {tw} m / {rw}°, plain KISS-ICP {tp} m / {rp}°",
              flush=True)


def bench_intel_increment() -> None:
    print("== intel beam increment: the converter's pi/179 against CARMEN's 1 degree", flush=True)
    frames = load_frames(DATA / LOGS["intel"])
    rel = load_relations(DATA / "intel.relations")
    for label, inc in (("pi/179", math.pi / 179), ("1 deg", math.radians(1.0))):
        changed = [Frame(f.index, f.stamp, tuple(dataclasses.replace(s, angle_increment=inc) for s in f.scans),
                         f.odometry, f.truth, f.flags) for f in frames]
        P, _, _ = trajectory(changed, "kiss")
        loc, every = rel_scores(frames, P, rel)
        print(f"  intel increment {label:7s}: local {loc.trans_mean_m:.4f} m {loc.rot_mean_deg:.3f}° | "
              f"all {every.trans_mean_m:.3f} m {every.rot_mean_deg:.2f}°", flush=True)


# the odometry of one source tree on one run, in a fresh process (PYTHONPATH = the tree)
_WORKER = """
import json, sys, time
import numpy as np
import recordings
from odometry import LaserOdometry
source, out, passes = sys.argv[1], sys.argv[2], int(sys.argv[3])
if source.startswith("sim:"):
    from recordings.simulate import simulate
    _, scenario, seed = source.split(":")
    frames = list(simulate(scenario, seed=int(seed)))
else:
    with recordings.open_run(source) as run:
        frames = list(run)
for f in frames:
    f.merged()
best = None
for _ in range(passes):
    odo = LaserOdometry("kiss")
    c0 = time.process_time()
    poses = [tuple(odo.register(f).pose) for f in frames]
    dt = (time.process_time() - c0) / len(frames)
    best = dt if best is None else min(best, dt)
np.save(out, np.array(poses))
print(json.dumps({"cpu_s": best}))
"""


def run_tree(tree: Path, source: str, passes: int) -> tuple[np.ndarray, float]:
    with tempfile.TemporaryDirectory(prefix="bench_odometry_") as tmp:
        out = Path(tmp) / "poses.npy"
        env = dict(os.environ, PYTHONPATH=str(tree))
        p = subprocess.run([sys.executable, "-c", _WORKER, source, str(out), str(passes)], env=env,
                           cwd=tmp, capture_output=True, text=True)
        if p.returncode:
            raise SystemExit(f"bench_odometry: the odometry of {tree} failed on {source}:\n{p.stderr}")
        return np.load(out), json.loads(p.stdout.strip().splitlines()[-1])["cpu_s"]


def bench_against(tree: Path, names: list[str], seeds: list[int], repeat: int, passes: int) -> None:
    from recordings.simulate import simulate

    print(f"== 3. this tree ({ROOT}) against {tree}: each in its own process, interleaved "
          f"{repeat} x {passes} passes; CPU ms / scan (fastest)", flush=True)
    sources = [f"sim:{s}:{seed}" for s in ("hall", "corridor") for seed in seeds]
    sources += [str(DATA / LOGS[n]) for n in names if (DATA / LOGS[n]).exists()]
    for source in sources:
        res: dict[str, tuple[np.ndarray, float]] = {}
        trees = {"this": ROOT, "other": tree}
        for r in range(repeat):
            for key in (("this", "other") if r % 2 == 0 else ("other", "this")):
                P, dt = run_tree(trees[key], source, passes)
                res[key] = (P, min(dt, res[key][1]) if key in res else dt)
        if source.startswith("sim:"):
            _, scenario, seed = source.split(":")
            T = np.array([f.truth.robot_pose for f in simulate(scenario, seed=int(seed))])
            figures = {k: f"ATE {ate(P, T):.4f} m" for k, (P, _) in res.items()}
            label = f"{scenario} seed {seed}"
        else:
            name = next(n for n in names if source.endswith(LOGS[n]))
            frames = load_frames(Path(source))
            rel = load_relations(DATA / f"{name}.relations")
            figures = {}
            for k, (P, _) in res.items():
                loc, every = rel_scores(frames, P, rel)
                figures[k] = (f"local {loc.trans_mean_m:.4f} m {loc.rot_mean_deg:.3f}° | all "
                              f"{every.trans_mean_m:.3f} m {every.rot_mean_deg:.2f}°")
            label = name
        this, other = res["this"][1], res["other"][1]
        print(f"  {label:16s} this: {figures['this']}, {1e3 * this:.3f} ms | other: {figures['other']}, "
              f"{1e3 * other:.3f} ms | cost ratio this / other {this / other:.3f}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--logs", default="mit-csail,intel,fr079")
    ap.add_argument("--sim-seeds", default="0,1")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--skip-sim", action="store_true")
    ap.add_argument("--repeat", type=int, default=1, help="interleaved timing passes per method")
    ap.add_argument("--settings", default="", help='extra OdometryConfig settings, '
                    '"label:field=value,field=value;label2:..."')
    ap.add_argument("--against", metavar="TREE", help="another source tree to compare with (section 3)")
    ap.add_argument("--passes", type=int, default=2, help="passes per process with --against")
    ap.add_argument("--intel-increment", action="store_true", help="also the intel beam-increment check")
    a = ap.parse_args()
    settings = parse_settings(a.settings)
    names = [n for n in a.logs.split(",") if n]
    seeds = [int(s) for s in a.sim_seeds.split(",") if s]
    print(f"setting default: {settings['default']}", flush=True)
    for label, cfg in settings.items():
        changed = {k: v for k, v in dataclasses.asdict(cfg).items()
                   if v != getattr(settings["default"], k)}
        if label != "default":
            print(f"setting {label}: {changed}", flush=True)
    if a.against:
        bench_against(Path(a.against).resolve(), [] if a.skip_real else names,
                      [] if a.skip_sim else seeds, max(1, a.repeat), max(1, a.passes))
        return 0
    if not a.skip_sim:
        bench_sim(seeds, settings)
    if not a.skip_real:
        if not DATA.is_dir():
            print(f"real logs not found at {DATA}; skipped")
        else:
            bench_real(names, settings, max(1, a.repeat))
            if a.intel_increment:
                bench_intel_increment()
    return 0


if __name__ == "__main__":
    sys.exit(main())
