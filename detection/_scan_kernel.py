"""Compiled segmentation and segment features (paper §3; :mod:`detection.segmentation`,
:mod:`detection.features`): one pass over the beams each."""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["segment", "features"]


@numba.njit(cache=True, nogil=True)
def segment(r, v, wraps, thr):  # pragma: no cover - compiled
    """(status, first, last, n_points, beams, offsets) of the runs of valid beams whose
    consecutive ranges differ by at most ``thr`` (with ``wraps``, beam n − 1 neighbours beam
    0); status 1 when a valid beam has a non-finite range."""
    n = r.shape[0]
    none = np.zeros(0, np.int64)
    any_valid = False
    for i in range(n):
        if v[i]:
            any_valid = True
            if not math.isfinite(r[i]):
                return 1, none, none, none, none, np.zeros(1, np.int64)
    if not any_valid:
        return 0, none, none, none, none, np.zeros(1, np.int64)
    link = np.empty(max(n - 1, 0), np.bool_)  # beams i and i + 1 in one segment
    all_linked = True
    for i in range(n - 1):
        link[i] = v[i] and v[i + 1] and abs(r[i + 1] - r[i]) <= thr
        all_linked = all_linked and link[i]
    wrap_link = wraps and n > 1 and v[n - 1] and v[0] and abs(r[0] - r[n - 1]) <= thr
    if wrap_link and all_linked:  # one closed ring of beams
        return (0, np.zeros(1, np.int64), np.full(1, n - 1, np.int64), np.full(1, n, np.int64),
                np.arange(n), np.array([0, n]))
    first = np.empty(n, np.int64)
    last = np.empty(n, np.int64)
    K = L = 0
    for i in range(n):
        if v[i] and (i == 0 or not link[i - 1]):
            first[K] = i
            K += 1
        if v[i] and (i == n - 1 or not link[i]):
            last[L] = i
            L += 1
    first, last = first[:K].copy(), last[:K].copy()
    if wrap_link:  # the run ending at n − 1 continues with the run starting at 0 (K >= 2)
        first = np.concatenate((first[1:K - 1], first[K - 1:]))
        last = np.concatenate((last[1:K - 1], last[:1]))
        K -= 1
    n_points = np.where(last >= first, last - first + 1, last + n - first + 1)
    offsets = np.zeros(K + 1, np.int64)
    offsets[1:] = np.cumsum(n_points)
    beams = np.empty(offsets[K], np.int64)
    for m in range(K):
        for q in range(n_points[m]):
            beams[offsets[m] + q] = (first[m] + q) % n
    return 0, first, last, n_points, beams, offsets


@numba.njit(cache=True, nogil=True)
def features(xy, ranges, first, last, beams, offsets, wraps, leg_lo, leg_hi):  # pragma: no cover - compiled
    """(width, gap, centroid, leg_centre) of every segment, as :mod:`detection.features`
    defines them."""
    M = first.shape[0]
    width = np.empty(M)
    gap = np.empty(M)
    centroid = np.zeros((M, 2))
    leg = np.empty((M, 2))
    for m in range(M):
        width[m] = math.hypot(xy[first[m], 0] - xy[last[m], 0], xy[first[m], 1] - xy[last[m], 1])
        if wraps:
            left = abs(ranges[first[m]] - ranges[last[(m - 1) % M]])
            right = abs(ranges[last[m]] - ranges[first[(m + 1) % M]])
        else:
            left = abs(ranges[first[m]] - ranges[last[m - 1]]) if m > 0 else np.nan
            right = abs(ranges[last[m]] - ranges[first[m + 1]]) if m < M - 1 else np.nan
        g = left if math.isnan(right) else (right if math.isnan(left) else max(left, right))
        gap[m] = 0.0 if math.isnan(g) else g
        for p in range(offsets[m], offsets[m + 1]):
            centroid[m, 0] += xy[beams[p], 0]
            centroid[m, 1] += xy[beams[p], 1]
        n = offsets[m + 1] - offsets[m]
        cx, cy = centroid[m, 0] / n, centroid[m, 1] / n
        centroid[m, 0], centroid[m, 1] = cx, cy
        rho = min(max(width[m] / 2.0, leg_lo), leg_hi)
        norm = math.hypot(cx, cy)
        push = (math.pi / 4.0) * rho / (norm if norm > 0 else 1.0)
        leg[m, 0], leg[m, 1] = cx + push * cx, cy + push * cy
    return width, gap, centroid, leg
