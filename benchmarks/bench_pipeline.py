"""The end-to-end pipeline: speed against KISS-ICP, tracking quality, memory on a long run (issue 8).

    nice python benchmarks/bench_pipeline.py [--seeds 7,8] [--duration 60] [--speed-duration 30]
        [--long-duration 3600] [--long-frames 6000] [--skip speed,quality,memory]

Prints, measured in one run:

1. **Speed** — the whole pipeline (:func:`tracker.pipeline.run_pipeline`: KISS odometry with
   people masked, detection with the default QFTR rules, JPDA / GNN tracking, CSV outputs
   written and flushed every frame) on a 720-beam simulated ``hall`` run, and KISS-ICP alone
   (``kiss_icp.kiss_icp.KissICP.register_frame`` with the project's ``KISSConfig``, see
   :func:`odometry.laser_odometry.kiss_config`, on the merged scan points as N×3 float64, z = 0,
   empty timestamps) on the same scans, **interleaved frame by frame** (KISS-ICP alone registers
   frame k just before the pipeline gets frame k), so that both see the same machine load.
   Frames are simulated before timing. Wall-clock medians / totals and process CPU time are
   printed with the ratio throughput(pipeline) / throughput(KISS-ICP) (target ≥ 0.5). The
   pipeline is timed on a run without truth (what ``qftrack track`` does on a real bag) and
   with truth (the streaming evaluator adds the CLEAR-MOT bookkeeping).
2. **Quality** — MOTA, IDF1, state accuracy (and leg precision / recall, %correct, ID switches)
   on simulated ``hall`` runs with seeds other than the shipped sample's (2026), for
   odometry ``kiss`` / ``truth`` × detector ``qftr`` (default rules) / ``truth`` (oracle) ×
   association ``jpda`` / ``gnn``; per seed and the mean over seeds (goal: MOTA ≥ 0.7 with
   ``kiss`` + ``qftr``).
3. **Memory** — RSS (``/proc/self/status`` VmRSS) sampled every 100 frames while the pipeline
   streams a long simulated ``hall`` run (``--long-duration`` s of simulated time, of which the
   first ``--long-frames`` frames are processed; 0 = all), with the RSS after 10 % and after
   100 % of the processed frames (once without the streaming evaluator, as on a run without
   truth, and once with it), the least-squares slope (MB per 1000 frames) over the second
   half, and the growth that slope extrapolates to over a one-hour run (36 000 frames).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

SAMPLE_SEED = 2026
HOUR_FRAMES = 36000


class FrameList:
    """A :class:`recordings.Run` over frames held in memory (simulated before timing).

    ``before_frame(frame)`` is called just before each frame is handed to the consumer, and the
    time the consumer spends between two frames is recorded (wall and CPU), so that the
    consumer's per-frame cost excludes whatever ``before_frame`` does.
    """

    def __init__(self, frames: list, info: Any, path: str,
                 before_frame: Callable[[Any], None] | None = None) -> None:
        self.frames, self.info, self.path = frames, info, path
        self.before_frame = before_frame
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def __iter__(self) -> Iterator:
        self.wall, self.cpu = [], []
        for f in self.frames:
            if self.before_frame is not None:
                self.before_frame(f)
            t, c = time.perf_counter(), time.process_time()
            yield f
            self.wall.append(time.perf_counter() - t)
            self.cpu.append(time.process_time() - c)

    def close(self) -> None:
        pass

    def __enter__(self) -> "FrameList":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def rss_mb() -> float:
    """The current resident set size of this process (MB), from /proc/self/status."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def heap_mb() -> tuple[float, float, float]:
    """glibc's ``mallinfo2`` (MB): bytes in use in the arenas, free but kept in them, and
    mmapped blocks; NaNs on other C libraries."""
    import ctypes

    class Mallinfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                     "usmblks", "fsmblks", "uordblks", "fordblks",
                                                     "keepcost")]
    try:
        fn = ctypes.CDLL("libc.so.6").mallinfo2
    except (OSError, AttributeError):
        return math.nan, math.nan, math.nan
    fn.restype = Mallinfo2
    m = fn()
    return m.uordblks / 2**20, m.fordblks / 2**20, m.hblkhd / 2**20


