"""Plain implementations written from the equations: the oracles of the tracker's compiled and
stacked code (they live here, not beside the fast code)."""

from __future__ import annotations

import itertools
import math

import numpy as np

from tracker.leg_association import LegOptions, frontier_width

LOG2PI = math.log(2 * math.pi)


def gauss_logpdf(y: np.ndarray, S: np.ndarray) -> float:
    """log N(y; 0, S) of one 2-vector."""
    return float(-0.5 * y @ np.linalg.solve(S, y) - 0.5 * math.log(np.linalg.det(S)) - LOG2PI)


def leg_options(xy, centres, covariances, leg_spread, pair_sigma, p_leg, clutter_density,
                threshold, max_separation, prune=0.0, log_prior=None, stride_scale=4.0):
    """The options of :func:`tracker.leg_association.leg_options`, one by one from its module
    docstring: lone leg i of track t when ``d²(l_i − ĉ_t; P_t + Σ_leg + R_pair) ≤ threshold``
    with ``w = 2p(1 − p) N(l_i; ĉ_t, P_t + Σ_leg + R_pair) / λ``; a pair of such legs at most
    ``max_separation`` apart with ``w = 2p² N(m; ĉ_t, P_t + R_pair) N(l_i − l_j; 0, Σ_s) / λ²``;
    kept when ``w ≥ prune·(1 − p)²``. Returns a list of (track, legs, z, R, loglik, logw)."""
    T, n = len(centres), len(xy)
    p = np.broadcast_to(np.asarray(p_leg, dtype=float), (T,))
    Rp = np.eye(2) * pair_sigma ** 2
    out = []
    for t in range(T):
        S1 = covariances[t] + leg_spread[t] + Rp
        prior = 0.0 if log_prior is None else float(log_prior[t])
        inside = [i for i in range(n)
                  if (xy[i] - centres[t]) @ np.linalg.solve(S1, xy[i] - centres[t]) <= threshold]
        opts = []
        for i in inside:
            ll = gauss_logpdf(xy[i] - centres[t], S1)
            opts.append(((i, -1), xy[i], leg_spread[t] + Rp, ll,
                         math.log(2 * p[t] * (1 - p[t])) + ll - math.log(clutter_density) + prior))
        for i, j in itertools.combinations(inside, 2):
            if math.dist(xy[i], xy[j]) > max_separation:
                continue
            mid = 0.5 * (xy[i] + xy[j])
            ll = gauss_logpdf(mid - centres[t], covariances[t] + Rp)
            ls = gauss_logpdf(xy[i] - xy[j], stride_scale * leg_spread[t])
            opts.append(((i, j), mid, Rp, ll,
                         math.log(2 * p[t] ** 2) + ll + ls - 2 * math.log(clutter_density) + prior))
        for legs, z, R, ll, lw in opts:
            if prune <= 0 or lw >= math.log((1 - p[t]) ** 2 * prune):
                out.append((t, legs, z, R, ll, lw))
    return out


def brute_force_marginals(opt: LegOptions, n_tracks: int) -> tuple[np.ndarray, np.ndarray]:
    """Leg-level JPDA marginals by every joint event of all tracks at once (exponential)."""
    per = [[-1] + list(np.flatnonzero(opt.track == t)) for t in range(n_tracks)]
    w = np.exp(opt.logw)
    beta, beta0, total = np.zeros(opt.size), np.zeros(n_tracks), 0.0
    for event in itertools.product(*per):
        used = [int(x) for k in event if k >= 0 for x in opt.legs[k] if x >= 0]
        if len(used) != len(set(used)):
            continue
        p = 1.0
        for t, k in enumerate(event):
            p *= opt.w0[t] if k < 0 else w[k]
        total += p
        for t, k in enumerate(event):
            if k < 0:
                beta0[t] += p
            else:
                beta[k] += p
    return beta / total, beta0 / total


def bounded_keep(masks: list[list[int]], order: list, max_events: int) -> int:
    """The most options per track (fewer than the most any has) whose frontier keeps the
    programme within ``max_events`` states, by trying every count from the top down."""
    keep = max(len(m) for m in masks)
    while keep > 1:
        keep -= 1
        if 2.0 ** frontier_width([[m[i] for i in q[:keep]] for m, q in zip(masks, order)]) <= max_events:
            return keep
    return 1


def pda(x, P, zs, Rs, w):
    """PDA update of Gaussians x (N, 4), P (N, 4, 4) with measurements zs (N, m, 2), Rs
    (N, m, 2, 2), weights w (N, m + 1) (missed first), one by one: each measurement's Kalman
    posterior (Joseph form), the mixture reduced to its mean and covariance, and
    ``log N(z; H x, H P Hᵀ + R)``."""
    H = np.eye(2, 4)
    N, m = zs.shape[:2]
    xo, Po, ll = np.empty((N, 4)), np.empty((N, 4, 4)), np.empty((N, m))
    for n in range(N):
        xs, Ps = [x[n]], [P[n]]
        for k in range(m):
            S = H @ P[n] @ H.T + Rs[n, k]
            K = P[n] @ H.T @ np.linalg.inv(S)
            y = zs[n, k] - H @ x[n]
            IKH = np.eye(4) - K @ H
            xs.append(x[n] + K @ y)
            Ps.append(IKH @ P[n] @ IKH.T + K @ Rs[n, k] @ K.T)
            ll[n, k] = gauss_logpdf(y, S)
        xo[n] = sum(wk * xk for wk, xk in zip(w[n], xs))
        Po[n] = sum(wk * (Pk + np.outer(xk - xo[n], xk - xo[n])) for wk, xk, Pk in zip(w[n], xs, Ps))
    return xo, Po, ll


