"""Compiled kernels of the JPDA (DESIGN §7): the sums over joint events, exact inside a cluster.

:func:`joint_event_marginals` enumerates every joint event of one cluster of tracks and
person candidates depth first (each track misses or takes one free gated candidate) and sums
their probabilities into the marginals — the definition of
:func:`tracker.association.jpda_exact`. :func:`option_marginals_kernel` is the leg-level
JPDA's frontier dynamic programme (:func:`tracker.leg_association.option_marginals`, its
states in flat arrays with open-addressing tables); :func:`cluster_marginals` runs it on every
cluster of tracks that share a gated leg, :func:`cluster_prep` does the clusters'
bookkeeping (largest weight, labels, alone or shared) and :func:`lone_marginals` the closed
form of a track alone with its options. Compiled on first use, cached on disk; tested
against brute-force enumeration and the Python programme (``tests/tracker``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["joint_event_marginals", "option_marginals_kernel", "track_components",
           "cluster_marginals", "cluster_prep", "lone_marginals"]


@njit(cache=True)
def joint_event_marginals(w: np.ndarray, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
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


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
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


@njit(cache=True)
def option_marginals_kernel(start: np.ndarray, mask: np.ndarray, w: np.ndarray, miss: np.ndarray,
                      ahead: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`tracker.leg_association.option_marginals` (the frontier dynamic programme over
    taken-leg masks) with flat arrays: the options of track t are ``start[t]:start[t+1]``
    with leg bit masks ``mask`` and weights ``w``; ``ahead[t]`` the legs tracks ≥ t want.
    The backward sums ``G_{t+1}`` are needed only at the states of the forward layer
    ``t + 1``, so they are computed layer by layer on those keys.

    The states of every layer are kept in insertion order in flat arrays, found through one
    open-addressing table per layer (:func:`_find`), without a typed dict's cost per
    operation."""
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


@njit(cache=True)
def track_components(track: np.ndarray, legs: np.ndarray, n_tracks: int,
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


@njit(cache=True)
def cluster_marginals(track: np.ndarray, legs: np.ndarray, ws: np.ndarray, w0s: np.ndarray,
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
        b, b0, total = option_marginals_kernel(cstart, mask, w, miss, ahead)
        for i in range(m_n):
            t = members[i]
            beta0[t] = b0[i] / total
            for j in range(cstart[i + 1] - cstart[i]):
                beta[start[t] + j] = b[cstart[i] + j] / total
    return skipped[:n_skipped]


@njit(cache=True, nogil=True)
def cluster_prep(track: np.ndarray, legs: np.ndarray, logw: np.ndarray, z: np.ndarray,
                  n_tracks: int, n_legs: int):
    """The bookkeeping of :func:`tracker.leg_association._clusters` before its logarithms, in
    one pass: each track's largest option log weight (from −∞; NaN propagates), its option
    count, its cluster label (:func:`track_components`), whether it is alone with options,
    whether it shares a cluster, and the mean position of its options."""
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
    label = track_components(track, legs, T, n_legs)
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


@njit(cache=True, nogil=True, error_model="numpy")
def lone_marginals(track: np.ndarray, ws: np.ndarray, w0s: np.ndarray, alone: np.ndarray,
                    beta: np.ndarray, beta0: np.ndarray) -> None:
    """The closed-form marginals of the tracks alone with their options (written into
    ``beta`` / ``beta0``): ``β = w / (w₀ + Σ w)``, ``β₀ = w₀ / (w₀ + Σ w)``."""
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