def rss_kinds_mb() -> tuple[float, float, float]:
    """This process's RSS (MB) in the brk heap, in anonymous mappings (other arenas, mmapped
    blocks, Python's arenas) and in file mappings (libraries), from /proc/self/smaps."""
    out = {"heap": 0.0, "anon": 0.0, "file": 0.0}
    kind = "anon"
    try:
        with open("/proc/self/smaps") as f:
            for line in f:
                if line.startswith("Rss:"):
                    if kind in out:
                        out[kind] += int(line.split()[1]) / 1024.0
                elif not line[:1].isupper():  # a mapping's header line
                    head = line.split(None, 5)
                    name = head[5].strip() if len(head) > 5 else ""
                    kind = ("heap" if name == "[heap]" else "stack" if name.startswith("[")
                            and name != "[anon]" else "file" if name.startswith("/") else "anon")
    except OSError:
        return math.nan, math.nan, math.nan
    return out["heap"], out["anon"], out["file"]


def make_config(odometry: str = "kiss", detector: str = "qftr", association: str = "jpda",
                mask_lag: int = 1, workers: int = 1):
    """The config of a benchmark run; ``mask_lag = 2`` with the mask radius ``qftrack track
    --workers 3`` uses (what ``workers = 3`` needs)."""
    from tracker.settings import MASK_RADIUS_LAG_2, Config

    cfg = Config()
    cfg.pipeline = dataclasses.replace(cfg.pipeline, odometry=odometry, detector=detector,
                                       association=association, mask_lag=mask_lag, workers=workers)
    if mask_lag == 2:
        cfg.pipeline = dataclasses.replace(cfg.pipeline, mask_radius=MASK_RADIUS_LAG_2)
    return cfg


def simulated(seed: int, duration: float) -> tuple[list, Any, str]:
    from recordings.simulate import simulate

    run = simulate("hall", seed=seed, duration=duration)
    return list(run), run.info, str(run.path)


def pipeline_once(frames: list, info: Any, path: str, cfg: Any, work: Path, name: str,
                  before_frame: Callable[[Any], None] | None = None,
                  on_frame: Callable[[Any], None] | None = None,
                  max_frames: int | None = None) -> tuple[Any, FrameList]:
    from tracker.pipeline import run_pipeline

    run = FrameList(frames, info, path, before_frame)
    out = work / name
    summary = run_pipeline(run, out, cfg, overwrite=True, on_frame=on_frame, max_frames=max_frames)
    shutil.rmtree(out, ignore_errors=True)
    return summary, run


# -- 1. speed --------------------------------------------------------------------------------

