"""The one-process pipeline: speed against KISS-ICP alone, quality on fixed seeds, memory on a long
run, A/B against another source tree, and ``--jobs`` over runs (issue 17).

    nice python benchmarks/bench_pipeline.py [--seeds 7,8] [--duration 60] [--speed-duration 30]
        [--long-duration 3600] [--long-frames 6000] [--skip speed,quality,memory,jobs]
        [--against PATH_OR_REV [--runs 3]] [--jobs 2 --job-runs 4]

Prints, measured in one run:

1. **Speed** — the whole pipeline (:func:`tracker.app.pipeline.run_pipeline`: KISS odometry with
   people masked, detection with the default QFTR rules, JPDA / GNN tracking, CSV outputs
   written and flushed every frame) on a 720-beam simulated ``hall`` run, and KISS-ICP alone
   (``kiss_icp.kiss_icp.KissICP.register_frame`` with the project's ``KISSConfig``, see
   :func:`odometry.laser_odometry.kiss_config`, on the merged scan points as N×3 float64, z = 0,
   empty timestamps) on the same scans, **interleaved frame by frame** (KISS-ICP alone registers
   frame k just before the pipeline gets frame k), so that both see the same machine load.
   Frames are simulated before timing. Wall-clock medians / totals and process CPU time are
   printed with the ratio throughput(pipeline) / throughput(KISS-ICP) (target ≥ 0.5).
2. **Quality** — MOTA, IDF1, state accuracy (and leg precision / recall, %correct, ID switches)
   on simulated ``hall`` runs with seeds other than the shipped sample's (2026), for
   odometry ``kiss`` / ``truth`` × detector ``qftr`` (default rules) / ``truth`` (oracle) ×
   association ``jpda`` / ``gnn``; per seed and the mean over seeds (goal: MOTA ≥ 0.7 with
   ``kiss`` + ``qftr``).
3. **Memory** — RSS (``/proc/self/status`` VmRSS) sampled every 100 frames while the pipeline
   streams a long simulated ``hall`` run, the least-squares slope over the second half and the
   growth it extrapolates to over a one-hour run (36 000 frames).
4. **A/B** (``--against PATH_OR_REV``: a folder holding a source tree, or a git revision
   unpacked with ``git archive``) — this tree's and the other tree's one-process pipeline,
   each in its own Python process (``PYTHONPATH`` = that tree), alternated run by run after a
   warm-up run each, on the same recorded run (hall seed 3, 30 s, no truth, kiss + qftr +
   JPDA): wall and CPU ms per frame, and the ratio this / other.
5. **Jobs** — ``qftrack track`` of ``--job-runs`` recordings (hall, 60 s each, kiss + qftr +
   JPDA) with ``--jobs`` processes against one process (:func:`tracker.app.batch.track_many`),
   alternated: wall seconds and the ratio (target ≤ 0.65 for 2 jobs over 4 runs on 2 cores).
"""

from __future__ import annotations

import argparse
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


def make_config(odometry: str = "kiss", detector: str = "qftr", association: str = "jpda"):
    """The config of a benchmark run."""
    from tracker.app.settings import Config

    cfg = Config()
    cfg.pipeline = dataclasses.replace(cfg.pipeline, odometry=odometry, detector=detector)
    cfg.sections["tracker"] = dataclasses.replace(cfg.tracker, association=association)
    return cfg


def simulated(seed: int, duration: float) -> tuple[list, Any, str]:
    from recordings.simulate import simulate

    run = simulate("hall", seed=seed, duration=duration)
    return list(run), run.info, str(run.path)


def pipeline_once(frames: list, info: Any, path: str, cfg: Any, work: Path, name: str,
                  before_frame: Callable[[Any], None] | None = None,
                  on_frame: Callable[[Any], None] | None = None,
                  max_frames: int | None = None) -> tuple[Any, FrameList]:
    from tracker.app.pipeline import run_pipeline

    run = FrameList(frames, info, path, before_frame)
    out = work / name
    summary = run_pipeline(run, out, cfg, overwrite=True, on_frame=on_frame, max_frames=max_frames)
    shutil.rmtree(out, ignore_errors=True)
    return summary, run


# -- 1. speed --------------------------------------------------------------------------------

def bench_speed(seed: int, duration: float, work: Path) -> None:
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
    for label, association, with_truth in (("pipeline jpda, no truth", "jpda", False),
                                           ("pipeline gnn, no truth", "gnn", False),
                                           ("pipeline jpda + evaluator", "jpda", True)):
        kiss = KissICP(kc)
        kw: list[float] = []
        kcpu: list[float] = []

        def register(f, kiss=kiss, kw=kw, kcpu=kcpu):
            t, c = time.perf_counter(), time.process_time()
            kiss.register_frame(clouds[f.index], empty)
            kw.append(time.perf_counter() - t)
            kcpu.append(time.process_time() - c)

        run_info = info if with_truth else dataclasses.replace(info, has_truth=False)
        summary, run = pipeline_once(frames if with_truth else bare, run_info, path,
                                     make_config(association=association), work, "speed",
                                     before_frame=register)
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
    print("  (rows without truth: frames without their ground truth, as from a real bag; with truth the "
          "detector also labels each segment's true class and the evaluator scores the frame)")


