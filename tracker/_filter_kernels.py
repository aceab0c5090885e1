"""Compiled kernels of the filters (DESIGN §7): the PDA update, the covariance test, the scan's rays.

:func:`pda_many` is the probabilistic data association update of many Gaussians in loops:
the Kalman posterior of every measurement (Joseph form), their mixture with the prior reduced
to its first two moments, the log-likelihoods (the equations of
:func:`tracker.motion_batch.update_pda_many`). :func:`spd_certain` decides, for a stack of covariances,
where the answer of a Cholesky test is certain (the covariance repair asks LAPACK only about
the rest). :func:`ray_fractions` looks up the beams nearest to the rays through many points
and counts those that pass beyond / stop short of them (:func:`tracker.visibility.
miss_likelihood`). Compiled on first use, cached on disk; tested against numpy and filterpy
with tolerances (``tests/tracker``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["pda_many", "spd_certain", "ray_fractions"]


@njit(cache=True)
def pda_many(x: np.ndarray, P: np.ndarray, zs: np.ndarray, Rs: np.ndarray,
              w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PDA update of N Gaussians x (N, 4), P (N, 4, 4) with measurements zs (N, m, 2),
    Rs (N, m, 2, 2) and normalised weights w (N, m + 1) (missed first); H = [I 0]."""
    N, m = zs.shape[0], zs.shape[1]
    x_post = np.empty((N, 4))
    P_post = np.empty((N, 4, 4))
    loglik = np.empty((N, m))
    log2pi = np.log(2.0 * np.pi)
    Xs = np.empty((m + 1, 4))
    Pk = np.empty((4, 4))
    IKH = np.empty((4, 4))
    for n in range(N):
        Ps = np.empty((m + 1, 4, 4))
        for i in range(4):
            Xs[0, i] = x[n, i]
            for j in range(4):
                Ps[0, i, j] = P[n, i, j]
        for k in range(m):
            a = P[n, 0, 0] + Rs[n, k, 0, 0]
            b = P[n, 0, 1] + Rs[n, k, 0, 1]
            c = P[n, 1, 0] + Rs[n, k, 1, 0]
            d = P[n, 1, 1] + Rs[n, k, 1, 1]
            det = a * d - b * c
            i00, i01, i10, i11 = d / det, -b / det, -c / det, a / det
            y0 = zs[n, k, 0] - x[n, 0]
            y1 = zs[n, k, 1] - x[n, 1]
            K = np.empty((4, 2))
            for i in range(4):
                K[i, 0] = P[n, i, 0] * i00 + P[n, i, 1] * i10
                K[i, 1] = P[n, i, 0] * i01 + P[n, i, 1] * i11
                Xs[k + 1, i] = x[n, i] + K[i, 0] * y0 + K[i, 1] * y1
            for i in range(4):
                for j in range(4):
                    IKH[i, j] = (1.0 if i == j else 0.0) - (K[i, j] if j < 2 else 0.0)
            for i in range(4):  # (I − KH) P
                for j in range(4):
                    acc = 0.0
                    for l in range(4):
                        acc += IKH[i, l] * P[n, l, j]
                    Pk[i, j] = acc
            for i in range(4):  # … (I − KH)ᵀ + K R Kᵀ
                for j in range(4):
                    acc = 0.0
                    for l in range(4):
                        acc += Pk[i, l] * IKH[j, l]
                    kr0 = K[i, 0] * Rs[n, k, 0, 0] + K[i, 1] * Rs[n, k, 1, 0]
                    kr1 = K[i, 0] * Rs[n, k, 0, 1] + K[i, 1] * Rs[n, k, 1, 1]
                    Ps[k + 1, i, j] = acc + kr0 * K[j, 0] + kr1 * K[j, 1]
            d2 = (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / det
            loglik[n, k] = -0.5 * d2 - 0.5 * np.log(det) - log2pi
        for i in range(4):
            acc = 0.0
            for k in range(m + 1):
                acc += w[n, k] * Xs[k, i]
            x_post[n, i] = acc
        for i in range(4):
            for j in range(4):
                acc = 0.0
                for k in range(m + 1):
                    acc += w[n, k] * (Ps[k, i, j] + (Xs[k, i] - x_post[n, i]) * (Xs[k, j] - x_post[n, j]))
                P_post[n, i, j] = acc
        for i in range(4):
            for j in range(i + 1, 4):
                s = 0.5 * (P_post[n, i, j] + P_post[n, j, i])
                P_post[n, i, j] = s
                P_post[n, j, i] = s
    return x_post, P_post, loglik


@njit(cache=True, inline="always")
def _wrap(a: float) -> float:
    """An angle into [−π, π)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True, nogil=True)
def ray_fractions(bearing: np.ndarray, ranges: np.ndarray, max_gap: float, phi: np.ndarray,
                   r: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The beam lookup and the two fractions of :func:`tracker.visibility.miss_likelihood`
    in one loop: for each point k of range
    ``r[k]`` and each ray bearing ``phi[k, j]`` (not wrapped yet), the nearest beam of
    ``bearing`` (n,) sorted in [−π, π) (ties to the beam above; a gap over ``max_gap``: no
    beam), ``ranges`` (n,) NaN = no return; the fraction of the rays whose beam returns more
    than ``margin`` beyond the point (free) and more than ``margin`` short of it (hidden)."""
    K, O, n = phi.shape[0], phi.shape[1], bearing.shape[0]
    free = np.zeros(K)
    hidden = np.zeros(K)
    if n == 0:
        return free, hidden  # every ray NaN: neither free nor hidden
    pos = 0
    prev = 0.0
    for k in range(K):
        rk = r[k]
        nf = 0
        nh = 0
        for j in range(O):
            ph = _wrap(phi[k, j])
            # searchsorted(bearing, ph, side="left"): the rays of a point go up in bearing
            # (until the wrap): from the previous ray's index a walk up finds the same index
            if j > 0 and ph >= prev:
                lo_i = pos
                while lo_i < n and bearing[lo_i] < ph:
                    lo_i += 1
            else:
                lo_i, hi_i = 0, n
                while lo_i < hi_i:
                    mid = (lo_i + hi_i) >> 1
                    if bearing[mid] < ph:
                        lo_i = mid + 1
                    else:
                        hi_i = mid
            pos = lo_i
            prev = ph
            hi = lo_i if lo_i < n else 0
            lo = hi - 1 if hi > 0 else n - 1
            gap_hi = abs(_wrap(bearing[hi] - ph))
            gap_lo = abs(_wrap(bearing[lo] - ph))
            if gap_hi <= gap_lo:
                idx, gap = hi, gap_hi
            else:
                idx, gap = lo, gap_lo
            if gap <= max_gap:
                rho = ranges[idx]
                if rho > rk + margin:
                    nf += 1
                if rho < rk - margin:
                    nh += 1
        free[k] = nf / O
        hidden[k] = nh / O
    return free, hidden


@njit(cache=True, nogil=True)
def spd_certain(Ps: np.ndarray) -> np.ndarray:
    """For stacked matrices (K, n, n), the test of :func:`tracker.motion.repair_covariance` where it is
    certain: 0 = fails (not finite, or not symmetric to 1e-9 of the largest |entry| — the
    same comparisons as numpy's), 1 = passes (symmetric and every pivot of an unpivoted
    Cholesky of the lower triangle is above 1e-8 of the largest |entry|, a margin far above
    rounding: LAPACK's factorisation cannot fail), 2 = not certain (a pivot near 0: ask
    LAPACK)."""
    K, n = Ps.shape[0], Ps.shape[1]
    out = np.zeros(K, dtype=np.int8)
    L = np.empty((n, n))
    for k in range(K):
        scale = 0.0
        finite = True
        for i in range(n):
            for j in range(n):
                v = Ps[k, i, j]
                if not np.isfinite(v):
                    finite = False
                a = abs(v)
                if a > scale:
                    scale = a
        if not finite:
            continue
        scale = max(scale, 1e-300)
        asym = 0.0
        for i in range(n):
            for j in range(n):
                a = abs(Ps[k, i, j] - Ps[k, j, i])
                if a > asym:
                    asym = a
        if not asym <= 1e-9 * scale:
            continue
        floor = 1e-8 * scale
        sure = True
        for j in range(n):
            d = Ps[k, j, j]
            for m in range(j):
                d -= L[j, m] * L[j, m]
            if not d > floor:
                sure = False
                break
            L[j, j] = np.sqrt(d)
            for i in range(j + 1, n):
                s = Ps[k, i, j]
                for m in range(j):
                    s -= L[i, m] * L[j, m]
                L[i, j] = s / L[j, j]
        out[k] = 1 if sure else 2
    return out