def bench_speed(seed: int, duration: float, work: Path, repeats: int = 2) -> None:
    from kiss_icp.kiss_icp import KissICP

    from odometry import OdometryConfig
    from odometry.laser_odometry import kiss_config

    frames, info, path = simulated(seed, duration)
    # the rows "no truth" get the frames without their truth, as from a real bag (with truth
    # the detector also labels every segment's true class, evaluation work); merged before timing
    bare = [dataclasses.replace(f, truth=None) for f in frames]
    beams = len(frames[0].merged())
    clouds = {}
    for f, b in zip(frames, bare):
        m = f.merged()
        b.merged()
        xy = m.xy[m.valid]
        clouds[f.index] = np.ascontiguousarray(np.column_stack((xy, np.zeros(len(xy)))), dtype=np.float64)
    empty = np.zeros(0, dtype=np.float64)
    kc = kiss_config(OdometryConfig())
    print(f"== 1. speed: hall seed {seed}, {len(frames)} frames of {beams} beams "
          f"(KISSConfig: voxel {kc.mapping.voxel_size} m, {kc.registration.max_num_threads} thread(s), "
          f"deskew {kc.data.deskew})")
    # warm-up: rules, numba kernels, KISS-ICP's first map
    pipeline_once(bare[:20], dataclasses.replace(info, has_truth=False), path, make_config(), work, "warm")

    rows = []
    worker_cpu: dict[int, float] = {}
    for label, association, with_truth, workers in (("pipeline jpda, no truth", "jpda", False, 1),
                                                    ("pipeline gnn, no truth", "gnn", False, 1),
                                                    ("pipeline jpda + evaluator", "jpda", True, 1),
                                                    ("jpda, workers 2 (main CPU)*", "jpda", False, 2),
                                                    ("jpda, workers 3 (main CPU)*", "jpda", False, 3)):
        kiss = KissICP(kc)
        kw: list[float] = []
        kcpu: list[float] = []

        def register(f, kiss=kiss, kw=kw, kcpu=kcpu):
            t, c = time.perf_counter(), time.process_time()
            kiss.register_frame(clouds[f.index], empty)
            kw.append(time.perf_counter() - t)
            kcpu.append(time.process_time() - c)

        run_info = info if with_truth else dataclasses.replace(info, has_truth=False)
        cfg = make_config(association=association, workers=workers, mask_lag=2 if workers == 3 else 1)
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        summary, run = pipeline_once(frames if with_truth else bare, run_info, path, cfg, work, "speed",
                                     before_frame=register)
        if workers > 1:  # the worker processes, reaped at the end of the run
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            worker_cpu[workers] = 1000 * ((after.ru_utime + after.ru_stime) -
                                          (children.ru_utime + children.ru_stime)) / len(frames)
        n = len(run.wall)
        assert n == len(kw) == len(frames), (n, len(kw))
        pw, pc = sum(run.wall), sum(run.cpu)
        rows.append((label, n, n / pw, 1000 * statistics.median(run.wall), 1000 * pc / n,
                     n / sum(kw), 1000 * statistics.median(kw), 1000 * sum(kcpu) / n,
                     sum(kw) / pw, statistics.median(kw) / statistics.median(run.wall),
                     sum(kcpu) / pc))
    print(f"  {'':28s} {'frames':>6s} | {'pipe fr/s':>9s} {'med ms':>7s} {'cpu ms':>7s} | "
          f"{'KISS fr/s':>9s} {'med ms':>7s} {'cpu ms':>7s} | ratio fr/s: {'total':>6s} {'median':>6s} {'cpu':>6s}")
    for r in rows:
        print(f"  {r[0]:28s} {r[1]:6d} | {r[2]:9.1f} {r[3]:7.2f} {r[4]:7.2f} | {r[5]:9.1f} {r[6]:7.2f} "
              f"{r[7]:7.2f} |             {r[8]:6.3f} {r[9]:6.3f} {r[10]:6.3f}")
    print("  ratio = throughput(pipeline) / throughput(KISS-ICP alone) = time(KISS) / time(pipeline);"
          " target >= 0.5")
    print(f"  * workers 2: the tracking process ran {worker_cpu[2]:.2f} CPU ms per frame beside the main "
          "process; workers 3 (mask_lag 2, mask radius 0.5 m): the odometry and tracking processes "
          f"together {worker_cpu[3]:.2f} CPU ms per frame. Their wall columns are not fair (the other "
          "processes run during KISS-ICP's next frame); the cpu ratio is the ratio with a free core "
          "per process as long as no other process needs more CPU per frame than the main one")
    print("  (rows without truth: frames without their ground truth, as from a real bag; with truth the "
          "detector also labels each segment's true class and the evaluator scores the frame)")
    bench_two_processes(bare, info, path, clouds, kc, work, repeats)
    bench_breakdown(bare, clouds, kc)


def kiss_pass(frames: list, clouds: dict, kc: Any, threads: int) -> float:
    """Wall seconds of KISS-ICP alone registering every frame (a fresh map)."""
    from kiss_icp.kiss_icp import KissICP

    kc = kc.model_copy(deep=True) if hasattr(kc, "model_copy") else kc
    kc.registration.max_num_threads = threads
    kiss = KissICP(kc)
    empty = np.zeros(0, dtype=np.float64)
    t = time.perf_counter()
    for f in frames:
        kiss.register_frame(clouds[f.index], empty)
    return time.perf_counter() - t


