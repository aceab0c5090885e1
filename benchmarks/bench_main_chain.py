"""The main process's detection chain of ``workers = 2`` (issue 8), old code against new,
interleaved frame by frame in one process (CPU time, ``time.process_time``).

``--old REV`` (default ``HEAD~1``): the detection modules of that revision
(``detection/detector.py``, ``detection/cli.py``; read with ``git show REV:path`` into a
temporary module) run beside the current ones on the same frames (hall, ``--seed``,
``--duration`` s, 720 beams, KISS-ICP poses of one shared registration):

1. ``PeopleDetector.detect`` per frame, old and new, and its stages (``stage_times``); the
   segments of the message to the tracking process (``segment_columns()`` pickled);
2. the tracking process's text: ``segment_text`` of a frame's segment values, old and new;
3. ``load_classifier`` of the shipped rule file (a ``Pipeline`` is made with it), old and new.

Every frame's segment values must be equal old and new (checked: the run stops otherwise).

Run: ``nice python benchmarks/bench_main_chain.py [--old REV] [--seed 3] [--duration 30]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def old_module(rev: str, path: str, name: str):
    """The module ``path`` as it was at ``rev`` (imported under ``name``)."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], check=True,
                          capture_output=True, text=True).stdout
    fd, tmp = tempfile.mkstemp(suffix=".py", prefix=name + "_")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    spec = importlib.util.spec_from_file_location(name, tmp)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    os.unlink(tmp)
    return mod


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="HEAD~1")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--no-truth", action="store_true",
                    help="frames without ground truth (as the end-to-end rows: no true classes)")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the frames (text, rules)")
    args = ap.parse_args()

    import detection.cli as new_cli
    from bench_pipeline import make_config, simulated
    from detection.detector import PeopleDetector
    from tracker.pipeline import Pipeline

    old_det = old_module(args.old, "detection/detector.py", "_old_detector")
    old_cli = old_module(args.old, "detection/cli.py", "_old_detection_cli")
    frames, info, path = simulated(args.seed, args.duration)
    if args.no_truth:
        import dataclasses
        frames = [dataclasses.replace(f, truth=None) for f in frames]
    pipe = Pipeline(make_config())
    cfg, clf = pipe.detector.config, pipe.detector.classifier
    warm = Pipeline(make_config())
    for d in (old_det.PeopleDetector(cfg, clf), PeopleDetector(cfg, clf)):  # compile, load caches
        for f in frames[:5]:
            d.detect(f, warm.register(f)[0])
    dets = {"old": old_det.PeopleDetector(cfg, clf), "new": PeopleDetector(cfg, clf)}
    for d in dets.values():
        d.stage_times = {}
    cpu = {"old": 0.0, "new": 0.0}
    msg = {"old": 0.0, "new": 0.0}
    values = []
    for k, f in enumerate(frames):
        pose, _ = pipe.register(f)
        pipe._legs.append(pipe._exclude_xy)  # (the mask is not what is measured here)
        got = {}
        for name in (("old", "new") if k % 2 == 0 else ("new", "old")):
            c = time.process_time()
            det = dets[name].detect(f, pose)
            cpu[name] += time.process_time() - c
            c = time.process_time()  # the message's segments: SegmentColumns, pickled
            pickle.dumps(det.segment_columns(), protocol=pickle.HIGHEST_PROTOCOL)
            msg[name] += time.process_time() - c
            got[name] = det.segment_values()
        if got["old"] != got["new"]:
            # NaN != NaN inside tuples compares by identity: compare the text
            if new_cli.segment_text(f.index, f.stamp, got["old"]) != new_cli.segment_text(
                    f.index, f.stamp, got["new"]):
                raise SystemExit(f"frame {f.index}: old and new segment values differ")
        values.append((f.index, f.stamp, got["new"]))
    n = len(frames)
    print(f"== hall seed {args.seed}, {n} frames, {info.lasers[0].beams if hasattr(info, 'lasers') else 720} beams; "
          f"old = {args.old}, new = working tree; CPU ms per frame, interleaved (order alternated)")
    print(f"  PeopleDetector.detect      old {1000 * cpu['old'] / n:7.3f}   new {1000 * cpu['new'] / n:7.3f}"
          f"   saved {1000 * (cpu['old'] - cpu['new']) / n:6.3f}")
    for stage in dets["new"].stage_times:
        o, w = dets["old"].stage_times.get(stage, 0.0), dets["new"].stage_times[stage]
        print(f"    {stage:22s}   old {1000 * o / n:7.3f}   new {1000 * w / n:7.3f}")
    print(f"  segment_columns + pickle   old {1000 * msg['old'] / n:7.3f}   new {1000 * msg['new'] / n:7.3f}"
          f"   (the segments of the message to the tracking process)")
    text = {"old": 0.0, "new": 0.0}
    for rep in range(args.repeats):
        for j, (i, stamp, v) in enumerate(values):
            order = (("old", old_cli), ("new", new_cli)) if (j + rep) % 2 == 0 else (("new", new_cli), ("old", old_cli))
            out = {}
            for name, mod in order:
                c = time.process_time()
                out[name] = mod.segment_text(i, stamp, v)
                text[name] += time.process_time() - c
            if out["old"] != out["new"]:
                raise SystemExit(f"frame {i}: segment_text differs")
    m = n * args.repeats
    print(f"  segment_text (tracking process)   old {1000 * text['old'] / m:7.3f}   new {1000 * text['new'] / m:7.3f}")
    rules = {"old": 0.0, "new": 0.0}
    for rep in range(max(args.repeats, 3)):
        for name, mod in ((("old", old_cli), ("new", new_cli)) if rep % 2 == 0 else (("new", new_cli), ("old", old_cli))):
            c = time.process_time()
            mod.load_classifier(None, cfg)
            rules[name] += time.process_time() - c
    r = max(args.repeats, 3)
    print(f"  load_classifier (per Pipeline)   old {1000 * rules['old'] / r:7.2f} ms   new {1000 * rules['new'] / r:7.2f} ms")


if __name__ == "__main__":
    main()
