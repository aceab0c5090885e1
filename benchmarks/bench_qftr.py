"""QFTR speed benchmark (issue 5), everything measured side by side in one run.

1. Classification cost per frame: all candidate segments of 720-beam simulated ``hall``
   frames classified with a 100-rule base (``QFTRClassifier.classify``: preparation of the
   batch, DOF matrix, inference), against ``kiss_icp.kiss_icp.KissICP.register_frame`` of the
   same scans (sequential registration, planar config). Bar: classify <= 0.5 × register.
2. Population evaluation: 200 rules × 1000 examples (real patterns from simulated office +
   hall runs; legs and static objects), vectorized ``dof_matrix`` (with a prepared batch, as
   the GA uses it) against the plain-loop reference ``dof_reference``. Bar: >= 50×.
   Three populations: GA generation 0 (triangles of width prec_i around an example, the
   seeding of paper §5.1), an "evolved" one (the same triangles widened 1–10×, the shape of
   later generations) and a worst case where every pair passes the cheap propositions.

Run: ``nice python benchmarks/bench_qftr.py [--quick]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from detection.detector import PeopleDetector
from detection.patterns import SegmentBatch
from detection.qftr import (QFTRClassifier, RuleArrays, dof_matrix, dof_reference,
                            prepare_batch)
from detection.rules import handmade_rules_path, load_rules
from recordings.simulate import simulate

try:
    import numba  # noqa: F401
    BACKENDS = ("numpy", "numba")
except ImportError:
    BACKENDS = ("numpy",)


def collect(scenario: str, seed: int, duration: float) -> tuple[list, list[SegmentBatch], np.ndarray]:
    """Frames, per-frame candidate batches and their true classes (truth poses)."""
    detector = PeopleDetector()
    frames, batches, labels = [], [], []
    for frame in simulate(scenario, seed=seed, duration=duration):
        det = detector.detect(frame, frame.truth.robot_pose)
        frames.append(frame)
        b = det.batch
        batches.append(SegmentBatch(b.gap, b.n_points, b.width, b.pnew))
        labels += [det.segments[int(k)].true_class for k in det.candidate_index]
    return frames, batches, np.array(labels, dtype=object)


def jittered_rule_base(rng: np.random.Generator, R: int) -> RuleArrays:
    """R rules around the hand-made one (various windows, labels, quantifiers, lags)."""
    base = load_rules(handmade_rules_path()).rules
    idx = np.zeros(R, dtype=int)
    rules = base.take(idx)
    scale = rng.uniform(0.7, 1.4, (R, 1))
    rules.gap[:, :2] *= scale
    rules.n_points[:, 2:] = np.round(rules.n_points[:, 2:] * scale)
    rules.width = np.sort(rules.width * rng.uniform(0.7, 1.4, (R, 4)), axis=1)
    rules.window[:] = rng.integers(0, 5, R)
    lo = rng.uniform(0.35, 0.7, R)
    rules.f_s[:] = np.stack([lo, lo + rng.uniform(0, 0.2, R), np.ones(R), np.ones(R)], axis=1)
    rules.q_s[:] = rng.uniform(0.2, 0.9, R)
    rules.q_tau[:] = rng.choice([0.0, 1.0, 0.5, 0.3], R)
    a = rng.integers(0, 6, R).astype(float)
    rules.f_tau[:] = np.stack([a, a + 1, np.minimum(a + 1 + rng.integers(0, 6, R), 10), np.full(R, 10.0)],
                              axis=1)
    rules.f_tau[:, 2] = np.maximum(rules.f_tau[:, 2], rules.f_tau[:, 1])
    rules.cls[:] = rng.choice([1, 2], R, p=[0.8, 0.2])
    assert rules.problems(windows=5) == []
    return rules


def seeded_population(rng: np.random.Generator, examples: SegmentBatch, positives: np.ndarray,
                      R: int, widen: np.ndarray) -> RuleArrays:
    """Paper §5.1 seeding: a triangle of half-width prec_i (× widen) around an example."""
    pick = rng.choice(positives, R, replace=False)
    P = examples.pnew[pick]
    w = rng.integers(0, 5, R)
    with np.errstate(invalid="ignore", divide="ignore"):
        vals = P[np.arange(R), w]  # (R, Λ, H)
        avg = np.nansum(vals, axis=2) / np.maximum(np.sum(~np.isnan(vals), axis=2), 1)
        avg = np.where(np.isnan(vals[:, :, 0]), np.nan, avg)
    avg = np.where(np.isnan(avg), -1.0, avg)
    lag = np.argmax(avg, axis=1) + 1.0
    pnew = np.clip(avg.max(axis=1), 0.0, 1.0)
    k = widen[:, None]

    def tri(c: np.ndarray, prec: float, lo: float = -np.inf, hi: float = np.inf) -> np.ndarray:
        t = c[:, None] + np.array([-1.0, 0.0, 0.0, 1.0]) * prec * k
        return np.clip(t, lo, hi)

    return RuleArrays(gap=tri(examples.gap[pick], 0.05), n_points=tri(examples.n_points[pick] * 1.0, 1.0),
                      width=tri(examples.width[pick], 0.03), window=w,
                      f_s=tri(pnew, 0.15, 0.0, 1.0), q_s=rng.uniform(0.2, 0.9, R),
                      q_tau=np.where(widen > 1, rng.choice([0.0, 0.5, 1.0], R), 0.0),
                      f_tau=tri(lag, 1.0), cls=np.ones(R, dtype=np.int64),
                      confidence=np.ones(R))


def best_of(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bench_frames(quick: bool) -> None:
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    duration = 8.0 if quick else 20.0
    frames, batches, _ = collect("hall", seed=11, duration=duration)
    rules = jittered_rule_base(np.random.default_rng(0), 100)
    results = {}
    for threads in (1, 0):
        config = KISSConfig()
        config.data.max_range = 30.0
        config.data.min_range = 0.05
        config.data.deskew = False
        config.mapping.voxel_size = 0.10
        config.registration.max_num_threads = threads
        icp = KissICP(config)
        reg = []
        for f in frames:
            m = f.merged()
            pts = np.column_stack([m.xy[m.valid], np.zeros(int(m.valid.sum()))]).astype(np.float64)
            t = time.perf_counter()
            icp.register_frame(pts, np.zeros(len(pts)))
            reg.append(time.perf_counter() - t)
        results[threads] = reg[10:]  # after the map warmed up
    n_cand = [len(b) for b in batches[10:]]  # from frame 10 on every lag is available
    n_pairs = [int((dof_matrix(rules, b) > 0).sum()) for b in batches[10:]]
    print(f"[1] hall, {len(frames)} frames of {frames[0].merged().ranges.size} beams; "
          f"candidates/frame median {statistics.median(n_cand):.0f} (max {max(n_cand)}); "
          f"100-rule base; rule×segment pairs with DOF > 0 median {statistics.median(n_pairs):.0f}")
    for threads, reg in results.items():
        print(f"    KissICP.register_frame (max_num_threads={threads or 'auto'}), median per frame: "
              f"{statistics.median(reg) * 1e3:.3f} ms")
    for backend in BACKENDS:
        clf = QFTRClassifier(rules, weights="W", aggregation="A", backend=backend)
        clf.classify(batches[-1])  # compile / warm up
        med_cls = statistics.median([best_of(lambda: clf.classify(b), 3) for b in batches[10:]])
        line = ", ".join(f"{med_cls / statistics.median(reg):.3f} (threads {threads or 'auto'})"
                         for threads, reg in results.items())
        worst = max(med_cls / statistics.median(reg) for reg in results.values())
        print(f"    classify [{backend}] (prepare + DOF matrix + inference), median per frame "
              f"{med_cls * 1e3:.3f} ms -> ratio classify/register {line} "
              f"(bar <= 0.5: {'PASS' if worst <= 0.5 else 'FAIL'})")


def bench_population(quick: bool) -> None:
    duration = 12.0 if quick else 25.0
    _, b1, y1 = collect("office", seed=21, duration=duration)
    _, b2, y2 = collect("hall", seed=22, duration=duration)
    allb = SegmentBatch.concatenate(b1 + b2)
    y = np.concatenate([y1, y2])
    rng = np.random.default_rng(1)
    legs = np.flatnonzero((y == "mp") | (y == "sp"))
    static = np.flatnonzero(y == "so")
    pick = np.concatenate([rng.choice(legs, 500, replace=False), rng.choice(static, 500, replace=False)])
    examples = allb.take(pick)
    positives = np.arange(500)
    pb = prepare_batch(examples)
    pb.sorted_values  # build once, as the GA does
    prep = best_of(lambda: prepare_batch(examples).sorted_values, 3)
    print(f"[2] 1000 examples (500 leg, 500 static-object segments; point axis {examples.pnew.shape[3]}), "
          f"sorted values + prefix sums of the numpy backend {prep * 1e3:.1f} ms (once per example "
          "set, not in the figures below)")
    R = 200
    pops = {
        "generation 0 (prec triangles)": seeded_population(rng, examples, positives, R, np.ones(R)),
        "evolved (triangles widened 1-10x)": seeded_population(rng, examples, positives, R,
                                                               rng.uniform(1, 10, R)),
    }
    wide = jittered_rule_base(rng, R)
    wide.gap[:] = (-1.0, 0.0, 1e3, 1e3)
    wide.n_points[:] = (-1.0, 0.0, 1e3, 1e3)
    wide.width[:] = (-1.0, 0.0, 1e3, 1e3)
    pops["worst case (every pair passes the cheap propositions)"] = wide
    for name, rules in pops.items():
        t = time.perf_counter()
        ref = dof_reference(rules, examples)
        slow = time.perf_counter() - t
        print(f"    {name}: pairs DOF>0 {np.mean(ref > 0) * 100:.1f} %; reference loops {slow:.2f} s")
        for backend in BACKENDS:
            D = dof_matrix(rules, pb, backend=backend)
            fast = best_of(lambda: dof_matrix(rules, pb, backend=backend), 3)
            err = float(np.abs(D - ref).max())
            ratio = slow / fast
            print(f"        [{backend}] {fast * 1e3:.1f} ms, ratio {ratio:.0f}x (bar >= 50: "
                  f"{'PASS' if ratio >= 50 else 'FAIL'}), max |diff| {err:.1e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter simulated runs")
    args = ap.parse_args()
    bench_frames(args.quick)
    bench_population(args.quick)


if __name__ == "__main__":
    main()
