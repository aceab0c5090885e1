"""Motion models of a person track, built on filterpy (DESIGN §7).

The state is ``x = (x, y, vx, vy)`` in the world frame and the measurement a position,
``z = H x + v`` with ``H = [I 0]``.

* :class:`CVMotion` — a constant-velocity :class:`filterpy.kalman.KalmanFilter` with
  white-noise acceleration (``Q_discrete_white_noise``).
* :class:`IMMMotion` — a :class:`filterpy.kalman.IMMEstimator` over that constant-velocity
  model and a near-constant-position model (velocity forgotten, position random walk);
  the probability of the CV mode says how likely the person is walking.

Both offer :meth:`update` (one measurement, filterpy's own update: GNN) and
:meth:`update_pda` (a set of measurements with association probabilities: the
JPDA/PDA update, Bar-Shalom & Li: the Gaussian mixture of the "missed" and the
per-measurement posteriors reduced to its first two moments). filterpy 2.0 wants column
vectors: every ``z`` goes in as ``z.reshape(-1, 1)``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Sequence

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import IMMEstimator, KalmanFilter

from tracker._kernels import HAVE_NUMBA, pda_many, spd_certain

__all__ = ["H", "cv_model", "static_model", "pda_update", "pda_update_batch", "repair_covariance",
           "repair_covariances", "repair_motions", "predict_many", "update_pda_many", "CVMotion",
           "IMMMotion", "make_motion", "miss_update_many", "blend_velocity_many"]

H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
_LOG2PI = math.log(2 * math.pi)


def _frozen(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    for a in arrays:
        a.flags.writeable = False
    return arrays


@lru_cache(maxsize=64)
def _cv_model(dt: float, accel_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    Q = Q_discrete_white_noise(dim=2, dt=dt, var=accel_sigma ** 2, block_size=2,
                               order_by_dim=False)
    return _frozen(F, Q)  # type: ignore[return-value]


def cv_model(dt: float, accel_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity transition ``F`` and discrete white-noise acceleration ``Q``.

    Cached per ``(dt, accel_sigma)`` (every track of a frame shares one step length): the
    arrays are read-only.
    """
    return _cv_model(float(dt), float(accel_sigma))


