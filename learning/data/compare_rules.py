"""Compare rule files on fresh simulated example sets (%correct, Eq. 27; #fp; #fn).

Usage: python learning/data/compare_rules.py TEST.npz[,TEST2.npz...] RULES.json... [--min-psi T,...]

Each rule file is scored with its own method options and inference threshold (``min_psi``
in the file) and, with ``--min-psi``, with those thresholds as well.
"""

from __future__ import annotations

import argparse

from detection.rules import load_rules
from learning.examples import load_many
from learning.ga import evaluate_rules


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("tests", help="comma list of example sets (each scored on its own)")
    ap.add_argument("rules", nargs="+")
    ap.add_argument("--min-psi", default=None)
    a = ap.parse_args()
    tests = a.tests.split(",")
    sets = {t: load_many([t]) for t in tests}
    extra = [float(v) for v in a.min_psi.split(",")] if a.min_psi else []
    for path in a.rules:
        base = load_rules(path)
        for t in [base.min_psi] + extra:
            cells = []
            tot_fp = 0
            for name, ex in sets.items():
                r = evaluate_rules(base.rules, ex, base.weights, base.aggregation, t)
                tot_fp += r["fp"]
                cells.append(f"{name.split('/')[-1]}: {r['correct']:.2f} % fp {r['fp']} "
                             f"fn {r['fn']}")
            print(f"{path} ({len(base)} rules, min_psi {t:g}): " + " | ".join(cells)
                  + f" | fp total {tot_fp}")


if __name__ == "__main__":
    main()
