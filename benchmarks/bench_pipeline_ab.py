"""The end-to-end pipeline of two source trees, alternated run by run (issue 8's throughput).

    nice python benchmarks/bench_pipeline_ab.py --old REV [--new REV] [--runs 3] [--workers 2]

``--old`` (and ``--new``, default: this working tree) are git revisions (or folders holding
a source tree, used as they are); each revision is unpacked
(``git archive``) into a folder under the temporary folder (kept, so that numba's caches of its
kernels survive) and measured in its own Python process (``PYTHONPATH`` = that tree), old and
new alternated ``--runs`` times after one warm-up run each (which compiles and caches the
kernels). Each run is ``bench_pipeline.py``'s end-to-end measurement: hall seed 3, 301 frames
of 720 beams without truth, KISS-ICP alone before and after, ``run_pipeline`` with
``pipeline.workers`` = ``--workers`` (comma-separated; 3 with ``mask_lag = 2``); it prints the
main process's and all processes' CPU ms per frame, KISS-ICP's, the CPU ratio on 2 free cores
(KISS / max(main, all / 2)) and the end-to-end wall ratio, then the medians per tree. Side by
side in one command, so both trees see the same machine load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_ONE = r'''
import dataclasses, os, resource, sys, tempfile, time
from pathlib import Path
tree = os.environ["QFTRACK_TREE"]
sys.path.insert(0, tree + "/benchmarks")
import numpy as np
import detection
assert detection.__file__.startswith(tree), detection.__file__
from bench_pipeline import FrameList, kiss_pass, make_config, pipeline_once, simulated
glue = {"reg": 0.0, "det": 0.0}
if os.environ.get("QFTRACK_GLUE"):
    from odometry.laser_odometry import LaserOdometry
    from detection.detector import PeopleDetector
    def timed(cls, name, key):
        fn = getattr(cls, name)
        def wrapper(*a, **k):
            c = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                glue[key] += time.process_time() - c
        setattr(cls, name, wrapper)
    timed(LaserOdometry, "register", "reg")
    timed(PeopleDetector, "detect", "det")
class Edges(FrameList):  # the wall time of the first frame's arrival and of the last frame's end
    def __iter__(self):
        self.first = self.last = None
        for f in super().__iter__():
            if self.first is None:
                self.first = time.perf_counter()
            yield f
        self.last = time.perf_counter()
import bench_pipeline
bench_pipeline.FrameList = Edges
from odometry import OdometryConfig
from odometry.laser_odometry import kiss_config
frames, info, path = simulated(3, 30.0)
bare = [dataclasses.replace(f, truth=None) for f in frames]
clouds = {}
for b in bare:
    m = b.merged()
    xy = m.xy[m.valid]
    clouds[b.index] = np.ascontiguousarray(np.column_stack((xy, np.zeros(len(xy)))), dtype=np.float64)
kc = kiss_config(OdometryConfig())
work = Path(tempfile.mkdtemp())
run_info = dataclasses.replace(info, has_truth=False)
pipeline_once(bare[:20], run_info, path, make_config(), work, "warm")
n = len(bare)
for workers in [int(w) for w in os.environ["QFTRACK_WORKERS"].split(",")]:
    c = time.process_time()
    w1 = kiss_pass(bare, clouds, kc, 1)
    kcpu = time.process_time() - c
    k0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    glue["reg"] = glue["det"] = 0.0
    t0 = time.perf_counter()
    summary, run = pipeline_once(bare, run_info, path,
                                 make_config(workers=workers, mask_lag=2 if workers == 3 else 1),
                                 work, "speed")
    t1 = time.perf_counter()
    k1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    start, tail = 1000 * (run.first - t0), 1000 * (t1 - run.last)  # (with the folder's removal)
    c = time.process_time()
    w2 = kiss_pass(bare, clouds, kc, 1)
    kcpu = 1000 * (kcpu + time.process_time() - c) / (2 * n)
    main = 1000 * sum(run.cpu) / n
    alls = main + 1000 * ((k1.ru_utime + k1.ru_stime) - (k0.ru_utime + k0.ru_stime)) / n
    print(f"RESULT {workers} {main:.4f} {alls:.4f} {kcpu:.4f} {kcpu / max(main, alls / min(2, workers)):.4f} "
          f"{(w1 + w2) / 2 / summary.seconds:.4f} {os.getloadavg()[0]:.1f} "
          f"{main - 1000 * (glue['reg'] + glue['det']) / n:.4f} {1000 * sum(run.wall) / n:.4f} "
          f"{start:.2f} {tail:.2f}", flush=True)
'''


def unpack(rev: str) -> Path:
    """The tree of ``rev`` in a folder of its own under the temporary folder (``rev`` a
    folder holding a source tree: that folder, as it is)."""
    if (Path(rev) / "tracker" / "pipeline.py").exists():
        return Path(rev).resolve()
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", rev], check=True, capture_output=True,
                         text=True).stdout.strip()
    folder = Path(tempfile.gettempdir()) / f"qftrack_tree_{sha[:12]}"
    if not (folder / "tracker" / "pipeline.py").exists():
        folder.mkdir(exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def run_tree(tree: Path, workers: str, glue: bool = False) -> list[tuple[float, ...]]:
    env = dict(os.environ, PYTHONPATH=str(tree), QFTRACK_TREE=str(tree), QFTRACK_WORKERS=workers,
               QFTRACK_GLUE="1" if glue else "")
    out = subprocess.run([sys.executable, "-c", _ONE], env=env, cwd=tempfile.gettempdir(),
                         capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"{tree}: the run failed:\n{out.stderr[-2000:]}")
    return [tuple(float(v) for v in line.split()[1:]) for line in out.stdout.splitlines()
            if line.startswith("RESULT ")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", required=True, help="git revision (or folder) of the old tree")
    ap.add_argument("--new", default=None,
                    help="git revision (or folder) of the new tree (default: this working tree)")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", default="2", help="comma-separated pipeline.workers values")
    ap.add_argument("--glue", action="store_true",
                    help="also time the main process outside register and detect (wrappers)")
    args = ap.parse_args()
    trees = {"old": unpack(args.old), "new": unpack(args.new) if args.new else ROOT}
    print(f"== end to end, hall seed 3, 301 frames of 720 beams, no truth; old = {args.old} "
          f"({trees['old']}), new = {args.new or 'working tree'}; {args.runs} runs each, alternated "
          "after a warm-up run of each")
    for tree in trees.values():
        run_tree(tree, args.workers, args.glue)  # compile and cache the kernels
    got: dict[tuple[str, int], list[tuple[float, ...]]] = {}
    for k in range(args.runs):
        for name in (("old", "new") if k % 2 == 0 else ("new", "old")):
            for r in run_tree(trees[name], args.workers, args.glue):
                w = int(r[0])
                got.setdefault((name, w), []).append(r)
                print(f"  {name} workers {w}: CPU ms/frame main {r[1]:.3f} all {r[2]:.3f} KISS {r[3]:.3f}"
                      f" -> CPU ratio on 2 free cores {r[4]:.3f}; end-to-end ratio {r[5]:.3f} (load {r[6]:.1f})"
                      + (f"; glue {r[7]:.4f}" if args.glue else "")
                      + f"; main wall {r[8]:.3f}, start {r[9]:.1f} ms, tail {r[10]:.1f} ms", flush=True)
    for w in sorted({w for _, w in got}):
        for name in ("old", "new"):
            rs = got[(name, w)]
            med = [statistics.median(r[j] for r in rs) for j in range(1, len(rs[0]))]
            print(f"  median {name} workers {w}: main {med[0]:.3f} all {med[1]:.3f} KISS {med[2]:.3f}"
                  f" -> CPU ratio {med[3]:.3f}; end-to-end ratio {med[4]:.3f}"
                  + (f"; glue {med[6]:.4f}" if args.glue else "")
                  + f"; main wall {med[7]:.3f}, start {med[8]:.1f} ms, tail {med[9]:.1f} ms")


if __name__ == "__main__":
    main()