@lru_cache(maxsize=64)
def _static_model(dt: float, static_sigma: float, speed_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    F = np.diag([1.0, 1.0, 0.0, 0.0])
    Q = np.diag([static_sigma ** 2 * dt, static_sigma ** 2 * dt, speed_sigma ** 2, speed_sigma ** 2])
    return _frozen(F, Q)  # type: ignore[return-value]


def static_model(dt: float, static_sigma: float, speed_sigma: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Near-constant-position transition: position random walk, velocity reset to ~0
    (cached, read-only arrays)."""
    return _static_model(float(dt), float(static_sigma), float(speed_sigma))


def repair_covariance(P: np.ndarray, min_eigenvalue: float = 1e-9) -> tuple[np.ndarray, bool]:
    """Return a symmetric positive definite version of ``P`` and whether it had to change.

    The test is a Cholesky factorisation of ``P`` (symmetric to 1e-9 relative); a failing
    matrix is symmetrised and its eigenvalues clipped to ``min_eigenvalue`` (scaled by the
    largest one). A non-finite matrix cannot be repaired and is returned unchanged with
    ``False``: the caller deletes the track.
    """
    if not np.all(np.isfinite(P)):
        return P, False
    if _spd(P[None])[0]:
        return P, False
    S = 0.5 * (P + P.T)
    w, V = np.linalg.eigh(S)
    floor = max(min_eigenvalue, 1e-12 * float(max(w.max(), 0.0)))
    w = np.maximum(w, floor)
    return (V * w) @ V.T, True


def _spd(Ps: np.ndarray) -> np.ndarray:
    """Which of the stacked matrices ``Ps`` (K, n, n) pass the test of :func:`repair_covariance`
    (finite, symmetric to 1e-9 relative, Cholesky succeeds). A compiled pass
    (:func:`tracker._kernels.spd_certain`) decides every matrix whose answer is certain (not
    finite or not symmetric: fails; every Cholesky pivot far above rounding: passes); LAPACK
    decides the rest, as :func:`_spd_reference` does for all."""
    if not HAVE_NUMBA:  # pragma: no cover
        return _spd_reference(Ps)
    sure = spd_certain(np.ascontiguousarray(Ps, dtype=np.float64))
    ok = sure == 1
    if ok.all():  # all certain to pass (the usual case): nothing to ask LAPACK
        return ok
    for k in np.flatnonzero(sure == 2):
        try:
            np.linalg.cholesky(Ps[k])
            ok[k] = True
        except np.linalg.LinAlgError:
            pass
    return ok


def _spd_reference(Ps: np.ndarray) -> np.ndarray:
    """:func:`_spd` in numpy: the symmetry test, then one LAPACK call when all pass."""
    scale = np.maximum(np.abs(Ps).max(axis=(1, 2)), 1e-300)
    ok = np.abs(Ps - Ps.transpose(0, 2, 1)).max(axis=(1, 2)) <= 1e-9 * scale
    ok &= np.isfinite(scale)
    if ok.all():
        try:
            np.linalg.cholesky(Ps)
            return ok
        except np.linalg.LinAlgError:
            pass
    for k in np.flatnonzero(ok):
        try:
            np.linalg.cholesky(Ps[k])
        except np.linalg.LinAlgError:
            ok[k] = False
    return ok


def repair_covariances(Ps: np.ndarray, min_eigenvalue: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """:func:`repair_covariance` of a stack (K, n, n): the repaired stack and a changed mask (K,).

    The cheap test (one batched Cholesky) runs first; only failing matrices are repaired.
    """
    ok = _spd(Ps)
    changed = np.zeros(len(Ps), bool)
    if ok.all():
        return Ps, changed
    out = Ps.copy()
    for k in np.flatnonzero(~ok):
        out[k], changed[k] = repair_covariance(Ps[k], min_eigenvalue)
    return out, changed


def pda_update(x: np.ndarray, P: np.ndarray, zs: np.ndarray, Rs: np.ndarray,
               beta0: float, betas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Probabilistic data association update of one Gaussian (JPDA step of DESIGN §7).

    Parameters
    ----------
    x : (4,) prior mean; P : (4, 4) prior covariance.
    zs : (m, 2) measurements; Rs : (m, 2, 2) their covariances.
    beta0 : probability that none of them is the target's; betas : (m,) the others.

    Returns
    -------
    x_post (4,), P_post (4, 4), and the log-likelihoods ``log N(z_j; H x, H P Hᵀ + R_j)``
    (m,). The posterior is the mixture ``β₀·N(x, P) + Σ β_j N(x_j, P_j)`` (x_j, P_j the
    Kalman posterior of measurement j, Joseph form) reduced to its mean and covariance.
    """
    if len(zs) == 0:
        return x.copy(), P.copy(), np.empty(0)
    xs, Ps, loglik = pda_update_batch(x[None], P[None], zs, Rs, beta0, betas)
    return xs[0], Ps[0], loglik[0]


def pda_update_batch(x: np.ndarray, P: np.ndarray, zs: np.ndarray, Rs: np.ndarray,
                     beta0: float, betas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`pda_update` of K Gaussians at once (e.g. the modes of one IMM) with the same
    measurements and association probabilities: x (K, 4), P (K, 4, 4) → x_post (K, 4),
    P_post (K, 4, 4), loglik (K, m)."""
    K, m = len(x), len(zs)
    if m == 0:
        return x.copy(), P.copy(), np.empty((K, 0))
    w = np.concatenate(([beta0], betas))
    return _pda(x, P, np.broadcast_to(zs, (K, m, 2)), np.broadcast_to(Rs, (K, m, 2, 2)),
                np.broadcast_to(w / w.sum(), (K, m + 1)))


def _pda(x: np.ndarray, P: np.ndarray, zs: np.ndarray, Rs: np.ndarray,
         w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_pda_numpy` by the numba kernel :func:`tracker._kernels.pda_many` when numba
    is there (same numbers to rounding)."""
    if HAVE_NUMBA:
        return pda_many(np.ascontiguousarray(x, dtype=np.float64),
                        np.ascontiguousarray(P, dtype=np.float64),
                        np.ascontiguousarray(zs, dtype=np.float64),
                        np.ascontiguousarray(Rs, dtype=np.float64),
                        np.ascontiguousarray(w, dtype=np.float64))
    return _pda_numpy(x, P, zs, Rs, w)


def _pda_numpy(x: np.ndarray, P: np.ndarray, zs: np.ndarray, Rs: np.ndarray,
               w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PDA update of N Gaussians x (N, 4), P (N, 4, 4), each with its own measurements
    zs (N, m, 2), Rs (N, m, 2, 2) and normalised weights w (N, m + 1) (missed first; a
    zero weight pads a short measurement list)."""
    S = P[:, None, :2, :2] + Rs  # (N, m, 2, 2)
    a, b, c, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
    det = a * d - b * c
    Sinv = np.empty_like(S)
    Sinv[..., 0, 0], Sinv[..., 1, 1] = d / det, a / det
    Sinv[..., 0, 1], Sinv[..., 1, 0] = -b / det, -c / det
    K_gain = P[:, None, :, :2] @ Sinv  # (N, m, 4, 2) = P Hᵀ S⁻¹
    y = zs - x[:, None, :2]  # (N, m, 2)
    xs = x[:, None] + (K_gain @ y[..., None])[..., 0]  # (N, m, 4)
    IKH = np.broadcast_to(np.eye(4), K_gain.shape[:2] + (4, 4)).copy()
    IKH[..., :2] -= K_gain
    Ps = IKH @ P[:, None] @ IKH.swapaxes(-1, -2) + K_gain @ Rs @ K_gain.swapaxes(-1, -2)
    X = np.concatenate((x[:, None], xs), axis=1)  # (N, m+1, 4)
    Pc = np.concatenate((P[:, None], Ps), axis=1)
    x_post = np.einsum("Nk,Nki->Ni", w, X)
    dX = X - x_post[:, None]
    P_post = np.einsum("Nk,Nkij->Nij", w, Pc) + np.einsum("Nk,Nki,Nkj->Nij", w, dX, dX)
    P_post = 0.5 * (P_post + P_post.swapaxes(-1, -2))
    y0, y1 = y[..., 0], y[..., 1]
    d2 = (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / det
    loglik = -0.5 * d2 - 0.5 * np.log(det) - _LOG2PI
    return x_post, P_post, loglik


def update_pda_many(motions: Sequence["CVMotion | IMMMotion"], zs: np.ndarray, Rs: np.ndarray,
                    beta0: np.ndarray, betas: np.ndarray, loglik_combined: np.ndarray) -> None:
    """The JPDA update (:meth:`IMMMotion.update_pda` / :meth:`CVMotion.update_pda`) of many
    tracks in one vectorised pass, without the covariance repair (call :func:`repair_motions`).

    Parameters
    ----------
    motions : T motion models, all of one class.
    zs : (T, m, 2), Rs : (T, m, 2, 2) each track's candidates, padded to a common m with
    weight 0; beta0 : (T,); betas : (T, m) (0 on padding); loglik_combined : (T, m) the
    log-likelihoods under each track's combined prediction (the gate's), any finite value
    on padding.
    """
    T, m = betas.shape
    if T == 0:
        return
    w = np.concatenate((beta0[:, None], betas), axis=1)
    w = w / w.sum(axis=1, keepdims=True)
    if isinstance(motions[0], CVMotion):
        if m:
            X = np.array([mo.kf.x[:, 0] for mo in motions])
            P = np.array([mo.kf.P for mo in motions])
            xp, Pp, _ = _pda(X, P, zs, Rs, w)
            for k in (betas > 0).any(axis=1).nonzero()[0].tolist():
                mo = motions[k]
                mo.kf.x = xp[k].reshape(-1, 1)
                mo.kf.P = Pp[k]
        return
    cbar = np.array([mo.imm.cbar for mo in motions])  # (T, 2)
    X = np.array([(mo.cv.x[:, 0], mo.static.x[:, 0]) for mo in motions])  # (T, 2, 4)
    P = np.array([(mo.cv.P, mo.static.P) for mo in motions])  # (T, 2, 4, 4)
    has = (betas > 0).any(axis=1) if m else np.zeros(T, bool)
    mu = cbar.copy()  # no measurement: the likelihood is flat (β₀ = 1), the modes only mix
    if has.any():
        h = has.nonzero()[0]
        n = len(h)
        hh = h.repeat(2)  # each track's rows twice: its two modes
        xp, Pp, loglik = _pda(X[h].reshape(2 * n, 4), P[h].reshape(2 * n, 4, 4), zs[hh], Rs[hh],
                              w[hh])
        terms = np.empty((2 * n, betas.shape[1] + 1))
        with np.errstate(divide="ignore", invalid="ignore"):
            terms[:, 0] = np.log(beta0[hh])
            np.subtract(np.log(betas[hh]) + loglik, loglik_combined[hh], out=terms[:, 1:])
            top = terms.max(axis=1)
            finite = np.isfinite(top)
            safe = np.where(finite, top, 0.0)
            logL = np.where(finite, safe + np.log(np.exp(terms - safe[:, None]).sum(axis=1)), 0.0)
        logL = logL.reshape(n, 2)
        mu[h] = cbar[h] * np.exp(logL - logL.max(axis=1, keepdims=True))
        X[h] = xp.reshape(n, 2, 4)
        P[h] = Pp.reshape(n, 2, 4, 4)
    mu /= mu.sum(axis=1, keepdims=True)
    # filterpy's IMMEstimator._compute_mixing_probabilities and _compute_state_estimate,
    # for all tracks at once
    M = np.array([mo.imm.M for mo in motions])
    cbar_new = np.einsum("ti,tij->tj", mu, M)
    omega = M * mu[:, :, None] / cbar_new[:, None, :]
    x = np.einsum("ti,tik->tk", mu, X)
    dX = X - x[:, None]
    Pc = np.einsum("ti,tikl->tkl", mu, P) + np.einsum("ti,tik,til->tkl", mu, dX, dX)
    # rows of the stacks (filterpy replaces x and P; IMMEstimator writes into its combined
    # x / P, rows of their own stack); the posteriors are rows of copies, as filterpy copies
    Xc = X[..., None]
    for k in has.nonzero()[0].tolist():
        mo = motions[k]
        mo.cv.x, mo.static.x = Xc[k, 0], Xc[k, 1]
        mo.cv.P, mo.static.P = P[k, 0], P[k, 1]
    xc = x[..., None]
    xc_post, Pc_post = xc.copy(), Pc.copy()
    for mo, observed, mu_k, cbar_k, omega_k, xc_k, Pc_k, xcp_k, Pcp_k in zip(
            motions, (beta0 < 0.5).tolist(), mu, cbar_new, omega, xc, Pc, xc_post, Pc_post):
        imm = mo.imm
        imm.mu, imm.cbar, imm.omega = mu_k, cbar_k, omega_k
        imm.x, imm.P = xc_k, Pc_k
        imm.x_post, imm.P_post = xcp_k, Pcp_k
        mo.observed = observed


@lru_cache(maxsize=64)
def _mode_transition(rate: float, dt: float) -> np.ndarray:
    """IMM mode transition matrix for one step (read-only, cached)."""
    p = 1.0 - math.exp(-rate * dt)
    p = min(max(p, 1e-6), 0.5)
    return _frozen(np.array([[1 - p, p], [p, 1 - p]]))[0]


_EYE2 = _frozen(np.eye(2))[0]


def _new_kf(z: np.ndarray, R: np.ndarray, speed_sigma: float) -> KalmanFilter:
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x = np.array([[z[0]], [z[1]], [0.0], [0.0]])  # column vector, as filterpy wants
    kf.P = np.zeros((4, 4))
    kf.P[:2, :2] = R
    kf.P[2, 2] = kf.P[3, 3] = speed_sigma ** 2
    kf.H = H.copy()
    kf.R = R.copy()
    return kf


class CVMotion:
    """Constant-velocity Kalman filter (filterpy) of one track."""

    def __init__(self, z: np.ndarray, R: np.ndarray, accel_sigma: float, initial_speed_sigma: float):
        self.kf = _new_kf(z, R, initial_speed_sigma)
        self.accel_sigma = accel_sigma
        self.repaired = False

    @property
    def x(self) -> np.ndarray:
        return self.kf.x[:, 0]

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    @property
    def p_cv(self) -> float:
        return float("nan")

    def predict(self, dt: float, repair: bool = True) -> None:
        F, Q = cv_model(dt, self.accel_sigma)
        self.kf.predict(F=F, Q=Q)
        if repair:
            self._repair()

    def update(self, z: np.ndarray, R: np.ndarray, repair: bool = True) -> None:
        self.kf.update(np.asarray(z, dtype=np.float64).reshape(-1, 1), R=R)
        if repair:
            self._repair()

    def update_pda(self, zs: np.ndarray, Rs: np.ndarray, beta0: float, betas: np.ndarray,
                   loglik_combined: np.ndarray | None = None, repair: bool = True) -> None:
        x, P, _ = pda_update(self.x, self.kf.P, zs, Rs, beta0, betas)
        self.kf.x = x.reshape(-1, 1)
        self.kf.P = P
        if repair:
            self._repair()

    def _repair(self) -> None:
        repair_motions([self])

    def covariances(self) -> list[np.ndarray]:
        """The covariances the repair watches (the filter's)."""
        return [self.kf.P]

    def set_covariance(self, k: int, P: np.ndarray) -> None:
        self.kf.P = P


class IMMMotion:
    """IMM (filterpy) over constant-velocity and near-constant-position models of one track.

    ``mu[0]`` is the probability of the constant-velocity (walking) mode. The mode
    transition matrix is rebuilt for each step from ``mode_switch_rate`` and the step
    length: ``p_switch = 1 − exp(−rate·dt)``.
    """

    def __init__(self, z: np.ndarray, R: np.ndarray, accel_sigma: float, static_sigma: float,
                 mode_switch_rate: float, initial_speed_sigma: float, p_cv: float = 0.5):
        self.cv = _new_kf(z, R, initial_speed_sigma)
        self.static = _new_kf(z, R, initial_speed_sigma)
        self.accel_sigma = accel_sigma
        self.static_sigma = static_sigma
        self.rate = mode_switch_rate
        p_cv = min(max(p_cv, 1e-3), 1 - 1e-3)
        self.imm = IMMEstimator([self.cv, self.static], np.array([p_cv, 1 - p_cv]),
                                self._transition(0.1))
        self.repaired = False
        self.observed = True  # False after a frame without a likely measurement


    def _transition(self, dt: float) -> np.ndarray:
        return _mode_transition(float(self.rate), float(dt))

    @property
    def x(self) -> np.ndarray:
        return self.imm.x[:, 0]

    @property
    def P(self) -> np.ndarray:
        return self.imm.P

    @property
    def p_cv(self) -> float:
        return float(self.imm.mu[0])

    def predict(self, dt: float, repair: bool = True) -> None:
        """IMM prediction; after an unobserved frame the modes do not switch (a coasting
        track keeps walking at its speed instead of drifting towards the static mode).
        With ``repair=False`` the caller repairs the covariances (:func:`repair_motions`)."""
        self.imm.M = self._transition(dt) if self.observed else _EYE2
        self.imm._compute_mixing_probabilities()  # filterpy caches cbar/omega from M
        self.cv.F, self.cv.Q = cv_model(dt, self.accel_sigma)
        self.static.F, self.static.Q = static_model(dt, self.static_sigma)
        self.imm.predict()
        if repair:
            self._repair()

    def update(self, z: np.ndarray, R: np.ndarray, repair: bool = True) -> None:
        for f in (self.cv, self.static):
            f.R = R
        self.imm.update(np.asarray(z, dtype=np.float64).reshape(-1, 1))
        self.observed = True
        if repair:
            self._repair()

    def update_pda(self, zs: np.ndarray, Rs: np.ndarray, beta0: float, betas: np.ndarray,
                   loglik_combined: np.ndarray | None = None, repair: bool = True) -> None:
        """JPDA update of every mode with the same association probabilities (IMM-JPDA).

        The mode likelihood is ``Λ_r = β₀ + Σ_j β_j N_r(z_j) / N(z_j)``, with ``N_r`` the
        likelihood under mode r and ``N`` under the combined prediction the β's came from:
        with one sure measurement it is the plain IMM likelihood, with none it is flat.
        """
        cv, st = self.cv, self.static
        if len(zs):
            if loglik_combined is None:
                _, _, loglik_combined = pda_update(self.x, self.imm.P, zs, Rs, beta0, betas)
            xs, Ps, loglik = pda_update_batch(np.stack((cv.x[:, 0], st.x[:, 0])),
                                              np.stack((cv.P, st.P)), zs, Rs, beta0, betas)
            cv.x, st.x = xs[0].reshape(-1, 1), xs[1].reshape(-1, 1)
            cv.P, st.P = Ps[0], Ps[1]
            with np.errstate(divide="ignore"):
                terms = np.concatenate((np.full((2, 1), math.log(beta0) if beta0 > 0 else -np.inf),
                                        np.log(betas)[None] + loglik - loglik_combined[None]),
                                       axis=1)
            top = terms.max(axis=1)
            finite = np.isfinite(top)
            safe = np.where(finite, top, 0.0)
            logL = np.where(finite, safe + np.log(np.exp(terms - safe[:, None]).sum(axis=1)), 0.0)
            mu = self.imm.cbar * np.exp(logL - logL.max())
        else:  # no measurement: the likelihood is flat (β₀ = 1), the modes only mix
            mu = self.imm.cbar.copy()
        self.imm.mu = mu / mu.sum()
        self.imm._compute_mixing_probabilities()
        self.imm._compute_state_estimate()
        self.imm.x_post = self.imm.x.copy()
        self.imm.P_post = self.imm.P.copy()
        self.observed = beta0 < 0.5
        if repair:
            self._repair()

    def _repair(self) -> None:
        repair_motions([self])

    def covariances(self) -> list[np.ndarray]:
        """The covariances the repair watches: each mode's and the combined one."""
        return [self.cv.P, self.static.P, self.imm.P]

    def set_covariance(self, k: int, P: np.ndarray) -> None:
        if k == 2:
            self.imm.P = P
        else:
            (self.cv, self.static)[k].P = P


def _imm_mixing(imms: Sequence["IMMMotion"], dt: float) -> tuple[np.ndarray, ...]:
    """The IMM mixing step of every track at once (filterpy's ``IMMEstimator.predict`` before
    the modes' Kalman predicts): transition matrices M, mode probabilities μ, predicted
    mode probabilities c̄, mixing probabilities ω and the mixed mean / covariance of each
    mode's filter (an unobserved track keeps its modes: M = I)."""
    step = {}  # the transition of each switching rate (IMMMotion._transition, cached)
    for m in imms:
        if m.rate not in step:
            step[m.rate] = m._transition(dt)
    M = np.array([step[m.rate] if m.observed else _EYE2 for m in imms])  # (T, 2, 2)
    mu = np.array([m.imm.mu for m in imms])  # (T, 2)
    cbar = np.einsum("ti,tij->tj", mu, M)
    omega = M * mu[:, :, None] / cbar[:, None, :]
    X = np.array([(m.cv.x[:, 0], m.static.x[:, 0]) for m in imms])  # (T, 2, 4)
    P = np.array([(m.cv.P, m.static.P) for m in imms])  # (T, 2, 4, 4)
    Xm = np.einsum("tji,tjk->tik", omega, X)  # mixed mean of filter i
    dX = X[:, None, :, :] - Xm[:, :, None, :]  # [t, i, j] = x_j − x̄_i
    Pm = np.einsum("tji,tjkl->tikl", omega, P) + np.einsum("tji,tijk,tijl->tikl", omega, dX, dX)
    return M, mu, cbar, omega, Xm, Pm


def predict_many(motions: Sequence["CVMotion | IMMMotion"], dt: float) -> None:
    """Predict many tracks to the same step ``dt``, without the covariance repair (call
    :func:`repair_motions`).

    For IMM tracks the mixing of :meth:`filterpy.kalman.IMMEstimator.predict` (mixing
    probabilities ``ω_ij = M_ij μ_i / c̄_j``, mixed means and covariances), each mode's
    :meth:`filterpy.kalman.KalmanFilter.predict` (``x = F x``, ``P = α² F P Fᵀ + Q``, the
    priors saved) and the combined estimate are computed for all tracks at once (the same
    products, stacked); the filterpy objects get the results. Same numbers as
    :meth:`IMMMotion.predict` (:func:`_predict_many_reference`, to rounding).
    """
    imms = [m for m in motions if isinstance(m, IMMMotion)]
    for m in motions:
        if not isinstance(m, IMMMotion):
            m.predict(dt, repair=False)
    if not imms:
        return
    a0 = imms[0]
    if any(m.accel_sigma != a0.accel_sigma or m.static_sigma != a0.static_sigma
           or m.cv._alpha_sq != 1.0 or m.static._alpha_sq != 1.0 or m.cv.B is not None
           or m.static.B is not None for m in imms):
        _predict_many_reference(imms, dt)
        return
    M, mu, cbar, omega, Xm, Pm = _imm_mixing(imms, dt)
    models = (cv_model(dt, a0.accel_sigma), static_model(dt, a0.static_sigma))
    Xp = np.empty_like(Xm)
    Pp = np.empty_like(Pm)
    for i, (F, Q) in enumerate(models):  # KalmanFilter.predict of mode i of every track
        Xp[:, i] = np.matmul(F, Xm[:, i, :, None])[..., 0]
        Pp[:, i] = np.matmul(np.matmul(F, Pm[:, i]), F.T) + Q
    x = np.einsum("ti,tik->tk", mu, Xp)
    d = Xp - x[:, None]
    Pc = np.einsum("ti,tikl->tkl", mu, Pp) + np.einsum("ti,tik,til->tkl", mu, d, d)
    # the filterpy objects get views of the stacks (their own rows; filterpy replaces x and
    # P, it never writes into them, except IMMEstimator's combined x / P, which are rows of
    # their own stack); the priors are rows of copies, as filterpy copies them
    (Fc, Qc), (Fs, Qs) = models
    Xc = Xp[..., None]  # (T, 2, 4, 1): column vectors, as filterpy keeps x
    Xc_prior, Pp_prior = Xc.copy(), Pp.copy()
    xc = x[..., None]
    xc_prior, Pc_prior = xc.copy(), Pc.copy()
    # (zip over the stacks: the same row views as indexing them, made faster)
    for m, M_k, cbar_k, omega_k, x_k, P_k, xp_k, Pp_k, xc_k, Pc_k, xcp_k, Pcp_k in zip(
            imms, M, cbar, omega, Xc, Pp, Xc_prior, Pp_prior, xc, Pc, xc_prior, Pc_prior):
        imm, cv, st = m.imm, m.cv, m.static
        imm.M, imm.cbar, imm.omega = M_k, cbar_k, omega_k
        cv.F, cv.Q, st.F, st.Q = Fc, Qc, Fs, Qs
        cv.x, st.x = x_k
        cv.P, st.P = P_k
        cv.x_prior, st.x_prior = xp_k
        cv.P_prior, st.P_prior = Pp_k
        imm.x, imm.P = xc_k, Pc_k
        imm.x_prior, imm.P_prior = xcp_k, Pcp_k


def _predict_many_reference(imms: Sequence["IMMMotion"], dt: float) -> None:
    """:func:`predict_many` of IMM tracks with each mode propagated by its filterpy
    :meth:`KalmanFilter.predict` (the previous code; also the path for tracks of mixed
    noise levels)."""
    M, mu, cbar, omega, Xm, Pm = _imm_mixing(imms, dt)
    models = (cv_model(dt, imms[0].accel_sigma), static_model(dt, imms[0].static_sigma))
    for k, m in enumerate(imms):
        m.imm.M, m.imm.cbar, m.imm.omega = M[k], cbar[k], omega[k]
        if m.accel_sigma != imms[0].accel_sigma or m.static_sigma != imms[0].static_sigma:
            models_k = (cv_model(dt, m.accel_sigma), static_model(dt, m.static_sigma))
        else:
            models_k = models
        for i, (f, (F, Q)) in enumerate(zip((m.cv, m.static), models_k)):
            f.x = Xm[k, i].reshape(-1, 1)
            f.P = Pm[k, i]
            f.F, f.Q = F, Q
            f.predict()
    X = np.array([(m.cv.x[:, 0], m.static.x[:, 0]) for m in imms])
    P = np.array([(m.cv.P, m.static.P) for m in imms])
    x = np.einsum("ti,tik->tk", mu, X)
    d = X - x[:, None]
    Pc = np.einsum("ti,tikl->tkl", mu, P) + np.einsum("ti,tik,til->tkl", mu, d, d)
    for k, m in enumerate(imms):
        m.imm.x = x[k].reshape(-1, 1)
        m.imm.P = Pc[k]
        m.imm.x_prior = m.imm.x.copy()
        m.imm.P_prior = m.imm.P.copy()


def repair_motions(motions: Sequence[CVMotion | IMMMotion]) -> None:
    """Repair the covariances of many tracks' motion models at once (:func:`repair_covariances`:
    one batched Cholesky test, eigenvalue clipping only where it fails); flags ``repaired``."""
    if not motions:
        return
    mats = [m.covariances() for m in motions]
    stack = np.array([P for ms in mats for P in ms])  # (np.stack: slower)
    if HAVE_NUMBA and stack.dtype == np.float64 and (spd_certain(stack) == 1).all():
        changed = None  # every matrix certain to pass the test: none changes (the usual case)
    else:
        fixed, changed = repair_covariances(stack)
    if changed is not None and changed.any():
        k = 0
        for m, ms in zip(motions, mats):
            for i in range(len(ms)):
                if changed[k]:
                    m.set_covariance(i, fixed[k])
                    m.repaired = True
                k += 1
    imms = [m for m in motions if isinstance(m, IMMMotion)]
    if imms:  # keep both IMM modes alive (IMMMotion.finish_repair, for all at once)
        mu = np.minimum(np.maximum(np.array([m.imm.mu for m in imms]), 1e-6), 1.0)  # np.clip
        mu /= mu.sum(axis=1, keepdims=True)
        for m, row in zip(imms, mu):
            m.imm.mu = row


def miss_update_many(motions: Sequence[CVMotion | IMMMotion], view: Any, samples: np.ndarray,
                     p_detect: float | np.ndarray, margin: float, half_width: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The negative-information update of missed tracks from the frame's scan
    (:func:`tracker.visibility.negative_update` on every mode; an IMM's mode probabilities
    are multiplied by each mode's likelihood of the miss, then its combined estimate and
    mixing probabilities are recomputed as filterpy's ``IMMEstimator.update`` does).

    Returns, per motion, the likelihood of the miss and the posterior fraction of rays
    blocked short of the track (hidden), both mixed over the modes.
    """
    from tracker.visibility import negative_update

    n = len(motions)
    if n == 0:
        return np.zeros(0), np.zeros(0)
    modes: list[tuple[int, Any]] = []
    for k, mo in enumerate(motions):
        kfs = (mo.kf,) if isinstance(mo, CVMotion) else (mo.cv, mo.static)
        modes.extend((k, f) for f in kfs)
    X = np.array([f.x[:, 0] for _, f in modes])
    P = np.array([f.P for _, f in modes])
    pd = np.asarray(p_detect, dtype=np.float64)
    pd = np.full(n, pd) if pd.ndim == 0 else np.broadcast_to(pd, (n,))
    pd_modes = pd[[k for k, _ in modes]]
    Xn, Pn, like, hid = negative_update(X, P, view, samples, pd_modes, margin, half_width)
    for (_, f), x, Pk in zip(modes, Xn, Pn):
        f.x = x.reshape(-1, 1)
        f.P = Pk
    out_like, out_hid = np.zeros(n), np.zeros(n)
    i = 0
    imms: list[tuple[IMMMotion, int]] = []  # (motion, row of its CV mode in Xn / Pn)
    for k, mo in enumerate(motions):
        if isinstance(mo, CVMotion):
            out_like[k], out_hid[k] = like[i], hid[i]
            i += 1
            continue
        mu = mo.imm.mu * like[i:i + 2]
        total = mu.sum()
        out_like[k] = total
        mu = mu / total if total > 0 else mo.imm.mu
        out_hid[k] = float(mu @ hid[i:i + 2])
        mo.imm.mu = mu
        imms.append((mo, i))
        i += 2
    if imms:
        _imm_estimates([m for m, _ in imms], Xn, Pn, np.array([r for _, r in imms]))
    return out_like, out_hid


def _imm_estimates(imms: Sequence[IMMMotion], Xn: np.ndarray, Pn: np.ndarray,
                   rows: np.ndarray) -> None:
    """filterpy's ``IMMEstimator._compute_mixing_probabilities`` and
    ``_compute_state_estimate`` (then ``x_post`` / ``P_post``) of many IMMs whose modes' x and
    P are rows ``rows`` (CV) and ``rows + 1`` (static) of ``Xn`` (K, 4) / ``Pn`` (K, 4, 4):
    the same operations element by element (``c̄ = μ·M`` by ``np.dot`` per track, ``ω_ij =
    M_ij μ_i / c̄_j``, ``x = 0 + x_1 μ_1 + x_2 μ_2``, ``P = 0 + Σ μ_r (y_r y_rᵀ + P_r)``),
    stacked. :func:`_imm_estimates_reference` calls filterpy's."""
    mu = np.array([m.imm.mu for m in imms])  # (T, 2)
    M = np.array([m.imm.M for m in imms])
    cbar = np.array([np.dot(m.imm.mu, m.imm.M) for m in imms])  # as filterpy (np.dot)
    omega = (M * mu[:, :, None]) / cbar[:, None, :]
    X = Xn[rows[:, None] + np.arange(2)]  # (T, 2, 4)
    P = Pn[rows[:, None] + np.arange(2)]  # (T, 2, 4, 4)
    x = np.zeros((len(imms), 4))
    for r in range(2):
        x += X[:, r] * mu[:, r, None]
    Pc = np.zeros((len(imms), 4, 4))
    for r in range(2):
        y = X[:, r] - x
        Pc += mu[:, r, None, None] * (y[:, :, None] * y[:, None, :] + P[:, r])
    xc = x[..., None]
    xc_post, Pc_post = xc.copy(), Pc.copy()
    for m, cbar_k, omega_k, xc_k, Pc_k, xcp_k, Pcp_k in zip(imms, cbar, omega, xc, Pc, xc_post,
                                                             Pc_post):
        imm = m.imm
        imm.cbar, imm.omega = cbar_k, omega_k
        imm.x, imm.P = xc_k, Pc_k
        imm.x_post, imm.P_post = xcp_k, Pcp_k


def _imm_estimates_reference(imms: Sequence[IMMMotion]) -> None:
    """:func:`_imm_estimates` by filterpy's own methods, IMM by IMM."""
    for m in imms:
        m.imm._compute_mixing_probabilities()
        m.imm._compute_state_estimate()
        m.imm.x_post = m.imm.x.copy()
        m.imm.P_post = m.imm.P.copy()


def blend_velocity_many(motions: Sequence[CVMotion | IMMMotion], v: np.ndarray,
                        alpha: float) -> None:
    """Pull the velocity of each motion towards ``v`` (K, 2): ``v ← (1 − α) v + α v_group``
    (a missed person walks with the group around it), covariances unchanged: a Kalman
    update with the group velocity as a measurement would also shrink the covariance of a
    coasting track and shift its position through the position-velocity correlation, and
    measured worse (bench_tracker, hall). An IMM moves its constant-velocity mode only and
    recombines its estimate (``x = Σ μ_r x_r``)."""
    for mo, vk in zip(motions, np.asarray(v, dtype=np.float64).reshape(-1, 2)):
        f = mo.kf if isinstance(mo, CVMotion) else mo.cv
        x = f.x.copy()
        x[2:, 0] = (1.0 - alpha) * x[2:, 0] + alpha * vk
        f.x = x
        if isinstance(mo, IMMMotion):
            mu = mo.imm.mu
            mo.imm.x = mu[0] * mo.cv.x + mu[1] * mo.static.x
            mo.imm.x_post = mo.imm.x.copy()


def make_motion(z: np.ndarray, R: np.ndarray, *, motion_model: str, accel_sigma: float,
                static_sigma: float, mode_switch_rate: float, initial_speed_sigma: float,
                p_cv: float = 0.5) -> CVMotion | IMMMotion:
    """The motion model of a new track at measurement ``z`` (2,) with covariance ``R``."""
    if motion_model == "cv":
        return CVMotion(z, R, accel_sigma, initial_speed_sigma)
    return IMMMotion(z, R, accel_sigma, static_sigma, mode_switch_rate, initial_speed_sigma, p_cv)
