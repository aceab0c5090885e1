"""The compiled kernels of the leg-level association against the equations, with tolerances:
the options of :func:`tracker.leg_association.leg_options` against the oracle written from
its module docstring, the per-track layout (:func:`option_rows`), the clusters' bookkeeping
and closed forms, and the flat-table dynamic programme against the Python one."""

from __future__ import annotations

import numpy as np
import pytest

from tracker._jpda_kernels import cluster_prep, lone_marginals, option_marginals_kernel
from tracker._leg_kernels import option_rows
from tracker.gating import gate_threshold
from tracker.leg_association import leg_options, option_marginals
from tracker.legs import leg_covariances

from . import oracles


def _case(rng: np.random.Generator, T: int, n: int, spread_out: float):
    centres = rng.uniform(0, spread_out, (T, 2))
    A = rng.normal(0, 0.15, (T, 2, 2))
    P = A @ A.transpose(0, 2, 1) + np.eye(2) * rng.uniform(1e-4, 0.02, (T, 1, 1))
    spread = leg_covariances(rng.normal(0, 1, (T, 2)), 0.3, 0.15)
    xy = (centres[rng.integers(0, T, n)] + rng.normal(0, 0.25, (n, 2))) if T \
        else rng.uniform(0, spread_out, (n, 2))
    return xy, centres, P, spread


