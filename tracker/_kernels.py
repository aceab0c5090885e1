"""numba kernels of the tracker (DESIGN §7): the exact JPDA sum over joint events, the PDA update.

:func:`joint_event_marginals` enumerates every joint event of one cluster depth first (each
track misses or takes one free gated candidate) and sums their probabilities into the
marginals — the definition of :func:`tracker.association.jpda_exact`, without Python
overhead per event. :func:`pda_many` is :func:`tracker.motion._pda` (the numpy reference)
in loops: the Kalman posterior of every measurement (Joseph form), their mixture with the
prior reduced to its first two moments, the log-likelihoods. ``HAVE_NUMBA`` says whether numba imports; without it the caller uses
its pure-Python dynamic programme (same numbers). :func:`option_marginals_kernel` is the
leg-level JPDA's frontier dynamic programme (:mod:`tracker.leg_association`; its states in
flat arrays with open-addressing tables, bit for bit the typed-dict kernel
:func:`option_marginals_dict`). Issue 8's speed work added the per-step glue of the leg
association, each with the numpy code it replaced as ``_..._reference`` (tested bit for bit):
:func:`leg_gate` (the gating and arithmetic of ``leg_options`` but its logarithms: numpy's
``log`` / ``exp`` / ``arctan2`` are SIMD code, not libm's to the last bit, and stay numpy's),
:func:`option_rows` (the options laid out per track, votes, explained legs, likeliest
option), :func:`cluster_prep` and :func:`lone_marginals` (the clusters' bookkeeping).
numba does not fuse multiply-adds (no ``fastmath``), so ``+ − × ÷`` give numpy's bits.
Compiled on first use, cached on disk.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HAVE_NUMBA", "joint_event_marginals", "pda_many", "option_marginals_kernel",
           "track_components", "cluster_marginals", "ray_fractions", "spd_certain", "leg_gate", "leg_weights",
           "option_rows", "cluster_prep", "lone_marginals"]

try:
    from numba import njit, types
    from numba.typed import Dict, List
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency, the fallback is for safety
    HAVE_NUMBA = False


def _joint_event_marginals(w: np.ndarray, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Unnormalised marginals ``beta`` (t, m), ``beta0`` (t,) and the total over all joint
    events ``P(θ) = Π_{(t,j)∈θ} w_tj Π_{t missed} w_t0`` (w_tj = 0: not gated)."""
    T, M = w.shape
    beta = np.zeros((T, M))
    beta0 = np.zeros(T)
    total = 0.0
    choice = np.full(T, -2, dtype=np.int64)  # -2 not started, -1 missed, j candidate
    used = np.zeros(M, dtype=np.bool_)
    prob = np.ones(T + 1)
    t = 0
    while t >= 0:
        if t == T:
            p = prob[T]
            total += p
            for k in range(T):
                c = choice[k]
                if c < 0:
                    beta0[k] += p
                else:
                    beta[k, c] += p
            t -= 1
            continue
        c = choice[t]
        if c >= 0:
            used[c] = False
        c += 1
        while 0 <= c < M and (w[t, c] <= 0.0 or used[c]):
            c += 1
        if c >= M:
            choice[t] = -2
            t -= 1
            continue
        choice[t] = c
        if c < 0:
            prob[t + 1] = prob[t] * w0[t]
        else:
            used[c] = True
            prob[t + 1] = prob[t] * w[t, c]
        t += 1
    return beta, beta0, total


