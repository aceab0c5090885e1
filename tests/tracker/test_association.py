"""JPDA marginals against brute-force enumeration of joint events; GNN; clusters; gating."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tracker.association import (association_weights, clusters, gnn, jpda, jpda_belief_propagation,
                                 jpda_exact)
from tracker.gating import gate, gate_threshold


def brute_force(w: np.ndarray, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple]:
    """Every joint event of all tracks at once (no clusters): P(θ) ∝ Π w_tj Π w_t0."""
    T, M = w.shape
    beta, beta0, total = np.zeros((T, M)), np.zeros(T), 0.0
    best, best_p = None, -1.0
    for event in itertools.product(range(-1, M), repeat=T):
        chosen = [j for j in event if j >= 0]
        if len(chosen) != len(set(chosen)):
            continue
        p = 1.0
        for t, j in enumerate(event):
            p *= w0[t] if j < 0 else w[t, j]
        if p == 0.0:
            continue
        total += p
        if p > best_p:
            best, best_p = event, p
        for t, j in enumerate(event):
            if j < 0:
                beta0[t] += p
            else:
                beta[t, j] += p
    return beta / total, beta0 / total, best


def random_case(rng: np.random.Generator, T: int, M: int):
    x = np.column_stack((rng.uniform(0, 3, T), rng.uniform(0, 3, T), rng.normal(0, 1, (T, 2))))
    P = np.array([np.diag(rng.uniform(0.01, 0.2, 4)) for _ in range(T)])
    z = rng.uniform(-0.5, 3.5, (M, 2))
    R = np.array([np.eye(2) * rng.choice([0.01, 0.04]) for _ in range(M)])
    g = gate(x, P, z, R, gate_threshold(0.999))
    return association_weights(g.loglik, g.inside, p_detect=0.9, p_gate=0.999,
                               clutter_density=rng.uniform(0.01, 1.0))


@pytest.mark.parametrize("seed", range(40))
def test_jpda_matches_brute_force_enumeration(seed):
    rng = np.random.default_rng(seed)
    w, w0 = random_case(rng, int(rng.integers(1, 5)), int(rng.integers(0, 6)))
    b_ref, b0_ref, best = brute_force(w, w0)
    r = jpda(w, w0)
    assert r.approximate_clusters == 0
    np.testing.assert_allclose(r.beta, b_ref, atol=1e-12)
    np.testing.assert_allclose(r.beta0, b0_ref, atol=1e-12)
    np.testing.assert_allclose(r.beta.sum(axis=1) + r.beta0, 1.0)
    # GNN is the most probable joint event
    assigned = gnn(w, w0)
    assert tuple(int(a) for a in assigned) == best


def test_jpda_exact_on_dense_weights_matches_brute_force():
    rng = np.random.default_rng(7)
    for _ in range(20):
        T, M = rng.integers(1, 5, size=2)
        w = rng.exponential(2.0, (T, M)) * (rng.random((T, M)) < 0.7)
        w0 = rng.uniform(0.05, 0.5, T)
        b_ref, b0_ref, _ = brute_force(w, w0)
        b, b0 = jpda_exact(w, w0) if M else (np.zeros((T, 0)), np.ones(T))
        np.testing.assert_allclose(b, b_ref, atol=1e-12)
        np.testing.assert_allclose(b0, b0_ref, atol=1e-12)


def test_large_cluster_uses_belief_propagation_close_to_exact():
    rng = np.random.default_rng(3)
    T, M = 6, 6
    w = rng.exponential(2.0, (T, M))
    w0 = np.full(T, 0.1)
    exact = jpda(w, w0, max_events=10 ** 9)
    approx = jpda(w, w0, max_events=100)
    assert exact.approximate_clusters == 0 and approx.approximate_clusters == 1
    np.testing.assert_allclose(approx.beta.sum(axis=1) + approx.beta0, 1.0)
    assert np.max(np.abs(approx.beta - exact.beta)) < 0.1
    # on a tree (a chain of tracks) belief propagation is exact
    chain = np.zeros((4, 3))
    for t in range(4):
        chain[t, max(t - 1, 0):min(t + 1, 3)] = rng.uniform(0.5, 3, min(t + 1, 3) - max(t - 1, 0))
    b, b0 = jpda_belief_propagation(chain, np.full(4, 0.2))
    b_ref, b0_ref, _ = brute_force(chain, np.full(4, 0.2))
    np.testing.assert_allclose(b, b_ref, atol=1e-9)
    np.testing.assert_allclose(b0, b0_ref, atol=1e-9)


def test_clusters_group_tracks_that_share_candidates():
    inside = np.array([[1, 0, 0, 0], [1, 1, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]], bool)
    got = sorted((tuple(ts), tuple(js)) for ts, js in clusters(inside))
    assert got == [((0, 1), (0, 1)), ((2,), (3,)), ((3,), ())]


def test_gate_is_the_chi2_mahalanobis_bound():
    x = np.array([[0.0, 0.0, 0.0, 0.0]])
    P = np.diag([0.03, 0.03, 1.0, 1.0])[None]
    R = np.eye(2)[None].repeat(3, axis=0) * 0.01
    thr = gate_threshold(0.99)
    assert thr == pytest.approx(9.2103, abs=1e-3)
    r = np.sqrt(thr * 0.04)
    z = np.array([[0.99 * r, 0.0], [0.0, 1.01 * r], [0.1, 0.1]])
    g = gate(x, P, z, R, thr)
    assert g.inside.tolist() == [[True, False, True]]
    assert g.d2[0, 2] == pytest.approx(0.02 / 0.04)
    S = np.eye(2) * 0.04
    ref = -0.5 * g.d2[0, 2] - 0.5 * np.log(np.linalg.det(S)) - np.log(2 * np.pi)
    assert g.loglik[0, 2] == pytest.approx(ref)
