"""Compiled kernels of the leg-level association (DESIGN §7, :mod:`tracker.leg_association`).

:func:`leg_options_kernel` makes every gated option of every track (a lone leg, or a pair of
legs close enough to be one person) with its log-likelihood and log weight, and drops those
weighing less than the pruning fraction of the miss; :func:`option_rows` lays the options out
per track for the PDA update, with the expected class votes, each leg's explained mass and
each track's likeliest option. Compiled on first use, cached on disk; tested against the
numpy equations with tolerances (``tests/tracker``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["leg_options_kernel", "option_rows"]


@njit(cache=True, nogil=True, error_model="numpy")
def leg_options_kernel(xy: np.ndarray, centres: np.ndarray, cov: np.ndarray, spread: np.ndarray,
                       rp: float, threshold: float, max_separation: float, stride_scale: float,
                       p: np.ndarray, log_keep: np.ndarray, log_lam: float, log_prior: np.ndarray):
    """The options of :func:`tracker.leg_association.leg_options` (its module docstring has
    the equations). ``xy`` (n, 2) legs; per track ``centres`` (T, 2), ``cov`` (T, 2, 2),
    ``spread`` (T, 2, 2) = ``Σ_leg``, ``p`` (T,) leg detection probabilities, ``log_keep``
    (T,) the log weight below which an option is dropped (−∞: none), ``log_prior`` (T,);
    ``rp`` = ``R_pair``'s variance; ``log_lam`` = log λ.

    For each track (in order) its lone legs i with ``d²(l_i − ĉ; P + Σ_leg + R_pair) ≤
    threshold`` (in order), then its pairs i < j of such legs at most ``max_separation``
    apart: the midpoint against ``P + R_pair`` and the stride ``l_i − l_j`` against
    ``stride_scale·Σ_leg``. Returns per option ``track`` (K,), ``legs`` (K, 2) (second -1:
    lone), ``z`` (K, 2), ``R`` (K, 2, 2), ``loglik`` (K,) and ``logw`` (K,)."""
    n, T = xy.shape[0], centres.shape[0]
    log2pi = np.log(2.0 * np.pi)
    inside = np.zeros((T, n), dtype=np.bool_)
    d2_all = np.empty((T, n))
    K = 0
    for t in range(T):  # the gate of a lone leg: how many options at most
        a = cov[t, 0, 0] + spread[t, 0, 0] + rp
        b = cov[t, 0, 1] + spread[t, 0, 1]
        c = cov[t, 1, 0] + spread[t, 1, 0]
        d = cov[t, 1, 1] + spread[t, 1, 1] + rp
        det = a * d - b * c
        m = 0
        for i in range(n):
            y0 = xy[i, 0] - centres[t, 0]
            y1 = xy[i, 1] - centres[t, 1]
            v = (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / det
            d2_all[t, i] = v
            if v <= threshold:
                inside[t, i] = True
                m += 1
        K += m + m * (m - 1) // 2
    track = np.empty(K, dtype=np.intp)
    legs = np.empty((K, 2), dtype=np.intp)
    z = np.empty((K, 2))
    R = np.zeros((K, 2, 2))
    loglik = np.empty(K)
    logw = np.empty(K)
    k = 0
    for t in range(T):
        a = cov[t, 0, 0] + spread[t, 0, 0] + rp
        b = cov[t, 0, 1] + spread[t, 0, 1]
        c = cov[t, 1, 0] + spread[t, 1, 0]
        d = cov[t, 1, 1] + spread[t, 1, 1] + rp
        log_det1 = np.log(a * d - b * c)
        am, bm, cm, dm = cov[t, 0, 0] + rp, cov[t, 0, 1], cov[t, 1, 0], cov[t, 1, 1] + rp
        det_m = am * dm - bm * cm
        a_s, b_s = stride_scale * spread[t, 0, 0], stride_scale * spread[t, 0, 1]
        c_s, d_s = stride_scale * spread[t, 1, 0], stride_scale * spread[t, 1, 1]
        det_s = a_s * d_s - b_s * c_s
        log_lone = np.log(2.0 * p[t] * (1.0 - p[t])) - log_lam + log_prior[t]
        log_pair = np.log(2.0 * p[t] * p[t]) - 2.0 * log_lam + log_prior[t]
        for i in range(n):  # lone legs
            if not inside[t, i]:
                continue
            ll = -0.5 * d2_all[t, i] - 0.5 * log_det1 - log2pi
            lw = log_lone + ll
            if lw >= log_keep[t]:
                track[k] = t
                legs[k, 0], legs[k, 1] = i, -1
                z[k, 0], z[k, 1] = xy[i, 0], xy[i, 1]
                R[k, 0, 0], R[k, 0, 1] = spread[t, 0, 0] + rp, spread[t, 0, 1]
                R[k, 1, 0], R[k, 1, 1] = spread[t, 1, 0], spread[t, 1, 1] + rp
                loglik[k], logw[k] = ll, lw
                k += 1
        for i in range(n):  # pairs
            if not inside[t, i]:
                continue
            for j in range(i + 1, n):
                if not inside[t, j] or np.hypot(xy[i, 0] - xy[j, 0], xy[i, 1] - xy[j, 1]) > max_separation:
                    continue
                mx = 0.5 * (xy[i, 0] + xy[j, 0])
                my = 0.5 * (xy[i, 1] + xy[j, 1])
                y0, y1 = mx - centres[t, 0], my - centres[t, 1]
                ll = -0.5 * (dm * y0 * y0 - (bm + cm) * y0 * y1 + am * y1 * y1) / det_m \
                    - 0.5 * np.log(det_m) - log2pi
                y0, y1 = xy[i, 0] - xy[j, 0], xy[i, 1] - xy[j, 1]
                ll_s = -0.5 * (d_s * y0 * y0 - (b_s + c_s) * y0 * y1 + a_s * y1 * y1) / det_s \
                    - 0.5 * np.log(det_s) - log2pi
                lw = log_pair + ll + ll_s
                if lw >= log_keep[t]:
                    track[k] = t
                    legs[k, 0], legs[k, 1] = i, j
                    z[k, 0], z[k, 1] = mx, my
                    R[k, 0, 0], R[k, 1, 1] = rp, rp
                    loglik[k], logw[k] = ll, lw
                    k += 1
    return track[:k], legs[:k], z[:k], R[:k], loglik[:k], logw[:k]

@njit(cache=True, nogil=True)
def option_rows(track: np.ndarray, legs: np.ndarray, z: np.ndarray, R: np.ndarray,
                 beta: np.ndarray, beta0: np.ndarray, loglik: np.ndarray, mp: np.ndarray,
                 sp: np.ndarray, n_tracks: int, n_legs: int):
    """The leg options of T tracks (``track`` sorted) laid out per track for the PDA update
    (:class:`tracker.associators.LegAssociator`): ``zs`` (T, m, 2), ``Rs`` (T, m, 2, 2)
    (identity on padding), ``b``, ``ll`` (T, m) (0 on padding), ``b0`` (T,) (1 for a track
    without options), the expected votes ``vm``, ``vs`` (T,) (``Σ β·(score_a + score_b)``,
    ``mp`` / ``sp`` with a 0 at the end for the missing second leg), the legs' explained mass
    (n,), each track's likeliest option (the first of equals, NaN last; -1 without options)
    and the option counts."""
    K, T = track.shape[0], n_tracks
    counts = np.zeros(T, dtype=np.int64)
    for k in range(K):
        counts[track[k]] += 1
    m = 0
    for t in range(T):
        m = max(m, counts[t])
    zs = np.zeros((T, m, 2))
    Rs = np.zeros((T, m, 2, 2))
    b = np.zeros((T, m))
    ll = np.zeros((T, m))
    b0 = np.empty(T)
    vm = np.zeros(T)
    vs = np.zeros(T)
    best = np.full(T, -1, dtype=np.int64)
    explained = np.zeros(n_legs)
    k = 0
    for t in range(T):
        b0[t] = beta0[t] if counts[t] > 0 else 1.0
        bk = -1
        for j in range(m):
            if j >= counts[t]:
                Rs[t, j, 0, 0] = 1.0
                Rs[t, j, 1, 1] = 1.0
                continue
            zs[t, j, 0], zs[t, j, 1] = z[k, 0], z[k, 1]
            Rs[t, j, 0, 0], Rs[t, j, 0, 1] = R[k, 0, 0], R[k, 0, 1]
            Rs[t, j, 1, 0], Rs[t, j, 1, 1] = R[k, 1, 0], R[k, 1, 1]
            v = beta[k]
            b[t, j] = v
            ll[t, j] = loglik[k]
            la, lb = legs[k, 0], legs[k, 1]
            vm[t] += v * (mp[la] + mp[lb if lb >= 0 else mp.shape[0] - 1])
            vs[t] += v * (sp[la] + sp[lb if lb >= 0 else sp.shape[0] - 1])
            if v == v and (bk < 0 or v > beta[bk]):
                bk = k
            k += 1
        if counts[t] > 0:
            best[t] = bk if bk >= 0 else k - counts[t]
    for k in range(K):
        explained[legs[k, 0]] += beta[k]
    for k in range(K):
        if legs[k, 1] >= 0:
            explained[legs[k, 1]] += beta[k]
    return zs, Rs, b, ll, b0, vm, vs, explained, best, counts