QUALITY_KEYS = ("mota", "idf1", "state_accuracy", "motp_m", "id_switches", "false_positives",
                "misses", "precision", "recall", "percent_correct")


# -- 2. quality ------------------------------------------------------------------------------

# the oracle detector takes the true legs through the fixed first-frame alignment, so its
# figures do not depend on the odometry: run it once, with truth odometry
COMBOS = [(o, "qftr", a) for o in ("kiss", "truth") for a in ("jpda", "gnn")] + \
    [("truth", "truth", a) for a in ("jpda", "gnn")]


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
    assoc = combo[2]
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
    from tracker.app.pipeline import run_pipeline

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


# -- 4. A/B against another tree -------------------------------------------------------------

#: one timed run of a tree's one-process pipeline (this tree's API or the one before issue 17)
_ONE = r"""
import os, sys, time
tree = os.environ["QFTRACK_TREE"]
import detection
assert detection.__file__.startswith(tree), detection.__file__
from recordings import open_run
try:
    from tracker.app.pipeline import run_pipeline
    from tracker.app.settings import Config
except ImportError:  # (a tree before issue 17)
    from tracker.pipeline import run_pipeline
    from tracker.settings import Config
with open_run(sys.argv[1]) as run:
    c = time.process_time()
    s = run_pipeline(run, sys.argv[2], Config(), overwrite=True, max_frames=int(sys.argv[3]))
    cpu = time.process_time() - c
print(f"RESULT {s.frames} {1000 * s.seconds / s.frames:.4f} {1000 * cpu / s.frames:.4f}")
"""


