"""Leg-level association: options of tracks over legs, exact marginals against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tracker.gating import gate_threshold
from tracker.leg_association import (leg_gnn, leg_jpda, leg_options,
                                     option_marginals)
from tracker.legs import leg_covariances

from .oracles import bounded_keep, brute_force_marginals


def random_case(rng: np.random.Generator, T: int, n: int):
    centres = rng.uniform(0, 2.0, (T, 2))
    P = np.array([np.eye(2) * rng.uniform(0.005, 0.05) for _ in range(T)])
    spread = leg_covariances(rng.normal(0, 1, (T, 2)), 0.3, 0.15)
    xy = rng.uniform(-0.3, 2.3, (n, 2))
    return xy, centres, P, spread


def options_of(rng, T, n, **kw):
    xy, centres, P, spread = random_case(rng, T, n)
    return leg_options(xy, centres, P, spread, pair_sigma=0.1, p_leg=0.8,
                       clutter_density=float(rng.uniform(0.01, 1.0)),
                       threshold=gate_threshold(0.999), max_separation=0.9, **kw)


@pytest.mark.parametrize("seed", range(30))
def test_leg_jpda_matches_brute_force_enumeration(seed):
    rng = np.random.default_rng(seed)
    T, n = int(rng.integers(1, 5)), int(rng.integers(0, 7))
    opt = options_of(rng, T, n)
    if opt.size > 40:  # keep the brute force small
        pytest.skip("too many options for the brute force")
    beta, beta0, approx = leg_jpda(opt, T, n)
    b_ref, b0_ref = brute_force_marginals(opt, T)
    assert approx == 0
    np.testing.assert_allclose(beta, b_ref, atol=1e-12)
    np.testing.assert_allclose(beta0, b0_ref, atol=1e-12)
    sums = np.bincount(opt.track, beta, minlength=T) + beta0
    np.testing.assert_allclose(sums, 1.0)
    # a leg is taken at most once in all: its marginals over tracks sum to at most 1
    taken = np.zeros(n)
    np.add.at(taken, opt.legs[:, 0], beta)
    second = opt.legs[:, 1] >= 0
    np.add.at(taken, opt.legs[second, 1], beta[second])
    assert np.all(taken <= 1 + 1e-12)


def test_options_of_one_person_walking():
    """One track, its two legs and a far leg: one option per near leg, one pair, nothing
    for the far leg; the pair dominates."""
    xy = np.array([[0.15, 0.0], [-0.15, 0.02], [5.0, 5.0]])
    opt = leg_options(xy, np.zeros((1, 2)), np.eye(2)[None] * 0.01,
                      leg_covariances(np.array([[1.0, 0.0]]), 0.3, 0.15), 0.1, 0.8, 0.01,
                      gate_threshold(0.999), 0.9)
    assert sorted(map(tuple, opt.legs.tolist())) == [(0, -1), (0, 1), (1, -1)]
    beta, beta0, _ = leg_jpda(opt, 1, 3)
    pair = int(np.flatnonzero(opt.legs[:, 1] >= 0)[0])
    assert beta[pair] > 0.99 and beta0[0] < 1e-3
    np.testing.assert_allclose(opt.z[pair], [0.0, 0.01])
    assert opt.w0[0] == pytest.approx(0.2 ** 2)


def test_two_tracks_do_not_share_a_leg():
    """Two persons side by side, three legs between them: each leg goes to at most one
    track, so both tracks cannot take the middle leg in one event."""
    xy = np.array([[-0.3, 0.0], [0.0, 0.0], [0.3, 0.0]])
    centres = np.array([[-0.2, 0.0], [0.2, 0.0]])
    opt = leg_options(xy, centres, np.array([np.eye(2) * 0.01] * 2),
                      leg_covariances(np.zeros((2, 2)), 0.3, 0.15), 0.1, 0.8, 0.01,
                      gate_threshold(0.999), 0.9)
    beta, beta0, _ = leg_jpda(opt, 2, 3)
    b_ref, b0_ref = brute_force_marginals(opt, 2)
    np.testing.assert_allclose(beta, b_ref, atol=1e-12)
    middle = np.zeros(2)
    for k in range(opt.size):
        if 1 in opt.legs[k]:
            middle[opt.track[k]] += beta[k]
    assert middle.sum() <= 1 + 1e-12


def test_option_marginals_forgets_closed_legs_exactly():
    """A chain of tracks each sharing one leg with the next: the frontier DP equals brute force."""
    rng = np.random.default_rng(3)
    T = 7
    options = [[(1 << t, float(rng.uniform(1, 5))), (1 << (t + 1), float(rng.uniform(1, 5))),
                ((1 << t) | (1 << (t + 1)), float(rng.uniform(1, 5)))] for t in range(T)]
    miss = [float(v) for v in rng.uniform(0.1, 1, T)]
    beta, beta0, total = option_marginals(options, miss)
    import itertools
    ref_total, ref0 = 0.0, np.zeros(T)
    for ev in itertools.product(*[range(-1, 3)] * T):
        masks = [options[t][k][0] if k >= 0 else 0 for t, k in enumerate(ev)]
        if sum(bin(m).count("1") for m in masks) != bin(np.bitwise_or.reduce(masks)).count("1"):
            continue
        p = math.prod(options[t][k][1] if k >= 0 else miss[t] for t, k in enumerate(ev))
        ref_total += p
        for t, k in enumerate(ev):
            if k < 0:
                ref0[t] += p
    assert total == pytest.approx(ref_total, rel=1e-12)
    np.testing.assert_allclose(np.array(beta0) / total, ref0 / ref_total, rtol=1e-12)


def test_large_cluster_is_bounded_and_still_a_distribution():
    rng = np.random.default_rng(0)
    T, n = 8, 16
    xy, centres, P, spread = random_case(rng, T, n)
    xy = xy * 0.4  # a crowd: every track gates many legs
    centres = centres * 0.4
    opt = leg_options(xy, centres, P, spread, 0.1, 0.8, 0.01, gate_threshold(0.999), 0.9)
    beta, beta0, approx = leg_jpda(opt, T, n, max_events=50)
    assert approx == 1
    sums = np.bincount(opt.track, beta, minlength=T) + beta0
    np.testing.assert_allclose(sums, 1.0)
    assert np.all(beta >= 0) and np.all(beta0 >= 0)


def test_leg_gnn_is_the_most_probable_joint_event():
    """GNN with two leg slots per track: each leg used once, and no joint event of the
    brute-force enumeration is more probable."""
    import itertools

    rng = np.random.default_rng(5)
    for _ in range(25):
        T, n = int(rng.integers(1, 5)), int(rng.integers(0, 7))
        opt = options_of(rng, T, n)
        if opt.size > 30:
            continue
        choice = leg_gnn(opt, T, n)
        used = [int(x) for k in choice if k >= 0 for x in opt.legs[k] if x >= 0]
        assert len(used) == len(set(used))
        assert all(k < 0 or opt.track[k] == t for t, k in enumerate(choice))

        def logp(event):
            return sum(math.log(opt.w0[t]) if k < 0 else opt.logw[k] for t, k in enumerate(event))

        best = -np.inf
        per = [[-1] + list(np.flatnonzero(opt.track == t)) for t in range(T)]
        for event in itertools.product(*per):
            legs = [int(x) for k in event if k >= 0 for x in opt.legs[k] if x >= 0]
            if len(legs) == len(set(legs)):
                best = max(best, logp(event))
        assert logp(choice) == pytest.approx(best, abs=1e-9)


def test_compiled_programme_equals_the_python_programme():
    from tracker.leg_association import _marginals

    rng = np.random.default_rng(11)
    for _ in range(20):
        T = int(rng.integers(2, 7))
        n = int(rng.integers(2, 12))
        options = []
        for _t in range(T):
            legs = rng.choice(n, size=int(rng.integers(0, min(n, 3) + 1)), replace=False)
            ops = [(1 << int(i), float(rng.uniform(0.1, 5))) for i in legs]
            ops += [((1 << int(i)) | (1 << int(j)), float(rng.uniform(0.1, 5)))
                    for a, i in enumerate(legs) for j in legs[a + 1:]]
            options.append(ops)
        miss = [float(v) for v in rng.uniform(0.05, 1, T)]
        b_ref, b0_ref, tot_ref = option_marginals(options, miss)
        b, b0, tot = _marginals(options, miss)
        assert tot == pytest.approx(tot_ref, rel=1e-12)
        np.testing.assert_allclose(b0, b0_ref, rtol=1e-12)
        for row, ref in zip(b, b_ref):
            np.testing.assert_allclose(row, ref, rtol=1e-12, atol=1e-300)


@pytest.mark.parametrize("seed", range(6))
def test_crowded_clusters_match_brute_force_and_the_bound_approximates(seed):
    """Crowded random cases: the marginals the cluster kernel writes equal the brute-force
    enumeration; with a tight bound the wide clusters are approximated, still a distribution."""
    rng = np.random.default_rng(100 + seed)
    T, n = 5, 7
    while True:  # crowded, but few enough joint events to enumerate
        xy, centres, P, spread = random_case(rng, T, n)
        opt = leg_options(xy * 0.6, centres * 0.6, P, spread, 0.1, 0.8, 0.05,
                          gate_threshold(0.999), 0.9, prune=1.0)
        if np.prod(np.bincount(opt.track, minlength=T) + 1.0) <= 3000 and opt.size > 2 * T:
            break
    beta, beta0, approx = leg_jpda(opt, T, n, 20000)
    b_ref, b0_ref = brute_force_marginals(opt, T)
    assert approx == 0
    np.testing.assert_allclose(beta, b_ref, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(beta0, b0_ref, rtol=1e-9, atol=1e-15)
    beta, beta0, approx = leg_jpda(opt, T, n, 4)
    if approx:
        sums = beta0 + np.bincount(opt.track, beta, minlength=T)
        np.testing.assert_allclose(sums, 1.0, rtol=1e-9)


def test_bad_leg_association_config():
    from tracker import TrackerConfig, TrackerError

    with pytest.raises(TrackerError, match="'p_leg': must be in"):
        TrackerConfig(p_leg=1.0)
    with pytest.raises(TrackerError, match="'leg_spread_along': must be > 0"):
        TrackerConfig(leg_spread_along=0.0)
    with pytest.raises(TrackerError, match="'option_pruning': must be >= 0"):
        TrackerConfig(option_pruning=-1.0)
    with pytest.raises(TrackerError, match="'leg_association': .* is not a bool"):
        TrackerConfig(leg_association=1)


@pytest.mark.parametrize("seed", range(40))
def test_bounded_cluster_keeps_as_many_options_as_the_top_down_search(seed):
    from tracker.leg_association import _bounded_keep

    rng = np.random.default_rng(seed)
    n_tracks, n_legs = int(rng.integers(2, 8)), int(rng.integers(3, 30))
    masks, order = [], []
    for _ in range(n_tracks):
        k = int(rng.integers(0, 40))
        legs = rng.integers(0, n_legs, size=(k, 2))
        masks.append([(1 << int(a)) | (1 << int(b)) if rng.random() < 0.7 else 1 << int(a)
                      for a, b in legs])
        order.append(rng.permutation(k))
    if max(len(m) for m in masks) == 0:
        masks[0], order[0] = [1], np.array([0])
    max_events = int(2 ** rng.integers(1, 12))
    assert _bounded_keep(masks, order, max_events) == bounded_keep(masks, order, max_events)