def spd(P: np.ndarray) -> bool:
    """The covariance test of :func:`tracker.motion.repair_covariance`: finite, symmetric to
    1e-9 of the largest entry, and LAPACK's Cholesky succeeds."""
    if not np.isfinite(P).all():
        return False
    scale = max(float(np.abs(P).max()), 1e-300)
    if np.abs(P - P.T).max() > 1e-9 * scale:
        return False
    try:
        np.linalg.cholesky(P)
        return True
    except np.linalg.LinAlgError:
        return False


def miss_likelihood(view, points, p_detect, margin, half_width, n_rays=5):
    """ℓ = 1 − P_D f and the hidden fraction h of :func:`tracker.visibility.miss_likelihood`,
    point by point and ray by ray: the nearest beam in bearing of each ray (none beyond
    ``view.max_gap``), free when it returns more than ``margin`` beyond the point, hidden when
    more than ``margin`` short of it."""
    offsets = np.linspace(-half_width, half_width, n_rays) if n_rays > 1 else np.zeros(1)
    pd = np.broadcast_to(np.asarray(p_detect, dtype=float), (len(points),))
    ell, hid = np.empty(len(points)), np.empty(len(points))
    for k, p in enumerate(points):
        d = p - view.origin
        r = math.hypot(*d)
        free = hidden = 0
        for o in offsets:
            phi = math.atan2(d[1], d[0]) + math.atan2(o, max(r, 1e-6))
            if not len(view.bearing):
                continue
            gaps = np.abs((view.bearing - phi + math.pi) % (2 * math.pi) - math.pi)
            i = int(np.argmin(gaps))
            if gaps[i] > view.max_gap:
                continue
            rho = view.ranges[i]
            free += rho > r + margin
            hidden += rho < r - margin
        ell[k] = 1 - pd[k] * free / len(offsets)
        hid[k] = hidden / len(offsets)
    return ell, hid


def predict(m, dt: float) -> None:
    """One track's prediction by filterpy itself (an IMM after a frame without a likely
    measurement keeps its modes: M = I), then the covariance repair."""
    from tracker.motion import CVMotion, cv_model, repair_motions, static_model

    if isinstance(m, CVMotion):
        m.predict(dt)
    else:
        m.imm.M = m._transition(dt) if m.observed else np.eye(2)
        m.imm._compute_mixing_probabilities()  # filterpy caches cbar / omega from M
        m.cv.F, m.cv.Q = cv_model(dt, m.accel_sigma)
        m.static.F, m.static.Q = static_model(dt, m.static_sigma)
        m.imm.predict()
    repair_motions([m])


def update(m, z: np.ndarray, R: np.ndarray) -> None:
    """One measurement by filterpy's own update."""
    from tracker.motion import CVMotion

    z = np.asarray(z, dtype=float).reshape(-1, 1)
    if isinstance(m, CVMotion):
        m.kf.update(z, R=R)
    else:
        m.cv.R = m.static.R = R
        m.imm.update(z)
        m.observed = True


def update_pda(m, zs, Rs, beta0: float, betas, loglik_combined=None) -> None:
    """One track's JPDA update from the equations: every mode's PDA posterior (:func:`pda`),
    the IMM mode likelihood ``Λ_r = β₀ + Σ_j β_j N_r(z_j) / N(z_j)``, then filterpy's mixing
    probabilities and combined estimate; the covariance repair."""
    from tracker.motion import CVMotion, repair_motions

    w = np.concatenate(([beta0], betas))[None] / (beta0 + np.sum(betas))
    if isinstance(m, CVMotion):
        if len(zs):
            x, P, _ = pda(m.kf.x[:, 0][None], m.kf.P[None], zs[None], Rs[None], w)
            m.kf.x, m.kf.P = x[0].reshape(-1, 1), P[0]
        repair_motions([m])
        return
    mu = m.imm.cbar.copy()
    if len(zs):
        if loglik_combined is None:
            loglik_combined = pda(m.x[None], m.imm.P[None], zs[None], Rs[None], w)[2][0]
        for r, f in enumerate((m.cv, m.static)):
            x, P, ll = pda(f.x[:, 0][None], f.P[None], zs[None], Rs[None], w)
            f.x, f.P = x[0].reshape(-1, 1), P[0]
            mu[r] *= beta0 + np.sum(np.asarray(betas) * np.exp(ll[0] - loglik_combined))
    m.imm.mu = mu / mu.sum()
    m.imm._compute_mixing_probabilities()
    m.imm._compute_state_estimate()
    m.imm.x_post, m.imm.P_post = m.imm.x.copy(), m.imm.P.copy()
    m.observed = beta0 < 0.5
    repair_motions([m])