def _pda_many(x: np.ndarray, P: np.ndarray, zs: np.ndarray, Rs: np.ndarray,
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


def _find(slots: np.ndarray, base: int, bits: int, keys: np.ndarray, key: int) -> int:
    """The entry index of ``key`` in the open-addressing table ``slots[base:base + 2**bits]``
    (-1: absent; a free slot holds -1)."""
    size_mask = (1 << bits) - 1
    h = key * -7046029254386353131  # Fibonacci hashing (wraps), the high bits mixed down
    h = (h ^ (h >> 29)) & size_mask
    while True:
        e = slots[base + h]
        if e < 0 or keys[e] == key:
            return e
        h = (h + 1) & size_mask


def _slot(slots: np.ndarray, base: int, bits: int, keys: np.ndarray, key: int) -> int:
    """The slot of ``key`` in the table (its own, or the free one where it would go)."""
    size_mask = (1 << bits) - 1
    h = key * -7046029254386353131
    h = (h ^ (h >> 29)) & size_mask
    while True:
        e = slots[base + h]
        if e < 0 or keys[e] == key:
            return base + h
        h = (h + 1) & size_mask


def _option_marginals(start: np.ndarray, mask: np.ndarray, w: np.ndarray, miss: np.ndarray,
                      ahead: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`tracker.leg_association.option_marginals` (the frontier dynamic programme over
    taken-leg masks) with flat arrays: the options of track t are ``start[t]:start[t+1]``
    with leg bit masks ``mask`` and weights ``w``; ``ahead[t]`` the legs tracks ≥ t want.
    The backward sums ``G_{t+1}`` are needed only at the states of the forward layer
    ``t + 1``, so they are computed layer by layer on those keys.

    The states of every layer are kept in insertion order in flat arrays, found through one
    open-addressing table per layer (:func:`_find`): the same sums in the same order as
    with dicts (:func:`_option_marginals_dict`, the same numbers bit for bit), without a
    typed dict's cost per operation."""
    T = len(miss)
    lstart = np.zeros(T + 2, dtype=np.int64)  # layer t: entries lstart[t]:lstart[t + 1]
    hbase = np.zeros(T + 1, dtype=np.int64)  # layer t's table: slots[hbase[t]:][:2**hbits[t]]
    hbits = np.zeros(T + 1, dtype=np.int64)
    cap = 256
    keys = np.empty(cap, dtype=np.int64)
    vals = np.empty(cap)
    slots = np.full(1024, -1, dtype=np.int64)
    keys[0] = 0
    vals[0] = 1.0
    lstart[1] = 1
    hbits[0] = 1
    slots[_slot(slots, 0, 1, keys, 0)] = 0
    used = 2
    for t in range(T):
        keep = ahead[t + 1]
        a, b = lstart[t], lstart[t + 1]
        bound = (b - a) * (1 + start[t + 1] - start[t])
        pc = 0
        x = keep
        while x:
            x &= x - 1
            pc += 1
        if pc < 40:
            bound = min(bound, 1 << pc)
        bits = 1
        while (1 << bits) < 2 * bound:
            bits += 1
        if used + (1 << bits) > len(slots):
            grown = np.full(max(2 * len(slots), used + (1 << bits)), -1, dtype=np.int64)
            grown[:used] = slots[:used]
            slots = grown
        if b + bound > cap:
            cap = max(2 * cap, b + bound)
            k2 = np.empty(cap, dtype=np.int64)
            v2 = np.empty(cap)
            k2[:b] = keys[:b]
            v2[:b] = vals[:b]
            keys, vals = k2, v2
        base = used
        hbase[t + 1], hbits[t + 1] = base, bits
        used += 1 << bits
        n = b
        for e in range(a, b):
            m, p = keys[e], vals[e]
            k = m & keep
            s_ = _slot(slots, base, bits, keys, k)
            if slots[s_] < 0:  # nxt[k] = nxt.get(k, 0.0) + p * miss[t]
                slots[s_] = n
                keys[n] = k
                vals[n] = 0.0 + p * miss[t]
                n += 1
            else:
                vals[slots[s_]] = vals[slots[s_]] + p * miss[t]
            for o in range(start[t], start[t + 1]):
                if m & mask[o] == 0:
                    k = (m | mask[o]) & keep
                    s_ = _slot(slots, base, bits, keys, k)
                    if slots[s_] < 0:
                        slots[s_] = n
                        keys[n] = k
                        vals[n] = 0.0 + p * w[o]
                        n += 1
                    else:
                        vals[slots[s_]] = vals[slots[s_]] + p * w[o]
        lstart[t + 2] = n
    g = np.empty(lstart[T + 1])  # G_t at the states of layer t
    for e in range(lstart[T], lstart[T + 1]):
        g[e] = 1.0
    for t in range(T - 1, -1, -1):
        keep = ahead[t + 1]
        base, bits = hbase[t + 1], hbits[t + 1]
        for e in range(lstart[t], lstart[t + 1]):
            m = keys[e]
            v = miss[t] * g[_find(slots, base, bits, keys, m & keep)]
            for o in range(start[t], start[t + 1]):
                if m & mask[o] == 0:
                    v += w[o] * g[_find(slots, base, bits, keys, (m | mask[o]) & keep)]
            g[e] = v
    total = g[0]
    beta = np.zeros(len(w))
    beta0 = np.zeros(T)
    for t in range(T):
        keep = ahead[t + 1]
        base, bits = hbase[t + 1], hbits[t + 1]
        for e in range(lstart[t], lstart[t + 1]):
            m, p = keys[e], vals[e]
            beta0[t] += p * miss[t] * g[_find(slots, base, bits, keys, m & keep)]
            for o in range(start[t], start[t + 1]):
                if m & mask[o] == 0:
                    beta[o] += p * w[o] * g[_find(slots, base, bits, keys, (m | mask[o]) & keep)]
    return beta, beta0, total


def _option_marginals_dict(start: np.ndarray, mask: np.ndarray, w: np.ndarray, miss: np.ndarray,
                      ahead: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`_option_marginals` with numba's typed dicts (the kernel it replaced; its oracle,
    bit for bit: the same sums in the same order, the states in insertion order)."""
    T = len(miss)
    layers = List()
    first = Dict.empty(key_type=types.int64, value_type=types.float64)
    first[0] = 1.0
    layers.append(first)
    for t in range(T):
        keep = ahead[t + 1]
        nxt = Dict.empty(key_type=types.int64, value_type=types.float64)
        for m, p in layers[t].items():
            k = m & keep
            nxt[k] = nxt.get(k, 0.0) + p * miss[t]
            for o in range(start[t], start[t + 1]):
                if m & mask[o] == 0:
                    k = (m | mask[o]) & keep
                    nxt[k] = nxt.get(k, 0.0) + p * w[o]
        layers.append(nxt)
    back = List()
    for t in range(T + 1):
        back.append(Dict.empty(key_type=types.int64, value_type=types.float64))
    for m in layers[T].keys():
        back[T][m] = 1.0
    for t in range(T - 1, -1, -1):
        keep = ahead[t + 1]
        g_next = back[t + 1]
        g = back[t]
        for m in layers[t].keys():
            v = miss[t] * g_next[m & keep]
            for o in range(start[t], start[t + 1]):
                if m & mask[o] == 0:
                    v += w[o] * g_next[(m | mask[o]) & keep]
            g[m] = v
    total = back[0][0]
    beta = np.zeros(len(w))
    beta0 = np.zeros(T)
    for t in range(T):
        keep = ahead[t + 1]
        g_next = back[t + 1]
        for m, p in layers[t].items():
            beta0[t] += p * miss[t] * g_next[m & keep]
            for o in range(start[t], start[t + 1]):
                if m & mask[o] == 0:
                    beta[o] += p * w[o] * g_next[(m | mask[o]) & keep]
    return beta, beta0, total


def _track_components(track: np.ndarray, legs: np.ndarray, n_tracks: int,
                      n_legs: int) -> np.ndarray:
    """Cluster label (the smallest track index) of every track, tracks joined when options
    of theirs share a leg (union-find over tracks and legs; ``legs[:, 1] = -1``: one leg)."""
    parent = np.arange(n_tracks + n_legs)
    for k in range(len(track)):
        for c in range(2):
            leg = legs[k, c]
            if leg < 0:
                continue
            a = track[k]
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            b = n_tracks + leg
            while parent[b] != b:
                parent[b] = parent[parent[b]]
                b = parent[b]
            if a != b:
                if a < b:
                    parent[b] = a
                else:
                    parent[a] = b
    label = np.empty(n_tracks, dtype=np.int64)
    for t in range(n_tracks):
        a = t
        while parent[a] != a:
            a = parent[a]
        label[t] = a
    return label


def _cluster_marginals(track: np.ndarray, legs: np.ndarray, ws: np.ndarray, w0s: np.ndarray,
                       label: np.ndarray, key: np.ndarray, n_legs: int, max_width: int,
                       beta: np.ndarray, beta0: np.ndarray) -> np.ndarray:
    """Exact leg-level JPDA marginals of every cluster of two or more tracks, in place.

    Tracks of one cluster (same ``label``) in order of ``key``; options of track t are the
    contiguous rows of ``track`` (sorted); each leg gets a bit in the cluster. A cluster
    whose frontier is wider than ``max_width`` legs (or that has more than 62 legs) is left
    to the caller: the returned array lists those labels."""
    T = len(w0s)
    K = len(track)
    start = np.zeros(T + 1, dtype=np.int64)
    for k in range(K):
        start[track[k] + 1] += 1
    for t in range(T):
        start[t + 1] += start[t]
    size = np.zeros(T, dtype=np.int64)
    for t in range(T):
        size[label[t]] += 1
    bit = np.full(n_legs, -1, dtype=np.int64)
    skipped = np.full(T, -1, dtype=np.int64)
    n_skipped = 0
    for root in range(T):
        if size[root] < 2 or label[root] != root:
            continue
        members = np.empty(size[root], dtype=np.int64)
        q = 0
        for t in range(T):
            if label[t] == root:
                members[q] = t
                q += 1
        members = members[np.argsort(key[members], kind="mergesort")]
        n_bits = 0
        too_many = False
        for t in members:
            for k in range(start[t], start[t + 1]):
                for c in range(2):
                    leg = legs[k, c]
                    if leg >= 0 and bit[leg] < 0:
                        if n_bits >= 62:
                            too_many = True
                        else:
                            bit[leg] = n_bits
                            n_bits += 1
        m_n = len(members)
        cstart = np.zeros(m_n + 1, dtype=np.int64)
        for i in range(m_n):
            cstart[i + 1] = cstart[i] + start[members[i] + 1] - start[members[i]]
        mask = np.zeros(cstart[m_n], dtype=np.int64)
        w = np.empty(cstart[m_n])
        miss = np.empty(m_n)
        for i in range(m_n):
            t = members[i]
            miss[i] = w0s[t]
            for j in range(start[t + 1] - start[t]):
                k = start[t] + j
                m = np.int64(0)
                for c in range(2):
                    leg = legs[k, c]
                    if leg >= 0 and bit[leg] >= 0:
                        m |= np.int64(1) << bit[leg]
                mask[cstart[i] + j] = m
                w[cstart[i] + j] = ws[k]
        ahead = np.zeros(m_n + 1, dtype=np.int64)
        for i in range(m_n - 1, -1, -1):
            m = ahead[i + 1]
            for j in range(cstart[i], cstart[i + 1]):
                m |= mask[j]
            ahead[i] = m
        width = 0
        before = np.int64(0)
        for i in range(m_n):
            x = before & ahead[i]
            cnt = 0
            while x:
                x &= x - 1
                cnt += 1
            width = max(width, cnt)
            for j in range(cstart[i], cstart[i + 1]):
                before |= mask[j]
        for t in members:  # the bits are this cluster's only
            for k in range(start[t], start[t + 1]):
                for c in range(2):
                    if legs[k, c] >= 0:
                        bit[legs[k, c]] = -1
        if too_many or width > max_width:
            skipped[n_skipped] = root
            n_skipped += 1
            continue
        b, b0, total = _option_marginals(cstart, mask, w, miss, ahead)
        for i in range(m_n):
            t = members[i]
            beta0[t] = b0[i] / total
            for j in range(cstart[i + 1] - cstart[i]):
                beta[start[t] + j] = b[cstart[i] + j] / total
    return skipped[:n_skipped]


def _wrap_pi(a: float) -> float:
    """``(a + π) % 2π − π`` (numpy's and Python's floor modulo) without the division where
    ``a + π`` lies in [−2π, 4π): ``fmod`` is exact there, and the floor modulo is then the
    value itself, the value − 2π (exact: Sterbenz) or the value + 2π (rounded, as the modulo
    rounds it)."""
    two_pi = 2.0 * np.pi
    x = a + np.pi
    if 0.0 <= x < two_pi:
        m = x
    elif two_pi <= x < 2.0 * two_pi:
        m = x - two_pi
    elif -two_pi < x < 0.0:
        m = x + two_pi
    else:
        m = x % two_pi
    return m - np.pi


def _ray_fractions(bearing: np.ndarray, ranges: np.ndarray, max_gap: float, phi: np.ndarray,
                   r: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The beam lookup of :func:`tracker.visibility.beam_ranges` and the two fractions of
    :func:`tracker.visibility.miss_likelihood` in one loop: for each point k of range
    ``r[k]`` and each ray bearing ``phi[k, j]`` (not wrapped yet; numpy computes them, its
    ``arctan2`` is not libm's to the last bit), the nearest beam of ``bearing`` (n,) sorted
    in [−π, π), ``ranges`` (n,) NaN = no return; the fraction of the rays whose beam returns
    more than ``margin`` beyond the point (free) and more than ``margin`` short of it
    (hidden). The same operations as the numpy code (``searchsorted`` left, ties to the beam
    above, wrap ``(a + π) mod 2π − π``)."""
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
            ph = _wrap_pi(phi[k, j])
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
            gap_hi = abs(_wrap_pi(bearing[hi] - ph))
            gap_lo = abs(_wrap_pi(bearing[lo] - ph))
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


def _spd_certain(Ps: np.ndarray) -> np.ndarray:
    """For stacked matrices (K, n, n), the test of :func:`tracker.motion._spd` where it is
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


def _leg_gate(xy: np.ndarray, centres: np.ndarray, cov: np.ndarray, spread: np.ndarray,
              rp: float, threshold: float, ok: np.ndarray, stride_scale: float,
              p: np.ndarray, w0: np.ndarray, prune: float):
    """The gating and the arithmetic of :func:`tracker.leg_association.leg_options` but the
    logarithms (numpy's ``log`` is not libm's to the last bit), the same operations in the
    same order: ``R1 = Σ_leg + R_pair``, ``S1 = P + R1``; for each track t (in order) its lone
    legs i with ``d2(l_i − ĉ_t; S1) ≤ threshold`` (in order), then its pairs i < j of gated
    legs with ``ok[i, j]`` (the legs close enough; in order), the midpoint's ``d2`` against
    ``P + R_pair`` and the stride's against ``stride_scale·Σ_leg``.

    Returns per option ``track``, ``legs`` (K, 2) (second -1: lone), ``z`` (K, 2), ``R``
    (K, 2, 2), ``d2`` (K,), ``d2s`` (K,) (the stride's; 0 for a lone leg), ``pair`` (K,)
    bool, and per track (6, T) what takes a logarithm next: the determinants of ``S1``,
    ``P + R_pair`` and ``stride_scale·Σ_leg``, ``2p(1 − p)``, ``2p²`` and ``w₀·prune``; and
    ``R1`` (T, 2, 2)."""
    n, T = xy.shape[0], centres.shape[0]
    R1 = np.empty((T, 2, 2))
    dets = np.empty((6, T))
    inside = np.zeros((T, n), dtype=np.bool_)
    d2_all = np.empty((T, n))
    K = 0
    for t in range(T):
        R1[t, 0, 0] = spread[t, 0, 0] + rp
        R1[t, 0, 1] = spread[t, 0, 1] + 0.0
        R1[t, 1, 0] = spread[t, 1, 0] + 0.0
        R1[t, 1, 1] = spread[t, 1, 1] + rp
        a = cov[t, 0, 0] + R1[t, 0, 0]
        b = cov[t, 0, 1] + R1[t, 0, 1]
        c = cov[t, 1, 0] + R1[t, 1, 0]
        d = cov[t, 1, 1] + R1[t, 1, 1]
        det = a * d - b * c
        dets[0, t] = det
        am, bm = cov[t, 0, 0] + rp, cov[t, 0, 1] + 0.0
        cm, dm = cov[t, 1, 0] + 0.0, cov[t, 1, 1] + rp
        dets[1, t] = am * dm - bm * cm
        a_s, b_s = stride_scale * spread[t, 0, 0], stride_scale * spread[t, 0, 1]
        c_s, d_s = stride_scale * spread[t, 1, 0], stride_scale * spread[t, 1, 1]
        dets[2, t] = a_s * d_s - b_s * c_s
        dets[3, t] = 2.0 * p[t] * (1.0 - p[t])
        dets[4, t] = 2.0 * (p[t] * p[t])
        dets[5, t] = w0[t] * prune
        m = 0
        for i in range(n):
            y0 = xy[i, 0] - centres[t, 0]
            y1 = xy[i, 1] - centres[t, 1]
            v = (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / det
            d2_all[t, i] = v
            if v <= threshold:
                inside[t, i] = True
                m += 1
        K += m
        for i in range(n):
            if inside[t, i]:
                for j in range(i + 1, n):
                    if inside[t, j] and ok[i, j]:
                        K += 1
    track = np.empty(K, dtype=np.intp)
    legs = np.empty((K, 2), dtype=np.intp)
    z = np.empty((K, 2))
    R = np.empty((K, 2, 2))
    d2 = np.empty(K)
    d2s = np.zeros(K)
    pair = np.zeros(K, dtype=np.bool_)
    k = 0
    for t in range(T):
        for i in range(n):
            if inside[t, i]:
                track[k] = t
                legs[k, 0], legs[k, 1] = i, -1
                z[k, 0], z[k, 1] = xy[i, 0], xy[i, 1]
                R[k] = R1[t]
                d2[k] = d2_all[t, i]
                k += 1
        am, bm = cov[t, 0, 0] + rp, cov[t, 0, 1] + 0.0
        cm, dm = cov[t, 1, 0] + 0.0, cov[t, 1, 1] + rp
        a_s, b_s = stride_scale * spread[t, 0, 0], stride_scale * spread[t, 0, 1]
        c_s, d_s = stride_scale * spread[t, 1, 0], stride_scale * spread[t, 1, 1]
        for i in range(n):
            if not inside[t, i]:
                continue
            for j in range(i + 1, n):
                if not (inside[t, j] and ok[i, j]):
                    continue
                track[k] = t
                legs[k, 0], legs[k, 1] = i, j
                mx = 0.5 * (xy[i, 0] + xy[j, 0])
                my = 0.5 * (xy[i, 1] + xy[j, 1])
                z[k, 0], z[k, 1] = mx, my
                R[k, 0, 0], R[k, 0, 1], R[k, 1, 0], R[k, 1, 1] = rp, 0.0, 0.0, rp
                y0 = mx - centres[t, 0]
                y1 = my - centres[t, 1]
                d2[k] = (dm * y0 * y0 - (bm + cm) * y0 * y1 + am * y1 * y1) / dets[1, t]
                y0 = xy[i, 0] - xy[j, 0]
                y1 = xy[i, 1] - xy[j, 1]
                d2s[k] = (d_s * y0 * y0 - (b_s + c_s) * y0 * y1 + a_s * y1 * y1) / dets[2, t]
                pair[k] = True
                k += 1
    return track, legs, z, R, d2, d2s, pair, dets, R1


def _option_rows(track: np.ndarray, legs: np.ndarray, z: np.ndarray, R: np.ndarray,
                 beta: np.ndarray, beta0: np.ndarray, loglik: np.ndarray, mp: np.ndarray,
                 sp: np.ndarray, n_tracks: int, n_legs: int):
    """The leg options of T tracks (``track`` sorted) laid out per track for the PDA update
    (:meth:`tracker.MultiTargetTracker._step_legs`): ``zs`` (T, m, 2), ``Rs`` (T, m, 2, 2)
    (identity on padding), ``b``, ``ll`` (T, m) (0 on padding), ``b0`` (T,) (1 for a track
    without options), the expected votes ``vm``, ``vs`` (T,) (``Σ β·(score_a + score_b)``,
    ``mp`` / ``sp`` with a 0 at the end for the missing second leg, summed in option order as
    ``np.bincount``), the legs' explained mass (n,) (the first legs in option order, then
    the second ones, as ``np.add.at`` twice), each track's likeliest option (the first of
    equals, NaN last, as ``np.lexsort``; -1 without options) and the option counts. The
    same operations as :func:`_option_rows_reference`."""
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


def _option_rows_reference(track: np.ndarray, legs: np.ndarray, z: np.ndarray, R: np.ndarray,
                           beta: np.ndarray, beta0: np.ndarray, loglik: np.ndarray,
                           mp: np.ndarray, sp: np.ndarray, n_tracks: int, n_legs: int):
    """:func:`_option_rows` in numpy (the code it replaced; its oracle)."""
    T, K = n_tracks, track.shape[0]
    starts = np.searchsorted(track, np.arange(T + 1))
    counts = np.diff(starts)
    m = int(counts.max()) if K else 0
    col = np.arange(K) - starts[track]
    zs = np.zeros((T, m, 2))
    Rs = np.broadcast_to(np.eye(2), (T, m, 2, 2)).copy()
    b = np.zeros((T, m))
    ll = np.zeros((T, m))
    zs[track, col] = z
    Rs[track, col] = R
    b[track, col] = beta
    ll[track, col] = loglik
    b0 = np.where(counts > 0, beta0, 1.0)
    a_, b_ = legs[:, 0], legs[:, 1]  # b_ = -1 → the padding 0 at the end
    vm = np.bincount(track, beta * (mp[a_] + mp[b_]), minlength=T)
    vs = np.bincount(track, beta * (sp[a_] + sp[b_]), minlength=T)
    explained = np.zeros(n_legs)
    np.add.at(explained, a_, beta)
    np.add.at(explained, b_[b_ >= 0], beta[b_ >= 0])
    best = np.full(T, -1)
    if K:
        order = np.lexsort((-beta, track))
        has = counts > 0
        best[has] = order[starts[:-1][has]]
    return zs, Rs, b, ll, b0, vm, vs, explained, best, counts


def _cluster_prep(track: np.ndarray, legs: np.ndarray, logw: np.ndarray, z: np.ndarray,
                  n_tracks: int, n_legs: int):
    """The bookkeeping of :func:`tracker.leg_association._clusters` before its logarithms, in
    one pass (:func:`_cluster_prep_reference` is the numpy code): each track's largest option
    log weight (``np.maximum.at`` from −∞, NaN propagates), its option count, its cluster
    label (:func:`_track_components`), whether it is alone with options, whether it shares
    a cluster, and the mean position of its options (``np.bincount`` sums / max(count, 1))."""
    T, K = n_tracks, track.shape[0]
    top = np.full(T, -np.inf)
    counts = np.zeros(T, dtype=np.int64)
    sx = np.zeros(T)
    sy = np.zeros(T)
    for k in range(K):
        t = track[k]
        a, v = top[t], logw[k]
        if not (a >= v or a != a):  # np.maximum(a, v)
            top[t] = v
        counts[t] += 1
        sx[t] += z[k, 0]
        sy[t] += z[k, 1]
    label = _components(track, legs, T, n_legs)
    per_label = np.zeros(T, dtype=np.int64)
    for t in range(T):
        per_label[label[t]] += 1
    alone = np.empty(T, dtype=np.bool_)
    shared = np.empty(T, dtype=np.bool_)
    cx = np.empty(T)
    cy = np.empty(T)
    for t in range(T):
        alone[t] = per_label[label[t]] == 1 and counts[t] > 0
        shared[t] = per_label[label[t]] > 1
        c = float(max(counts[t], 1))
        cx[t] = sx[t] / c
        cy[t] = sy[t] / c
    return top, counts, label, alone, shared, cx, cy


def _cluster_prep_reference(track: np.ndarray, legs: np.ndarray, logw: np.ndarray,
                            z: np.ndarray, n_tracks: int, n_legs: int):
    """:func:`_cluster_prep` in numpy (the code it replaced)."""
    T = n_tracks
    top = np.full(T, -np.inf)
    np.maximum.at(top, track, logw)
    counts = np.bincount(track, minlength=T)
    label = _track_components(track, legs, T, n_legs)
    per_label = np.bincount(label, minlength=T)
    n_opt = np.maximum(counts, 1)
    return (top, counts, label, (per_label[label] == 1) & (counts > 0), per_label[label] > 1,
            np.bincount(track, z[:, 0], minlength=T) / n_opt,
            np.bincount(track, z[:, 1], minlength=T) / n_opt)


def _lone_marginals(track: np.ndarray, ws: np.ndarray, w0s: np.ndarray, alone: np.ndarray,
                    beta: np.ndarray, beta0: np.ndarray) -> None:
    """The closed-form marginals of the tracks alone with their options (written into
    ``beta`` / ``beta0``): ``β = w / (w₀ + Σ w)``, ``β₀ = w₀ / (w₀ + Σ w)`` (the sum in option
    order from 0, as ``np.bincount``); :func:`_lone_marginals_reference` is the numpy code."""
    T = w0s.shape[0]
    acc = np.zeros(T)
    for k in range(track.shape[0]):
        acc[track[k]] += ws[k]
    total = np.empty(T)
    for t in range(T):
        total[t] = w0s[t] + acc[t]
    for k in range(track.shape[0]):
        if alone[track[k]]:
            beta[k] = ws[k] / total[track[k]]
    for t in range(T):
        if alone[t]:
            beta0[t] = w0s[t] / total[t]


def _lone_marginals_reference(track: np.ndarray, ws: np.ndarray, w0s: np.ndarray,
                              alone: np.ndarray, beta: np.ndarray, beta0: np.ndarray) -> None:
    """:func:`_lone_marginals` in numpy (the code it replaced)."""
    total = w0s + np.bincount(track, ws, minlength=len(w0s))
    mine = alone[track]
    beta[mine] = ws[mine] / total[track[mine]]
    beta0[alone] = w0s[alone] / total[alone]


def _leg_weights(track: np.ndarray, pair: np.ndarray, d2: np.ndarray, d2s: np.ndarray,
                 logs: np.ndarray, log_lam: float, log_prior: np.ndarray, has_prior: bool,
                 prune: bool, log2pi: float):
    """The log-likelihoods and log weights of the options of
    :func:`tracker.leg_association.leg_options` from the logarithms ``logs`` (6, T) of what
    :func:`_leg_gate` returned, the same operations in the same order as its numpy
    reference: ``ll = −d2/2 − log det / 2 − log 2π``; a pair's weight
    ``log 2p² + ll + ll_stride − 2 log λ``, a lone leg's ``log 2p(1 − p) + ll − log λ``; plus
    the track's log prior; kept when at least ``log(w₀·prune)`` (``prune``)."""
    K = track.shape[0]
    ll = np.empty(K)
    logw = np.empty(K)
    keep = np.ones(K, dtype=np.bool_)
    n_keep = 0
    for k in range(K):
        t = track[k]
        if pair[k]:
            v = -0.5 * d2[k] - 0.5 * logs[1, t] - log2pi
            s_ = -0.5 * d2s[k] - 0.5 * logs[2, t] - log2pi
            lw = logs[4, t] + v + s_ - 2.0 * log_lam
        else:
            v = -0.5 * d2[k] - 0.5 * logs[0, t] - log2pi
            lw = logs[3, t] + v - log_lam
        if has_prior:
            lw = lw + log_prior[t]
        ll[k] = v
        logw[k] = lw
        if prune:
            keep[k] = lw >= logs[5, t]
        if keep[k]:
            n_keep += 1
    return ll, logw, keep, n_keep


if HAVE_NUMBA:
    _wrap_pi = njit(cache=True, inline="always")(_wrap_pi)
    ray_fractions = njit(cache=True, nogil=True)(_ray_fractions)
    spd_certain = njit(cache=True, nogil=True)(_spd_certain)
    leg_gate = njit(cache=True, nogil=True, error_model="numpy")(_leg_gate)  # x / 0 as numpy
    leg_weights = njit(cache=True, nogil=True)(_leg_weights)
    option_rows = njit(cache=True, nogil=True)(_option_rows)
    cluster_prep = njit(cache=True, nogil=True)(_cluster_prep)
    lone_marginals = njit(cache=True, nogil=True, error_model="numpy")(_lone_marginals)
    joint_event_marginals = njit(cache=True)(_joint_event_marginals)
    pda_many = njit(cache=True)(_pda_many)
    _find = njit(cache=True, inline="always")(_find)
    _slot = njit(cache=True, inline="always")(_slot)
    option_marginals_kernel = njit(cache=True)(_option_marginals)
    option_marginals_dict = njit(cache=True)(_option_marginals_dict)
    _option_marginals = option_marginals_kernel  # what the cluster kernel calls
    _components = njit(cache=True)(_track_components)
    cluster_marginals = njit(cache=True)(_cluster_marginals)
else:  # pragma: no cover
    joint_event_marginals = _joint_event_marginals
    pda_many = None
    option_marginals_kernel = None
    option_marginals_dict = None
    _components = _track_components
    cluster_marginals = None
    ray_fractions = _ray_fractions
    spd_certain = _spd_certain
    leg_gate = _leg_gate
    leg_weights = _leg_weights
    option_rows = _option_rows_reference
    cluster_prep = _cluster_prep_reference
    lone_marginals = _lone_marginals_reference


def track_components(track: np.ndarray, legs: np.ndarray, n_tracks: int, n_legs: int) -> np.ndarray:
    """:func:`_track_components` (compiled when numba is there)."""
    return _components(np.ascontiguousarray(track, dtype=np.int64),
                       np.ascontiguousarray(legs, dtype=np.int64).reshape(-1, 2),
                       int(n_tracks), int(n_legs))
