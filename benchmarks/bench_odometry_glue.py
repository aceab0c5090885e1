"""The odometry's own cost around KISS-ICP (issue 8's throughput), old code against new,
interleaved frame by frame in one process, and the poses compared to the byte.

    nice python benchmarks/bench_odometry_glue.py [--old REV] [--seeds 3,4] [--duration 60]
        [--speed-seed 3] [--speed-duration 30] [--passes 3] [--logs mit-csail,intel,fr079]
        [--skip-real]

``--old REV`` (default ``HEAD``): ``odometry/laser_odometry.py``, ``registration.py``,
``se2.py``, ``forget.py`` and ``_kernels.py`` as they were at that revision (read with ``git show``, kept
as files under the temporary folder so numba caches their kernels, the old
``laser_odometry`` wired to the old ``registration`` / ``se2``); the rest of the package
(``config``, ``heap``, ``_glue``, ``recordings``) is the working tree's for both.

1. **Speed** (hall ``--speed-seed``, ``--speed-duration`` s, 720 beams, frames without their
   truth as from a real bag, no people mask; ``--passes`` passes, each pass one fresh
   ``LaserOdometry`` of each, frame by frame, old and new in alternating order): CPU time
   (``time.thread_time``) of ``register`` per frame, of KISS-ICP's
   ``_align_points_to_map`` inside it (timed by a proxy around the pybind registration
   object), of the map update (``_update_map``, which holds KISS-ICP's own map insertion and
   the map forgetting) and what is left: **our part** = register − align − map update.
   The medians over passes are printed, and the ratio new / old. Before the registrations of
   each frame, ``recordings.model.merge_scans`` of the frame (with its truth, as the
   pipeline's benchmark runs it) by the old ``model.py`` and the new one, timed the same way.
1b. **Speed, whole passes**: the same frames, each pass one fresh instance registering them
   all alone, old and new alternating pass by pass (``--passes`` rounded up to even): register
   and align per frame, medians (no instance on the other's cache).
2. **Byte identity**: the poses (float64 bytes) and flags of old and new on hall seeds
   ``--seeds`` over ``--duration`` s (frames without truth; once with no mask, once with the
   true legs masked as the pipeline masks detected legs) and on the three real SLAM logs of
   ``../shared/data/slam`` (``bench_odometry``'s readers). Any difference is printed and the
   exit code is 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

OLD_FILES = ("odometry/_kernels.py", "odometry/se2.py", "odometry/registration.py",
             "odometry/forget.py", "odometry/laser_odometry.py")


def old_odometry(rev: str):
    """The old ``laser_odometry`` module, importing the old ``_kernels``, ``se2`` and
    ``registration`` (``sys.modules`` swapped while each is executed, then restored)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", rev], check=True,
                         capture_output=True, text=True).stdout.strip()
    folder = Path(tempfile.gettempdir()) / f"qftrack_old_odometry_{sha[:12]}"
    folder.mkdir(exist_ok=True)
    saved = {p: sys.modules.get(_name(p)) for p in OLD_FILES}
    mods = {}
    try:
        for path in OLD_FILES:
            text = subprocess.run(["git", "-C", str(ROOT), "show", f"{sha}:{path}"], check=True,
                                  capture_output=True, text=True).stdout
            tmp = folder / path.replace("/", "_")
            if not tmp.exists() or tmp.read_text() != text:
                tmp.write_text(text)
            spec = importlib.util.spec_from_file_location(f"_old_{Path(path).stem}", tmp)
            mod = importlib.util.module_from_spec(spec)
            sys.modules[spec.name] = mod  # (dataclasses look their module up)
            sys.modules[_name(path)] = mod  # what the next old module imports
            spec.loader.exec_module(mod)
            mods[path] = mod
    finally:
        for path, mod in saved.items():
            if mod is None:
                sys.modules.pop(_name(path), None)
            else:
                sys.modules[_name(path)] = mod
    return mods["odometry/laser_odometry.py"], sha


def _name(path: str) -> str:
    return path[:-3].replace("/", ".")


class _AlignProxy:
    """Stands in for KISS-ICP's pybind ``_Registration``: times ``_align_points_to_map``."""

    def __init__(self, inner, clock: dict) -> None:
        self._inner, self._clock = inner, clock

    def _align_points_to_map(self, *args, **kw):
        t = time.thread_time()
        out = self._inner._align_points_to_map(*args, **kw)
        self._clock["align"] += time.thread_time() - t
        return out


def instrumented(cls, config=None):
    """A ``LaserOdometry`` of ``cls`` whose registration and map update are timed."""
    odo = cls("kiss", config)
    clock = {"align": 0.0, "map": 0.0}
    reg = odo._kiss.registration
    reg._registration = _AlignProxy(reg._registration, clock)
    update = odo._update_map

    def timed_update(points, T):
        t = time.thread_time()
        update(points, T)
        clock["map"] += time.thread_time() - t

    odo._update_map = timed_update
    return odo, clock


