"""Segmentation at range jumps (paper §3): reference loop vs the vectorized code, edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from detection import DetectionError
from detection.segmentation import segment_scan


def reference_segments(r, valid, wraps, thr):
    """Straight from the text: walk the beams, open a new segment at a jump or after an
    invalid beam; join the last and the first segment when the scan wraps and they touch."""
    n = len(r)
    segs, cur = [], []
    for i in range(n):
        if not valid[i]:
            if cur:
                segs.append(cur)
            cur = []
            continue
        if cur and abs(r[i] - r[cur[-1]]) > thr:
            segs.append(cur)
            cur = []
        cur.append(i)
    if cur:
        segs.append(cur)
    if wraps and len(segs) > 1 and segs[0][0] == 0 and segs[-1][-1] == n - 1 \
            and abs(r[0] - r[n - 1]) <= thr:
        segs = segs[1:-1] + [segs[-1] + segs[0]]
    return segs


def _as_lists(s):
    return [s.beams_of(m).tolist() for m in range(len(s))]


@pytest.mark.parametrize("seed", range(40))
def test_matches_reference_on_random_scans(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    # piecewise-constant ranges with small noise, some jumps, some invalid beams
    r = np.repeat(rng.uniform(0.5, 5, size=n), 1) + rng.normal(0, 0.03, n)
    r = np.where(rng.random(n) < 0.7, np.maximum.accumulate(np.ones(n)) * r[0] + rng.normal(0, .05, n), r)
    valid = rng.random(n) > 0.15
    wraps = bool(seed % 2)
    s = segment_scan(np.where(valid, r, np.nan), valid, wraps=wraps, jump_threshold=0.15)
    assert _as_lists(s) == reference_segments(r, valid, wraps, 0.15)
    assert s.n_points.sum() == valid.sum()
    assert (s.offsets[1:] - s.offsets[:-1] == s.n_points).all()


def test_wrap_around_joins_last_and_first_beams():
    r = np.array([1.0, 1.0, 3.0, 3.0, 3.0, 1.0, 1.0])
    v = np.ones(7, bool)
    s = segment_scan(r, v, wraps=True, jump_threshold=0.15)
    assert _as_lists(s) == [[2, 3, 4], [5, 6, 0, 1]]
    assert (s.first_beam[1], s.last_beam[1]) == (5, 1)
    s2 = segment_scan(r, v, wraps=False, jump_threshold=0.15)
    assert _as_lists(s2) == [[0, 1], [2, 3, 4], [5, 6]]


def test_full_ring_is_one_segment():
    s = segment_scan(np.full(10, 2.0), np.ones(10, bool), wraps=True, jump_threshold=0.15)
    assert _as_lists(s) == [list(range(10))]


def test_invalid_beam_ends_a_segment_and_single_beam_segment():
    r = np.array([1.0, 1.0, np.nan, 1.0, 5.0, 1.0])
    v = np.isfinite(r)
    s = segment_scan(r, v, wraps=False, jump_threshold=0.15)
    assert _as_lists(s) == [[0, 1], [3], [4], [5]]
    assert s.n_points.tolist() == [2, 1, 1, 1]


def test_no_valid_beam_gives_no_segment():
    s = segment_scan(np.full(5, np.nan), np.zeros(5, bool), wraps=True, jump_threshold=0.15)
    assert len(s) == 0 and s.beams.size == 0 and s.offsets.tolist() == [0]
    assert len(segment_scan(np.zeros(0), np.zeros(0, bool), wraps=False, jump_threshold=.15)) == 0


def test_bad_input():
    with pytest.raises(DetectionError, match="field 'ranges'"):
        segment_scan(np.ones(3), np.ones(4, bool), wraps=False, jump_threshold=0.15)
    with pytest.raises(DetectionError, match="jump_threshold"):
        segment_scan(np.ones(3), np.ones(3, bool), wraps=False, jump_threshold=0)
    with pytest.raises(DetectionError, match="non-finite"):
        segment_scan(np.array([1.0, np.inf]), np.ones(2, bool), wraps=False, jump_threshold=0.1)
