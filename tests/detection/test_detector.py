"""PeopleDetector on hand-made scenes: segments, candidates, patterns, truth, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detection import DetectionConfig, DetectionError, PeopleDetector, SegmentBatch
from .detection_scenes import scene_frame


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


def test_true_class_majority_vectorized_matches_per_segment():
    from detection.segmentation import segment_scan
    from detection.truth import _majority, segment_true_class
    rng = np.random.default_rng(3)
    r = rng.choice([1.0, 2.0, 3.0], 200)
    s = segment_scan(r, np.ones(200, bool), wraps=True, jump_threshold=0.15)
    cls = rng.choice([-1, 0, 1, 2], 200, p=[0.1, 0.4, 0.3, 0.2])
    assert _majority(cls, s) == [segment_true_class(cls[s.beams_of(m)]) for m in range(len(s))]
    assert segment_true_class(np.array([1, 2, 0])) == "mp"  # ties: mp, then sp, then so
    assert segment_true_class(np.array([2, 0])) == "sp"
    assert segment_true_class(np.array([-1, -1])) is None


def test_bad_input_no_valid_beam_pose_jump_and_bad_pose():
    det = PeopleDetector()
    f = scene_frame(0, (0.0, 0.0, 0.0), [], room=None)  # nothing in range: no valid beam
    d = det.detect(f, (0.0, 0.0, 0.0))
    assert d.segments == [] and len(d.batch) == 0 and "no_valid_beam" in d.flags
    assert d.batch.pnew.shape[:3] == (0, 5, 10)
    _walk(det, frames=5)
    g_before = det.grids.available_lags
    circles = [(1.0, 1.0, 0.06, 1, 1)]
    jump = det.detect(scene_frame(6, (4.0, 0.0, 0.0), circles), (4.0, 0.0, 0.0))
    assert g_before == 5 and "grid_reset" in jump.flags
    assert det.grids.available_lags == 0
    assert all(math.isnan(s.average_pnew) for s in jump.segments)  # no smeared history
    with pytest.raises(DetectionError, match="frame 7, field 'pose'"):
        det.detect(scene_frame(7, (4.0, 0.0, 0.0), circles), (math.inf, 0.0, 0.0))
    with pytest.raises(DetectionError, match="field 'pose'"):
        det.detect(scene_frame(7, (4.0, 0.0, 0.0), circles), None)


def test_segment_outside_grid_window_is_not_a_candidate():
    cfg = DetectionConfig(grid_size=4.0, recenter_distance=0.5)
    det = PeopleDetector(cfg)
    circles = [(1.0, 0.0, 0.06, 1, 1), (3.0, 3.0, 0.06, 2, 2)]  # second leg outside ±2 m
    d = det.detect(scene_frame(0, (0.0, 0.0, 0.0), circles, room=None), (0.0, 0.0, 0.0))
    by = {s.true_class: s for s in d.segments}
    assert by["mp"].is_candidate and not by["sp"].is_candidate
    assert math.isnan(by["sp"].average_pnew)


def test_single_beam_segment_is_a_candidate():
    det = PeopleDetector()
    # a thin pole far away: one beam
    f = scene_frame(0, (0.0, 0.0, 0.0), [(8.0, 0.0, 0.01, 2, 1)], room=None)
    d = det.detect(f, (0.0, 0.0, 0.0))
    assert [s.n_points for s in d.segments] == [1]
    assert d.segments[0].is_candidate and d.segments[0].width == 0.0
    assert d.batch.pnew.shape == (1, 5, 10, 1)


@pytest.mark.parametrize("scenario", ["office", "hall"])
def test_simulated_runs_prefilter_keeps_every_true_leg_and_pnew_separates(scenario):
    from recordings.simulate import simulate
    det = PeopleDetector()
    mp, rest, legs = [], [], 0
    for f in simulate(scenario, seed=5, duration=4.0):
        d = det.detect(f, f.truth.robot_pose)
        for s in d.segments:
            if s.true_class in ("mp", "sp"):
                legs += 1
                assert s.is_candidate, (f.index, s)  # the size prefilter never drops a leg
            if s.is_candidate and not math.isnan(s.average_pnew) and s.n_points >= 2:
                (mp if s.true_class == "mp" else rest).append(s.average_pnew)
    assert legs > 100 and len(mp) > 30
    # rank separation (ROC AUC) of average_pnew, mp vs the rest, on multi-point segments
    mp_a, rest_a = np.array(mp), np.array(rest)
    auc = (mp_a[:, None] > rest_a[None, :]).mean() + 0.5 * (mp_a[:, None] == rest_a[None, :]).mean()
    assert auc > 0.9


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["office", "hall"])
def test_average_pnew_auc_bar_on_simulated_runs(scenario):
    """Issue 4's bar: ROC AUC >= 0.95 of average_pnew, mp vs every other candidate, true poses."""
    from recordings.simulate import simulate
    det = PeopleDetector()
    mp, rest = [], []
    for f in simulate(scenario, seed=1, duration=20.0):
        for s in det.detect(f, f.truth.robot_pose).segments:
            if s.is_candidate and not math.isnan(s.average_pnew):
                (mp if s.true_class == "mp" else rest).append(s.average_pnew)
    from scipy.stats import rankdata
    r = rankdata(np.concatenate([mp, rest]))
    auc = (r[:len(mp)].sum() - len(mp) * (len(mp) + 1) / 2) / (len(mp) * len(rest))
    assert auc >= 0.95


def test_classifier_plugs_in_and_bad_classifier_output_is_an_error():
    class BySize:  # a toy classifier: narrow segments are moving legs
        def classify(self, batch):
            from types import SimpleNamespace
            cls = np.where(batch.width < 0.2, 1, 0)
            return SimpleNamespace(cls=cls, dof=np.where(cls == 1, 0.7, 0.0), psi=None)

    class Broken:
        def classify(self, batch):
            from types import SimpleNamespace
            return SimpleNamespace(cls=np.zeros(len(batch) + 1, int), dof=np.zeros(len(batch) + 1))

    d = _walk(PeopleDetector(classifier=BySize()), frames=3)[-1]
    legs = d.legs()
    assert legs and all(s.pred_class == "mp" and s.dof == 0.7 and s.width < 0.2 for s in legs)
    assert all(s.pred_class is None for s in d.segments if not s.is_candidate)
    mask = d.beam_mask()
    assert mask.sum() == sum(s.n_points for s in legs)
    with pytest.raises(DetectionError, match="frame 0: classifier returned"):
        _walk(PeopleDetector(classifier=Broken()), frames=1)