def bench_two_processes(frames: list, info: Any, path: str, clouds: dict, kc: Any, work: Path,
                        repeats: int = 2) -> None:
    """End to end, not interleaved: ``pipeline.workers`` 1, 2 and 3 (the tracking stage in a
    second process runs while the next frame is detected, with 3 the odometry in a third one
    registers the next frame meanwhile, so interleaving KISS-ICP frame by frame would hide
    their work under KISS-ICP's time). KISS-ICP alone runs right before and right after
    each pipeline run (mean of the two), with 1 thread (the project's KISSConfig) and with 2
    (the same two cores the 2-process pipeline may use)."""
    run_info = dataclasses.replace(info, has_truth=False)
    print(f"  end to end, not interleaved (jpda, no truth; KISS-ICP alone before and after each run):")
    print(f"  {'':28s} {'pipe fr/s':>9s} | {'KISS 1 thr':>10s} {'ratio':>6s} | {'KISS 2 thr':>10s} {'ratio':>6s}"
          f" | CPU ms/frame: {'main':>5s} {'all':>5s} {'KISS':>5s} -> CPU ratio on 2 free cores")
    n = len(frames)
    ratios: dict[int, list[float]] = {1: [], 2: [], 3: []}
    cpu_ratios: dict[int, list[float]] = {1: [], 2: [], 3: []}

    def cpu_now() -> tuple[float, float]:
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return 0.0, kids.ru_utime + kids.ru_stime

    for workers in (1, 2, 3) * repeats:
        c = time.process_time()
        k1 = [kiss_pass(frames, clouds, kc, 1)]
        kcpu = time.process_time() - c
        k2 = [kiss_pass(frames, clouds, kc, 2)]
        cfg = make_config(workers=workers, mask_lag=2 if workers == 3 else 1)
        kids0 = cpu_now()[1]
        summary, run = pipeline_once(frames, run_info, path, cfg, work, "speed2")
        kids1 = cpu_now()[1]
        c = time.process_time()
        k1.append(kiss_pass(frames, clouds, kc, 1))
        kcpu = 1000 * (kcpu + time.process_time() - c) / (2 * n)
        k2.append(kiss_pass(frames, clouds, kc, 2))
        pw, w1, w2 = summary.seconds, statistics.mean(k1), statistics.mean(k2)
        ratios[workers].append(w1 / pw)
        # CPU of the run per frame: this process while it handles the frames (not the
        # Pipeline's construction: the rule file), and the worker processes (reaped at the
        # end); on 2 free cores the run needs at least max(main, all / 2) per frame
        main_ms = 1000 * sum(run.cpu) / n
        all_ms = main_ms + 1000 * (kids1 - kids0) / n
        cr = kcpu / max(main_ms, all_ms / min(2, workers))
        cpu_ratios[workers].append(cr)
        print(f"  {'pipeline, workers = ' + str(workers):28s} {n / pw:9.1f} | {n / w1:10.1f} {w1 / pw:6.3f} | "
              f"{n / w2:10.1f} {w2 / pw:6.3f} | {'':13s} {main_ms:5.2f} {all_ms:5.2f} {kcpu:5.2f} -> {cr:.3f}"
              f"   (load {os.getloadavg()[0]:.1f})", flush=True)
    for workers, rs in ratios.items():
        print(f"  workers = {workers}: ratio vs KISS-ICP 1 thread over {len(rs)} runs: "
              + ", ".join(f"{r:.3f}" for r in rs) + f"; median {statistics.median(rs):.3f} -> target 0.5 "
              + ("met" if statistics.median(rs) >= 0.5 else "NOT met")
              + f"; CPU ratio on 2 free cores: median {statistics.median(cpu_ratios[workers]):.3f}")