@pytest.mark.parametrize("seed", range(40))
def test_options_are_the_equations_options(seed):
    rng = np.random.default_rng(seed)
    T, n = int(rng.integers(0, 9)), int(rng.integers(0, 16))
    xy, centres, P, spread = _case(rng, T, n, float(rng.uniform(0.5, 6.0)))
    p_leg = float(rng.uniform(0.5, 0.95)) if seed % 2 else rng.uniform(0.5, 0.95, T)
    kw = dict(pair_sigma=float(rng.uniform(0.05, 0.2)), p_leg=p_leg,
              clutter_density=float(rng.uniform(0.01, 1.0)),
              threshold=gate_threshold(float(rng.choice([0.99, 0.999]))),
              max_separation=float(rng.uniform(0.3, 1.2)),
              prune=float(rng.choice([0.0, 0.01, 1.0, 30.0])),
              log_prior=rng.choice([0.0, -2.0], T) if seed % 3 else None,
              stride_scale=float(rng.choice([1.0, 4.0])))
    got = leg_options(xy, centres, P, spread, **kw)
    want = oracles.leg_options(xy, centres, P, spread, **kw)
    assert got.size == len(want)
    assert [(int(t), tuple(int(i) for i in legs)) for t, legs in zip(got.track, got.legs)] \
        == [(t, legs) for t, legs, *_ in want]  # by track: lone legs, then pairs, in order
    for k, (_, _, z, R, ll, lw) in enumerate(want):
        np.testing.assert_allclose(got.z[k], z, rtol=1e-12)
        np.testing.assert_allclose(got.R[k], R, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose([got.loglik[k], got.logw[k]], [ll, lw], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got.w0, (1 - np.broadcast_to(p_leg, (T,))) ** 2)
    if seed == 1:
        assert got.size > 0  # the cases do gate legs


def test_options_of_a_crowd_with_views_as_inputs():
    rng = np.random.default_rng(99)
    T, n = 12, 30
    xy, centres, P, spread = _case(rng, T, n, 3.0)
    X = np.concatenate([centres, rng.normal(0, 1, (T, 2))], axis=1)  # (T, 4): views of it
    args = (xy, X[:, :2], P, spread, 0.1, 0.8, 0.05, gate_threshold(0.999), 0.9)
    got = leg_options(*args, prune=1.0, log_prior=np.zeros(T))
    want = oracles.leg_options(*args, prune=1.0, log_prior=np.zeros(T))
    np.testing.assert_allclose(got.logw, [w[5] for w in want], rtol=1e-9)
    assert (got.legs[:, 1] >= 0).any() and (got.legs[:, 1] < 0).any()  # pairs and lone legs
    assert np.all(np.diff(got.track) >= 0)  # grouped by track


def _option_rows(track, legs, z, R, beta, beta0, loglik, mp, sp, T, n):
    """The per-track layout, votes, explained mass and likeliest option, track by track."""
    counts = np.bincount(track, minlength=T)
    m = int(counts.max()) if len(track) else 0
    zs, Rs = np.zeros((T, m, 2)), np.broadcast_to(np.eye(2), (T, m, 2, 2)).copy()
    b, ll, b0 = np.zeros((T, m)), np.zeros((T, m)), np.where(counts > 0, beta0, 1.0)
    vm, vs, explained, best = np.zeros(T), np.zeros(T), np.zeros(n), np.full(T, -1)
    for t in range(T):
        ks = np.flatnonzero(track == t)
        for j, k in enumerate(ks):
            zs[t, j], Rs[t, j], b[t, j], ll[t, j] = z[k], R[k], beta[k], loglik[k]
            vm[t] += beta[k] * (mp[legs[k, 0]] + mp[legs[k, 1]])
            vs[t] += beta[k] * (sp[legs[k, 0]] + sp[legs[k, 1]])
        if len(ks):
            finite = [k for k in ks if not np.isnan(beta[k])]
            best[t] = max(finite, key=lambda k: (beta[k], -k)) if finite else ks[0]
    for k in range(len(track)):
        for leg in legs[k]:
            if leg >= 0:
                explained[leg] += beta[k]
    return zs, Rs, b, ll, b0, vm, vs, explained, best, counts


@pytest.mark.parametrize("seed", range(25))
def test_option_rows_lay_the_options_out_per_track(seed):
    rng = np.random.default_rng(seed)
    T, n = int(rng.integers(1, 9)), int(rng.integers(0, 16))
    xy, centres, P, spread = _case(rng, T, n, float(rng.uniform(0.5, 4.0)))
    opt = leg_options(xy, centres, P, spread, 0.1, 0.8, 0.05, gate_threshold(0.999), 0.9)
    K = opt.size
    beta = rng.choice([0.0, 0.25, 0.5, 1e-12], K) if seed % 4 == 0 else rng.uniform(0, 1, K)
    if seed % 5 == 1 and K:
        beta[rng.integers(0, K, 2)] = np.nan
    beta0 = rng.uniform(0, 1, T)
    mp = np.append(rng.choice([0.0, 0.7, 1.0], n), 0.0)
    sp = np.append(rng.choice([0.0, 0.3, 1.0], n), 0.0)
    args = (opt.track.astype(np.int64), opt.legs.astype(np.int64), opt.z, opt.R, beta, beta0,
            opt.loglik, mp, sp, T, n)
    for u, v in zip(option_rows(*args), _option_rows(*args)):
        np.testing.assert_allclose(np.asarray(u, dtype=float), np.asarray(v, dtype=float),
                                   rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("seed", range(25))
def test_cluster_bookkeeping_and_lone_marginals(seed):
    rng = np.random.default_rng(100 + seed)
    T, n = int(rng.integers(1, 10)), int(rng.integers(1, 16))
    xy, centres, P, spread = _case(rng, T, n, float(rng.uniform(0.5, 5.0)))
    opt = leg_options(xy, centres, P, spread, 0.1, 0.8, 0.05, gate_threshold(0.999), 0.9)
    track, legs = opt.track.astype(np.int64), opt.legs.astype(np.int64)
    top, counts, label, alone, shared, cx, cy = cluster_prep(track, legs, opt.logw, opt.z, T, n)
    # clusters by brute force: tracks joined when options of theirs share a leg
    groups = [{t} for t in range(T)]
    for leg in range(n):
        wanting = {int(t) for t, ls in zip(track, legs) if leg in ls}
        merged = set().union(*(g for g in groups if g & wanting)) if wanting else set()
        groups = [g for g in groups if not g & wanting] + ([merged] if merged else [])
    for t in range(T):
        mine = track == t
        group = next(g for g in groups if t in g)
        assert counts[t] == mine.sum() and label[t] == min(group)
        assert top[t] == (opt.logw[mine].max() if mine.any() else -np.inf)
        assert alone[t] == (len(group) == 1 and mine.any()) and shared[t] == (len(group) > 1)
        if mine.any():
            np.testing.assert_allclose([cx[t], cy[t]], opt.z[mine].mean(axis=0), rtol=1e-12)
    ws, w0s = rng.uniform(0, 2, opt.size), rng.uniform(0, 1, T)
    beta, beta0 = np.zeros(opt.size), np.ones(T)
    lone_marginals(track, ws, w0s, alone, beta, beta0)
    for t in np.flatnonzero(alone):
        mine = track == t
        total = w0s[t] + ws[mine].sum()
        np.testing.assert_allclose(beta[mine], ws[mine] / total, rtol=1e-12)
        np.testing.assert_allclose(beta0[t], w0s[t] / total, rtol=1e-12)
    assert np.all(beta[~alone[track]] == 0) and np.all(beta0[~alone] == 1)


@pytest.mark.parametrize("seed", list(range(12)) + [1000, 1001])
def test_table_programme_equals_the_python_programme(seed):
    """The frontier dynamic programme with flat states and open-addressing tables against
    :func:`tracker.leg_association.option_marginals` (crowded clusters too: tables grow)."""
    rng = np.random.default_rng(500 + seed)
    crowd = seed >= 1000  # 12 tracks on 12 legs, 4 each: thousands of states
    T = 12 if crowd else int(rng.integers(2, 10))
    n = 12 if crowd else int(rng.integers(2, 16))
    options = []
    for _t in range(T):
        legs = rng.choice(n, size=4 if crowd else int(rng.integers(0, min(n, 4) + 1)), replace=False)
        ops = [1 << int(i) for i in legs]
        ops += [(1 << int(i)) | (1 << int(j)) for a, i in enumerate(legs) for j in legs[a + 1:]]
        options.append([(m, float(w)) for m, w in zip(ops, rng.uniform(0.01, 5, len(ops)))])
    miss = [float(v) for v in rng.uniform(0.05, 1, T)]
    start = np.concatenate(([0], np.cumsum([len(o) for o in options]))).astype(np.int64)
    mask = np.array([m for o in options for m, _ in o], dtype=np.int64)
    w = np.array([x for o in options for _, x in o], dtype=np.float64)
    ahead = np.zeros(T + 1, dtype=np.int64)
    for t in range(T - 1, -1, -1):
        ahead[t] = ahead[t + 1] | np.bitwise_or.reduce(mask[start[t]:start[t + 1]], initial=0)
    b, b0, tot = option_marginals_kernel(start, mask, w, np.array(miss), ahead)
    rb, rb0, rtot = option_marginals(options, miss)
    assert tot == pytest.approx(rtot, rel=1e-12) and tot > 0
    np.testing.assert_allclose(b0, rb0, rtol=1e-12)
    np.testing.assert_allclose(b, np.concatenate([np.asarray(r, float) for r in rb] or [[]]),
                               rtol=1e-12, atol=1e-300)
