"""The numba engine (detection._kernels) against the numpy reference code: identical grids,
P_new patterns and detections (bit for bit), and engine selection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detection import DetectionConfig, DetectionError, PeopleDetector
from detection._kernels import ENGINES, resolve_engine
from detection.features import segment_features
from detection.grid import OccupancyGrids, logit
from detection.segmentation import segment_scan
from detection.pnew import pnew_at_cells, segment_patterns
from recordings.simulate import simulate

pytest.importorskip("numba")


def _scan(rng, pose, n, r_max):
    """Random beams from a laser near the robot; some hits far outside a small window."""
    x, y, th = pose
    ang = rng.uniform(-math.pi, math.pi, n)
    r = rng.uniform(0.05, r_max, n)
    mount = np.array([x + 0.1 * math.cos(th), y + 0.1 * math.sin(th)])
    origins = np.tile(mount, (n, 1))
    hits = origins + np.column_stack((r * np.cos(ang), r * np.sin(ang)))
    return origins, hits


@pytest.mark.parametrize("seed", range(3))
def test_grid_update_engines_identical_on_random_scans(seed):
    """Random walks with recentering, a pose jump (reset), weak beams, hits outside the
    window and beams along the axes: the two engines give the same log-odds, bit for bit."""
    rng = np.random.default_rng(seed)
    cfg = DetectionConfig(grid_size=5.0, recenter_distance=1.0, lags=3, p_occ_isolated=0.7)
    a, b = OccupancyGrids(cfg, "numpy"), OccupancyGrids(cfg, "numba")
    pose = (0.0, 0.0, 0.0)
    for k in range(12):
        step = 3.0 if k == 6 else 0.3  # frame 6 jumps: both reset
        pose = (pose[0] + rng.normal(0, step), pose[1] + rng.normal(0, step),
                pose[2] + rng.normal(0, 0.2))
        origins, hits = _scan(rng, pose, 200, 6.0)
        hits[:8] = origins[:8] + np.array([[1, 0], [-1, 0], [0, 1], [0, -1]] * 2) * 1.3
        weak = rng.random(len(hits)) < 0.2
        assert a.update(pose, origins, hits, weak) == b.update(pose, origins, hits, weak)
        assert a.origin == b.origin
        assert np.array_equal(a.ring, b.ring)
    assert (a.ring[a.slot(0)] != 0).sum() > 1000  # the scans did change the grid


@pytest.mark.parametrize("lags", [1, 70])
def test_grid_update_engines_identical_short_and_long_rings(lags):
    """Λ = 1 (two slots) and Λ = 70 (beyond the 64 slots whose changes the numba engine
    tracks: full copies) with a recentering walk: every slot identical."""
    rng = np.random.default_rng(lags)
    cfg = DetectionConfig(grid_size=3.0, recenter_distance=0.5, lags=lags)
    a, b = OccupancyGrids(cfg, "numpy"), OccupancyGrids(cfg, "numba")
    for k in range(80):
        pose = (0.05 * k, 0.02 * k, 0.1 * k)
        origins, hits = _scan(rng, pose, 30, 2.0)
        a.update(pose, origins, hits)
        b.update(pose, origins, hits)
        if k % 9 == 0:
            assert np.array_equal(a.ring, b.ring)
    assert np.array_equal(a.ring, b.ring)


def test_grid_update_token_wraps_around():
    """The numba engine's per-scan cell marks (uint8 tokens) survive more than 255 scans."""
    cfg = DetectionConfig(grid_size=3.0, recenter_distance=1.0, lags=2)
    rng = np.random.default_rng(4)
    a, b = OccupancyGrids(cfg, "numpy"), OccupancyGrids(cfg, "numba")
    for k in range(300):
        pose = (0.01 * math.sin(k), 0.0, 0.0)
        origins, hits = _scan(rng, pose, 20, 1.4)
        a.update(pose, origins, hits)
        b.update(pose, origins, hits)
    assert np.array_equal(a.ring, b.ring)


def _grids(seed, engine):
    rng = np.random.default_rng(seed)
    cfg = DetectionConfig(grid_size=2.0, recenter_distance=0.5, lags=5)
    g = OccupancyGrids(cfg, engine)
    for _ in range(4):  # 3 past grids of 5: the last lags are NaN
        g.push_logodds(rng.uniform(logit(cfg.p_min), logit(cfg.p_max), (g.n_cells, g.n_cells)))
    return g


