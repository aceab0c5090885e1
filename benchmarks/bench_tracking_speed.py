"""The tracking stage's CPU cost now against a base revision of the speed files, side by side (issue 8).

    nice python benchmarks/bench_tracking_speed.py [--base be883bf] [--seed 3] [--duration 30]
        [--repeats 3] [--files tracker/tracker.py,tracker/motion.py,...]

The defaults measure session 6's speed work (issue 8's bar: ≤ 1.2 CPU ms a step): the files
it changed, against ``be883bf`` (session 5's last commit). Session 5's figures:
``--base 1e77bdf --files tracker/motion.py,tracker/visibility.py,tracker/_kernels.py``.

The tracker's inputs of the end-to-end pipeline (hall ``--seed``, KISS odometry, QFTR
detections, the frame's scan: what :class:`tracker.pipeline.TrackingStage` gives
:meth:`tracker.MultiTargetTracker.step`) are recorded once. Then two trackers run them
**interleaved frame by frame** in this process, so that both see the same machine load:

* *now* — the ``tracker`` package of the work tree;
* *base* — a copy of that same package (imported as ``tracker_base``) in which only
  ``--files`` are taken from git revision ``--base``: the change measured is that of those
  files alone, whatever else changed in the tracker since.

Printed: CPU ms per step of each (total over the run, best of ``--repeats`` passes), the
ratio, and whether the tracks of the two are the same (bit for bit, every field the
pipeline writes).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SPEED_FILES = ("tracker/tracker.py,tracker/motion.py,tracker/management.py,tracker/visibility.py,"
               "tracker/leg_association.py,tracker/_kernels.py,tracker/types.py")


def base_package(rev: str, files: list[str], where: Path) -> Any:
    """The work tree's ``tracker`` package as ``tracker_base`` under ``where``, with
    ``files`` taken from git revision ``rev``; imported."""
    pkg = where / "tracker_base"
    pkg.mkdir()
    for src in (ROOT / "tracker").glob("*.py"):
        rel = f"tracker/{src.name}"
        text = (subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{rel}"], check=True,
                               capture_output=True, text=True).stdout if rel in files
                else src.read_text())
        text = re.sub(r"\b(from|import) tracker([.\s])", r"\1 tracker_base\2", text)
        (pkg / src.name).write_text(text)
    sys.path.insert(0, str(where))
    return importlib.import_module("tracker_base.tracker")


def record_inputs(seed: int, duration: float) -> tuple[list[tuple], Any]:
    """Per frame (legs, stamp, sensor, scan arrays) as the pipeline gives them to the tracker."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_pipeline import make_config, simulated

    from tracker.pipeline import Pipeline

    frames, _, _ = simulated(seed, duration)
    pipe = Pipeline(make_config())
    rec: list[tuple] = []
    step = pipe.tracker.step

    def recording(legs, stamp, sensor=None, scan=None):
        rec.append((list(legs), stamp, sensor,
                    None if scan is None else (tuple(scan.origin), scan.bearing.copy(), scan.ranges.copy())))
        return step(legs, stamp, sensor=sensor, scan=scan)

    pipe.tracker.step = recording
    for f in frames:
        pipe.step(dataclasses.replace(f, truth=None))
    return rec, pipe.tracker.config


def _key(tracks: list[Any]) -> list[tuple]:
    return [(t.id, t.x, t.y, t.vx, t.vy, np.asarray(t.covariance).tobytes(), t.p_moving, t.moving,
             t.confirmed, t.status) for t in tracks]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="be883bf", help="git revision of the files before the change")
    ap.add_argument("--files", default=SPEED_FILES, help="comma list of tracker files taken from --base")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    files = [f for f in args.files.split(",") if f]
    from tracker.tracker import MultiTargetTracker
    from tracker.visibility import ScanView

    rec, config = record_inputs(args.seed, args.duration)
    with tempfile.TemporaryDirectory(prefix="bench_tracking_") as tmp:
        base = base_package(args.base, files, Path(tmp))
        btypes = importlib.import_module("tracker_base.types")
        bvis = importlib.import_module("tracker_base.visibility")
        bcfg = importlib.import_module("tracker_base.config").TrackerConfig(**dataclasses.asdict(config))
        now_in = [(legs, st, se, None if sc is None else ScanView.from_polar(*sc)) for legs, st, se, sc in rec]
        base_in = [([btypes.LegMeasurement(**{f.name: getattr(m, f.name) for f in dataclasses.fields(m)})
                     for m in legs], st, se, None if sc is None else bvis.ScanView.from_polar(*sc))
                   for legs, st, se, sc in rec]
        n = len(rec)
        best = {"now": float("inf"), "base": float("inf")}
        same = True
        for rep in range(args.repeats):
            trackers = {"now": MultiTargetTracker(config), "base": base.MultiTargetTracker(bcfg)}
            cpu = {"now": 0.0, "base": 0.0}
            order = ("now", "base") if rep % 2 == 0 else ("base", "now")
            for k in range(n):
                out = {}
                for name in order:
                    legs, st, se, sc = (now_in if name == "now" else base_in)[k]
                    c = time.process_time()
                    out[name] = trackers[name].step(legs, st, sensor=se, scan=sc)
                    cpu[name] += time.process_time() - c
                same = same and _key(out["now"]) == _key(out["base"])
            for name in best:
                best[name] = min(best[name], 1000 * cpu[name] / n)
    print(f"tracking stage, hall seed {args.seed}, {n} frames (the pipeline's tracker inputs, with "
          f"the scan), interleaved frame by frame, best of {args.repeats}:")
    print(f"  base ({args.base}: {', '.join(files)}): {best['base']:6.3f} CPU ms per step")
    print(f"  now (work tree): {best['now']:6.3f} CPU ms per step  -> {best['base'] / best['now']:.2f}x, "
          f"{best['now'] - best['base']:+.3f} ms")
    print(f"  tracks the same, bit for bit, every frame: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
