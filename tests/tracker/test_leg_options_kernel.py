"""The compiled gating of :func:`tracker.leg_association.leg_options` against the numpy code
it replaced (``_leg_options_reference``): the same options in the same order, every array
bit for bit (issue 8, speed only)."""

from __future__ import annotations

import numpy as np
import pytest

from tracker.gating import gate_threshold
from tracker.leg_association import LegOptions, _leg_options_reference, leg_options
from tracker.legs import leg_covariances


def _same(a: LegOptions, b: LegOptions) -> None:
    for name in ("track", "legs", "z", "R", "logw", "loglik", "w0"):
        u, v = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert u.shape == v.shape, name
        assert u.dtype == v.dtype, name
        assert u.tobytes() == v.tobytes(), name  # bit for bit (the signs of zeros too)


def _case(rng: np.random.Generator, T: int, n: int, spread_out: float):
    centres = rng.uniform(0, spread_out, (T, 2))
    A = rng.normal(0, 0.15, (T, 2, 2))
    P = A @ A.transpose(0, 2, 1) + np.eye(2) * rng.uniform(1e-4, 0.02, (T, 1, 1))
    spread = leg_covariances(rng.normal(0, 1, (T, 2)), 0.3, 0.15)
    xy = np.concatenate([centres[rng.integers(0, T, n)] + rng.normal(0, 0.25, (n, 2))]) \
        if T else rng.uniform(0, spread_out, (n, 2))
    return xy, centres, P, spread


@pytest.mark.parametrize("seed", range(40))
def test_kernel_equals_numpy_options(seed):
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
    a = leg_options(xy, centres, P, spread, **kw)
    b = _leg_options_reference(xy, centres, P, spread, **kw)
    _same(a, b)
    if seed == 1:
        assert a.size > 0  # the cases do gate legs


def test_kernel_equals_numpy_with_non_contiguous_inputs_and_a_crowd():
    rng = np.random.default_rng(99)
    T, n = 12, 30
    xy, centres, P, spread = _case(rng, T, n, 3.0)
    X = np.concatenate([centres, rng.normal(0, 1, (T, 2))], axis=1)  # (T, 4): views of it
    args = (xy, X[:, :2], P, spread, 0.1, 0.8, 0.05, gate_threshold(0.999), 0.9)
    a = leg_options(*args, prune=1.0, log_prior=np.zeros(T))
    _same(a, _leg_options_reference(*args, prune=1.0, log_prior=np.zeros(T)))
    assert (a.legs[:, 1] >= 0).any() and (a.legs[:, 1] < 0).any()  # pairs and lone legs
    assert np.all(np.diff(a.track) >= 0)  # grouped by track


def test_degenerate_spread_gives_the_reference_numbers():
    rng = np.random.default_rng(3)
    xy, centres, P, spread = _case(rng, 3, 6, 1.0)
    spread[1] = 0.0  # a track whose stride covariance is singular
    args = (xy, centres, P, spread, 0.1, 0.8, 0.05, gate_threshold(0.999), 0.9)
    with np.errstate(divide="ignore", invalid="ignore"):
        _same(leg_options(*args), _leg_options_reference(*args))


@pytest.mark.parametrize("seed", range(25))
def test_option_rows_kernel_equals_numpy(seed):
    """The per-track layout of the options for the PDA update, the expected votes, the
    legs' explained mass and each track's likeliest option (ties, NaN) bit for bit."""
    from tracker._kernels import _option_rows_reference, option_rows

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
    got, ref = option_rows(*args), _option_rows_reference(*args)
    for u, v in zip(got, ref):
        assert np.shape(u) == np.shape(v)
        np.testing.assert_array_equal(u, v)
        assert np.asarray(u, dtype=np.float64).tobytes() == np.asarray(v, dtype=np.float64).tobytes()


