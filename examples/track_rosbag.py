"""Track people in a ROS bag (ROS1 .bag or a ROS2 folder) and print the metrics.

    python examples/track_rosbag.py RUN.bag OUT_DIR [--scan-topic /scan]

Without arguments it simulates a short `hall` run, writes it as a ROS1 bag (ground truth as a
topic) and tracks that: the same code path as a real recording.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from recordings import open_run, write_run
from recordings.simulate import simulate
from tracker.app.pipeline import run_pipeline
from tracker.app.settings import Config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", nargs="?")
    parser.add_argument("out", nargs="?")
    parser.add_argument("--scan-topic", action="append")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="qftrack-example-"))
    bag = args.bag
    if bag is None:
        bag = work / "hall.bag"
        write_run(bag, simulate("hall", seed=11, duration=8))
    out = Path(args.out) if args.out else work / "tracks"
    options = {"scan_topics": args.scan_topic} if args.scan_topic else {}
    with open_run(bag, **options) as run:
        print(f"{bag}: {run.info.frames} frames, lasers {[l.topic for l in run.info.lasers]}")
        summary = run_pipeline(run, out, Config(), overwrite=True)
    print(f"{summary.frames} frames tracked in {summary.seconds:.1f} s -> {out}")
    if summary.metrics:
        for key in ("mota", "idf1", "precision", "recall", "state_accuracy"):
            print(f"  {key:15s} {summary.metrics[key]:.3f}")


if __name__ == "__main__":
    main()
