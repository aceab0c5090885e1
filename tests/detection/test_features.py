"""Segment features (paper §3): nPoints, width, gap, centroid, leg centre vs a reference loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detection.features import segment_features
from detection.segmentation import segment_scan


def reference_features(segs, xy, wraps):
    """Paper §3 word for word: nPoints = |S|, width = ‖s_1 − s_n‖, gap = max of the range
    differences |‖s_1^m‖ − ‖s_n^{m−1}‖| and |‖s_n^m‖ − ‖s_1^{m+1}‖|."""
    M = len(segs)
    out = []
    for m, S in enumerate(segs):
        pts = [xy[i] for i in S]
        norm = lambda p: math.hypot(p[0], p[1])  # noqa: E731
        width = math.dist(pts[0], pts[-1])
        diffs = []
        if m > 0 or (wraps and M > 1) or (wraps and M == 1):
            prev = segs[m - 1]
            diffs.append(abs(norm(pts[0]) - norm(xy[prev[-1]])))
        if m < M - 1 or wraps:
            nxt = segs[(m + 1) % M]
            diffs.append(abs(norm(pts[-1]) - norm(xy[nxt[0]])))
        gap = max(diffs) if diffs else 0.0
        cx = sum(p[0] for p in pts) / len(pts)
        cy = sum(p[1] for p in pts) / len(pts)
        out.append((len(S), width, gap, cx, cy))
    return out


@pytest.mark.parametrize("seed", range(20))
def test_features_match_reference(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 80))
    ang = np.linspace(-math.pi, math.pi, n, endpoint=False)
    r = rng.choice([1.0, 1.5, 3.0], size=n) + rng.normal(0, 0.02, n)
    valid = rng.random(n) > 0.1
    xy = np.column_stack((r * np.cos(ang), r * np.sin(ang)))
    wraps = bool(seed % 2)
    s = segment_scan(np.where(valid, r, np.nan), valid, wraps=wraps, jump_threshold=0.15)
    f = segment_features(s, xy, r, wraps=wraps)
    ref = reference_features([s.beams_of(m).tolist() for m in range(len(s))], xy, wraps)
    assert len(f) == len(ref)
    for m, (k, w, g, cx, cy) in enumerate(ref):
        assert f.n_points[m] == k
        assert f.width[m] == pytest.approx(w, abs=1e-12)
        assert f.gap[m] == pytest.approx(g, abs=1e-12)
        assert f.centroid[m] == pytest.approx([cx, cy], abs=1e-12)


def test_leg_centre_of_a_circle_arc():
    # a leg of radius 6 cm at 2 m seen from the origin with 0.5° beams
    cx, rad = 2.0, 0.06
    ang = np.radians(np.arange(-3, 3.01, 0.5))
    t = cx * np.cos(ang) - np.sqrt(rad ** 2 - (cx * np.sin(ang)) ** 2 + 0j)
    hit = np.isreal(t) & (np.abs(t.imag) < 1e-12)
    ang, t = ang[hit], t[hit].real
    xy = np.column_stack((t * np.cos(ang), t * np.sin(ang)))
    s = segment_scan(t, np.ones(t.size, bool), wraps=False, jump_threshold=0.15)
    f = segment_features(s, xy, t, wraps=False)
    assert len(f) == 1
    assert f.centroid[0, 0] < cx - 0.03  # the arc is the near side
    assert math.dist(f.leg_centre[0], (cx, 0.0)) < 0.015


def test_single_point_segment():
    xy = np.array([[1.0, 0.0]])
    s = segment_scan(np.array([1.0]), np.array([True]), wraps=False, jump_threshold=0.15)
    f = segment_features(s, xy, np.array([1.0]), wraps=False)
    assert f.n_points.tolist() == [1] and f.width.tolist() == [0.0] and f.gap.tolist() == [0.0]
    assert f.leg_centre[0] == pytest.approx([1.0 + math.pi / 4 * 0.03, 0.0])
