"""Scan-based occlusion reasoning: what the laser scan says about a missed track (issue 7).

A track with no measurement in a frame is either hidden (something closer to the sensor
blocks every beam through it) or absent (the beams through it pass well beyond it: nobody
is there — negative information). :class:`ScanView` holds one frame's beams in the world
frame as seen from the sensor; :func:`miss_likelihood` gives, for points, the likelihood of
*not* detecting a person standing there,

    ℓ(p) = 1 − P_D · f(p),

where f(p) is the fraction of the beams across the person's width (``half_width`` either
side of p) that return more than ``margin`` beyond p. :func:`negative_update` applies it to
the motion models of missed tracks: every mode's Gaussian is represented by a fixed set
of whitened samples, re-weighted by ℓ and moment-matched back (the posterior of a miss,
p(x | no detection) ∝ ℓ(x)·N(x; x̂, P)), and an IMM's mode probabilities are multiplied by
each mode's mean ℓ. The prediction of a hidden walker thus moves into the shadow that can
hide it; a track in plain view keeps its shape and is flagged as *seen empty*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Sequence

import numpy as np

from tracker._filter_kernels import ray_fractions
from tracker.errors import TrackerError

__all__ = ["ScanView", "hidden_fraction", "miss_likelihood", "negative_update",
           "polar_of_merged", "whitened_samples"]


@dataclass(frozen=True, eq=False)
class ScanView:
    """One frame's laser returns as seen from one sensor position, in the world frame.

    Attributes
    ----------
    origin : (2,) sensor position (world frame, m).
    bearing : (n,) beam bearings (world frame, rad, in [−π, π)), sorted.
    ranges : (n,) ranges from ``origin`` (m); NaN = no return (no information).
    max_gap : largest bearing gap (rad) between a point and its beam; beyond it (outside
        the field of view) the scan says nothing.
    """

    origin: np.ndarray
    bearing: np.ndarray
    ranges: np.ndarray
    max_gap: float = math.radians(2.0)

    @classmethod
    def from_polar(cls, origin: Sequence[float], bearing: Any, ranges: Any,
                   max_gap: float = math.radians(2.0)) -> "ScanView":
        """A view from world-frame bearings and ranges (any order; NaN / inf ranges: no
        return)."""
        o = np.asarray(origin, dtype=np.float64).reshape(-1)
        b = np.asarray(bearing, dtype=np.float64).reshape(-1)
        r = np.asarray(ranges, dtype=np.float64).reshape(-1)
        if o.shape != (2,) or not np.all(np.isfinite(o)):
            raise TrackerError(f"tracker: field 'scan.origin': {origin!r} is not a finite (x, y)")
        if b.shape != r.shape:
            raise TrackerError(f"tracker: field 'scan.ranges': {r.shape[0]} ranges for "
                               f"{b.shape[0]} bearings")
        if not np.all(np.isfinite(b)):
            raise TrackerError("tracker: field 'scan.bearing': not finite")
        r = np.where(np.isfinite(r) & (r >= 0), r, np.nan)
        b = _wrap(b)
        order = np.argsort(b, kind="stable")
        return cls(o, b[order], r[order], float(max_gap))

    @classmethod
    def from_merged(cls, merged: Any, pose: Sequence[float]) -> "ScanView":
        """The view of a :class:`recordings.model.MergedScan` (robot frame, ranges from the
        robot origin) taken at robot ``pose`` (x, y, θ) in the world frame."""
        return cls.from_polar(*polar_of_merged(merged, pose))


def polar_of_merged(merged: Any, pose: Sequence[float]) -> tuple[tuple[float, float], np.ndarray, np.ndarray]:
    """What :meth:`ScanView.from_polar` takes for a merged scan seen from robot ``pose``:
    the robot position, world-frame bearings and ranges (NaN where no beam returned)."""
    x, y, th = (float(v) for v in pose)
    ranges = np.where(np.asarray(merged.valid), np.asarray(merged.ranges, dtype=np.float64), np.nan)
    return (x, y), np.asarray(merged.bearing, dtype=np.float64) + th, ranges


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles into [−π, π)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def _ray_bearings(view: ScanView, points: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World bearings (k, o) of the rays to ``points`` (k, 2) shifted sideways by ``offsets``
    (o,) metres at the point's range (not wrapped), and the points' ranges (k,)."""
    d = points - view.origin
    r = np.hypot(d[:, 0], d[:, 1])
    phi = np.arctan2(d[:, 1], d[:, 0])[:, None] + np.arctan2(offsets[None, :],
                                                            np.maximum(r, 1e-6)[:, None])
    return phi, r


@lru_cache(maxsize=16)
def _offsets(half_width: float, n_rays: int) -> np.ndarray:
    """The sideways offsets (m) of the rays across a point (cached, read-only)."""
    o = np.linspace(-half_width, half_width, n_rays) if n_rays > 1 else np.zeros(1)
    o.flags.writeable = False
    return o


