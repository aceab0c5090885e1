"""Run the paper's cross-validation protocol (k folds × r runs) for some methods.

    python examples/cross_validation.py [--folds 5] [--runs 2] [--methods TAW,TAN]

Writes results.jsonl (resumable: run it again and finished tasks are not redone), table.md and
table.csv in the output folder, in the layout of the paper's Tables 3 and 4. Pass
`scheduler="tcp://HOST:8786"` to `run_experiment` to spread the tasks over a Dask cluster.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

from learning import LearningConfig, build_examples, save_examples
from learning.experiment import ExperimentSpec, expand_methods, run_experiment


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--methods", default="TAW,TAN")
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--population", type=int, default=60)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="qftrack-cv-"))
    out.mkdir(parents=True, exist_ok=True)
    examples_file = out / "office_examples.npz"
    if not examples_file.exists():
        save_examples(examples_file, build_examples(["sim:office:3:10"], odometry="truth", stride=2))
    config = dataclasses.replace(LearningConfig(), max_iterations=args.iterations,
                                 population=args.population)
    spec = ExperimentSpec((str(examples_file),), folds=args.folds, runs=args.runs,
                          methods=expand_methods(args.methods), config=config)
    run_experiment(spec, out, workers=args.workers)
    print((out / "table.md").read_text())


if __name__ == "__main__":
    main()
