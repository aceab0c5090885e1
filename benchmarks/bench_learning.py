"""Benchmark of the learning stage (issue 6): the paper's 5-fold × 10-run protocol.

    nice python benchmarks/bench_learning.py [--out DIR] [--workers 2] [--runs 10]
        [--folds 5] [--iterations 100] [--population 200] [--datasets office,hall,legs]
        [--learn-min-psi] [--full-lags] [--paper-taw]

``--learn-min-psi`` learns the inference threshold on each training fold (DESIGN §6
Decision); ``--full-lags`` builds the example sets from frames where every lag exists
(DESIGN §6 Decision; the datasets get a ``_fl`` suffix); ``--paper-taw`` also runs TAW with
the paper's inference (threshold 0) on the same folds and seeds, for a side-by-side figure.
``--no-negatives`` is a sensitivity check only (not the issue's protocol): the example sets
keep their mp/sp examples and drop the static-object negatives (suffix ``_noneg``), the
literal reading of the paper's §5 ("our training and test (example) sets will only contain
static and moving people").

Datasets (built once into DIR, then reused):

* ``office`` — simulated office shaped like the paper's uscCoie (≈1100 examples of both
  classes): ``sim:office:1:9.5`` (seed 1, 9.5 s), ground-truth poses (the robot is static).
* ``hall`` — simulated hall shaped like uFrei (≈1350 examples, moving people only):
  ``sim:hall:1``, every 3rd frame, drifting wheel odometry for the grids.
* ``legs`` — the real leg_tracker data: the labelled legs of ``positive_*.bag`` and every
  segment of ``negative_2.bag`` as negatives.

Prints the examples counts, the time of one GA run with the paper's parameters on office,
the full tables (Markdown, the layout of the paper's Tables 3–4), whether the paper's
findings hold (W beats N, T beats U, +S cuts #R), the test %correct of TAW against the
paper's bars, and the wall time of each protocol. Experiments resume: re-running the script
with the same arguments redoes nothing finished.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from learning.config import METHODS, LearningConfig  # noqa: E402
from learning.examples import build_examples, load_examples, save_examples  # noqa: E402
from learning.experiment import ExperimentSpec, run_experiment, summarize, table_markdown  # noqa: E402
from learning.ga import QFTRLearner  # noqa: E402

DATA = Path(os.environ.get("QFTRACK_DATA", ROOT.parent / "shared" / "data"))
LEGS = DATA / "leg_tracker"
PAPER = {"office": 85.20, "hall": 80.72}  # TAW test %correct, Tables 3 and 4


def dataset_sources(name: str) -> tuple[list[str], dict]:
    if name == "office":
        return ["sim:office:1:9.5"], {"odometry": "auto"}
    if name == "hall":
        return ["sim:hall:1"], {"odometry": "wheel", "stride": 3}
    if name == "legs":
        pos = [f"pos:{p}" for p in sorted(LEGS.glob("positive_*_extracted.bag"))]
        return pos + [f"neg:{LEGS / 'negative_2.bag'}"], {"odometry": "none"}
    raise SystemExit(f"unknown dataset {name!r}")


def get_dataset(name: str, out: Path, full_lags: bool = False,
                no_negatives: bool = False) -> Path:
    if no_negatives:  # sensitivity: the same set without its negatives
        path = out / f"{name}{'_fl' if full_lags else ''}_noneg.npz"
        if not path.exists():
            ex = load_examples(get_dataset(name, out, full_lags))
            pos = ex.take(np.flatnonzero(ex.positive))
            pos.provenance["command"] = f"benchmarks/bench_learning.py dataset {name} --no-negatives"
            save_examples(path, pos)
        return path
    path = out / f"{name}{'_fl' if full_lags else ''}.npz"
    if not path.exists():
        sources, kw = dataset_sources(name)
        t0 = time.perf_counter()
        ex = build_examples(sources, full_lags=full_lags, **kw)
        ex.provenance["command"] = f"benchmarks/bench_learning.py dataset {name}"
        save_examples(path, ex)
        print(f"[{name}] built in {time.perf_counter() - t0:.1f} s from {sources[:2]}"
              f"{'...' if len(sources) > 2 else ''}")
    return path


def findings(rows: list[dict]) -> list[str]:
    by = {r["method"]: r for r in rows}
    out = []

    def cmp(a_letter: str, b_letter: str, pos: int, label: str) -> None:
        wins = total = 0
        diffs = []
        for m in by:
            core = m.replace("+S", "")
            if core[pos] != a_letter:
                continue
            other = core[:pos] + b_letter + core[pos + 1:] + ("+S" if m.endswith("+S") else "")
            if other in by:
                d = by[m]["test %correct"][0] - by[other]["test %correct"][0]
                diffs.append(d)
                total += 1
                wins += d > 0
        if total:
            out.append(f"{label}: better in {wins}/{total} pairs, mean test %correct "
                       f"difference {np.mean(diffs):+.2f}")

    cmp("W", "N", 2, "weights W vs N")
    cmp("T", "U", 0, "tournament T vs uniform U")
    cmp("A", "M", 1, "addition A vs maximum M")
    cuts = [(by[m]["#R"][0], by[m + "+S"]["#R"][0]) for m in by if not m.endswith("+S")
            and m + "+S" in by]
    if cuts:
        a, b = np.mean([c[0] for c in cuts]), np.mean([c[1] for c in cuts])
        out.append(f"+S cuts #R: mean {a:.1f} → {b:.1f} rules ({100 * (1 - b / a):.0f} % fewer); "
                   f"test %correct {np.mean([by[m]['test %correct'][0] for m in by if not m.endswith('+S')]):.2f}"
                   f" → {np.mean([by[m]['test %correct'][0] for m in by if m.endswith('+S')]):.2f}")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="/tmp/qftrack_bench_learning")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--population", type=int, default=200)
    ap.add_argument("--datasets", default="office,hall,legs")
    ap.add_argument("--methods", default="all")
    ap.add_argument("--skip-timing", action="store_true", help="skip the single GA run timing")
    ap.add_argument("--learn-min-psi", action="store_true",
                    help="learn the inference threshold on each training fold")
    ap.add_argument("--full-lags", action="store_true",
                    help="example sets from frames where every lag exists")
    ap.add_argument("--paper-taw", action="store_true",
                    help="also TAW with the paper's inference (side by side)")
    ap.add_argument("--no-negatives", action="store_true",
                    help="sensitivity only: drop the negatives from the example sets")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = LearningConfig(max_iterations=args.iterations, population=args.population,
                         learn_min_psi=args.learn_min_psi)
    print(f"configuration: {cfg.to_dict()}; full_lags {args.full_lags}")
    names = [n for n in args.datasets.split(",") if n]
    if "legs" in names and not LEGS.is_dir():
        print(f"[legs] skipped: {LEGS} not found")
        names.remove("legs")
    paths = {n: get_dataset(n, out, args.full_lags, args.no_negatives) for n in names}
    for n, p in paths.items():
        ex = load_examples(p)
        c = ex.class_counts()
        print(f"[{n}] {ex.n_ex} examples (mp {c['mp']}, sp {c['sp']}), {c['so']} negatives, "
              f"patterns {ex.batch.pnew.shape[1:]} (W+1, Λ, H)")

    if "office" in paths and not args.skip_timing:
        ex = load_examples(paths["office"])
        folds = ex.folds(args.folds)
        train = ex.take(np.flatnonzero(folds != 0))
        t0, c0 = time.perf_counter(), time.process_time()
        ln = QFTRLearner("TAW", config=cfg, random_state=0).fit(train)
        t1, c1 = time.perf_counter() - t0, time.process_time() - c0
        print(f"[office] one GA run (TAW, {cfg.max_iterations} iterations, population "
              f"{cfg.population}, {train.n_ex} examples + {len(train) - train.n_ex} negatives):"
              f" {t1:.1f} s wall, {c1:.1f} s CPU ({ln.ga_seconds_:.1f} s wall in the GA loop); "
              f"{len(ln.rule_arrays_)} rules, training %correct {ln.score(train):.2f}")

    methods = METHODS if args.methods == "all" else tuple(args.methods.split(","))
    for n, p in paths.items():
        spec = ExperimentSpec((str(p),), folds=args.folds, runs=args.runs, methods=methods,
                              seed=0, config=cfg)
        t0 = time.perf_counter()
        neg = "_noneg" if args.no_negatives else ""
        tag = ("_fl" if args.full_lags else "") + neg + ("_lt" if args.learn_min_psi else "")
        recs = run_experiment(spec, out / f"exp_{n}{tag}", workers=args.workers, progress=True)
        wall = time.perf_counter() - t0
        first = {}
        for r in recs:  # one record per GA run (task)
            first.setdefault((r["fold"], r["run"], r["method"][0]), r)
        ga = [r["ga_seconds"] for r in first.values()]
        cpu = [r["cpu_seconds"] for r in first.values() if "cpu_seconds" in r]
        print(f"\n[{n}] protocol {args.folds}-fold × {args.runs} runs × {len(methods)} methods: "
              f"{wall:.0f} s wall this invocation on {args.workers} workers "
              f"({len(ga)} GA runs shared by the methods, mean {np.mean(ga) if ga else 0:.1f} s "
              f"per GA run wall; mean {np.mean(cpu) if cpu else float('nan'):.1f} s CPU per task over "
              f"{len(cpu)} tasks timed; sum of task wall times {sum(r['seconds'] for r in first.values()):.0f} s; "
              f"estimated protocol time on 2 idle cores {np.mean(cpu) * len(first) / 2 / 60 if cpu else float('nan'):.1f} min)")
        rows = summarize(recs, methods)
        print(table_markdown(rows, f"{n}: {args.folds}-fold × {args.runs} runs"))
        for line in findings(rows):
            print(f"[{n}] {line}")
        taw = next((r for r in rows if r["method"] == "TAW"), None)
        if taw is not None:
            v = taw["test %correct"][0]
            bar = PAPER.get(n)
            verdict = "" if bar is None else (f" vs paper {bar:.2f}: {'PASS' if v >= bar else 'FAIL'}"
                                              f"; goal 90: {'PASS' if v >= 90 else 'FAIL'}")
            print(f"[{n}] TAW test %correct {v:.2f} (σcv {taw['test %correct'][1]:.2f}, "
                  f"σrun {taw['test %correct'][2]:.2f}){verdict}")
            for part in ("train", "test"):
                es = [r[part]["errors"] for r in recs if r["method"] == "TAW" and "errors" in r[part]]
                if es:
                    mean = {k: np.mean([e[k] for e in es]) for k in es[0]}
                    n_ex = np.mean([r[part]["n_ex"] for r in recs if r["method"] == "TAW"])
                    print(f"[{n}] TAW {part} errors per fold (mean of {len(es)} tasks, n_ex "
                          f"{n_ex:.1f}): " + ", ".join(f"{k} {v:.2f}" for k, v in mean.items()))
            best = max(rows, key=lambda r: r["test %correct"][0])
            print(f"[{n}] best method on test: {best['method']} {best['test %correct'][0]:.2f}")
        if args.learn_min_psi:
            for m in ("TAW", "TAW+S"):
                ts = [r["min_psi"] for r in recs if r["method"] == m and "min_psi" in r]
                if ts:
                    print(f"[{n}] {m} learned thresholds: median {np.median(ts):.3g}, "
                          f"range {min(ts):.3g}..{max(ts):.3g}, zero in {ts.count(0.0)}/{len(ts)}")
        if args.paper_taw and args.learn_min_psi:
            pspec = ExperimentSpec((str(p),), folds=args.folds, runs=args.runs, methods=("TAW",),
                                   seed=0, config=cfg.replace(learn_min_psi=False))
            prec = run_experiment(pspec, out / f"exp_{n}{'_fl' if args.full_lags else ''}{neg}",
                                  workers=args.workers, progress=True)
            prow = summarize(prec, ("TAW",))[0]
            print(f"[{n}] side by side, same folds and seeds: TAW test %correct paper inference "
                  f"{prow['test %correct'][0]:.2f} vs learned threshold "
                  f"{taw['test %correct'][0] if taw else float('nan'):.2f}")
            es = [r["test"]["errors"] for r in prec if "errors" in r["test"]]
            if es:
                print(f"[{n}] TAW paper inference test errors per fold (mean of {len(es)} tasks): "
                      + ", ".join(f"{k} {np.mean([e[k] for e in es]):.2f}" for k in es[0]))
        # the proposed inference variant (ψ threshold), on the records that carry it
        for m in methods:
            v = [r["test_min_psi"]["correct"] for r in recs if r["method"] == m and "test_min_psi" in r]
            if v:
                print(f"[{n}] {m:6s} test %correct with the proposed ψ ≥ 1e-3 inference: "
                      f"{np.mean(v):.2f} over {len(v)} tasks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