def unpack(rev: str) -> Path:
    """The tree of ``rev``: a folder holding a source tree as it is, or the git revision
    unpacked into a folder of its own under the temporary folder (kept: numba's caches)."""
    if (Path(rev) / "tracker").is_dir():
        return Path(rev).resolve()
    root = Path(__file__).resolve().parents[1]
    sha = subprocess.run(["git", "-C", str(root), "rev-parse", rev], check=True, capture_output=True,
                         text=True).stdout.strip()
    folder = Path(tempfile.gettempdir()) / f"qftrack_tree_{sha[:12]}"
    if not (folder / "tracker").is_dir():
        folder.mkdir(exist_ok=True)
        archive = subprocess.run(["git", "-C", str(root), "archive", sha], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def _tree_run(tree: Path, run: Path, out: Path, frames: int) -> tuple[float, float]:
    env = dict(os.environ, PYTHONPATH=str(tree), QFTRACK_TREE=str(tree))
    r = subprocess.run([sys.executable, "-c", _ONE, str(run), str(out), str(frames)], env=env,
                       cwd=tempfile.gettempdir(), capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"{tree}: the run failed:\n{r.stderr[-2000:]}")
    line = next(x for x in r.stdout.splitlines() if x.startswith("RESULT "))
    return float(line.split()[2]), float(line.split()[3])


def bench_against(rev: str, runs: int, work: Path, this: str | None = None) -> None:
    from recordings import write_run

    trees = {"this": Path(this).resolve() if this else Path(__file__).resolve().parents[1],
             "other": unpack(rev)}
    run = work / "ab.npz"
    frames, _, _ = simulated(3, 30.0)
    write_run(run, [dataclasses.replace(f, truth=None) for f in frames])
    print(f"== 4. A/B: this tree ({trees['this']}) against {rev} ({trees['other']}): hall seed 3, "
          f"{len(frames)} frames of 720 beams, no truth, kiss + qftr + jpda, one process each; "
          f"{runs} runs each, alternated, after a warm-up run of each")
    for tree in trees.values():
        _tree_run(tree, run, work / "ab", 20)  # compile and cache the kernels
    got: dict[str, list[tuple[float, float]]] = {"this": [], "other": []}
    for k in range(runs):
        for name in (("this", "other") if k % 2 == 0 else ("other", "this")):
            got[name].append(_tree_run(trees[name], run, work / "ab", len(frames)))
            print(f"  {name:5s} run {k + 1}: {got[name][-1][0]:.3f} wall ms, {got[name][-1][1]:.3f} "
                  f"CPU ms per frame (load {os.getloadavg()[0]:.1f})", flush=True)
    med = {n: [statistics.median(r[j] for r in rs) for j in (0, 1)] for n, rs in got.items()}
    print(f"  median per frame: this {med['this'][0]:.3f} wall / {med['this'][1]:.3f} CPU ms, other "
          f"{med['other'][0]:.3f} / {med['other'][1]:.3f} ms -> ratio this / other: wall "
          f"{med['this'][0] / med['other'][0]:.3f}, CPU {med['this'][1] / med['other'][1]:.3f} "
          "(bar: wall <= 1.15)")


# -- 5. jobs ---------------------------------------------------------------------------------

def bench_jobs(jobs: int, n_runs: int, work: Path, repeats: int = 1) -> None:
    from recordings import write_run
    from tracker.app.batch import track_many

    runs = []
    for k in range(n_runs):
        runs.append(work / f"job{k}.npz")
        write_run(runs[-1], simulate_frames(10 + k, 60.0))
    print(f"== 5. jobs: qftrack track of {n_runs} runs (hall seeds 10-{9 + n_runs}, 60 s, with truth, "
          f"kiss + qftr + jpda), --jobs {jobs} against --jobs 1, alternated, {repeats} time(s) each "
          f"({os.cpu_count()} cores)")
    times: dict[int, list[float]] = {1: [], jobs: []}
    for k in range(repeats):
        for j in ((1, jobs) if k % 2 == 0 else (jobs, 1)):
            out = work / f"jobs{j}"
            shutil.rmtree(out, ignore_errors=True)
            t = time.perf_counter()
            rows = track_many(runs, out, make_config(), jobs=j)
            times[j].append(time.perf_counter() - t)
            assert all(r["status"] == "ok" for r in rows), rows
            print(f"  --jobs {j}: {times[j][-1]:.1f} s (load {os.getloadavg()[0]:.1f})", flush=True)
    one, many = statistics.median(times[1]), statistics.median(times[jobs])
    print(f"  median: --jobs 1 {one:.1f} s, --jobs {jobs} {many:.1f} s -> ratio {many / one:.3f} "
          "(bar: <= 0.65 for 2 jobs over 4 runs)")


def simulate_frames(seed: int, duration: float) -> list:
    return simulated(seed, duration)[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="7,8", help="hall seeds of the quality runs (not 2026, and not 1-6, on which the pipeline's tracker defaults were tuned)")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per quality run")
    ap.add_argument("--speed-seed", type=int, default=3)
    ap.add_argument("--speed-duration", type=float, default=30.0)
    ap.add_argument("--long-seed", type=int, default=4)
    ap.add_argument("--long-duration", type=float, default=3600.0)
    ap.add_argument("--long-frames", type=int, default=6000, help="frames of the long run processed (0 = all)")
    ap.add_argument("--memory-truth", default="both", choices=("both", "yes", "no"),
                    help="memory run with the streaming evaluator (yes), without (no) or both")
    ap.add_argument("--memory-odometry", default="", help="odometry settings of the memory run, "
                    "e.g. map_reserve_voxels=0 (the defaults otherwise)")
    ap.add_argument("--skip", default="", help="comma list of speed, quality, memory, jobs")
    ap.add_argument("--against", metavar="PATH_OR_REV",
                    help="also time this tree's pipeline against another tree's (section 4)")
    ap.add_argument("--runs", type=int, default=3, help="A/B runs of each tree")
    ap.add_argument("--this", metavar="PATH", help="the tree measured against --against (default: "
                    "the one holding this script)")
    ap.add_argument("--jobs", type=int, default=2, help="processes of section 5")
    ap.add_argument("--job-runs", type=int, default=4, help="recordings of section 5")
    ap.add_argument("--job-repeats", type=int, default=1, help="timings of each --jobs value")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_pipeline_") as tmp:
        work = Path(tmp)
        if "speed" not in skip:
            bench_speed(args.speed_seed, args.speed_duration, work)
        if "quality" not in skip:
            bench_quality([int(s) for s in args.seeds.split(",")], args.duration, work)
        if args.against:
            bench_against(args.against, args.runs, work, args.this)
        if "jobs" not in skip:
            bench_jobs(args.jobs, args.job_runs, work, args.job_repeats)
        if "memory" not in skip:
            if skip >= {"speed", "quality", "jobs"} and args.memory_truth != "both":
                bench_memory(args.long_seed, args.long_duration, args.long_frames, work,
                             args.memory_truth == "yes", args.memory_odometry)
            else:  # a fresh process each, so that the RSS is not that of the sections before
                for truth in (("no", "yes") if args.memory_truth == "both" else (args.memory_truth,)):
                    sys.stdout.flush()
                    subprocess.run([sys.executable, __file__, "--skip", "speed,quality,jobs",
                                    "--memory-truth", truth, "--long-seed", str(args.long_seed),
                                    "--long-duration", str(args.long_duration),
                                    "--long-frames", str(args.long_frames),
                                    "--memory-odometry", args.memory_odometry], check=True)
    print(f"(benchmark total {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
