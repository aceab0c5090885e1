"""The vectorised paths of the tracker against plain per-track ones.

``predict_many`` / ``update_pda_many`` / ``repair_motions`` must give, track by track, the
numbers of filterpy's own ``IMMEstimator`` predict, of the PDA equations
(:mod:`tests.tracker.oracles`) and of ``repair_covariance``, and the JPDA
shortcuts (isolated tracks in closed form, two-track clusters in closed form, private
candidates folded out of the programme) the brute-force enumeration of joint events.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from tracker.association import jpda, jpda_exact
from tracker._filter_kernels import pda_many
from tracker.motion import CVMotion, IMMMotion, repair_covariance, repair_covariances, repair_motions
from tracker.motion_batch import predict_many, update_pda_many

from . import oracles
from .test_association import brute_force


def _motions(rng: np.random.Generator, n: int, kind: str) -> list:
    out = []
    for _ in range(n):
        z = rng.uniform(-3, 3, 2)
        R = np.eye(2) * rng.choice([0.01, 0.06])
        m = (IMMMotion(z, R, 1.5, 0.05, 0.1, 1.0, p_cv=float(rng.uniform(0.1, 0.9)))
             if kind == "imm" else CVMotion(z, R, 1.5, 1.0))
        for _ in range(int(rng.integers(0, 4))):  # some history: different modes and covariances
            oracles.predict(m, 0.1)
            oracles.update(m, z + rng.normal(0, 0.1, 2), R)
        if kind == "imm":
            m.observed = bool(rng.random() < 0.7)
        out.append(m)
    return out


def _state(m) -> list[np.ndarray]:
    if isinstance(m, IMMMotion):
        return [m.cv.x, m.cv.P, m.static.x, m.static.P, m.imm.x, m.imm.P, m.imm.mu,
                m.imm.cbar, m.imm.omega, np.array([m.observed], float)]
    return [m.kf.x, m.kf.P]


@pytest.mark.parametrize("kind", ["imm", "cv"])
@pytest.mark.parametrize("seed", range(6))
def test_predict_and_pda_update_of_many_tracks_equal_one_by_one(kind, seed):
    rng = np.random.default_rng(seed)
    T = int(rng.integers(1, 7))
    batch = _motions(rng, T, kind)
    single = copy.deepcopy(batch)
    dt = float(rng.choice([0.05, 0.1, 0.2]))
    predict_many(batch, dt)
    repair_motions(batch)
    for m in single:
        oracles.predict(m, dt)
    for a, b in zip(batch, single):
        for u, v in zip(_state(a), _state(b)):
            np.testing.assert_allclose(u, v, rtol=1e-12, atol=1e-12)
    # each track gets 0..3 candidates with association probabilities
    m_max = 3
    zs = np.zeros((T, m_max, 2))
    Rs = np.broadcast_to(np.eye(2), (T, m_max, 2, 2)).copy()
    betas = np.zeros((T, m_max))
    beta0 = np.ones(T)
    ll = np.zeros((T, m_max))
    for t, m in enumerate(single):
        k = int(rng.integers(0, m_max + 1))
        if k == 0:
            oracles.update_pda(m, np.empty((0, 2)), np.empty((0, 2, 2)), 1.0, np.empty(0))
            continue
        z = m.x[:2] + rng.normal(0, 0.3, (k, 2))
        R = np.array([np.eye(2) * rng.choice([0.01, 0.06]) for _ in range(k)])
        p = rng.dirichlet(np.ones(k + 1))
        combined = rng.normal(-1.0, 0.5, k)
        zs[t, :k], Rs[t, :k], betas[t, :k], beta0[t], ll[t, :k] = z, R, p[1:], p[0], combined
        oracles.update_pda(m, z, R, float(p[0]), p[1:], combined)
    update_pda_many(batch, zs, Rs, beta0, betas, ll)
    repair_motions(batch)
    for a, b in zip(batch, single):
        for u, v in zip(_state(a), _state(b)):
            np.testing.assert_allclose(u, v, rtol=1e-10, atol=1e-12)


def test_batched_repair_fixes_only_the_broken_matrices():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(6, 4, 4))
    Ps = np.einsum("kij,klj->kil", A, A) + 0.1 * np.eye(4)
    Ps[2] = np.diag([1.0, -0.5, 1.0, 1.0])  # indefinite
    Ps[4, 0, 1] += 0.3  # not symmetric
    fixed, changed = repair_covariances(Ps)
    assert changed.tolist() == [False, False, True, False, True, False]
    for k in range(6):
        ref, ref_changed = repair_covariance(Ps[k])
        assert ref_changed == changed[k]
        np.testing.assert_allclose(fixed[k], ref)
        np.linalg.cholesky(fixed[k])
    bad = Ps.copy()
    bad[1, 0, 0] = np.nan  # cannot be repaired: left as it is, not flagged
    fixed, changed = repair_covariances(bad)
    assert not changed[1] and np.isnan(fixed[1, 0, 0])


@pytest.mark.parametrize("seed", range(30))
def test_jpda_shortcuts_match_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    T, M = int(rng.integers(1, 7)), int(rng.integers(1, 8))
    # sparse gating: isolated tracks, two-track and larger clusters, private candidates
    w = rng.exponential(2.0, (T, M)) * (rng.random((T, M)) < 0.35)
    w0 = rng.uniform(0.05, 0.5, T)
    b_ref, b0_ref, _ = brute_force(w, w0)
    r = jpda(w, w0)
    assert r.approximate_clusters == 0
    np.testing.assert_allclose(r.beta, b_ref, atol=1e-12)
    np.testing.assert_allclose(r.beta0, b0_ref, atol=1e-12)
    if M:
        b, b0 = jpda_exact(w, w0)
        np.testing.assert_allclose(b, b_ref, atol=1e-12)
        np.testing.assert_allclose(b0, b0_ref, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_pda_kernel_equals_the_equations(seed):
    rng = np.random.default_rng(500 + seed)
    N, m = int(rng.integers(1, 9)), int(rng.integers(1, 5))
    A = rng.normal(size=(N, 4, 4))
    P = np.einsum("nij,nkj->nik", A, A) + 0.05 * np.eye(4)
    x = rng.normal(size=(N, 4))
    zs = x[:, None, :2] + rng.normal(0, 0.5, (N, m, 2))
    B = rng.normal(0, 0.2, (N, m, 2, 2))
    Rs = np.einsum("nkij,nklj->nkil", B, B) + 0.01 * np.eye(2)
    w = rng.dirichlet(np.ones(m + 1), N)
    w[:, -1] *= rng.random(N) < 0.5  # some zero (padding) weights
    w /= w.sum(axis=1, keepdims=True)
    for got, ref in zip(pda_many(x, P, zs, Rs, w), oracles.pda(x, P, zs, Rs, w)):
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)