@pytest.mark.parametrize("W", [0, 1, 4])
def test_pnew_engines_identical(W):
    a, b = _grids(1, "numpy"), _grids(1, "numba")
    rng = np.random.default_rng(W)
    cells = rng.integers(W, a.n_cells - W, size=(40, 2))
    pa, pb = pnew_at_cells(a, cells, W), pnew_at_cells(b, cells, W)
    assert np.isnan(pa[:, :, 3:]).all()
    assert np.array_equal(pa, pb, equal_nan=True)
    n_points = np.array([5, 1, 12, 22])
    cells = rng.integers(W, a.n_cells - W, size=(n_points.sum(), 2))
    cells[3] = cells[2]
    Pa, Pb = segment_patterns(a, cells, n_points, W), segment_patterns(b, cells, n_points, W)
    assert Pa.shape == (4, W + 1, 5, 22)
    assert np.array_equal(Pa, Pb, equal_nan=True)


def test_patterns_engines_identical_across_frames_resets_and_window_shifts():
    """The numba engine keeps square maxima across frames: cells that stay (and come back),
    window shifts, a reset (pose jump) and pushed grids must not reuse stale values."""
    rng = np.random.default_rng(11)
    cfg = DetectionConfig(grid_size=4.0, recenter_distance=0.6, lags=4)
    a, b = OccupancyGrids(cfg, "numpy"), OccupancyGrids(cfg, "numba")
    pose = (0.0, 0.0, 0.0)
    keep = rng.integers(10, a.n_cells - 10, size=(6, 2))
    for k in range(40):
        pose = (pose[0] + 0.12, pose[1] + rng.normal(0, 0.05), pose[2] + 0.1)
        if k == 25:
            pose = (pose[0] + 3.0, pose[1], pose[2])  # jump: reset
        origins, hits = _scan(rng, pose, 120, 3.0)
        if k == 30:
            pushed = a.logodds(0) + 0.1
            for g in (a, b):
                g.push_logodds(pushed)
        else:
            a.update(pose, origins, hits)
            b.update(pose, origins, hits)
        # every stored grid (slots written from the change log or by full copies)
        assert np.array_equal(a.ring, b.ring), k
        fresh = rng.integers(10, a.n_cells - 10, size=(8, 2))
        cells = np.concatenate((keep, fresh, keep[:2]))
        n_points = np.array([4, 2, 8, 2])
        for W in (4, 2):
            Pa = segment_patterns(a, cells, n_points, W)
            Pb = segment_patterns(b, cells, n_points, W)
            assert np.array_equal(Pa, Pb, equal_nan=True), (k, W)
    assert np.isfinite(Pa).any()


@pytest.mark.parametrize("scenario", ["office", "hall"])
def test_detector_engines_identical_on_simulated_runs(scenario):
    frames = list(simulate(scenario, seed=3, duration=2.0))
    a, b = PeopleDetector(engine="numpy"), PeopleDetector(engine="numba")
    assert (a.engine, b.engine) == ("numpy", "numba")
    n_cand = 0
    for f in frames:
        pose = f.truth.robot_pose
        da, db = a.detect(f, pose), b.detect(f, pose)
        assert np.array_equal(a.grids.ring, b.grids.ring)
        assert np.array_equal(da.batch.pnew, db.batch.pnew, equal_nan=True)
        assert np.array_equal(da.candidate_index, db.candidate_index)
        assert [vars(s) for s in da.segments].__repr__() == [vars(s) for s in db.segments].__repr__()
        n_cand += len(da.candidate_index)
    assert n_cand > 100


