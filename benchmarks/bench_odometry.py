"""Odometry benchmark: the bars of issue 3, measured side by side in one run.

    nice python benchmarks/bench_odometry.py [--logs mit-csail,intel,fr079] [--sim-seeds 0,1]
        [--skip-real] [--skip-sim] [--skip-intel-check]

Real logs (``../shared/data/slam``, Kümmerle relations, local = t2 − t1 < 10 s): wheel
odometry, plain KISS-ICP (voxel 0.1 m, wheel odometry as the initial guess, KISS-ICP's own
defaults otherwise) and ``LaserOdometry("kiss")`` on the same frames, with the cost per scan
of each (process CPU time, and wall time) and the ratio ours / plain. Simulated ``hall`` (walkers in groups up to 6 around the
robot) and ``corridor``: ATE of wheel, plain and ours. Intel beam increment: π/179 (the
converter's) against 1° (the CARMEN convention).
"""

from __future__ import annotations

import argparse
import math
import sys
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
GOAL = (0.025, 0.8)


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


class Cost(float):
    """Seconds per scan: the value is the process CPU time (all threads; robust on a shared
    machine, and fair to plain KISS-ICP's multi-threaded ICP); ``.wall`` is the wall time."""

    def __new__(cls, cpu: float, wall: float) -> "Cost":
        obj = super().__new__(cls, cpu)
        obj.wall = wall
        return obj


def trajectory(frames: list[Frame], method: str, config: OdometryConfig | None = None):
    """Poses (n, 3), CPU seconds per scan (a :class:`Cost`, with ``.wall``), flag counts. ``kiss+mask``: the beams the truth says
    hit people's legs are left out (what the pipeline does with the detected legs)."""
    if method == "plain":
        reg = PlainKiss()
        step = reg.register
    elif method == "kiss+mask":
        odo = LaserOdometry("kiss", config)

        def step(f):
            cls = f.merged().beam_class
            mask = None if cls is None else (cls == 1) | (cls == 2)
            return odo.register(f, exclude=mask)
    else:
        odo = LaserOdometry(method, config)
        step = lambda f: odo.register(f)  # noqa: E731
    poses, flags = [], {}
    t0, c0 = time.perf_counter(), time.process_time()
    for f in frames:
        r = step(f)
        if method == "plain":
            poses.append(tuple(r))
        else:
            poses.append(tuple(r.pose))
            for k in r.flags:
                flags[k] = flags.get(k, 0) + 1
    n = max(len(frames), 1)
    cpu, wall = (time.process_time() - c0) / n, (time.perf_counter() - t0) / n
    return np.array(poses), Cost(cpu, wall), flags


def load_frames(path: Path) -> list[Frame]:
    import recordings

    with recordings.open_run(path) as run:
        return list(run)


def rel_scores(frames, P, rel):
    S = np.array([f.stamp for f in frames])
    loc = relation_error(S, P, rel, max_span=LOCAL_SPAN_S)
    every = relation_error(S, P, rel)
    return loc, every


def bench_real(names: list[str], repeat: int = 1) -> bool:
    print("== real logs: Kümmerle relations, local (t2 - t1 < 10 s) | all ==", flush=True)
    print(f"{'log':10s} {'method':7s} {'local m':>8s} {'local °':>8s} {'n':>5s} | {'all m':>7s} "
          f"{'all °':>7s} {'n':>5s} | {'ms/scan':>7s}      {'ms/scan':>7s}       flags", flush=True)
    ok_all = True
    for name in names:
        frames = load_frames(DATA / LOGS[name])
        rel = load_relations(DATA / f"{name}.relations")
        res = {}
        # interleave the two registrations over the same frames (``repeat`` times each, the
        # fastest pass counts) to even out the load of a shared machine
        for method in ("wheel",) + ("plain", "kiss") * repeat:
            P, dt, flags = trajectory(frames, method)
            if method in res:
                res[method] = (res[method][0], res[method][1] + [dt], res[method][2])
            else:
                res[method] = (P, [dt], flags)
        for method in ("wheel", "plain", "kiss"):
            P, dts, flags = res[method]
            loc, every = rel_scores(frames, P, rel)
            res[method] = (P, dts, flags, loc)
            print(f"{name:10s} {method:7s} {loc.trans_mean_m:8.4f} {loc.rot_mean_deg:8.3f} "
                  f"{loc.count:5d} | {every.trans_mean_m:7.3f} {every.rot_mean_deg:7.2f} "
                  f"{every.count:5d} | {1e3 * min(dts):7.2f} cpu {1e3 * min(d.wall for d in dts):7.2f} wall  {flags}",
                  flush=True)
        w, p, k = res["wheel"][3], res["plain"][3], res["kiss"][3]
        (tw, rw), (tp, rp) = TABLE[name]
        beats_measured = (k.trans_mean_m < min(w.trans_mean_m, p.trans_mean_m)
                          and k.rot_mean_deg < min(w.rot_mean_deg, p.rot_mean_deg))
        beats_table = k.trans_mean_m < min(tw, tp) and k.rot_mean_deg < min(rw, rp)
        goal = k.trans_mean_m <= GOAL[0] and k.rot_mean_deg <= GOAL[1]
        ratio = min(res["kiss"][1]) / min(res["plain"][1])
        ratio_wall = min(d.wall for d in res["kiss"][1]) / min(d.wall for d in res["plain"][1])
        ok_all &= beats_measured and beats_table
        print(f"{name:10s} bar: beats wheel and plain (measured here) {'YES' if beats_measured else 'NO'}; "
              f"beats README table {'YES' if beats_table else 'NO'}; goal <= {GOAL[0]} m & "
              f"<= {GOAL[1]}° {'YES' if goal else 'NO'}; cost ratio kiss/plain {ratio:.2f} CPU "
              f"({ratio_wall:.2f} wall) (target <= 1.3)", flush=True)
    return ok_all


