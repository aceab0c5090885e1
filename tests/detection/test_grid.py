"""World occupancy grids: the compiled inverse sensor model against the cell-by-cell oracle,
the ring of past grids, the window, the bookkeeping that lets P_new skip work, resets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detection import DetectionConfig, DetectionError
from detection.grid import OccupancyGrids, logit, sigmoid
from recordings.model import transform_points

from .oracles import numpy_update, reference_update


def _random_scan(rng, n=90):
    """Robot-frame end points around the robot and the laser's position (one laser)."""
    ang = rng.uniform(-math.pi, math.pi, n)
    r = rng.uniform(0.3, 4.0, n)
    points = np.column_stack((r * np.cos(ang), r * np.sin(ang)))
    return points, np.tile(rng.uniform(-0.1, 0.1, 2), (n, 1))


def _in_window(grid: np.ndarray, grid_origin, origin) -> np.ndarray:
    """A grid stored with window origin ``grid_origin``, seen in the window at ``origin``
    (cells that were outside it unknown: 0)."""
    n = grid.shape[0]
    di, dj = origin[0] - grid_origin[0], origin[1] - grid_origin[1]
    out = np.zeros_like(grid)
    src_i, src_j = slice(max(di, 0), n + min(di, 0)), slice(max(dj, 0), n + min(dj, 0))
    dst_i, dst_j = slice(max(-di, 0), n + min(-di, 0)), slice(max(-dj, 0), n + min(-dj, 0))
    if abs(di) < n and abs(dj) < n:
        out[dst_i, dst_j] = grid[src_i, src_j]
    return out


@pytest.mark.parametrize("seed", range(4))
def test_update_and_ring_match_the_oracle_while_the_window_moves(seed):
    rng = np.random.default_rng(seed)
    cfg = DetectionConfig(grid_size=6.0, recenter_distance=0.3, lags=3, p_occ=0.9,
                          p_occ_isolated=0.7)
    g = OccupancyGrids(cfg)
    pose = (0.0, 0.0, 0.0)
    history = []  # the oracle's grid of every update, in the current window
    touched = shifts = 0
    for k in range(12):
        pose = (pose[0] + rng.normal(0.1, 0.05), pose[1] + rng.normal(0, 0.05),
                pose[2] + rng.normal(0, 0.2))
        points, lasers = _random_scan(rng)
        weak = rng.random(len(points)) < 0.3
        old_origin = g.origin
        g.update(pose, points, lasers, weak)
        if k and g.origin != old_origin:  # the window moved: cells leaving it are forgotten
            shifts += 1
            history = [_in_window(h, old_origin, g.origin) for h in history]
        before = history[-1] if history else np.zeros((g.n_cells,) * 2)
        expected = reference_update(before, g.origin, g.n_cells, cfg,
                                    transform_points(pose, lasers), transform_points(pose, points),
                                    weak)
        np.testing.assert_allclose(g.logodds(0), expected, atol=1e-5, rtol=0)
        touched += int((expected != before).sum())
        history.append(expected)
        # every stored grid is the grid of its frame
        for lag in range(1, g.available_lags + 1):
            np.testing.assert_allclose(g.logodds(lag), history[-1 - lag], atol=1e-5, rtol=0)
    assert touched > 500 and shifts >= 2
    assert g.available_lags == 3


def test_stamps_and_saturation_bits_describe_the_grids():
    rng = np.random.default_rng(4)
    cfg = DetectionConfig(grid_size=5.0, recenter_distance=0.4, lags=4)
    g = OccupancyGrids(cfg)
    pose = (0.0, 0.0, 0.0)
    for k in range(25):
        pose = (pose[0] + 0.06, pose[1] + rng.normal(0, 0.02), pose[2] + rng.normal(0, 0.05))
        g.update(pose, *_random_scan(rng, 120))
        newest = g.logodds(0)
        stamps = g.stamps.reshape(g.n_cells, g.n_cells)
        for lag in range(1, g.available_lags + 1):  # equal wherever unchanged since that grid
            same = g.logodds(lag) == newest
            assert same[stamps <= g.grid_id - lag].all()
        bits = np.unpackbits(g.marks.saturated, bitorder="little")[:g.n_cells ** 2]
        l_min = np.float32(logit(cfg.p_min))
        assert np.array_equal(bits.astype(bool), newest.reshape(-1) == l_min)
    assert (g.stamps > 0).any()


def test_probabilities_are_clamped_and_static_cells_saturate():
    cfg = DetectionConfig(grid_size=6.0, recenter_distance=1.0)
    g = OccupancyGrids(cfg)
    hits = np.array([[1.02, 0.02]])
    for _ in range(20):
        g.update((0.0, 0.0, 0.0), hits, np.zeros((1, 2)))
    p = g.probability()
    assert p.max() == pytest.approx(cfg.p_max, abs=1e-6)
    assert p.min() == pytest.approx(cfg.p_min, abs=1e-6)
    assert g.occupancy_at(hits)[0] == pytest.approx(cfg.p_max, abs=1e-6)
    assert g.occupancy_at([[0.5, 0.02]])[0] == pytest.approx(cfg.p_min, abs=1e-6)
    assert g.occupancy_at([[-1.0, -1.0]])[0] == pytest.approx(0.5)  # never seen