def _assert_same_segments(a, b):
    for name in ("first_beam", "last_beam", "n_points", "beams", "offsets"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.n_beams == b.n_beams


@pytest.mark.parametrize("seed", range(6))
def test_segmentation_and_features_engines_identical(seed):
    """Random scans with runs of invalid beams, jumps, wrapping or not, long segments (> 128
    points: numpy's pairwise summation blocks), single beams: identical segments and
    features, bit for bit."""
    rng = np.random.default_rng(seed)
    n = int(rng.choice([1, 2, 7, 300, 720]))
    ranges = np.repeat(rng.uniform(0.5, 8.0, n // 3 + 1), 3)[:n] + rng.normal(0, 0.03, n)
    if seed == 5:
        ranges = 3.0 + 0.001 * np.arange(n)  # one long smooth run
    valid = rng.random(n) > (0.0 if seed >= 4 else 0.1)
    ranges[~valid] = np.nan
    ang = np.linspace(-math.pi, math.pi, n, endpoint=False)
    xy = np.column_stack((ranges * np.cos(ang), ranges * np.sin(ang)))
    for wraps in (False, True):
        a = segment_scan(ranges, valid, wraps=wraps, jump_threshold=0.15, engine="numpy")
        b = segment_scan(ranges, valid, wraps=wraps, jump_threshold=0.15, engine="numba")
        _assert_same_segments(a, b)
        fa = segment_features(a, xy, ranges, wraps=wraps, engine="numpy")
        fb = segment_features(b, xy, ranges, wraps=wraps, engine="numba")
        for name in ("n_points", "width", "gap", "centroid", "leg_centre"):
            assert np.array_equal(getattr(fa, name), getattr(fb, name)), (wraps, name)
    if seed == 5:
        assert len(a) == 1 and a.n_points[0] == n


def test_segmentation_engines_edge_cases():
    for ranges, valid in [(np.zeros(0), np.zeros(0, bool)), (np.full(5, np.nan), np.zeros(5, bool)),
                          (np.array([1.0, 1.05, 3.0, 3.02, 1.04]), np.ones(5, bool))]:
        for wraps in (False, True):
            _assert_same_segments(
                segment_scan(ranges, valid, wraps=wraps, jump_threshold=0.15, engine="numpy"),
                segment_scan(ranges, valid, wraps=wraps, jump_threshold=0.15, engine="numba"))
    with pytest.raises(DetectionError, match="non-finite range"):
        segment_scan(np.array([1.0, np.inf]), np.ones(2, bool), wraps=False,
                     jump_threshold=0.15, engine="numba")


def test_engine_selection():
    assert set(ENGINES) == {"auto", "numba", "numpy"}
    assert resolve_engine("auto") == "numba"
    assert PeopleDetector().engine == "numba"
    assert PeopleDetector(engine="numpy").grids.engine == "numpy"
    with pytest.raises(DetectionError, match="engine.*'cuda'"):
        OccupancyGrids(engine="cuda")
    with pytest.raises(DetectionError, match="engine"):
        PeopleDetector(engine="fast")


def test_without_numba_auto_falls_back_to_numpy(monkeypatch):
    from detection import _kernels
    monkeypatch.setattr(_kernels, "HAVE_NUMBA", False)
    assert resolve_engine("auto") == "numpy"
    assert PeopleDetector().engine == "numpy"
    with pytest.raises(DetectionError, match="numba is not installed"):
        resolve_engine("numba")


@pytest.mark.parametrize("capacity, grid_size", [(16, 3.0), (256, 3.0), (256, 2.05)])
def test_patterns_engines_identical_when_the_change_log_overflows(capacity, grid_size):
    """The numba engine reads past grids only where a log of the last updates' changed cells
    says they differ from the newest; a log too small for them (entries overwritten before
    they expire) must rebuild that bitmap and copy whole ring slots, never give stale values
    (also with N² cells not a multiple of 8: the bitmap's last byte)."""
    from detection._kernels import ChangeLog
    rng = np.random.default_rng(capacity)
    cfg = DetectionConfig(grid_size=grid_size, recenter_distance=0.6, lags=6)
    a, b = OccupancyGrids(cfg, "numpy"), OccupancyGrids(cfg, "numba")
    b._log = ChangeLog(b.n_cells, cfg.lags + 1, capacity=capacity)
    pose = (0.0, 0.0, 0.0)
    fallbacks = 0
    for k in range(30):
        pose = (pose[0] + 0.04, pose[1] + rng.normal(0, 0.02), pose[2] + 0.05)
        n = 4 if k % 5 else 60  # mostly small scans, some that overflow the log
        origins, hits = _scan(rng, pose, n, 1.4)
        a.update(pose, origins, hits)
        b.update(pose, origins, hits)
        assert np.array_equal(a.ring, b.ring), k  # the log too small: full slot copies
        cells = rng.integers(5, a.n_cells - 5, size=(12, 2))
        cells[:4] = a.local_cells(hits[:4])  # cells the scans change
        cells = np.clip(cells, 5, a.n_cells - 6)
        n_points = np.array([4, 3, 5])
        Pa = segment_patterns(a, cells, n_points, 2)
        Pb = segment_patterns(b, cells, n_points, 2)
        assert np.array_equal(Pa, Pb, equal_nan=True), k
        fallbacks += int(b.patch_cache(2).counts[2])
    assert fallbacks > 0  # past grids were read where their cells changed


def test_new_ring_slots_copy_only_the_logged_cells(monkeypatch):
    """A new ring slot copies from the newest grid only the cells the change log names since
    the slot's grid (full copies after a window shift or a pushed grid); every slot stays
    equal to the numpy engine's full copies."""
    from detection import _kernels
    calls = []
    real = _kernels.copy_logged
    monkeypatch.setattr(_kernels, "copy_logged", lambda *a: calls.append(a[4] - a[3]) or real(*a))
    rng = np.random.default_rng(5)
    cfg = DetectionConfig(grid_size=3.0, recenter_distance=0.5, lags=3)
    a, b = OccupancyGrids(cfg, "numpy"), OccupancyGrids(cfg, "numba")
    for k in range(24):
        pose = (0.0 if k < 12 else 0.08 * (k - 11), 0.0, 0.0)  # stands, then drives (shifts)
        if k == 6:
            pushed = a.logodds(0) - 0.2
            for g in (a, b):
                g.push_logodds(pushed)
            continue
        origins, hits = _scan(rng, pose, 40, 1.4)
        a.update(pose, origins, hits)
        b.update(pose, origins, hits)
        assert np.array_equal(a.ring, b.ring), k
    assert 10 <= len(calls) <= 19  # partial copies, and full ones after the push and the shifts
    assert all(n >= 0 for n in calls) and sum(calls) > 0


@pytest.mark.parametrize("seed", range(6))
def test_majority_classes_equal_the_numpy_vote(seed):
    from detection._kernels import majority_classes
    from detection.segmentation import Segments
    from detection.truth import _majority

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    # few classes per segment: ties between mp, sp and so are frequent
    beam_class = rng.choice(np.array([-1, 0, 1, 2], np.int8), n, p=[0.3, 0.3, 0.2, 0.2])
    cuts = np.sort(rng.choice(np.arange(1, n), size=min(n - 1, int(rng.integers(0, 60))), replace=False))
    offsets = np.concatenate(([0], cuts, [n])).astype(np.int64)
    beams = rng.permutation(n).astype(np.int64)
    n_points = np.diff(offsets)
    segs = Segments(beams[offsets[:-1]], beams[offsets[1:] - 1], n_points, beams, offsets, n)
    want = _majority(beam_class, segs)
    assert majority_classes(beam_class, beams, offsets) == want
    assert majority_classes(beam_class.astype(np.int64), beams, offsets) == want
    assert set(want) <= {None, "so", "mp", "sp"}
    bad = beam_class.copy()
    bad[beams[0]] = 3
    assert majority_classes(bad, beams, offsets) is None
    with pytest.raises(DetectionError, match="beam_class"):
        _majority(bad, segs)
    assert majority_classes(beam_class.astype(np.float64), beams, offsets) is None


def test_majority_classes_of_no_segment():
    from detection._kernels import majority_classes

    assert majority_classes(np.zeros(5, np.int8), np.zeros(0, np.int64), np.zeros(1, np.int64)) == []


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_leg_xy_kernel_is_transform_points_of_the_legs(seed):
    """detection._kernels.leg_xy: the candidates coded mp (1) / sp (2), in order, through
    transform_points, bit for bit (other codes, 0 and 3, are not legs)."""
    from detection._kernels import leg_xy
    from recordings.model import transform_points

    rng = np.random.default_rng(seed)
    M = int(rng.integers(0, 40))
    leg = rng.normal(size=(M, 2)) * 5.0
    cand_idx = np.sort(rng.choice(M, size=int(rng.integers(0, M + 1)), replace=False)).astype(np.int64)
    codes = rng.integers(0, 4, size=cand_idx.shape[0]).astype(np.int64)
    pose = (float(rng.normal()), float(rng.normal()), float(rng.uniform(-4, 4)))
    got = leg_xy(pose, leg, cand_idx, codes)
    idx = [int(m) for m, c in zip(cand_idx, codes) if c in (1, 2)]
    want = transform_points(pose, leg[idx]) if idx else np.zeros((0, 2))
    assert got.dtype == want.dtype and got.shape == want.shape
    assert got.tobytes() == want.tobytes()
