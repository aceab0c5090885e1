"""P_new (paper Eq. 1–3, 16–17): the compiled patterns against Eq. 2's window minimum, on
random grids and along simulated runs (the reused maxima and the skipped reads of unchanged
cells must give Eq. 2 every frame, through window shifts and resets)."""

from __future__ import annotations

import numpy as np
import pytest

from detection import DetectionConfig, DetectionError, PeopleDetector
from detection.grid import OccupancyGrids, logit
from detection.pnew import candidates, pnew_at_cells, pnew_grid, pnew_summary
from recordings.model import transform_points
from recordings.simulate import simulate

from .oracles import eq2, numpy_pnew


@pytest.mark.parametrize("w", [0, 1, 3])
def test_pnew_grid_matches_eq2_loops(w):
    rng = np.random.default_rng(w)
    p_now, p_ref = rng.random((17, 13)), rng.random((17, 13))
    fast = pnew_grid(p_now, p_ref, w)
    for i in range(17):
        for j in range(13):
            assert fast[i, j] == pytest.approx(eq2(p_now, p_ref, i, j, w), abs=1e-12)
            if w == 0:  # Eq. 1
                assert fast[i, j] == pytest.approx(p_now[i, j] * (1.0 - p_ref[i, j]), abs=1e-12)


def _random_grids(seed, lags=4, pushes=6, windows=3):
    rng = np.random.default_rng(seed)
    cfg = DetectionConfig(grid_size=2.0, recenter_distance=0.5, lags=lags, windows=windows,
                          default_window=1)
    g = OccupancyGrids(cfg)
    for _ in range(pushes):
        g.push_logodds(rng.uniform(logit(cfg.p_min), logit(cfg.p_max), (g.n_cells, g.n_cells)))
    return g, rng


@pytest.mark.parametrize("seed", range(3))
def test_pnew_at_cells_matches_eq2_on_random_grids(seed):
    g, rng = _random_grids(seed)
    W = 3
    cells = rng.integers(W, g.n_cells - W, size=(25, 2))
    cells[3] = cells[0]  # a cell asked for twice
    fast = pnew_at_cells(g, cells)
    assert fast.shape == (25, W + 1, g.lags)
    p_now = g.probability(0)
    for lag in range(1, g.lags + 1):
        p_ref = g.probability(lag)
        for n, (i, j) in enumerate(cells):
            for w in range(W + 1):
                assert fast[n, w, lag - 1] == pytest.approx(eq2(p_now, p_ref, i, j, w), rel=1e-9)
    np.testing.assert_array_equal(fast[3], fast[0])
    # the numpy baseline of the benchmark gives the same numbers
    np.testing.assert_allclose(numpy_pnew(g.ring, g.slots(), cells, W), fast, rtol=1e-12)


def test_missing_lags_are_nan_and_cells_near_border_rejected():
    g, rng = _random_grids(0, lags=5, pushes=3, windows=2)
    out = pnew_at_cells(g, np.array([[10, 10]]))
    assert np.isfinite(out[:, :, :2]).all() and np.isnan(out[:, :, 2:]).all()
    with pytest.raises(DetectionError, match="border"):
        pnew_at_cells(g, np.array([[1, 10]]))
    with pytest.raises(DetectionError, match="border"):
        pnew_at_cells(g, np.array([[10, g.n_cells + 3]]))


@pytest.mark.parametrize("scenario, grid_size", [("office", 8.0), ("hall", 30.0)])
def test_patterns_along_a_run_are_eq2_of_its_grids(scenario, grid_size):
    cfg = DetectionConfig(grid_size=grid_size, recenter_distance=1.0, lags=6)
    det = PeopleDetector(cfg)
    frames = list(simulate(scenario, seed=4, duration=5.0))
    checked = shifts = 0
    origin = None
    for k, f in enumerate(frames):
        pose = tuple(f.truth.robot_pose)
        if k == 30:  # a pose jump: the grids (and every kept maximum) start over
            pose = (pose[0] + 5.0, pose[1], pose[2])
        d = det.detect(f, pose)
        g = det.grids
        shifts += origin is not None and g.origin != origin
        origin = g.origin
        if k % 3 or not len(d.batch):
            continue
        scan = f.merged()
        beams = np.concatenate([d.segmentation.beams_of(m) for m in d.candidate_index])
        cells = g.local_cells(transform_points(pose, scan.xy[beams]))
        p_now = g.probability(0)
        for lag in range(1, cfg.lags + 1):
            got = d.batch.values[:, :, lag - 1]
            if lag > g.available_lags:
                assert np.isnan(got).all()
                continue
            p_ref = g.probability(lag)
            for w in range(cfg.windows + 1):
                want = pnew_grid(p_now, p_ref, w)[cells[:, 0], cells[:, 1]]
                np.testing.assert_allclose(got[:, w], want, rtol=1e-9, atol=1e-15)
        checked += 1
    assert checked >= 10
    assert scenario == "hall" or shifts >= 1


def test_summaries_eq16_17():
    rng = np.random.default_rng(7)
    n_points = np.array([3, 1, 6])
    values = rng.random((10, 5, 4))
    values[:, :, 3] = np.nan  # a lag without a grid yet
    values[0:3, 2, 1] = values[0:3, 2, 0]  # a tie: the smallest lag wins
    w0 = 2
    avg, lag = pnew_summary(values, n_points, w0)
    start = np.concatenate([[0], np.cumsum(n_points)[:-1]])
    for m in range(3):
        sums = [sum(values[start[m] + h, w0, l] for h in range(n_points[m])) for l in range(3)]
        assert avg[m] == pytest.approx(max(sums) / n_points[m], rel=1e-12)  # Eq. 16
        assert lag[m] == int(np.argmax(sums)) + 1  # Eq. 17, λ in 1..Λ
    avg, lag = pnew_summary(np.full((5, 5, 10), np.nan), np.array([3, 2]), 3)
    assert np.isnan(avg).all() and np.isnan(lag).all()


def test_candidates_are_the_size_prefilter_inside_the_window():
    cfg = DetectionConfig(grid_size=6.0, recenter_distance=1.0, candidate_max_width=0.5,
                          candidate_min_points=2, candidate_max_points=30)
    det = PeopleDetector(cfg)
    for f in simulate("office", seed=2, duration=1.0):
        pose = tuple(f.truth.robot_pose)
        d = det.detect(f, pose)
    g, scan, segs = det.grids, f.merged(), d.segmentation
    widths = np.array([s.width for s in d.segments])
    cand, cells = candidates(g, scan.xy, segs, widths, pose, cfg)
    want, want_cells = [], []
    for m in range(len(segs)):
        c = g.local_cells(transform_points(pose, scan.xy[segs.beams_of(m)]))
        ok = (g.inside(c, margin=cfg.windows).all() and widths[m] <= 0.5
              and 2 <= segs.n_points[m] <= 30)
        want.append(ok)
        if ok:
            want_cells.append(c)
    assert cand.tolist() == want and 0 < sum(want) < len(want)
    np.testing.assert_array_equal(cells, np.concatenate(want_cells))
    assert [s.is_candidate for s in d.segments] == want
