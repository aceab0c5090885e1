"""Detection front end: quality of average_pnew and speed against KISS-ICP (issue 4's bar).

    python benchmarks/bench_detection.py [--duration 20] [--seed 1] [--scenarios office,hall]

Prints, per simulated scenario:

* ROC AUC of ``average_pnew`` (Eq. 16, default window) separating the segments of moving
  people's legs (``mp``) from every other candidate segment (``sp`` legs, static objects,
  mixed pixels), with ground-truth poses and with ``kiss`` poses; also with candidates of at
  least two points (single-beam segments are mostly the simulator's mixed pixels), and the
  number of true leg segments the coarse size prefilter dropped (must be 0), and whether the
  numba engine's detections equal the numpy reference engine's bit for bit on every frame;
* per-frame time of the whole front end (``PeopleDetector.detect``: merge, segmentation,
  features, grid update, P_new patterns of the candidates, summaries, truth classes,
  records) with the numpy engine (the reference code) and the numba engine (the default,
  :mod:`detection._kernels`), of the whole detector with the shipped default rule base
  (``QFTRClassifier``), and of ``KissICP.register_frame`` on the same scans (720 beams),
  measured interleaved frame by frame in one run, in an order that rotates every frame
  (wall-clock medians and process CPU time per frame, the latter insensitive to other
  processes on a shared machine); ratios to KISS;
* the CPU ms per frame of each stage (``PeopleDetector.stage_times``) of every detector, the
  sum of the stages the issue names (segmentation + features, grid update, P_new of the
  candidates; without merging the scans, truth classes and records) against KISS, and the
  numba / numpy front end speed-up, of the whole ``detect()`` and of those stages (issue 4:
  numba is acceptable at >= 3x).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def auc(pos: list[float], neg: list[float]) -> float:
    """Mann–Whitney ROC AUC (ties count one half)."""
    from scipy.stats import rankdata
    if not pos or not neg:
        return float("nan")
    r = rankdata(np.concatenate([pos, neg]))
    n1 = len(pos)
    return float((r[:n1].sum() - n1 * (n1 + 1) / 2) / (n1 * len(neg)))


def kiss_config(threads: int):
    from kiss_icp.config import KISSConfig
    cfg = KISSConfig()
    cfg.mapping.voxel_size = 0.1
    cfg.data.deskew = False
    cfg.data.max_range = 30.0
    cfg.data.min_range = 0.0
    cfg.registration.max_num_threads = threads
    return cfg


def kiss_poses(frames):
    """Robot poses from KISS-ICP: the odometry package's LaserOdometry('kiss') when present,
    else KissICP on the merged scan directly (wheel odometry as the initial guess)."""
    try:
        from odometry import LaserOdometry
    except ImportError:
        LaserOdometry = None
    if LaserOdometry is not None:
        odo = LaserOdometry(mode="kiss")
        return [tuple(float(v) for v in odo.register(f).pose) for f in frames], "odometry.LaserOdometry"
    from kiss_icp.kiss_icp import KissICP
    icp = KissICP(kiss_config(0))
    out = []
    for f in frames:
        m = f.merged()
        xy = m.xy[m.valid]
        icp.register_frame(np.column_stack((xy, np.zeros(len(xy)))), np.zeros(len(xy)))
        T = icp.last_pose
        out.append((float(T[0, 3]), float(T[1, 3]), float(np.arctan2(T[1, 0], T[0, 0]))))
    return out, "kiss_icp.KissICP (direct)"


def quality(frames, poses):
    """AUCs with the default (numba) engine; also whether the numpy reference engine gives
    bit-identical patterns and records on every frame."""
    from detection import PeopleDetector
    det = PeopleDetector()
    ref = PeopleDetector(engine="numpy")
    pos, neg, pos2, neg2 = [], [], [], []
    dropped = 0
    identical = True
    for f, p in zip(frames, poses):
        d = det.detect(f, p)
        r = ref.detect(f, p)
        identical = identical and (np.array_equal(d.batch.pnew, r.batch.pnew, equal_nan=True)
                                   and repr([vars(s) for s in d.segments])
                                   == repr([vars(s) for s in r.segments]))
        for s in d.segments:
            if not s.is_candidate:
                dropped += s.true_class in ("mp", "sp")
                continue
            if np.isnan(s.average_pnew):
                continue
            (pos if s.true_class == "mp" else neg).append(s.average_pnew)
            if s.n_points >= 2:
                (pos2 if s.true_class == "mp" else neg2).append(s.average_pnew)
    return auc(pos, neg), auc(pos2, neg2), len(pos), len(neg), dropped, identical


def speed(frames, poses):
    """Per-frame cost of the detector engines and of KISS-ICP, interleaved frame by frame.

    Returns (wall medians ms, CPU means ms, per-stage CPU means ms per detector)."""
    from kiss_icp.kiss_icp import KissICP

    from detection import PeopleDetector
    from detection._kernels import HAVE_NUMBA
    from detection.qftr import QFTRClassifier
    from detection.rules import default_rules_path, load_rules
    base = load_rules(default_rules_path())
    n_rules = len(base.rules)
    engines = {"front end numpy": ("numpy", None)}
    if HAVE_NUMBA:
        engines["front end numba"] = ("numba", None)
    engines[f"detector+QFTR({n_rules})"] = ("auto", QFTRClassifier(base))
    dets = {k: PeopleDetector(engine=e, classifier=cl) for k, (e, cl) in engines.items()}
    for d in dets.values():  # compile / warm up, then start over
        for f, p in zip(frames[:12], poses[:12]):
            d.detect(f, p)
        d.reset()
        d.stage_times = {}
    kiss = {th: KissICP(kiss_config(th)) for th in (1, 0)}
    clouds = []
    for f in frames:
        m = f.merged()
        xy = m.xy[m.valid]
        clouds.append(np.column_stack((xy, np.zeros(len(xy)))))
    names = [*engines, "kiss 1 thread", "kiss auto threads"]
    wall: dict[str, list[float]] = {k: [] for k in names}
    cpu: dict[str, list[float]] = {k: [] for k in names}

    def timed(name, fn):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall[name].append(time.perf_counter() - t)
        cpu[name].append(time.process_time() - c)

    steps = [(k, lambda f, p, c, k=k: dets[k].detect(f, p)) for k in engines]
    steps += [(name, lambda f, p, c, th=th: kiss[th].register_frame(c, np.zeros(len(c))))
              for th, name in ((1, "kiss 1 thread"), (0, "kiss auto threads"))]
    for i, (f, p, c) in enumerate(zip(frames, poses, clouds)):
        # the order rotates frame by frame: each step follows every other one equally often
        # (a step right after another one finds the caches filled with that one's data)
        for name, step in steps[i % len(steps):] + steps[:i % len(steps)]:
            timed(name, lambda: step(f, p, c))
    stages = {k: {s: 1000 * v / len(frames) for s, v in d.stage_times.items()}
              for k, d in dets.items()}
    return ({k: 1000 * statistics.median(v) for k, v in wall.items()},
            {k: 1000 * sum(v) / len(v) for k, v in cpu.items()}, stages)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenarios", default="office,hall")
    args = ap.parse_args()
    from recordings.simulate import simulate
    for sc in args.scenarios.split(","):
        frames = list(simulate(sc, seed=args.seed, duration=args.duration))
        truth = [f.truth.robot_pose for f in frames]
        beams = frames[0].merged().__len__()
        print(f"== {sc}: {len(frames)} frames, {beams} beams, seed {args.seed}")
        a, a2, npos, nneg, dropped, same = quality(frames, truth)
        print(f"  true poses : AUC(average_pnew, mp vs rest) = {a:.4f}   (>= 2 points: {a2:.4f})"
              f"   mp {npos}, rest {nneg}, true legs dropped by the prefilter: {dropped};"
              f" numba engine == numpy engine on every frame: {same}")
        kp, how = kiss_poses(frames)
        a, a2, npos, nneg, dropped, same = quality(frames, kp)
        err = np.hypot(*(np.array(kp)[:, :2] - np.array(truth)[:, :2]).T)
        print(f"  kiss poses : AUC(average_pnew, mp vs rest) = {a:.4f}   (>= 2 points: {a2:.4f})"
              f"   [{how}; final position error {err[-1]:.3f} m, max {err.max():.3f} m];"
              f" engines identical: {same}")
        med, cpu, stages = speed(frames, truth)
        for k in med:
            line = f"  {k:22s} wall median {med[k]:7.3f} ms   CPU mean {cpu[k]:7.3f} ms"
            if not k.startswith("kiss"):
                line += (f"   ratio /KISS (1 thread): wall {med[k] / med['kiss 1 thread']:5.2f},"
                         f" CPU {cpu[k] / cpu['kiss 1 thread']:5.2f};  (auto threads) wall "
                         f"{med[k] / med['kiss auto threads']:5.2f}")
            print(line)
        for k, st in stages.items():
            print(f"    stages CPU ms/frame, {k}: "
                  + ", ".join(f"{s} {v:.3f}" for s, v in st.items()))
        for k, st in stages.items():  # issue 4's list: segmentation, features, grid, P_new
            core = st["segments"] + st["grid"] + st["pnew"]
            print(f"  {k}: segmentation + features + grid update + P_new (issue 4's front end"
                  f" list, without merge / truth / records) {core:.3f} ms CPU = "
                  f"{core / cpu['kiss 1 thread']:.2f} x KISS (1 thread)")
        if "front end numba" in cpu:
            core = {k: st["segments"] + st["grid"] + st["pnew"] for k, st in stages.items()}
            print(f"  numba front end vs numpy front end (CPU): whole detect() "
                  f"{cpu['front end numpy'] / cpu['front end numba']:.2f}x faster; issue 4's "
                  f"stages {core['front end numpy'] / core['front end numba']:.2f}x faster "
                  f"(issue 4: numba acceptable at >= 3x)")


if __name__ == "__main__":
    main()