def old_model(sha: str):
    """``recordings/model.py`` at ``sha`` as a module of its own (its ``merge_scans``)."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{sha}:recordings/model.py"], check=True,
                          capture_output=True, text=True).stdout
    folder = Path(tempfile.gettempdir()) / f"qftrack_old_odometry_{sha[:12]}"
    folder.mkdir(exist_ok=True)
    tmp = folder / "recordings_model.py"
    if not tmp.exists() or tmp.read_text() != text:
        tmp.write_text(text)
    spec = importlib.util.spec_from_file_location("_old_recordings_model", tmp)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


def bench_speed(classes: dict, merges: dict, seed: int, duration: float, passes: int) -> None:
    from recordings.simulate import simulate

    with_truth = list(simulate("hall", seed=seed, duration=duration))
    frames = [dataclasses.replace(f, truth=None) for f in with_truth]
    for f in frames:
        f.merged()
    for cls in classes.values():  # compile / load the kernels
        odo = cls("kiss")
        for f in frames[:5]:
            odo.register(f)
    for merge in merges.values():
        merge(with_truth[0].scans, with_truth[0].truth)
    n = len(frames)
    print(f"== 1. speed: hall seed {seed}, {n} frames of {len(frames[0].merged())} beams, no truth, "
          f"no mask; {passes} passes, old / new alternating frame by frame (CPU ms a frame, "
          f"time.thread_time); merge_scans of each frame (with its truth: the beam classes "
          f"copied, as in the pipeline's benchmark) before its registrations ==", flush=True)
    rows: dict[str, list] = {k: [] for k in classes}
    for p in range(passes):
        odos = {k: instrumented(cls) for k, cls in classes.items()}
        total = dict.fromkeys(classes, 0.0)
        merge = dict.fromkeys(classes, 0.0)
        for i, f in enumerate(frames):
            order = list(classes) if i % 2 == 0 else list(classes)[::-1]
            g = with_truth[i]
            for k in order:
                t = time.thread_time()
                merges[k](g.scans, g.truth)
                merge[k] += time.thread_time() - t
            for k in order:
                odo = odos[k][0]
                t = time.thread_time()
                odo.register(f)
                total[k] += time.thread_time() - t
        for k in classes:
            c = odos[k][1]
            rows[k].append((total[k] / n, c["align"] / n, c["map"] / n, merge[k] / n))
            tot, al, mp, mg = rows[k][-1]
            print(f"  pass {p + 1} {k:3s}: register {1e3 * tot:.3f}  align {1e3 * al:.3f}  map update "
                  f"{1e3 * mp:.3f}  our part {1e3 * (tot - al - mp):.3f}  register − align "
                  f"{1e3 * (tot - al):.3f}  merge_scans {1e3 * mg:.4f}", flush=True)
    # medians over passes of each column, "our part" and "register − align" per pass first
    med = {k: [statistics.median(col) for col in zip(*[(t, a, m, t - a - m, t - a, g)
                                                       for t, a, m, g in rows[k]])]
           for k in classes}
    for k in classes:
        tot, al, mp, ours, rest, mg = med[k]
        print(f"  median {k:3s}: register {1e3 * tot:.3f}  align {1e3 * al:.3f}  map update {1e3 * mp:.3f}"
              f"  our part {1e3 * ours:.3f}  (register − align {1e3 * rest:.3f})  merge_scans "
              f"{1e3 * mg:.4f}")
    if set(classes) == {"old", "new"}:
        o, w = med["old"], med["new"]
        print(f"  new / old: register {w[0] / o[0]:.3f}; our part {w[3] / o[3]:.3f}; register − align "
              f"{w[4] / o[4]:.3f}; merge_scans {w[5] / o[5]:.3f}; saved {1e3 * (o[0] - w[0]):.3f} ms a "
              f"frame of register, {1e3 * (o[4] - w[4]):.3f} of register − align, "
              f"{1e3 * (o[3] - w[3]):.3f} "
              f"of our part (align {1e3 * (o[1] - w[1]):+.3f}, map update {1e3 * (o[2] - w[2]):+.3f}; the "
              f"two instances' align and map update differ by about ±0.015 when old and new are the "
              f"same code), {1e3 * (o[5] - w[5]):.4f} of merge_scans")


def bench_whole_passes(classes: dict, seed: int, duration: float, passes: int) -> None:
    """Each pass one instance registers every frame alone, old and new passes alternating
    (the order swapped every pass): no instance runs on the other's cache, as the odometry
    runs in the pipeline. CPU time of ``register`` and of KISS-ICP's ``_align_points_to_map``."""
    from recordings.simulate import simulate

    frames = [dataclasses.replace(f, truth=None) for f in simulate("hall", seed=seed, duration=duration)]
    for f in frames:
        f.merged()
    for cls in classes.values():  # past the first fold of the map forgetting (loads its kernel)
        odo = cls("kiss")
        for f in frames[:120]:
            odo.register(f)
    n = len(frames)
    print(f"== 1b. speed, whole passes: hall seed {seed}, {n} frames; {passes} passes of each, "
          f"old and new alternating pass by pass (CPU ms a frame, time.thread_time) ==", flush=True)
    rows: dict[str, list] = {k: [] for k in classes}
    for p in range(passes):
        for k in (list(classes) if p % 2 == 0 else list(classes)[::-1]):
            odo, clock = instrumented(classes[k])
            t = time.thread_time()
            for f in frames:
                odo.register(f)
            t = (time.thread_time() - t) / n
            rows[k].append((t, clock["align"] / n))
            print(f"  pass {p + 1} {k:3s}: register {1e3 * t:.3f}  align {1e3 * rows[k][-1][1]:.3f}  "
                  f"register − align {1e3 * (t - rows[k][-1][1]):.3f}", flush=True)
    med = {k: (statistics.median(t for t, _ in r), statistics.median(a for _, a in r),
               statistics.median(t - a for t, a in r)) for k, r in rows.items()}
    for k, (t, a, rest) in med.items():
        print(f"  median {k:3s}: register {1e3 * t:.3f}  align {1e3 * a:.3f}  register − align "
              f"{1e3 * rest:.3f}")
    if set(classes) == {"old", "new"}:
        o, w = med["old"], med["new"]
        print(f"  new / old: register {w[0] / o[0]:.3f}; register − align {w[2] / o[2]:.3f}; saved "
              f"{1e3 * (o[0] - w[0]):.3f} ms a frame of register, {1e3 * (o[2] - w[2]):.3f} of "
              f"register − align (align {1e3 * (o[1] - w[1]):+.3f})")