def bench_breakdown(frames: list, clouds: dict, kc: Any) -> None:
    """CPU time per frame of each stage of :meth:`tracker.pipeline.Pipeline.step` (jpda, no
    outputs), next to KISS-ICP alone, interleaved frame by frame; then the outputs of each
    frame written by the text writer and by the ``csv.writer`` rows of before (interleaved),
    and :meth:`~tracker.pipeline.Pipeline.front` alone (the main process with workers 2)."""
    from kiss_icp.kiss_icp import KissICP

    from tracker.pipeline import Pipeline, _Outputs

    pipe = Pipeline(make_config())
    cpu: dict[str, float] = {"odometry (LaserOdometry.register)": 0.0,
                             "detection (PeopleDetector.detect)": 0.0,
                             "tracking (MultiTargetTracker.step)": 0.0}

    def timed(name: str, fn: Callable) -> Callable:
        def wrapper(*a: Any, **k: Any) -> Any:
            c = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                cpu[name] += time.process_time() - c
        return wrapper

    names = list(cpu)
    pipe.odometry.register = timed(names[0], pipe.odometry.register)
    pipe.detector.detect = timed(names[1], pipe.detector.detect)
    pipe.tracker.step = timed(names[2], pipe.tracker.step)
    kiss = KissICP(kc)
    empty = np.zeros(0)
    total = kiss_cpu = front = 0.0
    writers = {"text (now)": 0.0, "csv.writer rows (before)": 0.0}
    with tempfile.TemporaryDirectory(prefix="bench_outputs_") as tmp:
        outputs = _Outputs(Path(tmp))
        olds = [open(Path(tmp) / f"old_{k}.csv", "w", newline="") for k in range(3)]
        old_writers = [csv.writer(o) for o in olds]
        try:
            for f in frames:
                c = time.process_time()
                kiss.register_frame(clouds[f.index], empty)
                kiss_cpu += time.process_time() - c
                c = time.process_time()
                r = pipe.step(f)
                total += time.process_time() - c
                c = time.process_time()
                outputs.write(r)
                writers["text (now)"] += time.process_time() - c
                c = time.process_time()
                for w, o, rows in zip(old_writers, olds, _old_rows(r)):
                    w.writerows(rows)
                    o.flush()
                writers["csv.writer rows (before)"] += time.process_time() - c
        finally:
            outputs.close()
            for o in olds:
                o.close()
    # what the main process does with workers = 2: odometry, detection, people mask, legs and
    # the message to the tracking process (pickled as the pipe does), interleaved: the legs
    # as objects then packed (before) and packed straight from the segment values (now)
    import pickle

    from detection.cli import segment_values
    from detection.detector import _Records

    pipe, packed = Pipeline(make_config()), Pipeline(make_config())
    front_obj = 0.0
    seg = {"records, tuples (before)": 0.0, "SegmentColumns + legs (before)": 0.0,
           "SegmentPacket + leg centres (now)": 0.0}
    for f in frames:
        c = time.process_time()
        _main_message(pipe.front(f))
        front_obj += time.process_time() - c
        c = time.process_time()
        g = packed.front(f, pack=True)
        _main_message(g)
        front += time.process_time() - c
        raw = g.detections.__dict__.get("_segments")
        if isinstance(raw, _Records):  # a frame's segments for the tracking process, both ways
            c = time.process_time()
            pickle.dumps(segment_values(g.detections), protocol=pickle.HIGHEST_PROTOCOL)
            seg["records, tuples (before)"] += time.process_time() - c
            c = time.process_time()
            cols = raw.columns()
            legs = cols.legs()
            np.array([(m[0], m[1]) for m in legs], dtype=np.float64).reshape(-1, 2)
            pickle.dumps((cols, legs), protocol=pickle.HIGHEST_PROTOCOL)
            seg["SegmentColumns + legs (before)"] += time.process_time() - c
            c = time.process_time()
            packet = raw.packet()
            packet.leg_xy()
            pickle.dumps((packet, None), protocol=pickle.HIGHEST_PROTOCOL)
            seg["SegmentPacket + leg centres (now)"] += time.process_time() - c
    n = len(frames)
    print(f"  breakdown of Pipeline.step (jpda, CPU ms per frame, no outputs), {n} frames:")
    for k, v in cpu.items():
        print(f"    {k:38s} {1000 * v / n:7.2f}  ({v / kiss_cpu:5.2f} x KISS-ICP alone)")
    rest = total - sum(cpu.values())
    print(f"    {'rest (people mask, measurements)':38s} {1000 * rest / n:7.2f}")
    print(f"    {'Pipeline.step total':38s} {1000 * total / n:7.2f}  ({total / kiss_cpu:5.2f} x); "
          f"KISS-ICP alone {1000 * kiss_cpu / n:.2f} ms -> step-only ratio {kiss_cpu / total:.3f}")
    print(f"    {'workers 2 main: front(pack) + message':38s} {1000 * front / n:7.2f}  ({front / kiss_cpu:5.2f} x; "
          f"a separate pass, not interleaved with KISS-ICP)")
    print(f"    {'  before: legs as objects, then packed':38s} {1000 * front_obj / n:7.2f}  "
          f"({front_obj / kiss_cpu:5.2f} x; interleaved with the line above)")
    for k, v in seg.items():
        print(f"    {'  segments, pickled: ' + k:38s} {1000 * v / n:7.3f}  (interleaved)")
    for k, v in writers.items():
        print(f"    {'outputs, ' + k:38s} {1000 * v / n:7.2f}  ({v / kiss_cpu:5.2f} x)")


_WRITER: list = []  # a _TrackingWorker's writing half with its ring (no process)


def _main_message(f: Any) -> bytes | None:
    """What :meth:`tracker.pipeline._TrackingWorker.submit` does with a frame without reply
    in the main process: a packed frame written into the shared ring (``_put_packet``, when
    the tree has one; the ring then marked read, as the tracking process would), else the
    message pickled as ``multiprocessing``'s pipe does (the main process's share of the
    messaging)."""
    import pickle

    from detection.cli import segment_values
    from tracker import pipeline as pl
    from tracker.pipeline import _pack_legs, _pose_line

    if hasattr(pl, "_Ring") and pl._RING_OK and type(f.values) is pl.SegmentPacket:
        if not _WRITER:
            w = pl._TrackingWorker.__new__(pl._TrackingWorker)
            w._ring = pl._Ring(pl._TrackingWorker.ring_size)
            _WRITER.append(w)
        w = _WRITER[0]
        if w._put_packet(f, True):
            w._ring.words[1] = w._ring.written  # (read: room for the next one)
            return None
    fr = f.frame
    if f.values is not None:  # Pipeline.detect(pack=True)
        legs, values, pool = f.packed, f.values, None
    else:
        legs, pool, values = _pack_legs(f.measurements), _pack_legs(f.aid_pool), segment_values(f.detections)
    return pickle.dumps(("frame", (fr.index, fr.stamp, f.pose[:2], "gap" in fr.flags,
                                   _pose_line(fr, f.pose, f.pose_flags), values, legs, pool, False)),
                        protocol=pickle.HIGHEST_PROTOCOL)


