"""Gating of person candidates by Mahalanobis distance with a χ² bound (DESIGN §7).

For track t with predicted position covariance ``P_t[:2, :2]`` and candidate j with
``z_j, R_j``: innovation ``y_tj = z_j − H x_t``, ``S_tj = H P_t Hᵀ + R_j``,
``d²_tj = y_tjᵀ S_tj⁻¹ y_tj``; the pair is gated when ``d²_tj ≤ χ²₂(P_G)``.
Vectorised over all pairs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

__all__ = ["Gate", "gate_threshold", "gate"]

_LOG2PI = math.log(2 * math.pi)


def gate_threshold(gate_probability: float, dim: int = 2) -> float:
    """The χ² quantile ``χ²_dim(P_G)``: a true measurement falls inside with probability P_G."""
    return float(chi2.ppf(gate_probability, dim))


@dataclass(frozen=True, eq=False)
class Gate:
    """Gating of T tracks against M candidates.

    ``d2`` (T, M) squared Mahalanobis distances, ``loglik`` (T, M) ``log N(z_j; H x_t, S_tj)``,
    ``inside`` (T, M) bool, ``threshold`` the χ² bound.
    """

    d2: np.ndarray
    loglik: np.ndarray
    inside: np.ndarray
    threshold: float


def gate(x: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray, threshold: float) -> Gate:
    """Gate predicted tracks ``x`` (T, 4), ``P`` (T, 4, 4) against candidates ``z`` (M, 2), ``R`` (M, 2, 2)."""
    T, M = len(x), len(z)
    if T == 0 or M == 0:
        e = np.zeros((T, M))
        return Gate(e, np.full((T, M), -np.inf), np.zeros((T, M), bool), threshold)
    y = z[None, :, :] - x[:, None, :2]  # (T, M, 2)
    S = P[:, None, :2, :2] + R[None, :, :, :]  # (T, M, 2, 2)
    a, b, c, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
    det = a * d - b * c
    y0, y1 = y[..., 0], y[..., 1]
    d2 = (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / det
    loglik = -0.5 * d2 - 0.5 * np.log(det) - _LOG2PI
    return Gate(d2, loglik, d2 <= threshold, threshold)
