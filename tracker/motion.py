"""Motion models of a person track, built on filterpy (DESIGN §7).

The state is ``x = (x, y, vx, vy)`` in the world frame and the measurement a position,
``z = H x + v`` with ``H = [I 0]``.

* :class:`CVMotion` — a constant-velocity :class:`filterpy.kalman.KalmanFilter` with
  white-noise acceleration (``Q_discrete_white_noise``).
* :class:`IMMMotion` — a :class:`filterpy.kalman.IMMEstimator` over that constant-velocity
  model and a near-constant-position model (velocity forgotten, position random walk);
  the probability of the CV mode says how likely the person is walking.

They hold the filterpy objects of one track; :mod:`tracker.motion_batch` predicts and
updates every track of a frame at once (the JPDA/PDA update, Bar-Shalom & Li: the Gaussian
mixture of the "missed" and the per-measurement posteriors reduced to its first two moments,
by :func:`tracker._filter_kernels.pda_many`) and hands each filterpy object its results.
filterpy 2.0 wants column vectors: every ``x`` is kept as ``(4, 1)``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Sequence

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import IMMEstimator, KalmanFilter

from tracker._filter_kernels import pda_many, spd_certain

__all__ = ["H", "cv_model", "static_model", "repair_covariance",
           "repair_covariances", "repair_motions", "CVMotion", "IMMMotion", "make_motion"]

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
    (:func:`tracker._filter_kernels.spd_certain`) decides every matrix whose answer is certain
    (not finite or not symmetric: fails; every Cholesky pivot far above rounding: passes);
    LAPACK decides the rest."""
    sure = spd_certain(np.ascontiguousarray(Ps, dtype=np.float64))
    ok = sure == 1
    for k in np.flatnonzero(sure == 2):
        try:
            np.linalg.cholesky(Ps[k])
            ok[k] = True
        except np.linalg.LinAlgError:
            pass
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


def _pda(x: np.ndarray, P: np.ndarray, zs: np.ndarray, Rs: np.ndarray,
         w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PDA update of N Gaussians x (N, 4), P (N, 4, 4), each with its own measurements
    zs (N, m, 2), Rs (N, m, 2, 2) and normalised weights w (N, m + 1) (missed first; a
    zero weight pads a short measurement list): :func:`tracker._filter_kernels.pda_many`."""
    f64 = np.ascontiguousarray
    return pda_many(f64(x, dtype=np.float64), f64(P, dtype=np.float64),
                    f64(zs, dtype=np.float64), f64(Rs, dtype=np.float64),
                    f64(w, dtype=np.float64))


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

    def predict(self, dt: float) -> None:
        """filterpy's predict (no covariance repair: :func:`repair_motions`)."""
        F, Q = cv_model(dt, self.accel_sigma)
        self.kf.predict(F=F, Q=Q)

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

    def covariances(self) -> list[np.ndarray]:
        """The covariances the repair watches: each mode's and the combined one."""
        return [self.cv.P, self.static.P, self.imm.P]

    def set_covariance(self, k: int, P: np.ndarray) -> None:
        if k == 2:
            self.imm.P = P
        else:
            (self.cv, self.static)[k].P = P


def repair_motions(motions: Sequence[CVMotion | IMMMotion]) -> None:
    """Repair the covariances of many tracks' motion models at once (:func:`repair_covariances`:
    one batched Cholesky test, eigenvalue clipping only where it fails); flags ``repaired``."""
    if not motions:
        return
    mats = [m.covariances() for m in motions]
    stack = np.array([P for ms in mats for P in ms])
    if stack.dtype == np.float64 and (spd_certain(stack) == 1).all():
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
        mu = np.clip(np.array([m.imm.mu for m in imms]), 1e-6, 1.0)
        mu /= mu.sum(axis=1, keepdims=True)
        for m, row in zip(imms, mu):
            m.imm.mu = row


def make_motion(z: np.ndarray, R: np.ndarray, *, motion_model: str, accel_sigma: float,
                static_sigma: float, mode_switch_rate: float, initial_speed_sigma: float,
                p_cv: float = 0.5) -> CVMotion | IMMMotion:
    """The motion model of a new track at measurement ``z`` (2,) with covariance ``R``."""
    if motion_model == "cv":
        return CVMotion(z, R, accel_sigma, initial_speed_sigma)
    return IMMMotion(z, R, accel_sigma, static_sigma, mode_switch_rate, initial_speed_sigma, p_cv)