def test_ring_keeps_last_lags_and_window_follows_robot():
    cfg = DetectionConfig(grid_size=4.0, recenter_distance=0.5, lags=4)
    g = OccupancyGrids(cfg)
    assert g.ring.nbytes == 5 * 80 * 80 * 4  # bounded: Λ + 1 grids of one window
    mark = None
    for k in range(40):  # drive 8 m along x: the window must follow, memory fixed
        x = 0.2 * k
        g.update((x, 0.0, 0.0), np.array([[0.5, 0.3]]), np.zeros((1, 2)))
        if k == 35:
            mark = np.array([[x + 0.5, 0.3]])
        assert abs(x - (g.extent()[0] + g.extent()[1]) / 2) <= 0.5 + 0.05
    assert g.ring.nbytes == 5 * 80 * 80 * 4
    # the hit of 4 frames ago is still in the grid 4 lags back, shifted with the window
    assert g.occupancy_at(mark, lag=4)[0] == pytest.approx(min(cfg.p_occ, cfg.p_max), abs=1e-6)
    with pytest.raises(DetectionError, match="field 'lag'"):
        g.logodds(5)
    with pytest.raises(DetectionError, match="outside the grid window"):
        g.occupancy_at([[100.0, 0.0]])


def test_pose_jump_resets_instead_of_smearing():
    cfg = DetectionConfig(grid_size=10.0, recenter_distance=2.0)
    g = OccupancyGrids(cfg)
    for k in range(5):
        assert not g.update((0.0, 0.0, 0.0), np.array([[1.0, 1.0]]), np.zeros((1, 2)))
    assert g.available_lags == 4
    assert g.update((3.0, 0.0, 0.0), np.array([[1.0, 1.0]]), np.zeros((1, 2)))
    assert g.available_lags == 0
    assert g.occupancy_at([[1.0, 1.0]])[0] == pytest.approx(0.5)  # old world forgotten
    assert g.update((3.0, 0.0, 2.0), np.array([[1.0, 1.0]]), np.zeros((1, 2)))


def test_scan_probability_is_the_last_scan_alone():
    rng = np.random.default_rng(2)
    cfg = DetectionConfig(grid_size=6.0, recenter_distance=1.0)
    g = OccupancyGrids(cfg)
    pose = (0.3, -0.2, 0.4)
    for _ in range(3):
        points, lasers = _random_scan(rng, 40)
        weak = rng.random(40) < 0.3
        g.update(pose, points, lasers, weak)
    # the oracle's steps on an empty grid: one step per cell, unclamped
    wide = DetectionConfig(grid_size=6.0, recenter_distance=1.0, p_min=1e-9, p_max=1 - 1e-9)
    steps = reference_update(np.zeros((g.n_cells,) * 2), g.origin, g.n_cells, wide,
                             transform_points(pose, lasers), transform_points(pose, points), weak)
    want = np.full(steps.shape, 0.5)
    want[np.isclose(steps, logit(cfg.p_free))] = cfg.p_free
    want[np.isclose(steps, logit(cfg.p_occ_isolated))] = cfg.p_occ_isolated
    want[np.isclose(steps, logit(cfg.p_occ))] = cfg.p_occ
    np.testing.assert_array_equal(g.scan_probability(), want)
    assert (want == cfg.p_free).sum() > 100 and (want == cfg.p_occ).sum() > 10


def test_bad_input():
    g = OccupancyGrids(DetectionConfig(grid_size=4.0, recenter_distance=0.5))
    with pytest.raises(DetectionError, match="field 'pose'"):
        g.update((math.nan, 0, 0), np.ones((1, 2)), np.zeros((1, 2)))
    with pytest.raises(DetectionError, match="field 'points'"):
        g.update((0, 0, 0), np.ones((1, 2)), np.zeros((2, 2)))
    with pytest.raises(DetectionError, match="no scan"):
        g.logodds(0)
    with pytest.raises(DetectionError, match="not finite"):
        g.update((0, 0, 0), np.array([[1.0, math.inf]]), np.zeros((1, 2)))
    with pytest.raises(DetectionError, match="not finite"):
        g.update((0, 0, 0), np.ones((1, 2)), np.array([[math.nan, 0.0]]))
    g.reset()
    g.update((0, 0, 0), np.zeros((0, 2)), np.zeros((0, 2)))  # a scan with no valid beam
    assert (g.probability() == 0.5).all()
    with pytest.raises(DetectionError, match="field 'weak'"):
        g.update((0, 0, 0), np.ones((2, 2)), np.zeros((2, 2)), np.ones(3, bool))
    with pytest.raises(DetectionError, match="field 'logodds'"):
        g.push_logodds(np.zeros((3, 3)))
    with pytest.raises(DetectionError, match="recenter_distance"):
        DetectionConfig(grid_size=4.0, recenter_distance=3.0)
    with pytest.raises(DetectionError, match="p_free"):
        DetectionConfig(p_free=0.6)


def test_sigmoid_inverts_logit():
    assert sigmoid(np.array([logit(0.3)]))[0] == pytest.approx(0.3)


def test_the_numpy_baseline_of_the_benchmark_is_the_oracle():
    rng = np.random.default_rng(9)
    cfg = DetectionConfig(grid_size=6.0, recenter_distance=1.0)
    g = OccupancyGrids(cfg)
    pose = (0.2, -0.1, 0.3)
    for _ in range(3):
        points, lasers = _random_scan(rng, 60)
        weak = rng.random(60) < 0.3
        before = g.logodds(0).copy() if g.grid_id else np.zeros((g.n_cells,) * 2, np.float32)
        g.update(pose, points, lasers, weak)
        args = (g.origin, cfg, transform_points(pose, lasers), transform_points(pose, points), weak)
        fast = numpy_update(before, *args)
        np.testing.assert_allclose(fast, reference_update(before, args[0], g.n_cells, *args[1:]),
                                   atol=1e-5, rtol=0)
        np.testing.assert_allclose(fast, g.logodds(0), atol=1e-6, rtol=0)
