"""The main process's detection chain of ``workers = 2`` (issue 8), old code against new,
interleaved frame by frame in one process (CPU time, ``time.process_time``).

``--old REV`` (default ``HEAD~1``): the modules of the main chain at that revision
(``detection/detector.py``, ``detection/grid.py``, ``detection/_kernels.py``,
``detection/qftr.py``, ``recordings/model.py``'s ``merge_scans``, ``detection/cli.py``; read
with ``git show REV:path`` into modules of their own, the old detector wired to the old grid,
kernels and classifier; kept as files under the temporary folder so that numba caches their
kernels) run beside the current ones on the same frames (hall, ``--seed``, ``--duration`` s,
720 beams, KISS-ICP poses of one shared registration):

1. ``merge_scans`` per frame, old and new;
2. ``PeopleDetector.detect`` per frame, old and new, and its stages (``stage_times``); what
   the main process does with a frame's segments for the tracking process: the segments
   (``segment_columns()`` and its legs before, ``segment_packet()`` and its leg centres when
   the revision has it), pickled;
3. the message through a real pipe to a process that drains it: one ``Connection.send`` per
   frame (before) against the frames two at a time, plain pickle and ``send_bytes`` (now);
4. the tracking process's text: ``segment_text`` of a frame's segment values, old and new;
5. ``load_classifier`` of the shipped rule file (a ``Pipeline`` is made with it), old and new;
6. when the working tree has them (session 6, second round), the pipeline's other
   main-process work, before and now: the people mask, the scan and pose row for the message
   (pickled), the check for a message from the tracking process (:func:`pipeline_extras`).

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
    """The module ``path`` as it was at ``rev`` (imported under ``name``). Its source stays
    in the temporary folder under a name of the revision and path (numba caches compiled
    kernels next to their source file, so a later run does not compile them again)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", rev], check=True,
                         capture_output=True, text=True).stdout.strip()
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{sha}:{path}"], check=True,
                          capture_output=True, text=True).stdout
    folder = Path(tempfile.gettempdir()) / f"qftrack_old_{sha[:12]}"
    folder.mkdir(exist_ok=True)
    tmp = folder / (path.replace("/", "_"))
    if not tmp.exists() or tmp.read_text() != text:
        tmp.write_text(text)
    spec = importlib.util.spec_from_file_location(name, tmp)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _drain(conn) -> None:  # the other end of the pipe (a forked process)
    while True:
        if conn.recv_bytes() == b"stop":
            return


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
    from tracker.app.pipeline import Pipeline

    import dataclasses
    import multiprocessing as mp

    import numpy as np

    import recordings.model as new_model
    from detection import qftr as new_qftr

    old_kernels = old_module(args.old, "detection/_kernels.py", "_old_kernels")
    old_grid = old_module(args.old, "detection/grid.py", "_old_grid")
    old_grid._kernels = old_kernels
    old_det = old_module(args.old, "detection/detector.py", "_old_detector")
    old_det._kernels, old_det.OccupancyGrids = old_kernels, old_grid.OccupancyGrids
    old_qftr = old_module(args.old, "detection/qftr.py", "_old_qftr")
    old_model = old_module(args.old, "recordings/model.py", "_old_model")
    old_cli = old_module(args.old, "detection/cli.py", "_old_detection_cli")
    frames, info, path = simulated(args.seed, args.duration)
    if args.no_truth:
        frames = [dataclasses.replace(f, truth=None) for f in frames]
    pipe = Pipeline(make_config())
    cfg, clf = pipe.detector.config, pipe.detector.classifier
    assert isinstance(clf, new_qftr.QFTRClassifier)
    old_clf = old_qftr.QFTRClassifier(clf.rules, weights=clf.weights,  # (a RuleBase: duck-typed)
                                      aggregation=clf.aggregation, slope=clf.slope,
                                      backend=clf.backend, min_psi=clf.min_psi)
    clfs = {"old": old_clf, "new": clf}
    warm = Pipeline(make_config())
    # compile, caches: every frame once (a window shift compiles the kernels it calls, e.g.
    # the saturation bitmap's rebuild, when first needed: not inside the timed pass)
    warm_poses = [warm.register(f)[0] for f in frames]
    for d in (old_det.PeopleDetector(cfg, old_clf), PeopleDetector(cfg, clf)):
        for f, pose in zip(frames, warm_poses):
            d.detect(f, pose)
    dets = {"old": old_det.PeopleDetector(cfg, old_clf), "new": PeopleDetector(cfg, clf)}
    for d in dets.values():
        d.stage_times = {}
    merges = {"old": old_model.merge_scans, "new": new_model.merge_scans}
    cpu = {"old": 0.0, "new": 0.0}
    merge = {"old": 0.0, "new": 0.0}
    msg = {"old": 0.0, "new": 0.0}
    values = []
    payloads: dict[str, list] = {"old": [], "new": []}
    for k, f in enumerate(frames):
        pose, _ = pipe.register(f)
        pipe._legs.append(pipe._exclude_xy)  # (the mask is not what is measured here)
        got = {}
        for name in (("old", "new") if k % 2 == 0 else ("new", "old")):
            c = time.process_time()
            merges[name](f.scans, f.truth)
            merge[name] += time.process_time() - c
            c = time.process_time()
            det = dets[name].detect(f, pose)
            cpu[name] += time.process_time() - c
            # what the main process makes of the segments for the tracking process, pickled
            c = time.process_time()
            packet = det.segment_packet() if hasattr(det, "segment_packet") else None
            if packet is not None:  # the detector's arrays and the legs' centres
                packet.leg_xy()
                seg, legs = packet, None
            else:  # the columns and their legs
                seg = det.segment_columns()
                legs = seg.legs()
                np.array([(m[0], m[1]) for m in legs], dtype=np.float64).reshape(-1, 2)
            pickle.dumps((seg, legs), protocol=pickle.HIGHEST_PROTOCOL)
            msg[name] += time.process_time() - c
            payloads[name].append((f.index, f.stamp, pose[:2], False, "", seg, legs, None,
                                   (pose[:2], f.merged().bearing + pose[2], f.merged().ranges), False))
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
    print(f"  merge_scans                old {1000 * merge['old'] / n:7.3f}   new {1000 * merge['new'] / n:7.3f}"
          f"   saved {1000 * (merge['old'] - merge['new']) / n:6.3f}")
    print(f"  PeopleDetector.detect      old {1000 * cpu['old'] / n:7.3f}   new {1000 * cpu['new'] / n:7.3f}"
          f"   saved {1000 * (cpu['old'] - cpu['new']) / n:6.3f}")
    for stage in dets["new"].stage_times:
        o, w = dets["old"].stage_times.get(stage, 0.0), dets["new"].stage_times[stage]
        print(f"    {stage:22s}   old {1000 * o / n:7.3f}   new {1000 * w / n:7.3f}")
    print(f"  segments for the message   old {1000 * msg['old'] / n:7.3f}   new {1000 * msg['new'] / n:7.3f}"
          f"   saved {1000 * (msg['old'] - msg['new']) / n:6.3f}   (made and pickled)")
    # the message through a pipe to a process that drains it (as the tracking process does,
    # here without the tracking): one Connection.send a frame, or two frames a message
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    here, there = ctx.Pipe()
    drain = ctx.Process(target=_drain, args=(there,), daemon=True)
    drain.start()
    there.close()
    pipe_cpu = {"old": 0.0, "new": 0.0}
    for rep in range(args.repeats):
        for j in range(0, n - 1, 2):
            for name in (("old", "new") if (j // 2 + rep) % 2 == 0 else ("new", "old")):
                a, b = payloads[name][j], payloads[name][j + 1]
                c = time.process_time()
                if name == "old":
                    here.send(("frame", a))
                    here.send(("frame", b))
                else:
                    here.send_bytes(pickle.dumps(("frames", [a, b]), protocol=pickle.HIGHEST_PROTOCOL))
                pipe_cpu[name] += time.process_time() - c
                time.sleep(0.0005)  # the reader waits for the next message, as it mostly does
    here.send_bytes(b"stop")
    drain.join()
    m = 2 * (n // 2) * args.repeats
    print(f"  message through the pipe   old {1000 * pipe_cpu['old'] / m:7.3f}   new {1000 * pipe_cpu['new'] / m:7.3f}"
          f"   (old: Connection.send a frame; new: two frames a message, pickle + send_bytes)")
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
    pipeline_extras(frames, [v[0] for v in values], args.repeats)


def pipeline_extras(frames: list, indices: list, repeats: int) -> None:
    """The main process's other per-frame work of ``workers = 2`` that session 6's second
    round changed, the two ways side by side (order alternated; the same results checked):

    * the people mask: ``transform_points`` of the legs then ``people_mask`` on the beams'
      columns (before) against ``people_mask_xy`` (one compiled call);
    * the frame's scan and pose row for the tracking process, pickled: ``_scan_arrays`` and
      ``_pose_line`` made here (before) against ``_PolarScan`` and the (pose, flags) tuple;
    * the check for a message from the tracking process: ``Connection.poll()`` against a
      kept ``select.poll`` object.
    """
    import multiprocessing as mp
    import select

    import numpy as np

    from recordings.model import invert_pose, transform_points
    from tracker.app import pipeline as pl
    from tracker._pipeline_kernels import people_mask

    if not hasattr(pl, "_PolarScan") or not hasattr(pl, "people_mask_xy"):
        return
    rng = np.random.default_rng(0)
    here, there = mp.Pipe()
    poller = select.poll()
    poller.register(here.fileno(), select.POLLIN)
    t = {k: [0.0, 0.0] for k in ("mask", "scan", "poll")}
    r2 = 0.35 ** 2
    m0 = frames[0].merged()  # compile / load both kernels first
    people_mask(m0.xy[:, 0], m0.xy[:, 1], m0.valid, np.zeros((1, 2)), r2)
    pl.people_mask_xy(m0.xy, m0.valid, np.zeros((1, 2)), (0.0, 0.0, 0.0), r2)
    for rep in range(repeats):
        for k, f in enumerate(frames):
            m = f.merged()
            pose = (0.01 * k, -0.02 * k, 0.001 * k)
            legs = rng.normal(0.0, 2.0, (int(rng.integers(1, 6)), 2))  # world legs near the robot
            pred = invert_pose(pose)
            for way in ((0, 1) if (k + rep) % 2 == 0 else (1, 0)):
                c = time.process_time()
                if way == 0:
                    got0 = people_mask(m.xy[:, 0], m.xy[:, 1], m.valid, transform_points(pred, legs), r2)
                else:
                    got1 = pl.people_mask_xy(m.xy, m.valid, legs, pred, r2)
                t["mask"][way] += time.process_time() - c
                c = time.process_time()
                if way == 0:
                    b0 = pickle.dumps((pl._pose_line(f, pose, ()), pl._scan_arrays(f, pose)),
                                      protocol=pickle.HIGHEST_PROTOCOL)
                else:
                    b1 = pickle.dumps(((pose, () + f.flags), pl._PolarScan(f, pose)),
                                      protocol=pickle.HIGHEST_PROTOCOL)
                t["scan"][way] += time.process_time() - c
                c = time.process_time()
                if way == 0:
                    here.poll()
                else:
                    poller.poll(0)
                t["poll"][way] += time.process_time() - c
            if (got0 is None) != (got1 is None) or (got0 is not None and not np.array_equal(got0, got1)):
                raise SystemExit(f"frame {f.index}: people masks differ")
            line, (pos, bearing, ranges) = pickle.loads(b0)
            (p1, flags), scan = pickle.loads(b1)
            pos1, bearing1, ranges1 = scan.arrays()
            if (line != pl._pose_row(f.index, f.stamp, p1, flags) or pos != pos1
                    or bearing.tobytes() != bearing1.tobytes() or ranges.tobytes() != ranges1.tobytes()):
                raise SystemExit(f"frame {f.index}: the scan or pose row differs")
    here.close()
    there.close()
    n = len(frames) * repeats
    print("  the pipeline's other main-process work (before / now, CPU ms per frame, interleaved):")
    for key, label in (("mask", "people mask (legs transformed, mask)"),
                       ("scan", "scan + pose row for the message, pickled"),
                       ("poll", "check for a message (poll)")):
        b, a = (1000 * v / n for v in t[key])
        print(f"    {label:42s} before {b:7.4f}   now {a:7.4f}   saved {b - a:7.4f}")


if __name__ == "__main__":
    main()