def trajectory(cls, frames, masks=None):
    odo = cls("kiss")
    poses, flags = [], []
    for i, f in enumerate(frames):
        r = odo.register(f, exclude=None if masks is None else masks[i])
        poses.append(tuple(r.pose))
        flags.append(r.flags)
    return np.array(poses, dtype=np.float64), flags


def compare(label: str, classes: dict, frames, masks=None) -> bool:
    got = {k: trajectory(cls, frames, masks) for k, cls in classes.items()}
    (po, fo), (pn, fn) = got["old"], got["new"]
    same = po.tobytes() == pn.tobytes() and fo == fn
    diff = "" if same else (f"; first differing frame {int(np.flatnonzero((po != pn).any(axis=1) | np.array([a != b for a, b in zip(fo, fn)]))[0])}"
                            if po.shape == pn.shape else f"; shapes {po.shape} {pn.shape}")
    print(f"  {label:34s} {len(frames):6d} frames: poses and flags {'IDENTICAL to the byte' if same else 'DIFFER'}{diff}",
          flush=True)
    return same


def bench_identity(classes: dict, seeds: list[int], duration: float, logs: list[str]) -> bool:
    from recordings.simulate import simulate

    print("== 2. byte identity, old against new ==", flush=True)
    ok = True
    for seed in seeds:
        frames = list(simulate("hall", seed=seed, duration=duration))
        masks = []
        for f in frames:
            cls = f.merged().beam_class
            masks.append(None if cls is None else (cls == 1) | (cls == 2))
        bare = [dataclasses.replace(f, truth=None) for f in frames]
        ok &= compare(f"hall seed {seed}, no truth, no mask", classes, bare)
        ok &= compare(f"hall seed {seed}, no truth, legs masked", classes, bare, masks)
        ok &= compare(f"hall seed {seed}, with truth (anchor)", classes, frames)
    if logs:
        from bench_odometry import DATA, LOGS, load_frames

        for name in logs:
            path = DATA / LOGS[name]
            if not path.exists():
                print(f"  {name}: {path} not found; skipped")
                continue
            ok &= compare(f"{name}", classes, load_frames(path))
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", default="HEAD")
    ap.add_argument("--seeds", default="3,4")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--speed-seed", type=int, default=3)
    ap.add_argument("--speed-duration", type=float, default=30.0)
    ap.add_argument("--passes", type=int, default=3)
    ap.add_argument("--logs", default="mit-csail,intel,fr079")
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-identity", action="store_true")
    a = ap.parse_args()
    from odometry.laser_odometry import LaserOdometry

    old, sha = old_odometry(a.old)
    print(f"old: {a.old} = {sha[:12]}; new: the working tree", flush=True)
    from recordings.model import merge_scans

    classes = {"old": old.LaserOdometry, "new": LaserOdometry}
    merges = {"old": old_model(sha).merge_scans, "new": merge_scans}
    if not a.skip_speed:
        bench_speed(classes, merges, a.speed_seed, a.speed_duration, max(1, a.passes))
        bench_whole_passes(classes, a.speed_seed, a.speed_duration, max(2, a.passes + a.passes % 2))
    ok = True
    if not a.skip_identity:
        ok = bench_identity(classes, [int(s) for s in a.seeds.split(",") if s], a.duration,
                            [] if a.skip_real else [n for n in a.logs.split(",") if n])
        print(f"all identical: {'YES' if ok else 'NO'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
