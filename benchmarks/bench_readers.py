"""Reader and writer throughput (frames/s) for 720-beam scans: npz, ROS1, ROS2 (sqlite3,
mcap), plus reading the real recordings when ``../shared/data`` is present.

    python benchmarks/bench_readers.py [--frames 3000] [--repeat 3]

All figures are measured side by side in one run (best of ``--repeat``); frames carry
720 ranges, wheel odometry, and full truth (two persons, four legs, per-beam classes and
objects), like a simulated run.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from recordings.model import Frame, FrameTruth, LaserScan, LegTruth, PersonTruth
from recordings.readers import open_run, write_run

DATA = Path(os.environ.get("QFTRACK_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


def make_frames(n: int, seed: int = 0) -> list[Frame]:
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n):
        t = 0.1 * i
        r = rng.uniform(0.5, 20.0, 720)
        sc = LaserScan(stamp=t, ranges=r, angle_min=-math.pi, angle_increment=math.pi / 360,
                       range_min=0.05, range_max=30.0, frame_id="laser", topic="/scan")
        bc = rng.integers(-1, 3, 720).astype(np.int8)
        bo = rng.integers(-1, 8, 720).astype(np.int32)
        truth = FrameTruth(frame="world",
                           persons=tuple(PersonTruth(p, 1.0 + t, float(p), True) for p in range(2)),
                           legs=tuple(LegTruth(g, g // 2, 1.0 + t, 0.1 * g, True, 0.06) for g in range(4)),
                           robot_pose=(t, 0.0, 0.0), beam_class=(bc,), beam_object=(bo,))
        frames.append(Frame(i, t, (sc,), odometry=(t, 0.01 * t, 0.0), truth=truth))
    return frames


def best_of(repeat: int, fn) -> float:  # type: ignore[no-untyped-def]
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    frames = make_frames(args.frames)
    n = len(frames)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, name, opts in (("npz", "r.npz", {}), ("npz (deflate)", "rc.npz", {"compress": True}),
                                  ("ROS1 bag", "r.bag", {}), ("ROS2 sqlite3", "r2", {}),
                                  ("ROS2 mcap", "r.mcap", {})):
            path = Path(tmp) / name

            def write() -> None:
                write_run(path, frames, overwrite=True, **opts)

            def read() -> None:
                with open_run(path) as run:
                    k = sum(1 for _ in run)
                assert k == n

            tw = best_of(args.repeat, write)
            tr = best_of(args.repeat, read)
            size = sum(p.stat().st_size for p in path.rglob("*")) if path.is_dir() else path.stat().st_size
            rows.append((label, n / tw, n / tr, size / n / 1024))
    print(f"synthetic run: {n} frames of 720 beams with odometry and full truth "
          f"(best of {args.repeat})")
    print(f"{'format':<16}{'write fr/s':>12}{'read fr/s':>12}{'KiB/frame':>11}")
    for label, w, r, kib in rows:
        print(f"{label:<16}{w:>12.0f}{r:>12.0f}{kib:>11.2f}")
    base = rows[0][2]
    print("read speed relative to npz: " + ", ".join(f"{lab} {r / base:.2f}" for lab, _, r, _ in rows))
    if DATA.is_dir():
        print(f"\nreal recordings ({DATA}):")
        print(f"{'file':<48}{'frames':>8}{'beams':>8}{'read fr/s':>12}")
        for rel in ("leg_tracker/negative_2.bag", "leg_tracker/demo_stationary_simple_environment.bag",
                    "leg_tracker/positive_4_extracted.bag", "slam/mit-csail.clf",
                    "slam/fr079.sort.bag", "slam/intel.sort.bag"):
            path = DATA / rel
            if not path.exists():
                continue
            count = [0]
            beams = [0]

            def read_real() -> None:
                with open_run(path) as run:
                    k = 0
                    for f in run:
                        k += 1
                    count[0] = k
                    beams[0] = sum(s.beams for s in f.scans)

            t = best_of(1, read_real)
            print(f"{rel:<48}{count[0]:>8}{beams[0]:>8}{count[0] / t:>12.0f}")


if __name__ == "__main__":
    main()
