"""The stacked steps of :mod:`tracker.motion_batch` and the compiled covariance test against
filterpy's own methods and LAPACK, track by track (to rounding)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from tracker.motion import IMMMotion, _spd, repair_covariances
from tracker.motion_batch import _imm_estimates, predict_many

from . import oracles
from .test_batched import _motions, _state


def _filters_state(m: IMMMotion) -> list[np.ndarray]:
    return _state(m) + [f.x_prior for f in (m.cv, m.static)] + [f.P_prior for f in (m.cv, m.static)] \
        + [m.imm.x_prior, m.imm.P_prior, m.imm.M]


@pytest.mark.parametrize("seed", range(8))
def test_stacked_predict_equals_filterpy_predict(seed):
    rng = np.random.default_rng(seed)
    batch = _motions(rng, int(rng.integers(1, 9)), "imm")
    ref = copy.deepcopy(batch)
    dt = float(rng.choice([0.05, 0.1, 0.3]))
    for _ in range(3):  # several steps: the written-back arrays feed the next one
        predict_many(batch, dt)
        for m in ref:
            oracles.predict(m, dt)
    for a, b in zip(batch, ref):
        for u, v in zip(_filters_state(a), _filters_state(b)):
            np.testing.assert_allclose(u, v, rtol=1e-12, atol=1e-12)
        assert a.cv.F is b.cv.F and a.static.Q is b.static.Q  # the cached models


def test_predict_refuses_tracks_of_other_noise_levels():
    batch = _motions(np.random.default_rng(3), 4, "imm")
    batch[2].accel_sigma = 0.7
    with pytest.raises(ValueError, match="noise levels differ"):
        predict_many(batch, 0.1)


def _hard_stack(rng: np.random.Generator) -> np.ndarray:
    """SPD, near-singular, singular, indefinite, asymmetric, non-finite and zero 4×4s."""
    A = rng.standard_normal((300, 4, 4))
    spd = A @ A.transpose(0, 2, 1)
    V = np.linalg.qr(rng.standard_normal((300, 4, 4)))[0]
    w = rng.choice([1.0, 1e-3, 1e-9, 1e-13, 0.0, -1e-14, -1e-6, -1.0], (300, 4))
    w[:, 0] = 1.0
    edge = (V * w[:, None, :]) @ V.transpose(0, 2, 1)
    sym = 0.5 * (edge + edge.transpose(0, 2, 1))
    asym = spd[:40].copy()
    asym[:, 1, 3] *= 1 + 1e-6
    nan = spd[:10].copy()
    nan[:, 0, 2] = np.nan
    inf = spd[:10].copy()
    inf[:, 3, 3] = np.inf
    tiny = spd[:20] * 1e-200
    return np.concatenate([spd, edge, sym, asym, nan, inf, tiny, np.zeros((5, 4, 4))])


@pytest.mark.parametrize("seed", range(3))
def test_compiled_spd_test_equals_lapack(seed):
    Ps = _hard_stack(np.random.default_rng(seed))
    got = _spd(Ps)
    want = np.array([oracles.spd(P) for P in Ps])
    np.testing.assert_array_equal(got, want)
    assert 0 < got.sum() < len(Ps)  # both answers occur


def test_repair_of_a_mixed_stack_changes_only_the_failures():
    Ps = _hard_stack(np.random.default_rng(7))
    finite = np.isfinite(Ps).all(axis=(1, 2))
    fixed, changed = repair_covariances(Ps)
    ok = np.array([oracles.spd(P) for P in Ps])
    np.testing.assert_array_equal(changed, ~ok & finite)
    np.testing.assert_array_equal(fixed[~changed], Ps[~changed])
    assert all(oracles.spd(P) for P in fixed[changed])


@pytest.mark.parametrize("seed", range(4))
def test_stacked_imm_estimates_equal_filterpys(seed):
    rng = np.random.default_rng(seed)
    batch = _motions(rng, int(rng.integers(1, 7)), "imm")
    for m in batch:  # other mode probabilities, as after a miss
        m.imm.mu = rng.dirichlet([1.0, 1.0])
    ref = copy.deepcopy(batch)
    Xn = np.array([f.x[:, 0] for m in batch for f in (m.cv, m.static)])
    Pn = np.array([f.P for m in batch for f in (m.cv, m.static)])
    _imm_estimates(batch, Xn, Pn, np.arange(0, 2 * len(batch), 2))
    for m in ref:  # filterpy's own
        m.imm._compute_mixing_probabilities()
        m.imm._compute_state_estimate()
    for a, b in zip(batch, ref):
        for u, v in zip((a.imm.x, a.imm.P, a.imm.x_post, a.imm.P_post, a.imm.cbar, a.imm.omega),
                        (b.imm.x, b.imm.P, b.imm.x, b.imm.P, b.imm.cbar, b.imm.omega)):
            assert u.shape == v.shape
            np.testing.assert_allclose(u, v, rtol=1e-12, atol=1e-15)
