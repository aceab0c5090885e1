"""PeopleDetector on hand-made scenes: segments, candidates, patterns, truth, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detection import DetectionConfig, DetectionError, PeopleDetector, SegmentBatch
from detection_scenes import scene_frame


def _walk(det, frames=25, pose=(0.0, 0.0, 0.0), seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(frames):
        circles = [(1.0 + 0.08 * k, 1.0, 0.06, 1, 1),  # moving leg
                   (-2.0, 0.5, 0.06, 2, 2),  # static leg
                   (2.0, -2.0, 0.2, 0, 3)]  # a bin (static object)
        f = scene_frame(k, pose, circles, noise=0.005, rng=rng)
        out.append(det.detect(f, pose))
    return out


def test_detector_separates_moving_leg_from_static_things():
    dets = _walk(PeopleDetector())
    last = dets[-1]
    by_class = {s.true_class: s for s in last.segments if s.is_candidate and s.true_class != "so"}
    assert set(by_class) == {"mp", "sp"}
    so = [s.average_pnew for s in last.segments if s.is_candidate and s.true_class == "so"]
    assert so and by_class["mp"].average_pnew > 0.3 > max(so + [by_class["sp"].average_pnew])
    # leg-centre estimate near the true centre (the arc is the near side)
    mp = by_class["mp"]
    assert math.hypot(mp.leg_centre_world[0] - (1.0 + 0.08 * 24), mp.leg_centre_world[1] - 1.0) < 0.03


def test_batch_rows_match_candidates():
    det = PeopleDetector()
    d = _walk(det, frames=12)[-1]
    assert isinstance(d.batch, SegmentBatch)
    cand = [s for s in d.segments if s.is_candidate]
    assert list(d.candidate_index) == [s.index for s in cand]
    assert d.batch.pnew.shape == (len(cand), 5, 10, max(s.n_points for s in cand))
    for row, s in zip(range(len(d.batch)), cand):
        assert d.batch.n_points[row] == s.n_points
        assert d.batch.width[row] == pytest.approx(s.width)
        p = d.batch.pnew[row]
        assert np.isnan(p[:, :, s.n_points:]).all()
        assert np.isfinite(p[:, :, :s.n_points]).all()  # 11 frames back exist after 12 frames
        assert ((p[:, :, :s.n_points] >= 0) & (p[:, :, :s.n_points] <= 1)).all()


def test_first_frame_has_no_lags():
    d = _walk(PeopleDetector(), frames=1)[0]
    assert len(d.batch) > 0 and np.isnan(d.batch.pnew).all()
    assert all(math.isnan(s.average_pnew) for s in d.segments)
