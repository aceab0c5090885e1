"""Oracles of the detection tests: plain loops straight from the paper's equations.

* :func:`reference_update` — the inverse sensor model of :class:`detection.grid.OccupancyGrids`
  (DESIGN §4), cell by cell;
* :func:`eq2` — P_new of paper Eq. 2 at one cell, the minimum over the window;
* :func:`numpy_update`, :func:`numpy_pnew` — the same two in plain vectorized numpy (the
  baselines the compiled kernels are timed against in ``benchmarks/bench_detection.py``);
* :func:`rule_dof`, :func:`filtered_signal`, :func:`temporal_dof` — the DOF of one rule on one
  segment (Eq. 10–14, DESIGN §5 and its missing-lag decision); :func:`dof_reference` the
  matrix; :func:`infer_reference` rule base inference (Eq. 25–26).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from detection import DetectionConfig
from detection.grid import logit
from detection.patterns import SegmentBatch
from detection.qftr import SLOPE, MP, SO, SP, Rule, RuleArrays

DIRECTIONS = 4096  # the direction bins of the grid's beam traversals


def window_exit(oi: int, oj: int, ca: float, sa: float, n: int) -> float:
    """The samples of a traversal from cell (oi, oj) along (ca, sa) that stay inside the n × n
    window, conservatively one early: ``max(⌈min(k_i, k_j)⌉ − 1, 0)`` with ``k_i = (n − oi −
    0.5)/cos`` (cos > 0), ``(oi + 0.5)/(−cos)`` (cos < 0), ∞ (cos = 0), likewise ``k_j``."""
    ki = (n - oi - 0.5) / ca if ca > 0 else ((oi + 0.5) / -ca if ca < 0 else math.inf)
    kj = (n - oj - 0.5) / sa if sa > 0 else ((oj + 0.5) / -sa if sa < 0 else math.inf)
    return max(math.ceil(min(ki, kj)) - 1.0, 0.0)


def reference_update(logodds: np.ndarray, origin: tuple[int, int], n: int, cfg: DetectionConfig,
                     origins: np.ndarray, hits: np.ndarray, weak=None) -> np.ndarray:
    """One scan added to the grid ``logodds`` (world beams ``origins`` → ``hits``).

    Per beam, walk the samples k = 0..⌈(r − free_margin)/c⌉ − 1 from the centre of the origin
    cell along the direction bin (4096 bins) of the line from that centre to the hit (r its
    length): cell offset floor(0.5 + k·(cos, sin)), stopping where the walk would leave the
    window (one sample early); crossed cells (not the beam's own hit cell) are free, the hit
    cell occupied (weakly for a weak beam); each cell changes once per scan, hits win, strong
    hits over weak ones; clamp."""
    c = cfg.cell_size
    free, occ, occ_weak = set(), set(), set()
    weak = [False] * len(hits) if weak is None else weak
    for (ox, oy), (hx, hy), wk in zip(origins, hits, weak):
        hit = (math.floor(hx / c) - origin[0], math.floor(hy / c) - origin[1])
        if 0 <= hit[0] < n and 0 <= hit[1] < n:
            (occ_weak if wk else occ).add(hit)
        oi, oj = math.floor(ox / c) - origin[0], math.floor(oy / c) - origin[1]
        if not (0 <= oi < n and 0 <= oj < n):
            continue
        cx, cy = (math.floor(ox / c) + 0.5) * c, (math.floor(oy / c) + 0.5) * c  # cell centre
        r = math.hypot(hx - cx, hy - cy)
        a = int(np.rint(math.atan2(hy - cy, hx - cx) * (DIRECTIONS / (2 * math.pi)))) % DIRECTIONS
        ang = (2 * math.pi / DIRECTIONS) * a
        ca, sa = math.cos(ang), math.sin(ang)
        count = int(min(math.ceil(max(r - cfg.free_margin, 0) / c), window_exit(oi, oj, ca, sa, n)))
        for k in range(count):
            cell = (oi + math.floor(0.5 + k * ca), oj + math.floor(0.5 + k * sa))
            assert 0 <= cell[0] < n and 0 <= cell[1] < n  # the walk never leaves the window
            if cell != hit:
                free.add(cell)
    out = logodds.astype(np.float64).copy()
    for cell in free - occ - occ_weak:
        out[cell] = max(out[cell] + logit(cfg.p_free), logit(cfg.p_min))
    for cell in occ_weak - occ:
        out[cell] = min(out[cell] + logit(cfg.p_occ_isolated), logit(cfg.p_max))
    for cell in occ:
        out[cell] = min(out[cell] + logit(cfg.p_occ), logit(cfg.p_max))
    return out


def numpy_update(logodds: np.ndarray, origin: tuple[int, int], cfg: DetectionConfig,
                 origins: np.ndarray, hits: np.ndarray, weak: np.ndarray) -> np.ndarray:
    """:func:`reference_update` vectorized over the beams and their samples (float32 steps,
    as the grid stores them)."""
    n, c = logodds.shape[0], cfg.cell_size
    hit = np.floor(hits / c).astype(np.int64) - origin
    o_cell = np.floor(origins / c)
    o = o_cell.astype(np.int64) - origin
    d = hits - (o_cell + 0.5) * c
    a = np.rint(np.arctan2(d[:, 1], d[:, 0]) * (DIRECTIONS / (2 * math.pi))).astype(np.int64) % DIRECTIONS
    ang = (2 * math.pi / DIRECTIONS) * a
    ca, sa = np.cos(ang), np.sin(ang)
    with np.errstate(divide="ignore", invalid="ignore"):
        ki = np.where(ca > 0, (n - o[:, 0] - 0.5) / ca, np.where(ca < 0, (o[:, 0] + 0.5) / -ca, np.inf))
        kj = np.where(sa > 0, (n - o[:, 1] - 0.5) / sa, np.where(sa < 0, (o[:, 1] + 0.5) / -sa, np.inf))
    inside = np.maximum(np.ceil(np.minimum(ki, kj)) - 1.0, 0.0)
    want = np.ceil(np.maximum(np.hypot(d[:, 0], d[:, 1]) - cfg.free_margin, 0.0) / c)
    o_in = ((o >= 0) & (o < n)).all(axis=1)
    counts = np.where(o_in, np.minimum(want, inside), 0).astype(np.int64)
    k = np.arange(int(counts.max()) if len(counts) else 0)
    take = k[None, :] < counts[:, None]
    fi = (o[:, 0, None] + np.floor(0.5 + k[None, :] * ca[:, None]).astype(np.int64))[take]
    fj = (o[:, 1, None] + np.floor(0.5 + k[None, :] * sa[:, None]).astype(np.int64))[take]
    h_in = ((hit >= 0) & (hit < n)).all(axis=1)
    strong, weak_hit = hit[h_in & ~weak], hit[h_in & weak]
    out = logodds.astype(np.float32).reshape(-1).copy()
    flat = lambda ij: ij[:, 0] * n + ij[:, 1]  # noqa: E731
    occ, occ_weak, free = flat(strong), flat(weak_hit), fi * n + fj
    before, before_weak = out[occ], out[occ_weak]
    # each crossed cell once (repeated indices write one value), then hits win, strong over weak
    out[free] = np.maximum(out[free] + np.float32(logit(cfg.p_free)), np.float32(logit(cfg.p_min)))
    l_max = np.float32(logit(cfg.p_max))
    out[occ_weak] = np.minimum(before_weak + np.float32(logit(cfg.p_occ_isolated)), l_max)
    out[occ] = np.minimum(before + np.float32(logit(cfg.p_occ)), l_max)
    return out.reshape(n, n)


def numpy_pnew(ring: np.ndarray, slots: np.ndarray, cells: np.ndarray, W: int) -> np.ndarray:
    """(n, W + 1, A) P_new (Eq. 2 by the max-filter identity) at local ``cells`` from the
    log-odds grids ``ring[slots]`` (``slots[0]`` the newest, ``slots[λ]`` λ frames back)."""
    d = np.arange(-W, W + 1)
    rows = cells[:, 0, None, None] + d[None, :, None]
    cols = cells[:, 1, None, None] + d[None, None, :]
    squares = ring[slots[1:, None, None, None], rows[None], cols[None]].astype(np.float64)
    cheb = np.maximum(np.abs(d)[:, None], np.abs(d)[None, :])
    p_now = 1.0 / (1.0 + np.exp(-ring[slots[0], cells[:, 0], cells[:, 1]].astype(np.float64)))
    out = np.empty((cells.shape[0], W + 1, slots.shape[0] - 1))
    for w in range(W + 1):
        m = np.where(cheb <= w, squares, -np.inf).max(axis=(2, 3))  # (A, n)
        out[:, w, :] = (p_now[None, :] * (1.0 - 1.0 / (1.0 + np.exp(-m)))).T
    return out


def eq2(p_now: np.ndarray, p_ref: np.ndarray, i: int, j: int, w: int, outside: float = 0.5) -> float:
    """Eq. 2: the minimum over the (2w+1)² window of P_occ^{ij}(t)·(1 − P_occ^{i+k,j+l}(t'))
    (cells outside the grid unknown, P = 0.5); w = 0 is Eq. 1."""
    best = np.inf
    for k in range(-w, w + 1):
        for l in range(-w, w + 1):
            a, b = i + k, j + l
            q = p_ref[a, b] if 0 <= a < p_ref.shape[0] and 0 <= b < p_ref.shape[1] else outside
            best = min(best, p_now[i, j] * (1.0 - q))
    return best


def _mu(x: float, t: Sequence[float]) -> float:
    a, b, c, d = (float(v) for v in t)
    if not math.isfinite(x):
        return 0.0
    if b <= x <= c:
        return 1.0
    if a < x < b:
        return (x - a) / (b - a)
    if c < x < d:
        return (d - x) / (d - c)
    return 0.0


def _q(p: float, q: float, slope: float) -> float:
    if p <= q - slope:
        return 0.0
    if p >= q:
        return 1.0
    return (p - (q - slope)) / slope


def filtered_signal(values: Sequence[float], f_s: Sequence[float], q_s: float,
                    slope: float = SLOPE) -> float:
    """FS(t_p) of Eq. 11 for the points' values at one lag (all points weighted 1)."""
    num = 0.0
    den = 0.0
    for v in values:
        num += min(_mu(float(v), f_s), 1.0)  # μ_Fs(P) ∧ μ_F_segment(h), μ_F_segment = 1
        den += 1.0
    return _q(num / den, q_s, slope)


def temporal_dof(fs: Sequence[float], f_tau: Sequence[float], q_tau: float,
                 available: Sequence[bool] | None = None, slope: float = SLOPE) -> float:
    """DOF of the quantified temporal proposition (Eq. 12, 13 or 14 by the q_tau gene);
    ``fs[j]`` is FS at lag λ = j + 1; unavailable lags are outside the support."""
    support = [j for j in range(len(fs))
               if _mu(j + 1.0, f_tau) > 0 and (available is None or available[j])]
    if not support:
        return 0.0
    if q_tau <= 0.0:  # Eq. 13, existential
        best = 0.0
        for j in support:
            best = max(best, min(fs[j], _mu(j + 1.0, f_tau)))
        return best
    if q_tau >= 1.0:  # Eq. 14, universal
        worst = 1.0
        for j in support:
            worst = min(worst, max(fs[j], 1.0 - _mu(j + 1.0, f_tau)))
        return worst
    num = 0.0
    den = 0.0
    for j in support:  # Eq. 12
        num += min(fs[j], _mu(j + 1.0, f_tau))
        den += _mu(j + 1.0, f_tau)
    return _q(num / den, q_tau, slope)


def rule_dof(rule: Rule, gap: float, n_points: int, width: float, pattern: np.ndarray,
             slope: float = SLOPE) -> float:
    """DOF of one rule on one segment (loops): ``pattern`` is ``P[w, λ, h]`` of the segment
    (its first ``n_points`` points are used)."""
    cheap = min(_mu(gap, rule.gap), _mu(float(n_points), rule.n_points), _mu(width, rule.width))
    if cheap <= 0.0:
        return 0.0
    lags = pattern.shape[1]
    fs: list[float] = []
    available: list[bool] = []
    for j in range(lags):
        values = [float(pattern[rule.window, j, h]) for h in range(int(n_points))]
        ok = len(values) > 0 and all(math.isfinite(v) for v in values)
        available.append(ok)
        fs.append(filtered_signal(values, rule.f_s, rule.q_s, slope) if ok else 0.0)
    return min(cheap, temporal_dof(fs, rule.f_tau, rule.q_tau, available, slope))


def dof_reference(rules: RuleArrays, batch: SegmentBatch, slope: float = SLOPE) -> np.ndarray:
    """(R, n) DOF matrix by plain loops over rules and segments (oracle of ``dof_matrix``)."""
    out = np.zeros((len(rules), len(batch)))
    for r in range(len(rules)):
        rule = rules.rule(r)
        for i in range(len(batch)):
            out[r, i] = rule_dof(rule, float(batch.gap[i]), int(batch.n_points[i]),
                                 float(batch.width[i]), batch.pnew[i], slope)
    return out


def infer_reference(dof: np.ndarray, rules: RuleArrays, weights: str = "N",
                    aggregation: str = "M", min_psi: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rule base inference by plain loops (Eq. 25–26, DESIGN §5's tie rule and threshold)."""
    R, n = dof.shape
    cls = np.zeros(n, dtype=np.int64)
    best = np.zeros(n)
    psi = np.zeros((n, 3))
    for i in range(n):
        top_phi = {MP: 0.0, SP: 0.0}
        top_dof = {MP: 0.0, SP: 0.0}
        for r in range(R):
            c = int(rules.cls[r])
            delta = 1.0 if weights == "N" else float(rules.confidence[r])
            phi = float(dof[r, i]) * delta  # Eq. 25
            if aggregation == "M":  # Eq. 26
                psi[i, c] = max(psi[i, c], phi)
            else:
                psi[i, c] += phi
            if phi > top_phi[c]:
                top_phi[c] = phi
                top_dof[c] = float(dof[r, i])
        if psi[i, MP] == 0.0 and psi[i, SP] == 0.0:
            cls[i] = SO
        elif max(psi[i, MP], psi[i, SP]) < min_psi:  # below the inference threshold
            cls[i] = SO
        elif psi[i, MP] > psi[i, SP]:
            cls[i] = MP
        elif psi[i, SP] > psi[i, MP]:
            cls[i] = SP
        else:
            cls[i] = MP if top_phi[MP] >= top_phi[SP] else SP
        best[i] = top_dof[cls[i]] if cls[i] != SO else 0.0
    return cls, best, psi
