"""Genetic operators against their definitions (paper §5.2–§5.3, Eq. 19–20)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from learning.chromosome import N_GENES, TRAPEZOIDS, WINDOW, Domains
from learning.operators import (breed, crossover, gamma, mutate, pcblx, pcblx_trapezoid,
                                tournament, uniform)


def _domains():
    lo = np.zeros(N_GENES)
    hi = np.ones(N_GENES) * 2.0
    lo[WINDOW], hi[WINDOW] = 0, 4
    return Domains(lo, hi)


def _random_genes(rng, n, dom):
    G = rng.uniform(dom.lo, dom.hi, (n, N_GENES))
    for s in TRAPEZOIDS:
        G[:, s] = np.sort(G[:, s], axis=1)
    G[:, WINDOW] = np.rint(G[:, WINDOW])
    return G


def test_pcblx_offspring_inside_parent_centred_intervals():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 10, 5000)
    y = rng.uniform(0, 10, 5000)
    for alpha in (0.3, 1.0):
        z, v = pcblx(x, y, 0.0, 10.0, alpha, rng)
        I = np.abs(x - y) * alpha
        assert np.all(z >= np.maximum(0, x - I) - 1e-12) and np.all(z <= np.minimum(10, x + I) + 1e-12)
        assert np.all(v >= np.maximum(0, y - I) - 1e-12) and np.all(v <= np.minimum(10, y + I) + 1e-12)
    # the interval is used whole: offspring reach beyond the segment [x, y]
    z, _ = pcblx(np.full(4000, 5.0), np.full(4000, 6.0), 0.0, 10.0, 1.0, rng)
    assert z.min() < 4.1 and z.max() > 5.9


def test_pcblx_identical_parents_copy():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 1, 100)
    z, v = pcblx(x, x, 0.0, 1.0, 1.0, rng)
    np.testing.assert_array_equal(z, x)
    np.testing.assert_array_equal(v, x)


def test_trapezoid_pcblx_keeps_order_and_paper_bounds():
    rng = np.random.default_rng(2)
    k = np.sort(rng.uniform(0, 5, (3000, 4)), axis=1)
    r = np.sort(rng.uniform(0, 5, (3000, 4)), axis=1)
    k2, r2 = pcblx_trapezoid(k, r, 0.0, 5.0, 1.0, rng)
    for child, parent in ((k2, k), (r2, r)):
        assert np.all(np.diff(child, axis=1) >= 0)
        I = np.abs(k - r)
        # each point lies in the hull of the paper's intervals of the parent
        low = np.minimum(np.maximum(0, parent - I).min(axis=1), parent[:, 1])
        assert np.all(child >= np.maximum(0, parent - I).min(axis=1, keepdims=True) - 1e-12)
        assert np.all(child <= np.minimum(5, parent + I).max(axis=1, keepdims=True) + 1e-12)
        # left points never pass the parent's κ3, right points never fall below κ2
        assert np.all(child[:, :2] <= parent[:, 2:3] + 1e-12)
        assert np.all(child[:, 2:] >= parent[:, 1:2] - 1e-12)
        assert low.shape == (3000,)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 1.0), st.integers(0, 100))
def test_crossover_and_mutation_keep_chromosomes_valid(seed, alpha, iteration):
    rng = np.random.default_rng(seed)
    dom = _domains()
    X, Y = _random_genes(rng, 20, dom), _random_genes(rng, 20, dom)
    for G in (*crossover(X, Y, dom, alpha, rng), mutate(X, dom, iteration, 100, 5.0, rng)):
        assert np.all(G >= dom.lo - 1e-12) and np.all(G <= dom.hi + 1e-12)
        for s in TRAPEZOIDS:
            assert np.all(np.diff(G[:, s], axis=1) >= -1e-12)
        assert np.all(G[:, WINDOW] == np.rint(G[:, WINDOW]))


def test_gamma_shrinks_with_iterations():
    rng = np.random.default_rng(3)
    r = rng.random(20000)
    means = [gamma(it, np.ones_like(r), 100, 5.0, r).mean() for it in (0, 25, 50, 75, 99)]
    assert all(a > b for a, b in zip(means, means[1:]))
    # at iteration 0 Γ(0, val) = val·(1 − r): uniform on [0, val]
    assert abs(means[0] - 0.5) < 0.01
    assert means[-1] < 0.01
    # Γ never exceeds val and is 0 at the last iteration
    assert np.all(gamma(10, 2.0, 100, 5.0, r) <= 2.0)
    assert np.all(gamma(100, 2.0, 100, 5.0, r) == 0.0)


def test_mutation_changes_one_gene_within_bounds():
    rng = np.random.default_rng(4)
    dom = _domains()
    X = _random_genes(rng, 500, dom)
    M = mutate(X, dom, 0, 100, 5.0, rng)
    changed = np.count_nonzero(~np.isclose(M, X), axis=1)
    assert changed.max() <= 1 and changed.mean() > 0.8


def test_tournament_prefers_fitter_and_uniform_is_permutation():
    rng = np.random.default_rng(5)
    fit = np.arange(10, dtype=float)
    winners = tournament(fit, 20000, rng)
    counts = np.bincount(winners, minlength=10) / 20000
    # P(i wins) = (2i + 1)/100 for a binary tournament with replacement
    np.testing.assert_allclose(counts, (2 * np.arange(10) + 1) / 100, atol=0.01)
    u = uniform(fit, 10, rng)
    assert sorted(u.tolist()) == list(range(10))


def test_breed_sizes_and_class_inheritance():
    rng = np.random.default_rng(6)
    dom = _domains()
    G = _random_genes(rng, 7, dom)
    cls = np.array([1, 2, 1, 2, 1, 2, 1])
    chosen = np.arange(7)
    OG, OC = breed(G, cls, chosen, dom, p_crossover=1.0, alpha=1.0, iteration=0,
                   max_iterations=10, nu=5.0, rng=rng)
    assert OG.shape == (7, N_GENES)
    # couples (0,1), (2,3), (4,5): children Z from the first parent, V from the second
    assert OC.tolist() == [1, 1, 1, 2, 2, 2, 1]


def test_gamma_rejects_nothing_but_clips_iteration():
    r = np.array([0.5])
    assert gamma(200, np.array([1.0]), 100, 5.0, r)[0] == pytest.approx(0.0)