def _old_rows(r: Any) -> tuple[list, Iterator[list], Iterator[list]]:
    """The poses, segments and tracks rows of one frame as the pipeline wrote them through
    ``csv.writer`` before the text writer (timed for the before / after of the outputs)."""
    from detection.cli import segment_rows
    from tracker.pipeline import _fixed, _fmt

    fr = r.frame

    def tracks() -> Iterator[list]:
        for t in r.tracks:
            legs = ";".join(str(getattr(m.segment, "index", "")) for m in t.legs
                            if getattr(m.segment, "index", None) is not None)
            P = t.covariance
            yield [fr.index, f"{fr.stamp:.6f}", t.id, _fixed(t.x), _fixed(t.y), _fixed(t.vx),
                   _fixed(t.vy), _fmt(float(P[0, 0])), _fmt(float(P[0, 1])), _fmt(float(P[1, 1])),
                   "moving" if t.moving else "static", _fmt(t.p_moving), _fmt(bool(t.confirmed)),
                   t.status, legs]
    poses = [[fr.index, f"{fr.stamp:.6f}", f"{r.pose[0]:.6f}", f"{r.pose[1]:.6f}", f"{r.pose[2]:.6f}",
              ";".join(dict.fromkeys(r.pose_flags + fr.flags))]]
    return poses, segment_rows(r.detections) if r.detections is not None else iter(()), tracks()


# -- 2. quality ------------------------------------------------------------------------------

QUALITY_KEYS = ("mota", "idf1", "state_accuracy", "motp_m", "id_switches", "precision", "recall",
                "percent_correct", "false_positives", "misses")

# the oracle detector takes the true legs through the fixed first-frame alignment, so its
# figures do not depend on the odometry: run it once, with truth odometry
COMBOS = [(o, "qftr", a) for o in ("kiss", "truth") for a in ("jpda", "gnn")] + \
    [("truth", "truth", a) for a in ("jpda", "gnn")] + [("kiss", "qftr", "jpda", 2)]
# the last: mask_lag 2, mask radius 0.5 m (what workers = 3 computes, here in one process)


def bench_quality(seeds: list[int], duration: float, work: Path) -> None:
    print(f"== 2. quality: hall, {duration:g} s, seeds {', '.join(map(str, seeds))} "
          f"(the shipped sample is seed {SAMPLE_SEED}); default rules; match radius 0.5 m")
    results: dict[tuple[str, str, str], list[dict[str, Any]]] = {c: [] for c in COMBOS}
    head = (f"  {'seed':>4s} {'odometry':8s} {'detector':8s} {'assoc':5s} | {'MOTA':>6s} {'IDF1':>6s} "
            f"{'state':>6s} {'MOTP':>6s} {'IDsw':>5s} {'FP':>6s} {'miss':>6s} | {'prec':>6s} {'rec':>6s} "
            f"{'%corr':>6s} | {'fr/s':>5s}")
    print(head)
    for seed in seeds:
        if seed == SAMPLE_SEED:
            raise SystemExit(f"seed {SAMPLE_SEED} is the shipped sample's; choose other seeds")
        frames, info, path = simulated(seed, duration)
        for combo in COMBOS:
            summary, run = pipeline_once(frames, info, path, make_config(*combo), work, "quality")
            m = dict(summary.metrics)
            m["fps"] = len(run.wall) / sum(run.wall)
            results[combo].append(m)
            print(_quality_row(str(seed), combo, m), flush=True)
    print("  mean over seeds:")
    for combo in COMBOS:
        ms = results[combo]
        mean = {k: float(np.mean([m[k] for m in ms])) for k in (*QUALITY_KEYS, "fps")}
        print(_quality_row("mean", combo, mean))
    k2 = [m["mota"] for m in results[("kiss", "qftr", "jpda", 2)]]
    print(f"  workers 3 configuration (mask_lag 2, mask radius 0.5 m): mean MOTA {np.mean(k2):.3f} -> "
          f"{'met' if np.mean(k2) >= 0.7 else 'NOT met'}")
    kq = [m["mota"] for m in results[("kiss", "qftr", "jpda")]]
    print(f"  goal MOTA >= 0.7 with kiss odometry + default rules (JPDA): mean {np.mean(kq):.3f} -> "
          f"{'met' if np.mean(kq) >= 0.7 else 'NOT met'}")


