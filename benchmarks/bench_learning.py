"""Benchmark of the learning stage (issue 6): the paper's 5-fold × 10-run protocol.

    nice python benchmarks/bench_learning.py [--out DIR] [--workers 2] [--runs 10]
        [--folds 5] [--iterations 100] [--population 200] [--datasets office,hall,legs]
        [--learn-min-psi] [--no-full-lags] [--paper-taw] [--w0 auto|N]
        [--w0-candidates 0,1,3] [--seed-fs eq18|triangle] [--separability]

``--learn-min-psi`` learns the inference threshold on each training fold (DESIGN §6
Decision); the example sets hold complete temporal patterns only (every lag λ = 1..Λ, the
lead's decision and ``qftrack examples``' default; ``--no-full-lags`` builds the earlier sets
instead, without the ``_fl`` suffix); ``--paper-taw`` also runs TAW with the paper's
inference (threshold 0) on the same folds and seeds, for a side-by-side figure. ``--w0``
is the window of the examples' summary values (Eq. 16–18) and the seed rules (the patterns
are the same, so each set is the w0 = 3 one with its summary values recomputed; suffix
``_w0N``). ``--w0 auto`` (the default) chooses it per test fold from ``--w0-candidates`` by
an inner cross-validation on that fold's training folds only (:func:`choose_w0`); the
protocol then runs at every chosen w0 and each test fold takes the records of its own
choice (nested cross-validation: the test fold never chooses). ``--seed-fs`` overrides the
F_s seeding (default ``LearningConfig``'s ``eq18``). ``--separability`` prints, for every
dataset with static legs, how well each window of the pattern tells ``sp`` legs from the
leg-sized ``so`` negatives on the training folds of fold 0 (ROC AUC of the largest P_new at
the largest lag, and of average_pnew at that window) and a k-nearest-neighbour reference
%correct (Eq. 27) on the same folds: what the rules can see, not a learned result.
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
from learning.examples import build_examples, load_examples, save_examples, summary_values  # noqa: E402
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
                no_negatives: bool = False, w0: int = 3) -> Path:
    if w0 != 3:  # the same patterns, summary values at another window
        path = out / f"{name}{'_fl' if full_lags else ''}{'_noneg' if no_negatives else ''}_w0{w0}.npz"
        if not path.exists():
            ex = load_examples(get_dataset(name, out, full_lags, no_negatives))
            ex.average_pnew, ex.t_pnew, ex.q_s = summary_values(ex.batch.pnew, ex.batch.n_points,
                                                                ex.cls, w0)
            ex.provenance["w0"] = w0
            ex.provenance["command"] = f"benchmarks/bench_learning.py dataset {name} --w0 {w0}"
            save_examples(path, ex)
        return path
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
        ex = build_examples(sources, full_lags=full_lags, w0=3, **kw)
        ex.provenance["command"] = f"benchmarks/bench_learning.py dataset {name}"
        save_examples(path, ex)
        print(f"[{name}] built in {time.perf_counter() - t0:.1f} s from {sources[:2]}"
              f"{'...' if len(sources) > 2 else ''}")
    return path


def _auc(x: np.ndarray, pos: np.ndarray, neg: np.ndarray) -> float:
    """ROC AUC of score ``x``: P(a positive row scores above a negative one), ties half."""
    from scipy.stats import rankdata

    a, b = np.nan_to_num(x[pos]), np.nan_to_num(x[neg])
    if not (a.size and b.size):
        return float("nan")
    r = rankdata(np.concatenate([a, b]))
    return float((r[:a.size].sum() - a.size * (a.size + 1) / 2) / (a.size * b.size))


def knn_correct(ex, folds: np.ndarray, k: int, w0: int = 3) -> list[float]:
    """%correct (Eq. 27) per test fold of a k-nearest-neighbour vote (negatives included as
    class so) on standardised gap, log nPoints, width and average_pnew at w = 0, 1, w0."""
    from learning.evaluation import fitness_pop

    b = ex.batch
    cols = [b.gap, np.log(np.maximum(b.n_points, 1)), b.width]
    for w in sorted({0, 1, w0}):
        cols.append(summary_values(b.pnew, b.n_points, ex.cls, w)[0])
    X = np.stack(cols, axis=1)
    X = (X - X.mean(axis=0)) / np.where(X.std(axis=0) > 0, X.std(axis=0), 1.0)
    out = []
    for f in range(int(folds.max()) + 1):
        tr, te = folds != f, folds == f
        d = ((X[te][:, None, :] - X[tr][None, :, :]) ** 2).sum(axis=2)
        lab = ex.cls[tr][np.argsort(d, axis=1)[:, :k]]
        votes = np.stack([(lab == c).sum(axis=1) for c in range(3)], axis=1)
        out.append(100.0 * fitness_pop(np.argmax(votes, axis=1), ex.cls[te])[0])
    return out


def separability(name: str, ex, k_folds: int) -> None:
    """Print what each window of the pattern tells sp legs from leg-sized so negatives."""
    b, c = ex.batch, ex.cls
    folds = ex.folds(k_folds)
    tr = folds != 0
    sp, so = tr & (c == 2), tr & (c == 0) & (b.width <= 0.25) & (b.n_points <= 25)
    if not sp.any():
        print(f"[{name}] separability: no static legs")
        return
    print(f"[{name}] separability, training folds of fold 0: {int(sp.sum())} sp legs vs "
          f"{int(so.sum())} leg-sized so negatives (width <= 0.25 m, nPoints <= 25)")
    with np.errstate(all="ignore"):
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            for w in range(b.pnew.shape[1]):
                top = np.nanmax(b.pnew[:, w, -1], axis=1)
                avg = summary_values(b.pnew, b.n_points, c, w)[0]
                print(f"[{name}]   w = {w}: AUC sp vs so of max_h P[w, Λ, h] {_auc(top, sp, so):.3f}, "
                      f"of average_pnew {_auc(avg, sp, so):.3f}")
    for nm, x in (("width", b.width), ("nPoints", b.n_points), ("gap", b.gap)):
        print(f"[{name}]   {nm}: AUC sp vs so {_auc(np.asarray(x, float), sp, so):.3f}")
    w0 = int(ex.provenance.get("w0", 3))
    for k in (1, 5, 15):
        v = knn_correct(ex, folds, k, w0)
        print(f"[{name}] reference, not the protocol: {k}-nearest-neighbour %correct on the same "
              f"{k_folds} folds {np.mean(v):.2f} (per fold {', '.join(f'{x:.1f}' for x in v)})")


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


_INNER: dict = {}


def _inner_init(paths: dict[int, str], k: int) -> None:
    for w, p in paths.items():
        ex = load_examples(p)
        _INNER[w] = (ex, ex.folds(k))


def _inner_task(w: int, fold: int, inner: int, run: int, cfg: LearningConfig) -> tuple:
    """TAW learned on the folds other than ``fold`` and ``inner``, scored on ``inner``."""
    from learning.ga import evaluate_rules, learn_methods

    ex, folds = _INNER[w]
    train = ex.take(np.flatnonzero((folds != fold) & (folds != inner)))
    val = ex.take(np.flatnonzero(folds == inner))
    rng = np.random.default_rng([1, fold, inner, run, w])  # not the protocol's seeds
    lr = learn_methods(train, ["TAW"], cfg.replace(w0=w), rng)[0]["TAW"]
    return w, fold, inner, evaluate_rules(lr.rules, val, "W", "A", lr.min_psi)["correct"]


def choose_w0(name: str, paths: dict[int, Path], k: int, cfg: LearningConfig, workers: int,
              runs: int = 1, cache: Path | None = None) -> dict[int, int]:
    """The summary window w0 for each test fold, chosen on that fold's training folds only.

    For test fold f, every candidate w0 learns TAW on the training folds but one (g ≠ f)
    and is scored on g (%correct, Eq. 27); the candidate with the best mean over the k − 1
    inner folds wins (ties: the first candidate). The test fold is never seen.
    """
    import json
    from concurrent.futures import ProcessPoolExecutor

    key = {"paths": {str(w): str(p) for w, p in paths.items()}, "k": k, "runs": runs,
           "config": cfg.to_dict()}
    if cache is not None and cache.exists() and json.loads(cache.read_text())["key"] == key:
        res = [tuple(r) for r in json.loads(cache.read_text())["results"]]  # same inputs: reuse
    else:
        jobs = [(w, f, g, r) for w in paths for f in range(k) for g in range(k) if g != f
                for r in range(runs)]
        with ProcessPoolExecutor(max(workers, 1), initializer=_inner_init,
                                 initargs=({w: str(p) for w, p in paths.items()}, k)) as pool:
            res = list(pool.map(_inner_task, *zip(*jobs), [cfg] * len(jobs)))
        if cache is not None:
            cache.write_text(json.dumps({"key": key, "results": res}))
    score = {(w, f): float(np.mean([c for w2, f2, _, c in res if (w2, f2) == (w, f)]))
             for w in paths for f in range(k)}
    choice = {}
    for f in range(k):
        choice[f] = max(paths, key=lambda w: (score[(w, f)], -list(paths).index(w)))
        print(f"[{name}] choose w0, test fold {f}: inner validation TAW %correct "
              + ", ".join(f"w0 {w} {score[(w, f)]:.2f}" for w in paths) + f" → w0 {choice[f]}")
    return choice


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="/tmp/qftrack_bench_learning")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--runs", type=int, default=10, help="runs per fold (0: datasets only)")
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--population", type=int, default=200)
    ap.add_argument("--datasets", default="office,hall,legs")
    ap.add_argument("--methods", default="all")
    ap.add_argument("--skip-timing", action="store_true", help="skip the single GA run timing")
    ap.add_argument("--learn-min-psi", action="store_true",
                    help="learn the inference threshold on each training fold")
    ap.add_argument("--full-lags", action=argparse.BooleanOptionalAction, default=True,
                    help="example sets from frames where every lag exists (default, DESIGN §6; "
                         "--no-full-lags: the earlier sets with rows missing some lags)")
    ap.add_argument("--paper-taw", action="store_true",
                    help="also TAW with the paper's inference (side by side)")
    ap.add_argument("--w0", default="auto",
                    help="window of the summary values and the seed rules: N, or 'auto' "
                         "(default): chosen per outer fold by an inner cross-validation on "
                         "that fold's training folds only (see choose_w0)")
    ap.add_argument("--w0-candidates", default="0,1,3",
                    help="the windows 'auto' chooses from (default 0,1,3)")
    ap.add_argument("--inner-runs", type=int, default=1,
                    help="GA runs per inner fold when choosing w0 (default 1)")
    ap.add_argument("--seed-fs", default=None, choices=("triangle", "eq18"),
                    help="F_s seeding of the examples population (default: LearningConfig's)")
    ap.add_argument("--separability", action="store_true",
                    help="print what each pattern window tells sp from so (and a k-NN reference)")
    ap.add_argument("--no-negatives", action="store_true",
                    help="sensitivity only: drop the negatives from the example sets")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    auto = args.w0 == "auto"
    cands = [int(x) for x in args.w0_candidates.split(",")] if auto else [int(args.w0)]
    cfg = LearningConfig(max_iterations=args.iterations, population=args.population,
                         learn_min_psi=args.learn_min_psi, w0=cands[0])
    if args.seed_fs:
        cfg = cfg.replace(seed_fs=args.seed_fs)
    print(f"configuration: {cfg.to_dict()}; full_lags {args.full_lags}; w0 "
          f"{'auto from ' + str(cands) if auto else cands[0]}")
    names = [n for n in args.datasets.split(",") if n]
    if "legs" in names and not LEGS.is_dir():
        print(f"[legs] skipped: {LEGS} not found")
        names.remove("legs")
    paths = {n: {w: get_dataset(n, out, args.full_lags, args.no_negatives, w) for w in cands}
             for n in names}
    for n, pw in paths.items():
        ex = load_examples(pw[cands[0]])
        c = ex.class_counts()
        print(f"[{n}] {ex.n_ex} examples (mp {c['mp']}, sp {c['sp']}), {c['so']} negatives, "
              f"patterns {ex.batch.pnew.shape[1:]} (W+1, Λ, H), full lags "
              f"{ex.provenance.get('full_lags', False)}, summary windows w0 {cands}")
        if args.separability:
            separability(n, ex, args.folds)

    methods = METHODS if args.methods == "all" else tuple(args.methods.split(","))
    if args.runs == 0:  # datasets (and --separability) only
        return 0
    neg = "_noneg" if args.no_negatives else ""
    fl = "_fl" if args.full_lags else ""
    for n, pw in paths.items():
        t0 = time.perf_counter()
        if auto:
            ctag = fl + neg + ("_lt" if args.learn_min_psi else "")
            choice = choose_w0(n, pw, args.folds, cfg, args.workers, args.inner_runs,
                               out / f"w0_choice_{n}{ctag}.json")
        else:
            choice = {f: cands[0] for f in range(args.folds)}
        print(f"[{n}] w0 per test fold: {choice}"
              + (f" (inner cross-validation: {time.perf_counter() - t0:.0f} s wall)" if auto else ""))
        if n == "office" and not args.skip_timing:
            w = max(set(choice.values()), key=list(choice.values()).count)
            ex = load_examples(pw[w])
            folds = ex.folds(args.folds)
            train = ex.take(np.flatnonzero(folds != 0))
            t1, c1 = time.perf_counter(), time.process_time()
            ln = QFTRLearner("TAW", config=cfg.replace(w0=w), random_state=0).fit(train)
            t1, c1 = time.perf_counter() - t1, time.process_time() - c1
            print(f"[office] one GA run (TAW, w0 {w}, {cfg.max_iterations} iterations, population "
                  f"{cfg.population}, {train.n_ex} examples + {len(train) - train.n_ex} negatives):"
                  f" {t1:.1f} s wall, {c1:.1f} s CPU ({ln.ga_seconds_:.1f} s wall in the GA loop); "
                  f"{len(ln.rule_arrays_)} rules, training %correct {ln.score(train):.2f}")
        t0 = time.perf_counter()
        recs, prec = [], []
        for w in sorted(set(choice.values())):
            wcfg = cfg.replace(w0=w)
            spec = ExperimentSpec((str(pw[w]),), folds=args.folds, runs=args.runs,
                                  methods=methods, seed=0, config=wcfg)
            wtag = f"_w0{w}" if w != 3 else ""
            stag = "_eq18" if wcfg.seed_fs == "eq18" else ""
            tag = fl + neg + wtag + stag + ("_lt" if args.learn_min_psi else "")
            recs += [r for r in run_experiment(spec, out / f"exp_{n}{tag}", workers=args.workers,
                                               progress=True) if choice[r["fold"]] == w]
            if args.paper_taw and args.learn_min_psi:
                pspec = ExperimentSpec((str(pw[w]),), folds=args.folds, runs=args.runs,
                                       methods=("TAW",), seed=0,
                                       config=wcfg.replace(learn_min_psi=False))
                prec += [r for r in run_experiment(pspec, out / f"exp_{n}{fl}{neg}{wtag}{stag}",
                                                   workers=args.workers, progress=True)
                         if choice[r["fold"]] == w]
        wall = time.perf_counter() - t0
        report(n, recs, prec, methods, args, wall)
    return 0


def report(n: str, recs: list[dict], prec: list[dict], methods: tuple[str, ...],
           args: argparse.Namespace, wall: float) -> None:
    """Print the protocol's tables, findings, bars and error breakdowns of one dataset."""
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
    if prec:
        prow = summarize(prec, ("TAW",))[0]
        print(f"[{n}] side by side, same folds and seeds: TAW test %correct paper inference "
              f"{prow['test %correct'][0]:.2f} vs learned threshold "
              f"{taw['test %correct'][0] if taw else float('nan'):.2f}")
        es = [r["test"]["errors"] for r in prec if "errors" in r["test"]]
        if es:
            print(f"[{n}] TAW paper inference test errors per fold (mean of {len(es)} tasks): "
                  + ", ".join(f"{k} {np.mean([e[k] for e in es]):.2f}" for k in es[0]))
    for m in methods:  # the proposed inference variant (ψ threshold), on the records that carry it
        v = [r["test_min_psi"]["correct"] for r in recs if r["method"] == m and "test_min_psi" in r]
        if v:
            print(f"[{n}] {m:6s} test %correct with the proposed ψ ≥ 1e-3 inference: "
                  f"{np.mean(v):.2f} over {len(v)} tasks")


if __name__ == "__main__":
    sys.exit(main())