@pytest.mark.parametrize("seed", range(25))
def test_cluster_bookkeeping_kernels_equal_numpy(seed):
    """The compiled bookkeeping of the leg JPDA's clusters (largest weight, counts, labels,
    alone / shared, mean option position) and the closed-form marginals of lone tracks, bit
    for bit against the numpy code they replaced."""
    from tracker._kernels import (_cluster_prep_reference, _lone_marginals_reference,
                                  cluster_prep, lone_marginals)

    rng = np.random.default_rng(100 + seed)
    T, n = int(rng.integers(1, 10)), int(rng.integers(1, 16))
    xy, centres, P, spread = _case(rng, T, n, float(rng.uniform(0.5, 5.0)))
    opt = leg_options(xy, centres, P, spread, 0.1, 0.8, 0.05, gate_threshold(0.999), 0.9)
    track, legs = opt.track.astype(np.int64), opt.legs.astype(np.int64)
    logw = opt.logw.copy()
    if seed % 5 == 2 and opt.size:
        logw[rng.integers(0, opt.size)] = np.nan
    got = cluster_prep(track, legs, logw, opt.z, T, n)
    with np.errstate(invalid="ignore"):  # np.maximum of a NaN
        ref = _cluster_prep_reference(track, legs, logw, opt.z, T, n)
    for u, v in zip(got, ref):
        assert np.asarray(u).tobytes() == np.asarray(v).tobytes()
    alone = got[3]
    ws, w0s = rng.uniform(0, 2, opt.size), rng.uniform(0, 1, T)
    b1, b01, b2, b02 = np.zeros(opt.size), np.ones(T), np.zeros(opt.size), np.ones(T)
    lone_marginals(track, ws, w0s, alone, b1, b01)
    _lone_marginals_reference(track, ws, w0s, alone, b2, b02)
    assert b1.tobytes() == b2.tobytes() and b01.tobytes() == b02.tobytes()
    if seed == 0:
        assert alone.any() or got[4].any()


@pytest.mark.parametrize("seed", list(range(12)) + [1000, 1001])
def test_table_dynamic_programme_equals_the_dict_one_bit_for_bit(seed):
    """The frontier dynamic programme with flat insertion-ordered states and open-addressing
    tables (tracker._kernels.option_marginals_kernel) against the typed-dict kernel it
    replaced: the same sums in the same order, so the same bits (crowded clusters too)."""
    from tracker._kernels import HAVE_NUMBA, option_marginals_dict, option_marginals_kernel

    if not HAVE_NUMBA:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(500 + seed)
    crowd = seed >= 1000  # 12 tracks on 12 legs, 4 each: thousands of states (tables grow)
    T = 12 if crowd else int(rng.integers(2, 10))
    n = 12 if crowd else int(rng.integers(2, 16))
    counts, masks, ws = [], [], []
    for _t in range(T):
        size = 4 if crowd else int(rng.integers(0, min(n, 4) + 1))
        legs = rng.choice(n, size=size, replace=False)
        ops = [1 << int(i) for i in legs]
        ops += [(1 << int(i)) | (1 << int(j)) for a, i in enumerate(legs) for j in legs[a + 1:]]
        counts.append(len(ops))
        masks += ops
        ws += list(rng.uniform(0.01, 5, len(ops)))
    start = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
    mask = np.array(masks, dtype=np.int64)
    w = np.array(ws, dtype=np.float64)
    miss = rng.uniform(0.05, 1, T)
    ahead = np.zeros(T + 1, dtype=np.int64)
    for t in range(T - 1, -1, -1):
        m = int(ahead[t + 1])
        for o in range(start[t], start[t + 1]):
            m |= int(mask[o])
        ahead[t] = m
    b, b0, tot = option_marginals_kernel(start, mask, w, miss, ahead)
    rb, rb0, rtot = option_marginals_dict(start, mask, w, miss, ahead)
    assert b.tobytes() == rb.tobytes() and b0.tobytes() == rb0.tobytes() and tot == rtot
    assert tot > 0 and np.all(b >= 0)
