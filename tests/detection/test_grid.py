"""World occupancy grids: inverse sensor model vs a reference loop, window, ring, resets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detection import DetectionConfig, DetectionError
from detection.grid import TRAVERSAL_ANGLES, OccupancyGrids, beam_exit, logit, sigmoid


def reference_update(logodds, origin, n, cfg, origins, hits, weak=None):
    """Per beam, walk the samples k = 0..⌈(r − free_margin)/c⌉ − 1 from the centre of the
    origin cell along the direction bin (4096 bins) of the line from that centre to the hit
    (r its length): cell offset
    floor(0.5 + k·(cos, sin)), stopping where the walk would leave the window (one sample
    early, as documented); crossed cells (not the beam's own hit cell) are free, the hit
    cell occupied (weakly for a weak beam); each cell changes once per scan, hits win,
    strong hits over weak ones; clamp."""
    c = cfg.cell_size
    bins = TRAVERSAL_ANGLES
    free, occ, occ_weak = set(), set(), set()
    weak = [False] * len(hits) if weak is None else weak
    for (ox, oy), (hx, hy), wk in zip(origins, hits, weak):
        hit = (math.floor(hx / c) - origin[0], math.floor(hy / c) - origin[1])
        if 0 <= hit[0] < n and 0 <= hit[1] < n:
            (occ_weak if wk else occ).add(hit)
        oi, oj = math.floor(ox / c) - origin[0], math.floor(oy / c) - origin[1]
        if not (0 <= oi < n and 0 <= oj < n):
            continue
        cx, cy = (math.floor(ox / c) + 0.5) * c, (math.floor(oy / c) + 0.5) * c  # cell centre
        r = float(np.hypot(hx - cx, hy - cy))
        a = int(np.rint(math.atan2(hy - cy, hx - cx) * (bins / (2 * math.pi)))) % bins
        ang = (2 * math.pi / bins) * a
        ca, sa = math.cos(ang), math.sin(ang)
        limit = float(beam_exit(np.array([oi]), np.array([oj]), np.array([ca]), np.array([sa]), n)[0])
        count = int(min(math.ceil(max(r - cfg.free_margin, 0) / c), limit))
        for k in range(count):
            cell = (oi + math.floor(0.5 + k * ca), oj + math.floor(0.5 + k * sa))
            assert 0 <= cell[0] < n and 0 <= cell[1] < n  # the walk never leaves the window
            if cell != hit:
                free.add(cell)
    out = logodds.astype(np.float64).copy()
    for cell in free - occ - occ_weak:
        out[cell] = max(out[cell] + logit(cfg.p_free), logit(cfg.p_min))
    for cell in occ_weak - occ:
        out[cell] = min(out[cell] + logit(cfg.p_occ_isolated), logit(cfg.p_max))
    for cell in occ:
        out[cell] = min(out[cell] + logit(cfg.p_occ), logit(cfg.p_max))
    return out


def _random_scan(rng, pose, n=90):
    ang = rng.uniform(-math.pi, math.pi, n)
    r = rng.uniform(0.3, 4.0, n)
    x, y, th = pose
    hits = np.column_stack((x + r * np.cos(ang + th), y + r * np.sin(ang + th)))
    origins = np.tile([x, y], (n, 1))
    return origins, hits


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("seed", range(4))
def test_update_matches_reference(seed, engine):
    rng = np.random.default_rng(seed)
    cfg = DetectionConfig(grid_size=6.0, recenter_distance=1.0, lags=3,
                          p_occ=0.9, p_occ_isolated=0.7)
    g = OccupancyGrids(cfg, engine=engine)
    pose = (0.0, 0.0, 0.0)
    expected = None
    mismatched = touched = 0
    for k in range(5):
        pose = (pose[0] + rng.normal(0, 0.05), pose[1] + rng.normal(0, 0.05), pose[2] + rng.normal(0, 0.2))
        origins, hits = _random_scan(rng, pose)
        weak = rng.random(len(hits)) < 0.3
        before = None if k == 0 else g.logodds(0).astype(np.float64)
        g.update(pose, origins, hits, weak)
        prev = np.zeros((g.n_cells,) * 2) if before is None else before
        expected = reference_update(prev, g.origin, g.n_cells, cfg, origins, hits, weak)
        got = g.logodds(0).astype(np.float64)
        diff = ~np.isclose(got, expected, atol=1e-5)
        mismatched += int(diff.sum())
        touched += int((expected != prev).sum())
        assert diff.sum() == 0
    assert touched > 500
    assert g.available_lags == 3


def test_probabilities_are_clamped_and_static_cells_saturate():
    cfg = DetectionConfig(grid_size=6.0, recenter_distance=1.0)
    g = OccupancyGrids(cfg)
    hits = np.array([[1.02, 0.02]])
    for _ in range(20):
        g.update((0.0, 0.0, 0.0), np.zeros((1, 2)), hits)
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
        origins, hits = np.array([[x, 0.0]]), np.array([[x + 0.5, 0.3]])
        g.update((x, 0.0, 0.0), origins, hits)
        if k == 35:
            mark = hits.copy()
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
        assert not g.update((0.0, 0.0, 0.0), np.zeros((1, 2)), np.array([[1.0, 1.0]]))
    assert g.available_lags == 4
    assert g.update((3.0, 0.0, 0.0), np.tile([3.0, 0.0], (1, 1)), np.array([[4.0, 1.0]]))
    assert g.available_lags == 0
    assert g.occupancy_at([[1.0, 1.0]])[0] == pytest.approx(0.5)  # old world forgotten
    assert g.update((3.0, 0.0, 2.0), np.tile([3.0, 0.0], (1, 1)), np.array([[4.0, 1.0]]))


def test_bad_input():
    g = OccupancyGrids(DetectionConfig(grid_size=4.0, recenter_distance=0.5))
    with pytest.raises(DetectionError, match="field 'pose'"):
        g.update((math.nan, 0, 0), np.zeros((1, 2)), np.ones((1, 2)))
    with pytest.raises(DetectionError, match="field 'hits'"):
        g.update((0, 0, 0), np.zeros((2, 2)), np.ones((1, 2)))
    with pytest.raises(DetectionError, match="no scan"):
        g.logodds(0)
    g.update((0, 0, 0), np.zeros((0, 2)), np.zeros((0, 2)))  # a scan with no valid beam
    assert (g.probability() == 0.5).all()
    with pytest.raises(DetectionError, match="field 'weak'"):
        g.update((0, 0, 0), np.zeros((2, 2)), np.ones((2, 2)), np.ones(3, bool))
    with pytest.raises(DetectionError, match="field 'logodds'"):
        g.push_logodds(np.zeros((3, 3)))
    with pytest.raises(DetectionError, match="recenter_distance"):
        DetectionConfig(grid_size=4.0, recenter_distance=3.0)
    with pytest.raises(DetectionError, match="p_free"):
        DetectionConfig(p_free=0.6)


def test_sigmoid_inverts_logit():
    assert sigmoid(np.array([logit(0.3)]))[0] == pytest.approx(0.3)
