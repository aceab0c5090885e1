"""Diagnosis of the pipeline's memory on a long simulated hall run (issue 8; not a benchmark).

    nice python benchmarks/diag_memory.py [--what pipeline|odometry|detector] [--frames 15000]
        [--every 500] [--tracemalloc] [--seed 4] [--duration 3600]

Prints every ``--every`` frames: RSS, glibc ``mallinfo2`` (heap bytes in use, heap bytes free but
kept, mmapped bytes), the points and voxels in KISS-ICP's local map, the RSS by mapping kind
(brk heap, anonymous, files), the live tracks, and (``--tracemalloc``) the bytes tracemalloc
traces (Python objects + numpy buffers). Counting the map's voxels copies the whole map (MBs of
temporaries, freed again): the RSS is read before it, but later samples can still show the
freed copies until the next heap trim, so take RSS trends from ``bench_pipeline.py``.
"""

from __future__ import annotations

import argparse
import ctypes
import time
import tracemalloc

import numpy as np



class _Mallinfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                 "usmblks", "fsmblks", "uordblks", "fordblks",
                                                 "keepcost")]


_libc = ctypes.CDLL("libc.so.6")
_libc.mallinfo2.restype = _Mallinfo2


def smaps_mb() -> dict[str, float]:
    """This process's RSS split by mapping kind (MB), from /proc/self/smaps: ``heap`` (the main
    arena's brk heap), ``anon`` (anonymous mappings: other glibc arenas, large mmapped blocks,
    numpy's big buffers, LLVM's code), ``file`` (libraries and other files), ``stack``."""
    out = {"heap": 0.0, "anon": 0.0, "file": 0.0, "stack": 0.0}
    kind = "anon"
    with open("/proc/self/smaps") as f:
        for line in f:
            head = line.split(None, 6)
            if len(head) >= 5 and "-" in head[0] and ":" not in head[0]:
                name = head[5].strip() if len(head) > 5 else ""
                kind = ("heap" if name == "[heap]" else "stack" if name.startswith("[stack")
                        else "file" if name.startswith("/") else "anon")
            elif line.startswith("Rss:"):
                out[kind] += int(line.split()[1]) / 1024.0
    return out


def kiss_voxels(odo) -> tuple[int, int]:
    """(points, voxels) of KISS-ICP's local map (voxels: distinct cells of the map's points)."""
    if odo._kiss is None:
        return 0, 0
    pts = odo._kiss.local_map.point_cloud()
    if len(pts) == 0:
        return 0, 0
    cells = np.floor(pts / odo.config.voxel_size).astype(np.int64)
    return len(pts), len(np.unique(cells, axis=0))


def main() -> None:
    from bench_pipeline import rss_mb  # the sibling script (its folder is on sys.path)

    ap = argparse.ArgumentParser()
    ap.add_argument("--what", default="pipeline", choices=("pipeline", "odometry", "detector"))
    ap.add_argument("--frames", type=int, default=15000)
    ap.add_argument("--every", type=int, default=500)
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--tracemalloc", action="store_true")
    ap.add_argument("--snapshots", default="", help="comma list of frames to snapshot (tracemalloc)")
    ap.add_argument("--trim", action="store_true", help="malloc_trim(0) before each sample (its CPU ms shown)")
    args = ap.parse_args()

    from recordings.simulate import simulate
    from tracker.app.pipeline import Pipeline
    from tracker.app.settings import Config

    run = simulate("hall", seed=args.seed, duration=args.duration)
    pipe = Pipeline(Config())
    odo, det = pipe.odometry, pipe.detector
    snaps = {int(s) for s in args.snapshots.split(",") if s}
    if args.tracemalloc or snaps:
        tracemalloc.start(25 if snaps else 1)
    saved = {}
    print(f"{'frames':>7s} {'RSS':>7s} {'heap_use':>8s} {'heap_free':>9s} {'mmap':>7s} {'mmapN':>5s} "
          f"{'kiss_pts':>8s} {'voxels':>7s} {'s_heap':>6s} {'s_anon':>6s} {'s_file':>6s} {'tracks':>6s} {'traced':>7s} {'trim_ms':>7s} {'s':>5s}", flush=True)
    t0 = time.perf_counter()
    for k, frame in enumerate(run):
        if k >= args.frames:
            break
        if args.what == "pipeline":
            pipe.step(frame)
        elif args.what == "odometry":
            odo.register(frame)
        else:
            det.detect(frame, tuple(float(v) for v in frame.truth.robot_pose))
        n = k + 1
        if n in snaps:
            saved[n] = tracemalloc.take_snapshot()
        if n % args.every == 0 or n == 1:
            trim_ms = float("nan")
            if args.trim:
                c = time.thread_time()
                _libc.malloc_trim(0)
                trim_ms = 1e3 * (time.thread_time() - c)
            m = _libc.mallinfo2()
            sm = smaps_mb()  # before kiss_voxels: its copy of the map (MBs) would show in the RSS
            rss = rss_mb()
            pts, vox = kiss_voxels(odo) if args.what != "detector" else (0, 0)
            ntr = len(pipe.tracker._tracks)
            tr = tracemalloc.get_traced_memory()[0] / 1e6 if tracemalloc.is_tracing() else float("nan")
            print(f"{n:7d} {rss:7.1f} {m.uordblks / 1e6:8.1f} {m.fordblks / 1e6:9.1f} "
                  f"{m.hblkhd / 1e6:7.1f} {m.hblks:5d} {pts:8d} {vox:7d} {sm['heap']:6.1f} {sm['anon']:6.1f} "
                  f"{sm['file']:6.1f} {ntr:6d} {tr:7.1f} {trim_ms:7.2f} "
                  f"{time.perf_counter() - t0:5.0f}",
                  flush=True)
    keys = sorted(saved)
    for a, b in zip(keys, keys[1:]):
        print(f"== tracemalloc diff {a} -> {b} (top 15 by size growth)")
        for st in saved[b].compare_to(saved[a], "traceback")[:15]:
            print(f"  {st.size_diff / 1e6:+8.2f} MB {st.count_diff:+7d} blocks")
            for line in st.traceback.format()[-8:]:
                print("     " + line)


if __name__ == "__main__":
    main()