def _quality_row(seed: str, combo: tuple[str, str, str], m: dict[str, Any]) -> str:
    def f(v: Any, w: int = 6, p: int = 3) -> str:
        return f"{v:{w}.{p}f}" if isinstance(v, (int, float)) and math.isfinite(v) else f"{'nan':>{w}s}"
    if combo[1] == "truth":  # the oracle classifies no segment: no detection figures
        det = f"{'-':>6s} {'-':>6s} {'-':>6s}"
    else:
        det = f"{f(m['precision'])} {f(m['recall'])} {f(m['percent_correct'], 6, 1)}"
    assoc = combo[2] + ("/lag2" if len(combo) > 3 and combo[3] == 2 else "")
    return (f"  {seed:>4s} {combo[0]:8s} {combo[1]:8s} {assoc:5s} | {f(m['mota'])} {f(m['idf1'])} "
            f"{f(m['state_accuracy'])} {f(m['motp_m'])} {f(m['id_switches'], 5, 0)} "
            f"{f(m['false_positives'], 6, 0)} {f(m['misses'], 6, 0)} | {det} | {f(m['fps'], 5, 1)}")


# -- 3. memory -------------------------------------------------------------------------------

class _NoTruth:
    """A run seen without its ground truth (``info.has_truth`` False: no streaming evaluator),
    frames streamed from the wrapped run."""

    def __init__(self, run: Any) -> None:
        self.run, self.path = run, run.path
        self.info = dataclasses.replace(run.info, has_truth=False)

    def __iter__(self) -> Iterator:
        return iter(self.run)

    def close(self) -> None:
        self.run.close()


