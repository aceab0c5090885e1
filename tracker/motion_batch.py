"""The steps of :mod:`tracker.motion` for all the tracks of a frame at once (DESIGN §7).

The tracker predicts, updates and takes the scan's negative information of every track in
one stacked numpy pass each (and the compiled PDA kernel), then hands the results back to
each track's filterpy objects: the numbers of the per-track methods of
:class:`tracker.motion.CVMotion` / :class:`tracker.motion.IMMMotion` to rounding (tested
track by track against them and filterpy's ``IMMEstimator``).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from tracker.motion import _EYE2, CVMotion, IMMMotion, _pda, cv_model, static_model

__all__ = ["predict_many", "update_pda_many", "miss_update_many", "blend_velocity_many"]


def update_pda_many(motions: Sequence["CVMotion | IMMMotion"], zs: np.ndarray, Rs: np.ndarray,
                    beta0: np.ndarray, betas: np.ndarray, loglik_combined: np.ndarray) -> None:
    """The JPDA update of many tracks in one vectorised pass, without the covariance repair
    (call :func:`tracker.motion.repair_motions`). Each mode of a track takes the PDA
    posterior of its measurements; an IMM's mode likelihood is ``Λ_r = β₀ + Σ_j β_j
    N_r(z_j) / N(z_j)`` (``N_r`` under mode r, ``N`` under the combined prediction the β's came
    from: with one sure measurement the plain IMM likelihood, with none flat), then filterpy's
    mixing probabilities and combined estimate.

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
    products, stacked); the filterpy objects get the results: the numbers of filterpy's own
    ``IMMEstimator.predict`` to rounding (an unobserved track keeps its modes: M = I). The
    tracks share the noise levels (one tracker's).
    """
    imms = [m for m in motions if isinstance(m, IMMMotion)]
    for m in motions:
        if not isinstance(m, IMMMotion):
            m.predict(dt)
    if not imms:
        return
    a0 = imms[0]
    if any(m.accel_sigma != a0.accel_sigma or m.static_sigma != a0.static_sigma for m in imms):
        raise ValueError("predict_many: the tracks' noise levels differ")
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
    ``c̄ = μ M``, ``ω_ij = M_ij μ_i / c̄_j``, ``x = Σ μ_r x_r``, ``P = Σ μ_r (y_r y_rᵀ + P_r)``
    with ``y_r = x_r − x``, stacked."""
    mu = np.array([m.imm.mu for m in imms])  # (T, 2)
    M = np.array([m.imm.M for m in imms])
    cbar = np.einsum("ti,tij->tj", mu, M)
    omega = M * mu[:, :, None] / cbar[:, None, :]
    X = Xn[rows[:, None] + np.arange(2)]  # (T, 2, 4)
    P = Pn[rows[:, None] + np.arange(2)]  # (T, 2, 4, 4)
    x = np.einsum("tr,tri->ti", mu, X)
    y = X - x[:, None]
    Pc = np.einsum("tr,trij->tij", mu, P) + np.einsum("tr,tri,trj->tij", mu, y, y)
    xc = x[..., None]
    for m, cbar_k, omega_k, xc_k, Pc_k in zip(imms, cbar, omega, xc, Pc):
        imm = m.imm
        imm.cbar, imm.omega = cbar_k, omega_k
        imm.x, imm.P = xc_k, Pc_k
        imm.x_post, imm.P_post = xc_k.copy(), Pc_k.copy()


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
