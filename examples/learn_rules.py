"""Learn a QFTR rule base from labelled runs and save it as a rule file.

    python examples/learn_rules.py [--out rules.json] [--method TAW+S] [--iterations 30]

Examples come from simulated `office` and `hall` runs (exact ground truth); use your own
labelled recordings by passing their paths as sources to `build_examples`.
"""

from __future__ import annotations

import argparse

from detection.rules import describe_rules, save_rules
from learning import QFTRLearner, build_examples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="rules.json")
    parser.add_argument("--method", default="TAW+S")
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    examples = build_examples(["sim:office:1:8", "sim:hall:2:15"], odometry="truth", stride=2)
    print(f"{len(examples)} examples")
    learner = QFTRLearner(method=args.method, max_iterations=args.iterations,
                          population=args.population, random_state=args.seed).fit(examples)
    print(f"{len(learner.rules_)} rules, training %correct {learner.score(examples):.1f}")
    save_rules(args.out, learner.rules_)
    print(describe_rules(learner.rules_))
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
