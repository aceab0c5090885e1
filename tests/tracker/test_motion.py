"""filterpy motion models: PDA update against filterpy's own update, IMM modes, SPD covariances."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from tracker import LegMeasurement, MultiTargetTracker, TrackerConfig
from tracker._filter_kernels import pda_many
from tracker.motion import CVMotion, IMMMotion, cv_model, repair_covariance

from . import oracles


def pda_update(x, P, zs, Rs, b0, b):
    """The compiled PDA update of one Gaussian."""
    w = np.concatenate(([b0], b))
    xs, Ps, ll = pda_many(x[None], P[None], zs[None], Rs[None], (w / w.sum())[None])
    return xs[0], Ps[0], ll[0]


def is_spd(P: np.ndarray) -> bool:
    if not np.allclose(P, P.T, atol=1e-12 * max(1.0, np.abs(P).max())):
        return False
    return bool(np.all(np.linalg.eigvalsh(0.5 * (P + P.T)) > 0))


def test_cv_model_is_white_noise_acceleration():
    F, Q = cv_model(0.1, 2.0)
    assert F[0, 2] == F[1, 3] == 0.1
    assert Q[0, 0] == pytest.approx(0.25 * 0.1 ** 4 * 4.0)
    assert Q[0, 2] == pytest.approx(0.5 * 0.1 ** 3 * 4.0)
    assert Q[2, 2] == pytest.approx(0.1 ** 2 * 4.0)
    assert Q[0, 1] == Q[0, 3] == 0.0


def test_pda_with_one_sure_measurement_is_the_kalman_update():
    rng = np.random.default_rng(0)
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x = rng.normal(size=(4, 1))
    A = rng.normal(size=(4, 4))
    kf.P = A @ A.T + np.eye(4)
    kf.H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    R = np.diag([0.02, 0.03])
    z = rng.normal(size=2)
    x, P, loglik = pda_update(kf.x[:, 0].copy(), kf.P.copy(), z[None], R[None], 0.0, np.array([1.0]))
    kf.update(z.reshape(-1, 1), R=R)
    np.testing.assert_allclose(x, kf.x[:, 0], atol=1e-12)
    np.testing.assert_allclose(P, kf.P, atol=1e-12)
    assert loglik[0] == pytest.approx(kf.log_likelihood)


def test_pda_update_is_the_moment_matched_mixture():
    x = np.array([0.0, 0.0, 1.0, 0.0])
    P = np.diag([0.04, 0.04, 0.5, 0.5])
    zs = np.array([[0.1, 0.0], [-0.1, 0.05]])
    Rs = np.array([np.eye(2) * 0.01] * 2)
    b0, b = 0.2, np.array([0.5, 0.3])
    x_post, P_post, _ = pda_update(x, P, zs, Rs, b0, b)
    # reference: each hypothesis by filterpy, then mixture moments
    means, covs = [x], [P]
    for z, R in zip(zs, Rs):
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.x, kf.P, kf.H = x.reshape(-1, 1).copy(), P.copy(), np.eye(2, 4)
        kf.update(z.reshape(-1, 1), R=R)
        means.append(kf.x[:, 0])
        covs.append(kf.P)
    w = np.array([b0, *b])
    m = sum(wi * mi for wi, mi in zip(w, means))
    C = sum(wi * (Ci + np.outer(mi - m, mi - m)) for wi, mi, Ci in zip(w, means, covs))
    np.testing.assert_allclose(x_post, m, atol=1e-12)
    np.testing.assert_allclose(P_post, C, atol=1e-12)


def test_imm_mode_probability_separates_walking_from_standing():
    R = np.eye(2) * 0.01
    walk = IMMMotion(np.zeros(2), R, 1.5, 0.05, 0.5, 1.0)
    stand = IMMMotion(np.zeros(2), R, 1.5, 0.05, 0.5, 1.0)
    rng = np.random.default_rng(1)
    for k in range(1, 30):
        for m, pos in ((walk, [0.1 * k, 0.0]), (stand, [0.0, 0.0])):
            oracles.predict(m, 0.1)
            oracles.update(m, np.array(pos) + rng.normal(0, 0.03, 2), R)
    assert walk.p_cv > 0.9
    assert stand.p_cv < 0.2
    assert walk.x[2] == pytest.approx(1.0, abs=0.15)


def test_repair_covariance_restores_spd_and_says_so():
    P = np.diag([1.0, 1.0, 1.0, 1.0])
    P[0, 1], P[1, 0] = 2.0, 2.0  # indefinite
    Q, changed = repair_covariance(P)
    assert changed and is_spd(Q)
    Q2, changed2 = repair_covariance(Q)
    assert not changed2 and Q2 is Q
    bad = np.full((4, 4), np.nan)
    assert repair_covariance(bad)[1] is False


legs_strategy = st.lists(
    st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.sampled_from(["mp", "sp", None])),
             max_size=6),
    min_size=1, max_size=25)


@settings(max_examples=40, deadline=None)
@given(frames=legs_strategy, association=st.sampled_from(["jpda", "gnn"]),
       motion=st.sampled_from(["imm", "cv"]), dt=st.floats(0.01, 2.0))
def test_covariances_stay_symmetric_positive_definite(frames, association, motion, dt):
    tracker = MultiTargetTracker(TrackerConfig(association=association, motion_model=motion))
    for k, legs in enumerate(frames):
        tracks = tracker.step([LegMeasurement(x, y, c, 1.0) for x, y, c in legs], k * dt)
        for tr in tracks:
            assert is_spd(tr.covariance), tr
            assert 0.0 <= tr.p_moving <= 1.0
            assert np.isfinite([tr.x, tr.y, tr.vx, tr.vy]).all()
        for st_ in tracker._tracks:
            if isinstance(st_.motion, IMMMotion):
                assert is_spd(st_.motion.cv.P) and is_spd(st_.motion.static.P)
                assert st_.motion.imm.mu.sum() == pytest.approx(1.0)
            else:
                assert isinstance(st_.motion, CVMotion) and is_spd(st_.motion.P)