def miss_likelihood(view: ScanView, points: np.ndarray, p_detect: float, margin: float,
                    half_width: float, n_rays: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """ℓ(p) = 1 − P_D·f(p) of not detecting a person at each of ``points`` (k, 2), and the
    fraction h(p) of the rays across it that return more than ``margin`` short of it
    (hidden).

    f(p) is the fraction of ``n_rays`` rays spread over ±``half_width`` (m) across the
    point that return more than ``margin`` beyond it. A ray returning near the point, or
    with no return, says nothing.
    """
    offsets = _offsets(float(half_width), int(n_rays))
    # the rays' bearings, then one compiled pass for the beam lookup and the two fractions
    phi, r = _ray_bearings(view, points, offsets)
    free, hidden = ray_fractions(view.bearing, view.ranges, float(view.max_gap), phi, r,
                                 float(margin))
    return 1.0 - np.asarray(p_detect) * free, hidden


def whitened_samples(n: int, dim: int = 4, seed: int = 0) -> np.ndarray:
    """``n`` fixed samples (n, dim) with sample mean exactly 0 and covariance exactly I
    (a seeded normal draw, centred and whitened): a uniform weighting leaves a Gaussian
    unchanged to rounding."""
    u = np.random.default_rng(seed).standard_normal((n, dim))
    u -= u.mean(axis=0)
    C = u.T @ u / n
    L = np.linalg.cholesky(C)
    return np.linalg.solve(L, u.T).T


def negative_update(means: np.ndarray, covs: np.ndarray, view: ScanView, samples: np.ndarray,
                    p_detect: float, margin: float, half_width: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The miss posterior of K Gaussians (means (K, 4), covs (K, 4, 4); position first).

    Each Gaussian is represented by ``x̂ + L u`` over the whitened ``samples`` u (N, 4)
    (``P = L Lᵀ``); the weights ℓ(x̂ + L u) (:func:`miss_likelihood`) give the moment-matched
    posterior ``x̂ + L μ_w``, ``L C_w Lᵀ`` (μ_w, C_w: weighted mean / covariance of u).

    Returns
    -------
    means, covs : the posterior moments.
    likelihood : (K,) the mean weight (the likelihood of the miss under each Gaussian).
    hidden : (K,) the posterior mass of rays blocked short of the track.
    """
    K = means.shape[0]
    if K == 0:
        return means, covs, np.zeros(0), np.zeros(0)
    S = 0.5 * (covs + covs.swapaxes(-1, -2))
    w_, V = np.linalg.eigh(S)
    L = V * np.sqrt(np.maximum(w_, 0.0))[:, None, :]  # L Lᵀ = P, also for PSD P
    pts = means[:, None, :] + np.einsum("kij,nj->kni", L, samples)  # (K, N, 4)
    pd = np.asarray(p_detect, dtype=np.float64)
    if pd.shape != (K,):
        pd = np.broadcast_to(pd, (K,))
    ell, hid = miss_likelihood(view, pts[..., :2].reshape(-1, 2),
                               np.repeat(pd, samples.shape[0]), margin, half_width)
    ell = ell.reshape(K, -1)
    hid = hid.reshape(K, -1)
    total = ell.sum(axis=1)
    wn = ell / total[:, None]
    mu = wn @ samples  # (K, 4)
    du = samples[None, :, :] - mu[:, None, :]
    C = np.einsum("kn,kni,knj->kij", wn, du, du)
    new_means = means + np.einsum("kij,kj->ki", L, mu)
    new_covs = np.einsum("kij,kjl,kml->kim", L, C, L)
    new_covs = 0.5 * (new_covs + new_covs.swapaxes(-1, -2))
    return new_means, new_covs, total / samples.shape[0], (wn * hid).sum(axis=1)


def hidden_fraction(view: ScanView, centres: np.ndarray, covariances: np.ndarray,
                    samples: np.ndarray, margin: float, half_width: float) -> np.ndarray:
    """For T predicted positions (centres (T, 2), covariances (T, 2, 2)), the mean fraction
    of the rays through the samples ``c + L u`` (``u`` the first two columns of
    ``samples``) that return more than ``margin`` short of them: how much of each track's
    prediction something closer hides from the sensor."""
    T = centres.shape[0]
    if T == 0:
        return np.zeros(0)
    S = 0.5 * (covariances + covariances.swapaxes(-1, -2))
    w_, V = np.linalg.eigh(S)
    L = V * np.sqrt(np.maximum(w_, 0.0))[:, None, :]
    pts = centres[:, None, :] + np.einsum("kij,nj->kni", L, samples[:, :2])
    _, hid = miss_likelihood(view, pts.reshape(-1, 2), 0.0, margin, half_width)
    hid = hid.reshape(T, -1)
    return hid.mean(axis=1)
