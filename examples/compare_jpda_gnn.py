"""Compare JPDA and GNN association on the same simulated run, with the oracle and the QFTR detector.

    python examples/compare_jpda_gnn.py [--seed 5] [--duration 20]

The oracle detector (the legs the simulator says are visible) separates tracker errors from
detector errors.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

from recordings.simulate import simulate
from tracker.app.pipeline import run_pipeline
from tracker.app.settings import Config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="qftrack-compare-"))
    print(f"{'detector':9s} {'association':11s} {'MOTA':>6s} {'IDF1':>6s} {'IDsw':>5s} {'state':>6s}")
    for detector in ("truth", "qftr"):
        for association in ("jpda", "gnn"):
            config = Config()
            config.pipeline = dataclasses.replace(config.pipeline, detector=detector, odometry="truth")
            config.sections["tracker"] = dataclasses.replace(config.tracker, association=association)
            run = simulate("hall", seed=args.seed, duration=args.duration)
            s = run_pipeline(run, work / f"{detector}-{association}", config)
            m = s.metrics
            print(f"{detector:9s} {association:11s} {m['mota']:6.3f} {m['idf1']:6.3f} "
                  f"{m['id_switches']:5d} {m['state_accuracy']:6.3f}")


if __name__ == "__main__":
    main()