def with_increment(frames: list[Frame], inc: float) -> list[Frame]:
    out = []
    for f in frames:
        scans = tuple(LaserScan(s.stamp, s.ranges, s.angle_min, inc, s.range_min, s.range_max,
                                s.mount, s.frame_id, s.topic) for s in f.scans)
        out.append(Frame(f.index, f.stamp, scans, f.odometry, f.truth, f.flags))
    return out


def bench_intel_increment() -> None:
    print("== intel beam increment: converter's pi/179 against CARMEN's 1 degree ==", flush=True)
    frames = load_frames(DATA / LOGS["intel"])
    rel = load_relations(DATA / "intel.relations")
    for label, inc in (("pi/179", math.pi / 179), ("1 deg", math.radians(1.0))):
        P, dt, _ = trajectory(with_increment(frames, inc), "kiss")
        loc, every = rel_scores(frames, P, rel)
        print(f"intel increment {label:7s}: local {loc.trans_mean_m:.4f} m {loc.rot_mean_deg:.3f}° | "
              f"all {every.trans_mean_m:.3f} m {every.rot_mean_deg:.2f}°", flush=True)


def bench_sim(seeds: list[int]) -> bool:
    from recordings.simulate import simulate

    print("== simulated runs: ATE (m, SE(2)-aligned) ==", flush=True)
    ok = True
    for scenario in ("hall", "corridor"):
        for seed in seeds:
            frames = list(simulate(scenario, seed=seed))
            T = np.array([f.truth.robot_pose for f in frames])
            row = {}
            for method in ("wheel", "plain", "kiss", "kiss+mask"):
                P, dt, flags = trajectory(frames, method)
                if method == "plain":
                    P = np.array([tuple(Pose2D(*T[0]) @ Pose2D(*p)) for p in P])
                row[method] = (ate(P, T), dt, flags)
            better = row["kiss"][0] < row["wheel"][0]
            ok &= better
            print(f"{scenario:8s} seed {seed}: ATE wheel {row['wheel'][0]:.4f}  plain {row['plain'][0]:.4f}  "
                  f"kiss {row['kiss'][0]:.4f}  kiss+legs masked {row['kiss+mask'][0]:.4f}  -> kiss < wheel {'YES' if better else 'NO'}; "
                  f"CPU ms/scan plain {1e3 * row['plain'][1]:.2f} kiss {1e3 * row['kiss'][1]:.2f} "
                  f"(ratio {row['kiss'][1] / row['plain'][1]:.2f}); flags {row['kiss'][2]}", flush=True)
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--logs", default="mit-csail,intel,fr079")
    ap.add_argument("--sim-seeds", default="0,1")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--skip-sim", action="store_true")
    ap.add_argument("--skip-intel-check", action="store_true")
    ap.add_argument("--repeat", type=int, default=1, help="timing passes of plain and kiss per log")
    a = ap.parse_args()
    print(f"config: {OdometryConfig()}", flush=True)
    ok = True
    if not a.skip_sim:
        ok &= bench_sim([int(s) for s in a.sim_seeds.split(",") if s])
    if not a.skip_real:
        if not DATA.is_dir():
            print(f"real logs not found at {DATA}; skipped")
        else:
            ok &= bench_real([n for n in a.logs.split(",") if n], max(1, a.repeat))
            if not a.skip_intel_check:
                bench_intel_increment()
    print(f"all bars met: {'YES' if ok else 'NO'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
