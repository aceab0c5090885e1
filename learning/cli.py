"""``qftrack examples``, ``qftrack learn`` and ``qftrack experiment``."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(sub: Any) -> None:
    p = sub.add_parser("examples", help="build a learning example set from labelled runs",
                       description="Run the detector over labelled runs and save the example "
                                   "set (paper Eq. 15-18): one example per mp/sp leg segment, "
                                   "the so segments of the same frames as negatives. RUN is a "
                                   "recorded run, neg:PATH (a run without people: every "
                                   "segment is a negative) or sim:SCENARIO[:SEED[:DURATION]].")
    p.add_argument("runs", nargs="+", metavar="RUN")
    p.add_argument("--out", required=True, help="output file (.npz)")
    p.add_argument("--odometry", default="auto", choices=("auto", "truth", "wheel", "kiss", "none"),
                   help="robot poses for the occupancy grids (default: truth when known, "
                        "else wheel odometry, else a stationary robot)")
    p.add_argument("--max-frames", type=int, default=None, help="frames per run at most")
    p.add_argument("--min-points", type=int, default=3,
                   help="leave out segments with fewer points (default 3)")
    p.add_argument("--stride", type=int, default=1,
                   help="keep the examples of every N-th frame (default 1: all)")
    p.add_argument("--w0", type=int, default=0,
                   help="window half-size of the summary values and the seed rules' window "
                        "(Eq. 15-18; default 0, where a static leg's sway shows); "
                        "learn from these examples with the same w0 in the [learning] table")
    p.add_argument("--full-lags", action=argparse.BooleanOptionalAction, default=True,
                   help="keep only segments whose pattern has every lag λ = 1..Λ (the "
                        "paper's pattern, Eq. 16-18; leaves out the first Λ frames of a run, "
                        "where reference grids are missing; default on, DESIGN §6). "
                        "--no-full-lags also keeps segments with some lags missing")
    p.add_argument("--config", default=None, help="TOML file with a [detection] table")
    p.set_defaults(func=_examples)

    p = sub.add_parser("learn", help="learn a QFTR rule base with the genetic algorithm",
                       description="Learn a rule base from example sets (paper §5) and save it "
                                   "as a rule file, with a plot of the GA's progress.")
    p.add_argument("examples", nargs="+", metavar="EXAMPLES")
    p.add_argument("--method", default="TAW+S", help="T|U, M|A, N|W, optional +S (default TAW+S)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=None, help="maxIterations (default 100)")
    p.add_argument("--population", type=int, default=None, help="pop_maxSize (default 200)")
    p.add_argument("--config", default=None, help="TOML file with a [learning] table")
    p.add_argument("--min-psi", type=float, default=None, metavar="T",
                   help="inference threshold: a segment is a person only when its largest "
                        "soundness ψ reaches T (used by the GA's fitness_pop and the rule "
                        "subset selection, and saved in the rule file; default 0, the paper)")
    p.add_argument("--learn-min-psi", action="store_true",
                   help="learn the inference threshold on the training examples (the one "
                        "that maximises training %%correct; --min-psi is then its floor)")
    p.add_argument("--out", required=True, help="rule file (.json)")
    p.add_argument("--plot", default=None, help="progress plot (default: OUT with .progress.png)")
    p.add_argument("--no-plot", action="store_true")
    p.set_defaults(func=_learn)

    p = sub.add_parser("experiment", help="k-fold × runs cross-validation of the methods",
                       description="The paper's protocol (§6): k folds (contiguous blocks of "
                                   "time) × r runs per method; writes DIR/results.jsonl "
                                   "(resumable), DIR/table.md and DIR/table.csv.")
    p.add_argument("examples", nargs="+", metavar="EXAMPLES")
    p.add_argument("--folds", type=int, default=5)
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--methods", default="all", help="'all' or a comma list, e.g. TAW,TAW+S")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: the number of CPUs)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the tasks on this Dask scheduler (tcp://host:8786)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=None)
    p.add_argument("--population", type=int, default=None)
    p.add_argument("--config", default=None, help="TOML file with a [learning] table")
    p.add_argument("--learn-min-psi", action="store_true",
                   help="learn the inference threshold on each training fold")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_experiment)


def _learning_config(args: argparse.Namespace) -> Any:
    from learning.config import LearningConfig

    cfg = LearningConfig.from_toml(args.config) if args.config else LearningConfig()
    from learning.errors import LearningError
    for name in ("iterations", "population"):
        v = getattr(args, name)
        if v is not None and v < (1 if name == "iterations" else 2):
            raise LearningError(f"--{name} {v}: too small")
    t = getattr(args, "min_psi", None)
    if t is not None and not (0.0 <= t < float("inf")):
        raise LearningError(f"--min-psi {t}: must be a number >= 0")
    learn_t = True if getattr(args, "learn_min_psi", False) else None
    return cfg.replace(max_iterations=args.iterations, population=args.population,
                       min_psi=t, learn_min_psi=learn_t)


def _learning_table(path: str) -> dict[str, Any]:
    from learning.errors import LearningError
    from recordings.configs import toml_table

    return dict(toml_table(path, "learning", LearningError))


def _examples(args: argparse.Namespace) -> int:
    from learning.examples import build_examples, save_examples
    from learning.errors import LearningError

    if args.w0 < 0:
        raise LearningError(f"--w0 {args.w0}: must be >= 0")

    det_cfg = None
    if args.config:
        from detection import DetectionConfig
        from recordings.configs import read_toml
        det_cfg = DetectionConfig.from_mapping(read_toml(args.config, LearningError).get("detection", {}),
                                               source=args.config)
    from tqdm import tqdm
    with tqdm(unit="frame", desc="examples") as bar:
        ex = build_examples(args.runs, detection_config=det_cfg, odometry=args.odometry,
                            max_frames=args.max_frames, stride=args.stride,
                            min_points=args.min_points, w0=args.w0,
                            full_lags=args.full_lags, progress=bar.update)
    ex.provenance["command"] = "qftrack " + shlex.join(sys.argv[1:])
    path = save_examples(args.out, ex)
    counts = ex.class_counts()
    print(f"{path}: {ex.n_ex} examples (mp {counts['mp']}, sp {counts['sp']}) and "
          f"{counts['so']} negatives from {len(ex.provenance['sources'])} run(s)")
    return 0


def _learn(args: argparse.Namespace) -> int:
    from detection.rules import save_rules
    from learning.examples import load_many
    from learning.ga import QFTRLearner
    from importlib.metadata import version

    cfg = _learning_config(args)
    ex = load_many(args.examples)
    w0 = int(ex.provenance.get("w0", 3))
    if cfg.w0 != w0:  # the seed rules' window must be the one of the summary values
        if args.config and "w0" in _learning_table(args.config):
            from learning.errors import LearningError
            raise LearningError(f"{args.config}: w0 = {cfg.w0}, but the example sets' summary "
                                f"values were made with w0 = {w0} (qftrack examples --w0)")
        cfg = cfg.replace(w0=w0)
    from tqdm import tqdm
    with tqdm(total=cfg.max_iterations + 1, unit="it", desc=f"learn {args.method}") as bar:
        learner = QFTRLearner(args.method, config=cfg, random_state=args.seed).fit(
            ex, callback=lambda entry: bar.update(1))
    base = learner.rules_
    base.provenance.update({"command": "qftrack " + shlex.join(sys.argv[1:]),
                            "seed": args.seed, "version": f"qftrack {version('qftrack')}",
                            "examples": [str(p) for p in args.examples],
                            "example_sets": _example_provenance(args.examples)})
    path = save_rules(args.out, base)
    print(f"{path}: {len(base)} rules ({learner.method_.name}), training %correct "
          f"{100 * learner.fitness_pop_:.2f} on {ex.n_ex} examples, GA {learner.ga_seconds_:.1f} s")
    if not args.no_plot:
        from learning.plots import plot_progress
        plot = Path(args.plot) if args.plot else Path(args.out).with_suffix(".progress.png")
        plot_progress(learner.history_, plot, title=f"{learner.method_.name}, seed {args.seed}")
        print(f"{plot}: GA progress")
    return 0


def _example_provenance(paths: list[str]) -> list[dict[str, Any]]:
    """How each example file was made (from its own provenance)."""
    from learning.examples import load_examples

    out = []
    for p in paths:
        prov = load_examples(p).provenance
        out.append({"path": str(p), **{k: prov.get(k) for k in
                    ("command", "sources", "odometry", "min_points", "w0", "created_by")}})
    return out


def _experiment(args: argparse.Namespace) -> int:
    import os

    from learning.experiment import ExperimentSpec, expand_methods, run_experiment

    cfg = _learning_config(args)
    spec = ExperimentSpec(tuple(str(p) for p in args.examples), folds=args.folds,
                          runs=args.runs, methods=expand_methods(args.methods),
                          seed=args.seed, config=cfg)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        from learning.errors import LearningError
        raise LearningError(f"--workers {workers}: must be at least 1")
    records = run_experiment(spec, args.out, workers=workers, scheduler=args.scheduler,
                             progress=not args.no_progress)
    out = Path(args.out)
    print((out / "table.md").read_text(), end="")
    print(f"{out / 'results.jsonl'}: {len(records)} records; tables in {out / 'table.md'}, "
          f"{out / 'table.csv'}")
    return 0
