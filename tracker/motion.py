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

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import IMMEstimator, KalmanFilter

__all__ = ["H", "cv_model", "static_model", "pda_update", "repair_covariance", "CVMotion",
           "IMMMotion", "make_motion"]

H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
_LOG2PI = math.log(2 * math.pi)


def cv_model(dt: float, accel_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity transition ``F`` and discrete white-noise acceleration ``Q``."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    Q = Q_discrete_white_noise(dim=2, dt=dt, var=accel_sigma ** 2, block_size=2,
                               order_by_dim=False)
    return F, Q


def static_model(dt: float, static_sigma: float, speed_sigma: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Near-constant-position transition: position random walk, velocity reset to ~0."""
    F = np.diag([1.0, 1.0, 0.0, 0.0])
    Q = np.diag([static_sigma ** 2 * dt, static_sigma ** 2 * dt, speed_sigma ** 2, speed_sigma ** 2])
    return F, Q


def repair_covariance(P: np.ndarray, min_eigenvalue: float = 1e-9) -> tuple[np.ndarray, bool]:
    """Return a symmetric positive definite version of ``P`` and whether it had to change.

    The test is a Cholesky factorisation of ``P`` (symmetric to 1e-9 relative); a failing
    matrix is symmetrised and its eigenvalues clipped to ``min_eigenvalue`` (scaled by the
    largest one). A non-finite matrix cannot be repaired and is returned unchanged with
    ``False``: the caller deletes the track.
    """
    if not np.all(np.isfinite(P)):
        return P, False
    scale = max(float(np.max(np.abs(P))), 1e-300)
    if np.max(np.abs(P - P.T)) <= 1e-9 * scale:
        try:
            np.linalg.cholesky(P)
            return P, False
        except np.linalg.LinAlgError:
            pass
    S = 0.5 * (P + P.T)
    w, V = np.linalg.eigh(S)
    floor = max(min_eigenvalue, 1e-12 * float(max(w.max(), 0.0)))
    w = np.maximum(w, floor)
    return (V * w) @ V.T, True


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
    m = len(zs)
    if m == 0:
        return x.copy(), P.copy(), np.empty(0)
    PHt = P[:, :2]  # P Hᵀ
    S = P[None, :2, :2] + Rs  # (m, 2, 2)
    Sinv = np.linalg.inv(S)
    K = PHt[None] @ Sinv  # (m, 4, 2)
    y = zs - x[:2]  # (m, 2)
    xs = x[None] + np.einsum("mij,mj->mi", K, y)  # (m, 4)
    IKH = np.eye(4)[None] - K @ H[None]
    Ps = IKH @ P[None] @ IKH.transpose(0, 2, 1) + K @ Rs @ K.transpose(0, 2, 1)
    w = np.concatenate(([beta0], betas))
    w = w / w.sum()
    X = np.concatenate((x[None], xs))
    Pc = np.concatenate((P[None], Ps))
    x_post = w @ X
    dX = X - x_post
    P_post = np.einsum("k,kij->ij", w, Pc) + np.einsum("k,ki,kj->ij", w, dX, dX)
    P_post = 0.5 * (P_post + P_post.T)
    det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
    d2 = np.einsum("mi,mij,mj->m", y, Sinv, y)
    loglik = -0.5 * d2 - 0.5 * np.log(det) - _LOG2PI
    return x_post, P_post, loglik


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

    def predict(self, dt: float) -> None:
        F, Q = cv_model(dt, self.accel_sigma)
        self.kf.predict(F=F, Q=Q)
        self._repair()

    def update(self, z: np.ndarray, R: np.ndarray) -> None:
        self.kf.update(np.asarray(z, dtype=np.float64).reshape(-1, 1), R=R)
        self._repair()

    def update_pda(self, zs: np.ndarray, Rs: np.ndarray, beta0: float, betas: np.ndarray,
                   loglik_combined: np.ndarray | None = None) -> None:
        x, P, _ = pda_update(self.x, self.kf.P, zs, Rs, beta0, betas)
        self.kf.x = x.reshape(-1, 1)
        self.kf.P = P
        self._repair()

    def _repair(self) -> None:
        P, changed = repair_covariance(self.kf.P)
        if changed:
            self.kf.P = P
            self.repaired = True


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
        p = 1.0 - math.exp(-self.rate * dt)
        p = min(max(p, 1e-6), 0.5)
        return np.array([[1 - p, p], [p, 1 - p]])

    @property
    def x(self) -> np.ndarray:
        return self.imm.x[:, 0]

    @property
    def P(self) -> np.ndarray:
        return self.imm.P

    @property
    def p_cv(self) -> float:
        return float(self.imm.mu[0])

    def predict(self, dt: float) -> None:
        """IMM prediction; after an unobserved frame the modes do not switch (a coasting
        track keeps walking at its speed instead of drifting towards the static mode)."""
        self.imm.M = self._transition(dt) if self.observed else np.eye(2)
        self.imm._compute_mixing_probabilities()  # filterpy caches cbar/omega from M
        self.cv.F, self.cv.Q = cv_model(dt, self.accel_sigma)
        self.static.F, self.static.Q = static_model(dt, self.static_sigma)
        self.imm.predict()
        self._repair()

    def update(self, z: np.ndarray, R: np.ndarray) -> None:
        for f in (self.cv, self.static):
            f.R = R
        self.imm.update(np.asarray(z, dtype=np.float64).reshape(-1, 1))
        self.observed = True
        self._repair()

    def update_pda(self, zs: np.ndarray, Rs: np.ndarray, beta0: float, betas: np.ndarray,
                   loglik_combined: np.ndarray | None = None) -> None:
        """JPDA update of every mode with the same association probabilities (IMM-JPDA).

        The mode likelihood is ``Λ_r = β₀ + Σ_j β_j N_r(z_j) / N(z_j)``, with ``N_r`` the
        likelihood under mode r and ``N`` under the combined prediction the β's came from:
        with one sure measurement it is the plain IMM likelihood, with none it is flat.
        """
        if loglik_combined is None:
            _, _, loglik_combined = pda_update(self.x, self.imm.P, zs, Rs, beta0, betas)
        logL = np.empty(2)
        for r, f in enumerate((self.cv, self.static)):
            x, P, loglik = pda_update(f.x[:, 0], f.P, zs, Rs, beta0, betas)
            f.x = x.reshape(-1, 1)
            f.P = P
            with np.errstate(divide="ignore"):
                terms = np.concatenate(([math.log(beta0) if beta0 > 0 else -np.inf],
                                        np.log(betas) + loglik - loglik_combined))
            top = terms.max()
            logL[r] = top + math.log(np.exp(terms - top).sum()) if np.isfinite(top) else 0.0
        mu = self.imm.cbar * np.exp(logL - logL.max())
        self.imm.mu = mu / mu.sum()
        self.imm._compute_mixing_probabilities()
        self.imm._compute_state_estimate()
        self.imm.x_post = self.imm.x.copy()
        self.imm.P_post = self.imm.P.copy()
        self.observed = beta0 < 0.5
        self._repair()

    def _repair(self) -> None:
        for f in (self.cv, self.static):
            P, changed = repair_covariance(f.P)
            if changed:
                f.P = P
                self.repaired = True
        P, changed = repair_covariance(self.imm.P)
        if changed:
            self.imm.P = P
            self.repaired = True
        mu = np.clip(self.imm.mu, 1e-6, 1.0)  # keep both modes alive
        self.imm.mu = mu / mu.sum()


def make_motion(z: np.ndarray, R: np.ndarray, *, motion_model: str, accel_sigma: float,
                static_sigma: float, mode_switch_rate: float, initial_speed_sigma: float,
                p_cv: float = 0.5) -> CVMotion | IMMMotion:
    """The motion model of a new track at measurement ``z`` (2,) with covariance ``R``."""
    if motion_model == "cv":
        return CVMotion(z, R, accel_sigma, initial_speed_sigma)
    return IMMMotion(z, R, accel_sigma, static_sigma, mode_switch_rate, initial_speed_sigma, p_cv)
