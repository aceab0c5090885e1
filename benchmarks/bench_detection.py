"""Detection front end: quality of average_pnew and speed against KISS-ICP (issue 4's bar).

    python benchmarks/bench_detection.py [--duration 20] [--seed 1] [--scenarios office,hall]

Prints, per simulated scenario:

* ROC AUC of ``average_pnew`` (Eq. 16, default window) separating the segments of moving
  people's legs (``mp``) from every other candidate segment (``sp`` legs, static objects,
  mixed pixels), with ground-truth poses and with ``kiss`` poses; also with candidates of at
  least two points (single-beam segments are mostly the simulator's mixed pixels), and the
  number of true leg segments the coarse size prefilter dropped (must be 0);
* per-frame time of the whole front end (``PeopleDetector.detect``: merge, segmentation,
  features, grid update, P_new patterns of the candidates, summaries, truth classes,
  records), and of ``KissICP.register_frame`` on the same
  scans (720 beams), measured interleaved frame by frame in one run (wall-clock medians and
  process CPU time per frame, the latter insensitive to other processes on a shared
  machine); ratios detect / KISS;
* the CPU time of the two heaviest stages (grid update, P_new at the candidate cells) in the
  package's numpy code and in numba versions (when numba is installed; it is not a
  dependency): P_new the same definition (checked equal), the grid update a per-beam walk
  from the exact laser origin (the numpy code walks precomputed traversals). numba would be
  justified only at >= 3x on the whole front end.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np


def auc(pos: list[float], neg: list[float]) -> float:
    """Mann–Whitney ROC AUC (ties count one half)."""
    from scipy.stats import rankdata
    if not pos or not neg:
        return float("nan")
    r = rankdata(np.concatenate([pos, neg]))
    n1 = len(pos)
    return float((r[:n1].sum() - n1 * (n1 + 1) / 2) / (n1 * len(neg)))


def kiss_config(threads: int):
    from kiss_icp.config import KISSConfig
    cfg = KISSConfig()
    cfg.mapping.voxel_size = 0.1
    cfg.data.deskew = False
    cfg.data.max_range = 30.0
    cfg.data.min_range = 0.0
    cfg.registration.max_num_threads = threads
    return cfg


def kiss_poses(frames):
    """Robot poses from KISS-ICP: the odometry package's LaserOdometry('kiss') when present,
    else KissICP on the merged scan directly (wheel odometry as the initial guess)."""
    try:
        from odometry import LaserOdometry
    except ImportError:
        LaserOdometry = None
    if LaserOdometry is not None:
        odo = LaserOdometry(mode="kiss")
        return [tuple(float(v) for v in odo.register(f).pose) for f in frames], "odometry.LaserOdometry"
    from kiss_icp.kiss_icp import KissICP
    icp = KissICP(kiss_config(0))
    out = []
    for f in frames:
        m = f.merged()
        xy = m.xy[m.valid]
        icp.register_frame(np.column_stack((xy, np.zeros(len(xy)))), np.zeros(len(xy)))
        T = icp.last_pose
        out.append((float(T[0, 3]), float(T[1, 3]), float(np.arctan2(T[1, 0], T[0, 0]))))
    return out, "kiss_icp.KissICP (direct)"


def quality(frames, poses):
    from detection import PeopleDetector
    det = PeopleDetector()
    pos, neg, pos2, neg2 = [], [], [], []
    dropped = 0
    for f, p in zip(frames, poses):
        d = det.detect(f, p)
        for s in d.segments:
            if not s.is_candidate:
                dropped += s.true_class in ("mp", "sp")
                continue
            if np.isnan(s.average_pnew):
                continue
            (pos if s.true_class == "mp" else neg).append(s.average_pnew)
            if s.n_points >= 2:
                (pos2 if s.true_class == "mp" else neg2).append(s.average_pnew)
    return auc(pos, neg), auc(pos2, neg2), len(pos), len(neg), dropped


# --- numba variants of the two heaviest stages, to check whether numba would buy >= 3x ----
# (it does not: see the printout; the package therefore stays pure numpy)

def _trace_update_py(grid, seen, token, origins, hits, weak, cell_size, free_margin, i0, j0,
                     l_free, l_occ, l_occ_weak, l_min, l_max):  # pragma: no cover - compiled below
    """Inverse sensor model on ``grid`` (N × N float32 log-odds), once per cell per scan:
    hits first (they win; strong hits before ``weak`` ones, which add ``l_occ_weak``), then
    the cells crossed by each beam (samples every cell side up to ``free_margin`` short of
    the hit). ``seen`` (N × N int32) marks the cells done in this scan with ``token``."""
    n = grid.shape[0]
    nb = hits.shape[0]
    for rnd in range(2):
        for b in range(nb):
            if weak[b] != rnd:
                continue
            ci = int(math.floor(hits[b, 0] / cell_size)) - i0
            cj = int(math.floor(hits[b, 1] / cell_size)) - j0
            if 0 <= ci < n and 0 <= cj < n and seen[ci, cj] != token:
                seen[ci, cj] = token
                v = grid[ci, cj] + (l_occ if rnd == 0 else l_occ_weak)
                grid[ci, cj] = v if v < l_max else l_max
    for b in range(nb):
        dx = hits[b, 0] - origins[b, 0]
        dy = hits[b, 1] - origins[b, 1]
        r = math.hypot(dx, dy)
        if r <= 0:
            continue
        count = int(math.ceil(max(r - free_margin, 0.0) / cell_size))
        ux = dx * (1.0 / r)
        uy = dy * (1.0 / r)
        ox = origins[b, 0] / cell_size - i0
        oy = origins[b, 1] / cell_size - j0
        for k in range(count):
            px = ox + k * ux
            py = oy + k * uy
            if px < 0 or py < 0 or px >= n or py >= n:
                continue
            ci = int(px)
            cj = int(py)
            if seen[ci, cj] != token:
                seen[ci, cj] = token
                v = grid[ci, cj] + l_free
                grid[ci, cj] = v if v > l_min else l_min


def _pnew_cells_py(ring, slots, cells, W, out):  # pragma: no cover - compiled below
    """out[c, w, a] = P_occ(t)·(1 − max over the (2w+1)² square of P_occ(t − λ)) with the
    grids ring[slots[0]] (current) and ring[slots[a]] (λ = a), log-odds in."""
    n = cells.shape[0]
    cur = slots[0]
    for c in range(n):
        i = cells[c, 0]
        j = cells[c, 1]
        p_now = 1.0 / (1.0 + math.exp(-float(ring[cur, i, j])))
        for a in range(1, slots.shape[0]):
            g = ring[slots[a]]
            m = g[i, j]
            out[c, 0, a - 1] = p_now * (1.0 - 1.0 / (1.0 + math.exp(-float(m))))
            for w in range(1, W + 1):
                for l in range(j - w, j + w + 1):
                    v = g[i - w, l]
                    if v > m:
                        m = v
                    v = g[i + w, l]
                    if v > m:
                        m = v
                for k in range(i - w + 1, i + w):
                    v = g[k, j - w]
                    if v > m:
                        m = v
                    v = g[k, j + w]
                    if v > m:
                        m = v
                out[c, w, a - 1] = p_now * (1.0 - 1.0 / (1.0 + math.exp(-float(m))))



def numba_stages(frames, poses):
    """CPU ms per frame of the grid update and of P_new at the candidate cells, numpy (the
    package) vs numba versions of the same definitions, on the same frames."""
    try:
        import numba
    except ImportError:
        return None
    trace = numba.njit(cache=False)(_trace_update_py)
    pcells = numba.njit(cache=False)(_pnew_cells_py)
    from detection import PeopleDetector
    from detection.pnew import pnew_at_cells
    det = PeopleDetector()
    seen = np.zeros((det.grids.n_cells,) * 2, np.int32)
    t_np_u = t_nb_u = t_np_p = t_nb_p = 0.0
    n = 0
    for f, p in zip(frames, poses):
        g = det.grids
        before = g.ring[g.slot(0)].copy() if g.available_lags or g._count else None
        d = det.detect(f, p)  # the numpy update (timed below on a replay)
        if before is None or not len(d.candidate_index):
            continue
        from detection.detector import _beams_world
        scan = f.merged()
        hits, origins = _beams_world(f, scan, p)
        segs = d.segmentation
        iso = np.zeros(len(scan), bool)
        iso[segs.first_beam[segs.n_points == 1]] = True
        weak = iso[scan.valid]
        grid = before.copy()
        c0 = time.process_time()
        from detection.grid import beam_cells
        free, occ, occw = beam_cells(origins, hits, g.cell_size, g.config.free_margin, g.origin,
                                     g.n_cells, weak)
        flat = grid.reshape(-1)
        b, bw = flat[occ], flat[occw]
        flat[free] = np.maximum(flat[free] + np.float32(g.l_free), np.float32(g.l_min))
        flat[occw] = np.minimum(bw + np.float32(g.l_occ_weak), np.float32(g.l_max))
        flat[occ] = np.minimum(b + np.float32(g.l_occ), np.float32(g.l_max))
        t_np_u += time.process_time() - c0
        grid2 = before.copy()
        n += 1
        c0 = time.process_time()
        trace(grid2, seen, np.int32(n), origins, hits, weak.astype(np.uint8), g.cell_size,
              float(g.config.free_margin), g.origin[0], g.origin[1], np.float32(g.l_free),
              np.float32(g.l_occ), np.float32(g.l_occ_weak), np.float32(g.l_min),
              np.float32(g.l_max))
        t_nb_u += time.process_time() - c0 if n > 1 else 0.0
        from recordings.model import transform_points
        pts = transform_points(p, scan.xy[segs.beams])
        cells = np.unique(g.local_cells(pts)[np.repeat(np.isin(np.arange(len(segs)), d.candidate_index), segs.n_points)], axis=0)
        W = det.config.windows
        c0 = time.process_time()
        ref = pnew_at_cells(g, cells, W)
        t_np_p += time.process_time() - c0
        out = np.full_like(ref, np.nan)
        slots = np.array([g.slot(lag) for lag in range(0, g.available_lags + 1)])
        c0 = time.process_time()
        pcells(g.ring, slots, cells, W, out)
        t_nb_p += time.process_time() - c0 if n > 1 else 0.0
        assert np.allclose(out, ref, atol=1e-5, equal_nan=True)
    n1 = max(n - 1, 1)
    return {"update numpy": 1000 * t_np_u / n, "update numba": 1000 * t_nb_u / n1,
            "pnew numpy": 1000 * t_np_p / n, "pnew numba": 1000 * t_nb_p / n1}


def speed(frames, poses):
    from kiss_icp.kiss_icp import KissICP

    from detection import PeopleDetector
    engines = ["numpy"]
    dets = {e: PeopleDetector() for e in engines}
    for e in engines:  # compile / warm up, then start over
        for f, p in zip(frames[:3], poses[:3]):
            dets[e].detect(f, p)
        dets[e].reset()
    kiss = {th: KissICP(kiss_config(th)) for th in (1, 0)}
    clouds = []
    for f in frames:
        m = f.merged()
        xy = m.xy[m.valid]
        clouds.append(np.column_stack((xy, np.zeros(len(xy)))))
    names = [*engines, "kiss 1 thread", "kiss auto threads"]
    wall: dict[str, list[float]] = {k: [] for k in names}
    cpu: dict[str, list[float]] = {k: [] for k in names}

    def timed(name, fn):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall[name].append(time.perf_counter() - t)
        cpu[name].append(time.process_time() - c)

    for f, p, c in zip(frames, poses, clouds):
        for e in engines:
            timed(e, lambda: dets[e].detect(f, p))
        for th, name in ((1, "kiss 1 thread"), (0, "kiss auto threads")):
            timed(name, lambda: kiss[th].register_frame(c, np.zeros(len(c))))
    return ({k: 1000 * statistics.median(v) for k, v in wall.items()},
            {k: 1000 * sum(v) / len(v) for k, v in cpu.items()})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenarios", default="office,hall")
    args = ap.parse_args()
    from recordings.simulate import simulate
    for sc in args.scenarios.split(","):
        frames = list(simulate(sc, seed=args.seed, duration=args.duration))
        truth = [f.truth.robot_pose for f in frames]
        beams = frames[0].merged().__len__()
        print(f"== {sc}: {len(frames)} frames, {beams} beams, seed {args.seed}")
        a, a2, npos, nneg, dropped = quality(frames, truth)
        print(f"  true poses : AUC(average_pnew, mp vs rest) = {a:.4f}   (>= 2 points: {a2:.4f})"
              f"   mp {npos}, rest {nneg}, true legs dropped by the prefilter: {dropped}")
        kp, how = kiss_poses(frames)
        a, a2, npos, nneg, dropped = quality(frames, kp)
        err = np.hypot(*(np.array(kp)[:, :2] - np.array(truth)[:, :2]).T)
        print(f"  kiss poses : AUC(average_pnew, mp vs rest) = {a:.4f}   (>= 2 points: {a2:.4f})"
              f"   [{how}; final position error {err[-1]:.3f} m, max {err.max():.3f} m]")
        med, cpu = speed(frames, truth)
        for k in med:
            line = f"  {k:18s} wall median {med[k]:7.3f} ms   CPU mean {cpu[k]:7.3f} ms"
            if not k.startswith("kiss"):
                line += (f"   ratio detect/KISS (1 thread): wall {med[k] / med['kiss 1 thread']:5.2f},"
                         f" CPU {cpu[k] / cpu['kiss 1 thread']:5.2f};  (auto threads) wall "
                         f"{med[k] / med['kiss auto threads']:5.2f}")
            print(line)
        nb = numba_stages(frames, truth)
        if nb is None:
            print("  (numba not installed: no numba comparison)")
        else:
            print(f"  numba check, CPU ms/frame: grid update numpy {nb['update numpy']:.3f} vs "
                  f"numba {nb['update numba']:.3f} ({nb['update numpy'] / nb['update numba']:.2f}x); "
                  f"P_new numpy {nb['pnew numpy']:.3f} vs numba {nb['pnew numba']:.3f} "
                  f"({nb['pnew numpy'] / nb['pnew numba']:.2f}x)")


if __name__ == "__main__":
    main()
