"""Association at the level of legs: a person track explains 0, 1 or 2 legs (DESIGN §7).

Instead of pairing legs into person candidates first and associating candidates with
tracks, every track here offers its own *options* — miss, one leg ``i``, or a pair of
legs ``{i, j}`` — and a joint event gives each track one option with every leg used by
at most one track (multi-detection JPDA). A wrong pre-pairing can then no longer drag a
track onto a neighbour's legs: which legs go together is decided jointly with which track
takes them.

Measurement model of a person at ``c`` (predicted ``N(c; ĉ_t, P_t)``), each of its legs
detected with probability ``p`` (``p_leg``): legs at ``c ± s/2`` with the stride
``s ~ N(0, Σ_s)``, ``Σ_s = 4 Σ_leg`` (``Σ_leg`` the leg spread around the centre of
:func:`tracker.legs.leg_covariances`, longer along a walker's heading), plus a hip noise
``R_pair`` on the midpoint. The weights of a track's options, likelihood ratios against
clutter of density λ (legs per m²), are

* miss: ``w_t0 = (1 − p)²``,
* one leg ``i``: ``w_ti = 2p(1 − p) · N(l_i; ĉ_t, P_t + Σ_leg + R_pair) / λ``,
* two legs ``{i, j}``:
  ``w_tij = 2 p² · N(m_ij; ĉ_t, P_t + R_pair) · N(l_i − l_j; 0, Σ_s) / λ²``
  (``m_ij`` the midpoint; the factor 2: either leg may be the left one),

and ``P(θ) ∝ Π_t w_t,θ(t)`` over the joint events θ (Bar-Shalom, Daum & Huang 2009 Eq. 38
with more than one measurement per target allowed, as in the multi-detection JPDA of
Habtemariam et al. 2013). The marginal ``β_to`` of every option is exact inside each
cluster of tracks that share a gated leg (dynamic programme over the set of taken legs,
:func:`option_marginals`); a cluster with more joint events than a bound keeps only the
most likely options of each track (bounded approximation). A track is then updated by the
PDA update with one pseudo-measurement per option: the leg with covariance
``Σ_leg + R_pair``, or the midpoint with ``R_pair``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tracker._jpda_kernels import (cluster_marginals, cluster_prep, lone_marginals,
                                   option_marginals_kernel)
from tracker._leg_kernels import leg_options_kernel

__all__ = ["LegOptions", "leg_options", "option_marginals", "option_map", "frontier_width",
           "leg_jpda", "leg_gnn"]


@dataclass(frozen=True, eq=False)
class LegOptions:
    """The options of T tracks over n legs, flattened (K options in all).

    ``track`` (K,) owning track; ``legs`` (K, 2) leg indices (second -1 for a lone leg);
    ``z`` (K, 2) pseudo-measurement; ``R`` (K, 2, 2) its covariance; ``logw`` (K,) log
    weight (see the module docstring); ``loglik`` (K,) ``log N(z; ĉ_t, P_t + R)`` (the
    likelihood under the combined prediction, for the IMM mode update); ``w0`` (T,) miss
    weights.
    """

    track: np.ndarray
    legs: np.ndarray
    z: np.ndarray
    R: np.ndarray
    logw: np.ndarray
    loglik: np.ndarray
    w0: np.ndarray

    @property
    def size(self) -> int:
        return len(self.track)


def leg_options(xy: np.ndarray, centres: np.ndarray, covariances: np.ndarray,
                leg_spread: np.ndarray, pair_sigma: float, p_leg: float | np.ndarray,
                clutter_density: float, threshold: float, max_separation: float,
                prune: float = 0.0, log_prior: np.ndarray | None = None,
                stride_scale: float = 4.0) -> LegOptions:
    """Every gated option of every track (:func:`tracker._leg_kernels.leg_options_kernel`).

    Parameters
    ----------
    xy : (n, 2) legs; centres : (T, 2) predicted person positions; covariances : (T, 2, 2)
    their covariances; leg_spread : (T, 2, 2) ``Σ_leg`` per track; pair_sigma : hip noise
    (m) of the midpoint; p_leg : detection probability of one leg (one for all tracks or
    one per track, (T,), in (0, 1)); clutter_density : λ;
    threshold : χ²₂ gate of a leg (against ``P_t + Σ_leg + R_pair``); max_separation : two
    legs further apart are not one person; prune : options weighing less than this
    fraction of the miss weight are dropped (they change the marginals by less than that
    fraction, and dropping them splits crowds into smaller clusters); log_prior : (T,) a
    log weight added to every option of a track; stride_scale : ``Σ_s = stride_scale·Σ_leg``.
    The options come grouped by track: its lone legs, then its pairs.
    """
    n, T = len(xy), len(centres)
    p = np.asarray(p_leg, dtype=np.float64)
    p = np.full(T, p) if p.ndim == 0 else np.broadcast_to(p, (T,))
    w0 = (1.0 - p) ** 2
    if n == 0 or T == 0:
        return LegOptions(np.empty(0, np.intp), np.empty((0, 2), np.intp), np.empty((0, 2)),
                          np.empty((0, 2, 2)), np.empty(0), np.empty(0), w0)
    with np.errstate(divide="ignore"):
        log_keep = np.log(w0 * prune) if prune > 0 else np.full(T, -np.inf)
    prior = np.zeros(T) if log_prior is None else log_prior
    f64 = np.ascontiguousarray
    track, legs, z, R, loglik, logw = leg_options_kernel(
        f64(xy, dtype=np.float64), f64(centres, dtype=np.float64),
        f64(covariances, dtype=np.float64), f64(leg_spread, dtype=np.float64),
        float(pair_sigma) ** 2, float(threshold), float(max_separation), float(stride_scale),
        f64(p, dtype=np.float64), log_keep, math.log(clutter_density), f64(prior, dtype=np.float64))
    return LegOptions(track, legs, z, R, logw, loglik, w0)


def option_marginals(options: list[list[tuple[int, float]]], miss: list[float]
                     ) -> tuple[list[list[float]], list[float], float]:
    """Unnormalised marginals of one cluster by a dynamic programme over taken-leg masks.

    ``options[t]`` lists ``(mask, weight)`` of track t (mask: bit set of the legs it
    takes); ``miss[t]`` its miss weight. With ``A_t`` the legs some track ``≥ t`` can take,
    ``F_t(S)`` (S ⊆ A_t) sums the partial events of tracks ``< t`` whose taken legs meet
    ``A_t`` in exactly ``S``, and ``G_t(S)`` the events of tracks ``≥ t`` avoiding ``S``
    (legs no later track wants are forgotten, which keeps the states few when the tracks
    come in spatial order):
    ``β_t0 ∝ Σ_S F_t(S) w_t0 G_{t+1}(S ∩ A_{t+1})``,
    ``β_to ∝ Σ_{S ∩ o = ∅} F_t(S) w_to G_{t+1}((S ∪ o) ∩ A_{t+1})``.
    Returns (per-option marginals, per-track miss marginals, total).
    """
    t_n = len(options)
    ahead = [0] * (t_n + 1)  # A_t
    for t in range(t_n - 1, -1, -1):
        m = ahead[t + 1]
        for bit, _ in options[t]:
            m |= bit
        ahead[t] = m
    forward: list[dict[int, float]] = [{0: 1.0}]
    for t in range(t_n):
        nxt: dict[int, float] = {}
        keep = ahead[t + 1]
        for mask, p in forward[t].items():
            k = mask & keep
            nxt[k] = nxt.get(k, 0.0) + p * miss[t]
            for bit, wt in options[t]:
                if not mask & bit:
                    k = (mask | bit) & keep
                    nxt[k] = nxt.get(k, 0.0) + p * wt
        forward.append(nxt)
    backward: list[dict[int, float]] = [{} for _ in range(t_n + 1)]

    def g(t: int, mask: int) -> float:  # mask ⊆ A_t
        if t == t_n:
            return 1.0
        memo = backward[t]
        v = memo.get(mask)
        if v is None:
            keep = ahead[t + 1]
            v = miss[t] * g(t + 1, mask & keep)
            for bit, wt in options[t]:
                if not mask & bit:
                    v += wt * g(t + 1, (mask | bit) & keep)
            memo[mask] = v
        return v

    total = g(0, 0)
    beta: list[list[float]] = []
    beta0: list[float] = []
    for t in range(t_n):
        b0 = 0.0
        keep = ahead[t + 1]
        row = [0.0] * len(options[t])
        for mask, p in forward[t].items():
            b0 += p * miss[t] * g(t + 1, mask & keep)
            for k, (bit, wt) in enumerate(options[t]):
                if not mask & bit:
                    row[k] += p * wt * g(t + 1, (mask | bit) & keep)
        beta.append(row)
        beta0.append(b0)
    return beta, beta0, total


def frontier_width(masks: list[list[int]]) -> int:
    """Most legs "open" at once in :func:`option_marginals` (wanted both by a track before
    and by one at or after some position): the states of a step are at most 2 to that."""
    ahead, width = 0, 0
    after = [0] * (len(masks) + 1)
    for t in range(len(masks) - 1, -1, -1):
        m = after[t + 1]
        for bit in masks[t]:
            m |= bit
        after[t] = m
    for t, ms in enumerate(masks):
        width = max(width, bin(ahead & after[t]).count("1"))
        for bit in ms:
            ahead |= bit
    return width


def _bounded_keep(masks: list[list[int]], order: list, max_events: int) -> int:
    """The most options per track (each track's likeliest first, ``order``), fewer than the
    most any track has, whose :func:`frontier_width` keeps the dynamic programme within
    ``max_events`` states; 1 when none does. The width only grows as each track keeps more
    options (the kept sets are nested), so a bisection finds the same number as trying
    every count from the top down (what this did before: thousands of tries on a cluttered
    real bag)."""
    def fits(keep: int) -> bool:
        return 2.0 ** frontier_width([[m[i] for i in q[:keep]] for m, q in zip(masks, order)]) \
            <= max_events

    lo, hi = 1, max(len(m) for m in masks) - 1  # the answer is in [lo, hi], or 1
    if hi < 1 or not fits(lo):
        return 1
    while lo < hi:  # invariant: fits(lo)
        mid = (lo + hi + 1) // 2
        if fits(mid):
            lo = mid
        else:
            hi = mid - 1
    return lo


def _clusters(opt: LegOptions, n_tracks: int, n_legs: int, max_events: int,
              compiled: bool = False):
    """The clusters of tracks sharing a gated leg, ready for the dynamic programmes:
    ``(tracks, option indices per track, (mask, scaled weight) lists, scaled miss weights)``
    for clusters of two or more tracks, the mask (T,) of tracks alone with options, the
    scaled option and miss weights, and how many clusters were bounded (see
    :func:`leg_jpda`). With ``compiled`` the exact marginals of the shared clusters are
    first written by :func:`tracker._jpda_kernels.cluster_marginals` (into the last two items
    returned) and only the clusters it leaves (too wide) are prepared here."""
    T = n_tracks
    # each track's largest option weight, its cluster (tracks joined by a shared leg:
    # connected components of the track–leg graph), whether it is alone, and the mean
    # position of its options (which orders the tracks of a cluster)
    track64, legs64 = opt.track.astype(np.int64), opt.legs.astype(np.int64)
    top, counts, label, lone_tracks, in_shared, cx, cy = cluster_prep(
        track64, legs64, np.ascontiguousarray(opt.logw, dtype=np.float64),
        np.ascontiguousarray(opt.z, dtype=np.float64), T, n_legs)
    log_scale = np.maximum(np.log(opt.w0), top)  # per-track scaling keeps products in range
    ws = np.exp(opt.logw - log_scale[opt.track])
    w0s = np.exp(np.log(opt.w0) - log_scale)
    shared, approx = [], 0
    beta, beta0 = np.zeros(opt.size), np.ones(T)
    many = in_shared.nonzero()[0]
    if len(many) == 0:
        return shared, lone_tracks, ws, w0s, approx, beta, beta0
    if compiled:
        cm, cn = cx[many], cy[many]
        dx, dy = cm - cm.mean(), cn - cn.mean()
        angle = 0.5 * math.atan2(2.0 * float(dx @ dy), float(dx @ dx - dy @ dy))
        key = cx * math.cos(angle) + cy * math.sin(angle)  # one axis for all clusters
        left = cluster_marginals(track64, legs64, ws,
                                 w0s, label, key, n_legs, int(math.log2(max_events)),
                                 beta, beta0)
        if len(left) == 0:  # (the usual case: every shared cluster done)
            return shared, lone_tracks, ws, w0s, approx, beta, beta0
        many = many[np.isin(label[many], left)]
        if len(many) == 0:
            return shared, lone_tracks, ws, w0s, approx, beta, beta0
    starts = np.concatenate(([0], np.cumsum(counts)))
    by_label = many[np.argsort(label[many], kind="stable")]
    cuts = np.flatnonzero(np.diff(label[by_label])) + 1
    for ts_arr in np.split(by_label, cuts):
        # tracks in order along the cluster's main axis: few legs are "open" at a time
        dx, dy = cx[ts_arr] - cx[ts_arr].mean(), cy[ts_arr] - cy[ts_arr].mean()
        angle = 0.5 * math.atan2(2.0 * float(dx @ dy), float(dx @ dx - dy @ dy))
        ts_arr = ts_arr[np.argsort(dx * math.cos(angle) + dy * math.sin(angle), kind="stable")]
        ts = [int(t) for t in ts_arr]
        ks = [list(range(starts[t], starts[t + 1])) for t in ts]
        kidx = np.concatenate([np.arange(starts[t], starts[t + 1]) for t in ts])
        lc = opt.legs[kidx]
        uniq = np.unique(lc[:, 0].tolist() + lc[lc[:, 1] >= 0, 1].tolist())
        pa = np.searchsorted(uniq, lc[:, 0])
        pb = np.searchsorted(uniq, np.maximum(lc[:, 1], 0))
        if len(uniq) <= 62:
            flat = ((np.int64(1) << pa) | np.where(lc[:, 1] >= 0, np.int64(1) << pb, 0)).tolist()
        else:  # Python integers have no width limit
            flat = [(1 << int(x)) | ((1 << int(y)) if c >= 0 else 0)
                    for x, y, c in zip(pa, pb, lc[:, 1])]
        masks, pos = [], 0
        for k in ks:
            masks.append(flat[pos:pos + len(k)])
            pos += len(k)
        if 2.0 ** frontier_width(masks) > max_events:  # bounded: most likely options only
            approx += 1
            order = [np.argsort(-ws[k], kind="stable") if k else [] for k in ks]
            keep = _bounded_keep(masks, order, max_events)
            top_k = [q[:keep] for q in order]
            ks = [[k[i] for i in q] for k, q in zip(ks, top_k)]
            masks = [[m[i] for i in q] for m, q in zip(masks, top_k)]
        options = [list(zip(m, ws[k].tolist())) for m, k in zip(masks, ks)]
        shared.append((ts, ks, options, [float(w0s[t]) for t in ts]))
    return shared, lone_tracks, ws, w0s, approx, beta, beta0


def leg_jpda(opt: LegOptions, n_tracks: int, n_legs: int, max_events: int = 20000
             ) -> tuple[np.ndarray, np.ndarray, int]:
    """Marginals ``β`` (K,) of every option and ``β₀`` (T,), and the number of clusters
    approximated: when the dynamic programme of a cluster could have more than
    ``max_events`` states (2 to the :func:`frontier_width`), each track keeps its most
    likely options until the bound holds."""
    if opt.size == 0:
        return np.zeros(0), np.ones(n_tracks), 0
    shared, alone, ws, w0s, approx, beta, beta0 = _clusters(opt, n_tracks, n_legs, max_events,
                                                            compiled=True)
    # a track alone: closed form
    lone_marginals(opt.track.astype(np.int64), ws, w0s, alone, beta, beta0)
    for ts, ks, options, miss in shared:
        b, b0, total = _marginals(options, miss)
        for t, k, row, r0 in zip(ts, ks, b, b0):
            beta[k] = np.asarray(row) / total
            beta0[t] = r0 / total
    return beta, beta0, approx


def _marginals(options: list[list[tuple[int, float]]], miss: list[float]
               ) -> tuple[list, list, float]:
    """:func:`option_marginals` by the compiled kernel; clusters of more than 62 legs (never
    in practice) stay in Python."""
    top = max((bit for ops in options for bit, _ in ops), default=0)
    if top.bit_length() > 62:
        return option_marginals(options, miss)
    counts = [len(ops) for ops in options]
    start = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
    mask = np.array([bit for ops in options for bit, _ in ops], dtype=np.int64)
    w = np.array([wt for ops in options for _, wt in ops], dtype=np.float64)
    ahead = np.zeros(len(options) + 1, dtype=np.int64)
    for t in range(len(options) - 1, -1, -1):
        m = int(ahead[t + 1])
        for bit, _ in options[t]:
            m |= bit
        ahead[t] = m
    b, b0, total = option_marginals_kernel(start, mask, w, np.asarray(miss, dtype=np.float64),
                                           ahead)
    return [b[start[t]:start[t + 1]] for t in range(len(options))], list(b0), float(total)


def option_map(options: list[list[tuple[int, float]]], miss: list[float]) -> list[int]:
    """The most probable joint event of one cluster: the option index of each track (-1:
    miss), by the dynamic programme of :func:`option_marginals` with max for sum."""
    t_n = len(options)
    ahead = [0] * (t_n + 1)
    for t in range(t_n - 1, -1, -1):
        m = ahead[t + 1]
        for bit, _ in options[t]:
            m |= bit
        ahead[t] = m
    layer: dict[int, float] = {0: 0.0}  # log probability of the best partial event
    back: list[dict[int, tuple[int, int]]] = []
    for t in range(t_n):
        nxt: dict[int, float] = {}
        ptr: dict[int, tuple[int, int]] = {}
        keep = ahead[t + 1]
        for mask, v in layer.items():
            cands = [(-1, 0, miss[t])] + [(k, bit, wt) for k, (bit, wt) in enumerate(options[t])
                                          if not mask & bit]
            for k, bit, wt in cands:
                if wt <= 0:
                    continue
                key = (mask | bit) & keep
                val = v + math.log(wt)
                if key not in nxt or val > nxt[key]:
                    nxt[key] = val
                    ptr[key] = (mask, k)
        back.append(ptr)
        layer = nxt
    choice = [-1] * t_n
    mask = max(layer, key=layer.__getitem__)
    for t in range(t_n - 1, -1, -1):
        mask, choice[t] = back[t][mask]
    return choice


def leg_gnn(opt: LegOptions, n_tracks: int, n_legs: int, max_events: int = 20000) -> np.ndarray:
    """Global nearest neighbour with two leg slots per track: the most probable joint event
    (:func:`option_map` per cluster; a cluster past the bound of :func:`leg_jpda` keeps its
    tracks' likeliest options). Returns the option index chosen by each track, or -1."""
    choice = np.full(n_tracks, -1, dtype=np.intp)
    if opt.size == 0:
        return choice
    shared, alone, ws, w0s = _clusters(opt, n_tracks, n_legs, max_events)[:4]
    starts = np.searchsorted(opt.track, np.arange(n_tracks + 1))
    for t in np.flatnonzero(alone):
        k = starts[t] + int(np.argmax(ws[starts[t]:starts[t + 1]]))
        if ws[k] > w0s[t]:
            choice[t] = k
    for ts, ks, options, miss in shared:
        for t, k, c in zip(ts, ks, option_map(options, miss)):
            if c >= 0:
                choice[t] = k[c]
    return choice