def bench_memory(seed: int, duration: float, max_frames: int, work: Path, with_truth: bool,
                 odometry_set: str = "") -> None:
    from recordings.simulate import simulate
    from tracker.pipeline import run_pipeline

    t = time.perf_counter()
    run = simulate("hall", seed=seed, duration=duration)
    build = time.perf_counter() - t
    if not with_truth:
        run = _NoTruth(run)
    total = run.info.frames
    n_target = total if not max_frames else min(max_frames, total)
    print(f"== 3. memory: hall seed {seed}, {duration:g} s simulated ({total} frames, simulator built "
          f"in {build:.0f} s), streaming the first {n_target} frames (kiss + qftr + jpda, "
          f"{'with' if with_truth else 'WITHOUT'} the streaming evaluator), simulator frames "
          f"generated on the fly")
    samples: list[tuple[int, float, float, int]] = []  # frames done, RSS, peak, live tracks
    detail: dict[int, tuple[float, ...]] = {}  # with each sample: mallinfo2 and the RSS by kind
    every = 100
    count = [0]
    rss0 = rss_mb()

    def sample(r: Any) -> None:
        count[0] += 1
        if count[0] % every == 0 or count[0] == 1:
            samples.append((count[0], rss_mb(), peak_rss_mb(), len(r.tracks)))
            detail[count[0]] = heap_mb() + rss_kinds_mb()

    out = work / "memory"
    cfg = make_config()
    if odometry_set:  # e.g. "map_reserve_voxels=0,heap_trim_interval=0"
        changes = {k: type(getattr(cfg.odometry, k))(v) for k, v in
                   (item.split("=", 1) for item in odometry_set.split(","))}
        cfg.sections["odometry"] = dataclasses.replace(cfg.odometry, **changes)
        print(f"  odometry settings changed: {changes}")
    t = time.perf_counter()
    summary = run_pipeline(run, out, cfg, overwrite=True, on_frame=sample, max_frames=n_target)
    secs = time.perf_counter() - t
    sizes = {p.name: p.stat().st_size / 1e6 for p in out.iterdir()}
    shutil.rmtree(out, ignore_errors=True)
    n = summary.frames
    print(f"  {n} frames in {secs:.0f} s ({n / secs:.1f} frames/s); RSS before the run {rss0:.1f} MB; "
          f"outputs on disk: " + ", ".join(f"{k} {v:.1f} MB" for k, v in sorted(sizes.items())))
    print(f"  {'frames':>7s} {'RSS MB':>8s} {'peak MB':>8s} {'tracks':>6s} | malloc: {'in use':>6s} "
          f"{'free':>5s} {'mmap':>5s} | RSS: {'heap':>6s} {'anon':>6s} {'files':>6s}")
    shown = [s for s in samples if s[0] == 1 or s[0] % 1000 == 0]  # every 1000 frames
    nan6 = (math.nan,) * 6
    for s in shown + ([samples[-1]] if samples[-1] is not shown[-1] else []):
        d = detail.get(s[0], nan6)
        print(f"  {s[0]:7d} {s[1]:8.1f} {s[2]:8.1f} {s[3]:6d} |         {d[0]:6.1f} {d[1]:5.1f} "
              f"{d[2]:5.1f} |      {d[3]:6.1f} {d[4]:6.1f} {d[5]:6.1f}")
    at10 = min(samples, key=lambda s: abs(s[0] - 0.1 * n))
    at100 = samples[-1]
    half = [s for s in samples if s[0] >= n / 2]
    slope = float(np.polyfit([s[0] for s in half], [s[1] for s in half], 1)[0]) * 1000 if len(half) >= 3 else math.nan
    growth = at100[1] - at10[1]
    print(f"  RSS after 10 % ({at10[0]} frames): {at10[1]:.1f} MB; after 100 % ({at100[0]} frames): "
          f"{at100[1]:.1f} MB; growth {growth:+.1f} MB ({100 * growth / at10[1]:+.1f} %); peak "
          f"{peak_rss_mb():.1f} MB")
    if n >= HOUR_FRAMES:  # the run covers the hour (or more): nothing left to extrapolate
        print(f"  slope over the second half: {slope:+.3f} MB / 1000 frames (measured over {n} frames, "
              f"{n / HOUR_FRAMES:.1f} h)")
    else:
        print(f"  slope over the second half: {slope:+.3f} MB / 1000 frames -> extrapolated growth over "
              f"the rest of a one-hour run ({HOUR_FRAMES} frames): {slope * (HOUR_FRAMES - n) / 1000:+.1f} MB"
              f"  (extrapolated from {n} frames)")
    hour = slope * HOUR_FRAMES / 1000
    flat = growth <= max(0.05 * at10[1], 10.0) and (not math.isfinite(hour) or hour <= 10.0)
    print(f"  flat (growth 10 %->100 % <= max(5 %, 10 MB) and slope x one hour <= 10 MB, i.e. "
          f"{hour:+.1f} MB): {'yes' if flat else 'NO'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="7,8", help="hall seeds of the quality runs (not 2026, and not 1-6, on which the pipeline's tracker defaults were tuned)")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per quality run")
    ap.add_argument("--speed-seed", type=int, default=3)
    ap.add_argument("--speed-duration", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=2, help="end-to-end runs of each workers setting")
    ap.add_argument("--long-seed", type=int, default=4)
    ap.add_argument("--long-duration", type=float, default=3600.0)
    ap.add_argument("--long-frames", type=int, default=6000, help="frames of the long run processed (0 = all)")
    ap.add_argument("--memory-truth", default="both", choices=("both", "yes", "no"),
                    help="memory run with the streaming evaluator (yes), without (no) or both")
    ap.add_argument("--memory-odometry", default="", help="odometry settings of the memory run, "
                    "e.g. map_reserve_voxels=0 (the defaults otherwise)")
    ap.add_argument("--skip", default="", help="comma list of speed, quality, memory")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_pipeline_") as tmp:
        work = Path(tmp)
        if "speed" not in skip:
            bench_speed(args.speed_seed, args.speed_duration, work, args.repeats)
        if "quality" not in skip:
            bench_quality([int(s) for s in args.seeds.split(",")], args.duration, work)
        if "memory" not in skip:
            if skip >= {"speed", "quality"} and args.memory_truth != "both":
                bench_memory(args.long_seed, args.long_duration, args.long_frames, work,
                             args.memory_truth == "yes", args.memory_odometry)
            else:  # a fresh process each, so that the RSS is not that of the sections before
                for truth in (("no", "yes") if args.memory_truth == "both" else (args.memory_truth,)):
                    sys.stdout.flush()
                    subprocess.run([sys.executable, __file__, "--skip", "speed,quality",
                                    "--memory-truth", truth, "--long-seed", str(args.long_seed),
                                    "--long-duration", str(args.long_duration),
                                    "--long-frames", str(args.long_frames),
                                    "--memory-odometry", args.memory_odometry], check=True)
    print(f"(benchmark total {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
