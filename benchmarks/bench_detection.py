"""Detection front end: quality of average_pnew, cost per frame against KISS-ICP, and the
compiled kernels against their plain versions, all measured side by side in one run.

    nice python benchmarks/bench_detection.py [--duration 20] [--seed 1] [--scenarios office,hall]
                                              [--quick]

Prints, per simulated scenario:

1. ROC AUC of ``average_pnew`` (Eq. 16, default window) separating the segments of moving
   people's legs (``mp``) from every other candidate (``sp`` legs, static objects, mixed
   pixels), with ground-truth poses and with ``kiss`` poses (also on candidates of at least
   two points), and the true leg segments the coarse size prefilter dropped (must be 0);
2. the cost per frame of ``PeopleDetector.detect`` without and with the shipped rule base,
   and of ``KissICP.register_frame`` on the same scans, interleaved frame by frame in an order
   that rotates every frame (wall medians and process CPU means, the latter less sensitive to
   other processes); the CPU ms of each stage (``stage_times``) and ratios to KISS;
3. the compiled kernels against their plain vectorized numpy versions (the oracles of
   ``tests/detection/oracles.py``), on the same inputs, alternated frame by frame: the grid
   update (``OccupancyGrids.update`` vs ``numpy_update``), P_new of the candidates' cells
   (``pnew_at_cells``, with the square maxima kept across frames as in the detector, vs
   ``numpy_pnew``), and the classification of every frame's candidates
   (``QFTRClassifier.classify`` vs the plain loops ``dof_reference`` + ``infer_reference`` on
   a few frames);

and, once, 4. population evaluation as the genetic algorithm does it: 200 rules × 1000
examples (real patterns of simulated office and hall runs), ``dof_matrix`` against the plain
loops ``dof_reference``, for a generation-0 population (triangles around examples, paper
§5.1), an evolved one (the triangles widened) and a worst case (every pair passes the cheap
propositions).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.detection.oracles


def auc(pos: list[float], neg: list[float]) -> float:
    """Mann–Whitney ROC AUC (ties count one half; values equal to 12 decimals are ties, so
    that the figure does not depend on the order in which a segment's P_new was summed)."""
    from scipy.stats import rankdata
    if not pos or not neg:
        return float("nan")
    r = rankdata(np.round(np.concatenate([pos, neg]), 12))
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
    """Robot poses from odometry.LaserOdometry('kiss')."""
    from odometry import LaserOdometry
    odo = LaserOdometry(mode="kiss")
    return [tuple(float(v) for v in odo.register(f).pose) for f in frames]


def quality(frames, poses):
    """AUCs of average_pnew (mp against every other candidate) and the legs dropped."""
    from detection import PeopleDetector
    det = PeopleDetector()
    pos, neg, pos2, neg2 = [], [], [], []
    dropped = 0
    for f, p in zip(frames, poses):
        for s in det.detect(f, p).segments:
            if not s.is_candidate:
                dropped += s.true_class in ("mp", "sp")
                continue
            if np.isnan(s.average_pnew):
                continue
            (pos if s.true_class == "mp" else neg).append(s.average_pnew)
            if s.n_points >= 2:
                (pos2 if s.true_class == "mp" else neg2).append(s.average_pnew)
    return auc(pos, neg), auc(pos2, neg2), len(pos), len(neg), dropped


def speed(frames, poses, classifier):
    """Per-frame cost of the detector (without / with the rule base) and of KISS-ICP,
    interleaved frame by frame. Returns (wall medians ms, CPU means ms, stage CPU ms)."""
    from kiss_icp.kiss_icp import KissICP

    from detection import PeopleDetector
    dets = {"detect": PeopleDetector(), f"detect+QFTR({len(classifier.rule_arrays)})":
            PeopleDetector(classifier=classifier)}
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
    steps = [(k, lambda f, p, c, k=k: dets[k].detect(f, p)) for k in dets]
    steps += [(name, lambda f, p, c, th=th: kiss[th].register_frame(c, np.zeros(len(c))))
              for th, name in ((1, "kiss 1 thread"), (0, "kiss auto threads"))]
    wall: dict[str, list[float]] = {k: [] for k, _ in steps}
    cpu: dict[str, list[float]] = {k: [] for k, _ in steps}
    for i, (f, p, c) in enumerate(zip(frames, poses, clouds)):
        # the order rotates frame by frame: each step follows every other one equally often
        for name, step in steps[i % len(steps):] + steps[:i % len(steps)]:
            t, u = time.perf_counter(), time.process_time()
            step(f, p, c)
            wall[name].append(time.perf_counter() - t)
            cpu[name].append(time.process_time() - u)
    stages = {k: {s: 1000 * v / len(frames) for s, v in d.stage_times.items()}
              for k, d in dets.items()}
    return ({k: 1000 * statistics.median(v) for k, v in wall.items()},
            {k: 1000 * sum(v) / len(v) for k, v in cpu.items()}, stages)


def kernels(frames, poses, classifier, reference_frames: int) -> None:
    """The compiled grid update, P_new and classification against their plain versions."""
    from detection import DetectionConfig, PeopleDetector
    from detection.grid import OccupancyGrids
    from detection.pnew import candidates, pnew_at_cells
    from recordings.model import transform_points
    from tests.detection.oracles import (dof_reference, infer_reference, numpy_pnew,
                                         numpy_update)

    cfg = DetectionConfig()
    det = PeopleDetector(cfg)
    inputs = []  # per frame: the update's arguments, the candidates' cells, the batch
    for f, p in zip(frames, poses):
        d = det.detect(f, p)
        points, lasers, weak = det.grids._last_scan
        scan = f.merged()
        widths = np.array([s.width for s in d.segments])
        _, cells = candidates(det.grids, scan.xy, d.segmentation, widths, p, cfg)
        inputs.append((p, points, lasers, weak, cells, d.batch))
    t = dict.fromkeys(("grid", "grid numpy", "pnew", "pnew numpy", "classify", "classify loops"), 0.0)
    g = OccupancyGrids(cfg)
    for rep in range(2):
        g.reset()
        for i, (p, points, lasers, weak, cells, batch) in enumerate(inputs):
            u = time.process_time()
            g.update(p, points, lasers, weak)
            t["grid"] += time.process_time() - u
            before = g.logodds(1).copy() if g.available_lags else np.zeros_like(g.logodds(0))
            hits, origins = transform_points(p, points), transform_points(p, lasers)
            u = time.process_time()
            plain = numpy_update(before, g.origin, cfg, origins, hits, weak)
            t["grid numpy"] += time.process_time() - u
            if rep == 0 and not np.allclose(plain, g.logodds(0), atol=1e-6):
                raise SystemExit(f"frame {i}: the numpy grid update differs")
            steps = [("pnew", lambda: pnew_at_cells(g, cells)),
                     ("pnew numpy", lambda: numpy_pnew(g.ring, g.slots(), cells, cfg.windows)),
                     ("classify", lambda: classifier.classify(batch))]
            for name, fn in (steps if i % 2 else steps[::-1]):
                u = time.process_time()
                fn()
                t[name] += time.process_time() - u
    n = 2 * len(inputs)
    sample = inputs[-reference_frames:]
    u = time.process_time()
    for *_, batch in sample:
        infer_reference(dof_reference(classifier.rule_arrays, batch), classifier.rule_arrays,
                        classifier.weights, classifier.aggregation, classifier.min_psi)
    loops = (time.process_time() - u) / len(sample)
    ms = {k: 1000 * v / n for k, v in t.items()}
    ms["classify loops"] = 1000 * loops
    print(f"  kernels vs plain versions (CPU ms/frame, {len(inputs)} frames, alternated):")
    print(f"    grid update      compiled {ms['grid']:7.3f}   numpy {ms['grid numpy']:7.3f}   "
          f"ratio {ms['grid numpy'] / ms['grid']:5.1f}x")
    print(f"    P_new of cells   compiled {ms['pnew']:7.3f}   numpy {ms['pnew numpy']:7.3f}   "
          f"ratio {ms['pnew numpy'] / ms['pnew']:5.1f}x")
    both_c, both_n = ms["grid"] + ms["pnew"], ms["grid numpy"] + ms["pnew numpy"]
    print(f"    grid + P_new     compiled {both_c:7.3f}   numpy {both_n:7.3f}   "
          f"ratio {both_n / both_c:5.1f}x")
    print(f"    classify         compiled {ms['classify']:7.3f}   plain loops "
          f"{ms['classify loops']:7.1f} ({len(sample)} frames)   ratio "
          f"{ms['classify loops'] / ms['classify']:5.0f}x")


def population(quick: bool) -> None:
    """dof_matrix against the plain loops on GA-like populations (200 rules × 1000 examples)."""
    from detection import DetectionConfig, PeopleDetector
    from detection.patterns import SegmentBatch
    from detection.qftr import RuleArrays, dof_matrix
    from recordings.simulate import simulate
    from tests.detection.oracles import dof_reference

    batches, labels = [], []
    for sc, seed in (("office", 21), ("hall", 22)):
        det = PeopleDetector(DetectionConfig())
        for k, f in enumerate(simulate(sc, seed=seed, duration=10.0 if quick else 25.0)):
            d = det.detect(f, f.truth.robot_pose)
            if k >= 10 and len(d.batch):  # every lag available
                batches.append(d.batch)
                labels += [d.segments[m].true_class for m in d.candidate_index]
    allb, y = SegmentBatch.concatenate(batches), np.array(labels, dtype=object)
    rng = np.random.default_rng(1)
    pick = np.concatenate([rng.choice(np.flatnonzero((y == "mp") | (y == "sp")), 500, replace=False),
                           rng.choice(np.flatnonzero(y == "so"), 500, replace=False)])
    ex = allb.take(pick)
    R = 200

    def seeded(widen: np.ndarray) -> RuleArrays:  # paper §5.1: triangles of half-width prec_i
        src = rng.choice(500, R, replace=False)
        w = rng.integers(0, ex.windows, R)
        with np.errstate(invalid="ignore"):
            avg = np.nanmean(ex.pnew[src, w], axis=2)  # (R, Λ): the mean P_new at each lag
        avg = np.where(np.isnan(avg), -1.0, avg)
        lag, level = np.argmax(avg, axis=1) + 1.0, np.clip(avg.max(axis=1), 0.0, 1.0)

        def tri(c, prec, lo=-np.inf, hi=np.inf):
            return np.clip(c[:, None] + np.array([-1.0, 0.0, 0.0, 1.0]) * prec * widen[:, None], lo, hi)

        return RuleArrays(gap=tri(ex.gap[src], 0.05), n_points=tri(ex.n_points[src] * 1.0, 1.0),
                          width=tri(ex.width[src], 0.03), window=w, f_s=tri(level, 0.15, 0.0, 1.0),
                          q_s=rng.uniform(0.2, 0.9, R),
                          q_tau=np.where(widen > 1, rng.choice([0.0, 0.5, 1.0], R), 0.0),
                          f_tau=tri(lag, 1.0), cls=np.ones(R, np.int64), confidence=np.ones(R))

    wide = seeded(rng.uniform(1, 10, R))
    for name in ("gap", "n_points", "width"):
        getattr(wide, name)[:] = (-1.0, 0.0, 1e3, 1e3)
    pops = {"generation 0": seeded(np.ones(R)), "evolved (widened 1-10x)": seeded(rng.uniform(1, 10, R)),
            "worst case (every pair past the cheap propositions)": wide}
    print(f"== population evaluation: {R} rules x {len(ex)} examples (500 legs, 500 static objects)")
    for name, rules in pops.items():
        u = time.process_time()
        ref = dof_reference(rules, ex)
        slow = time.process_time() - u
        dof_matrix(rules, ex)
        fast = min(_timed(lambda: dof_matrix(rules, ex)) for _ in range(3))
        print(f"  {name:52s} pairs DOF>0 {np.mean(ref > 0) * 100:5.1f} %   dof_matrix "
              f"{fast * 1e3:7.2f} ms   loops {slow:6.2f} s   ratio {slow / fast:6.0f}x   "
              f"max |diff| {np.abs(dof_matrix(rules, ex) - ref).max():.1e}")


def _timed(fn) -> float:
    u = time.process_time()
    fn()
    return time.process_time() - u


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenarios", default="office,hall")
    ap.add_argument("--quick", action="store_true", help="shorter runs, fewer reference frames")
    args = ap.parse_args()
    from detection import DetectionConfig, load_classifier
    from recordings.simulate import simulate
    classifier, _ = load_classifier(None, DetectionConfig())
    for sc in args.scenarios.split(","):
        frames = list(simulate(sc, seed=args.seed, duration=8.0 if args.quick else args.duration))
        truth = [tuple(f.truth.robot_pose) for f in frames]
        print(f"== {sc}: {len(frames)} frames, {len(frames[0].merged())} beams, seed {args.seed}")
        a, a2, npos, nneg, dropped = quality(frames, truth)
        print(f"  true poses : AUC(average_pnew, mp vs rest) = {a:.4f} (>= 2 points: {a2:.4f});"
              f" mp {npos}, rest {nneg}; true legs dropped by the prefilter: {dropped}")
        kp = kiss_poses(frames)
        a, a2, *_ = quality(frames, kp)
        err = np.hypot(*(np.array(kp)[:, :2] - np.array(truth)[:, :2]).T)
        print(f"  kiss poses : AUC(average_pnew, mp vs rest) = {a:.4f} (>= 2 points: {a2:.4f});"
              f" final position error {err[-1]:.3f} m, max {err.max():.3f} m")
        med, cpu, stages = speed(frames, truth, classifier)
        for k in med:
            line = f"  {k:22s} wall median {med[k]:7.3f} ms   CPU mean {cpu[k]:7.3f} ms"
            if not k.startswith("kiss"):
                line += (f"   /KISS (1 thread): wall {med[k] / med['kiss 1 thread']:5.2f}, CPU "
                         f"{cpu[k] / cpu['kiss 1 thread']:5.2f}")
            print(line)
        for k, st in stages.items():
            core = st["classify"] + st["grid"] + st["pnew"]
            print(f"    stages CPU ms/frame, {k}: " + ", ".join(f"{s} {v:.3f}" for s, v in st.items())
                  + f"; classify + grid + P_new {core:.3f} = {core / cpu['kiss 1 thread']:.2f} x KISS")
        kernels(frames, truth, classifier, 3 if args.quick else 10)
    population(args.quick)


if __name__ == "__main__":
    main()
