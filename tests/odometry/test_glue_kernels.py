"""The odometry's compiled glue (``odometry._glue``, issue 8's throughput) gives the bits of
the Python steps it replaced: CPython's ``math.hypot``, the ``Pose2D`` algebra,
``information_eigen``, ``correct_step``, numpy's matmul of the map points, and whole runs of
``LaserOdometry`` with ``fast`` on and off."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odometry import LaserOdometry, OdometryConfig, Pose2D
from odometry import _glue
from odometry._kernels import HAVE_NUMBA
from odometry.errors import OdometryError
from odometry.forget import HitClock, voxel_keys_reference
from odometry.registration import correct_step, information_eigen

needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")


def bits(values) -> bytes:
    return np.array(values, dtype=np.float64).tobytes()


@needs_numba
def test_py_hypot_is_cpythons_math_hypot():
    rng = np.random.default_rng(11)
    xs, ys = [], []
    for scale in (1e-310, 1e-300, 1e-9, 0.1, 1.0, 30.0, 1e6, 1e300):
        xs.append(rng.uniform(-scale, scale, 4000))
        ys.append(rng.uniform(-scale, scale, 4000) * 10.0 ** rng.uniform(-12, 0, 4000))
    x, y = np.concatenate(xs), np.concatenate(ys)
    y[:2000] = x[:2000] * (1 + rng.uniform(-1e-9, 1e-9, 2000))  # near-equal legs
    got = np.array([_glue.py_hypot(a, b) for a, b in zip(x, y)])
    assert got.tobytes() == bits([math.hypot(a, b) for a, b in zip(x, y)])
    # where the C library's hypot (numpy's) differs from CPython's, py_hypot is CPython's
    assert (np.hypot(x, y) != got).any()
    special = [0.0, -0.0, 5e-324, -2.5e-308, 1.0, -3.0, 1.7976931348623157e308, math.inf,
               -math.inf, math.nan]
    for a in special:
        for b in special:
            want = math.hypot(a, b)
            got = _glue.py_hypot(a, b)
            assert (math.isnan(want) and math.isnan(got)) or bits([got]) == bits([want]), (a, b)


@needs_numba
def test_pose_algebra_is_pose2d_bit_for_bit():
    rng = np.random.default_rng(12)
    for _ in range(3000):
        a = Pose2D(*rng.normal(0.0, 20.0, 2), float(rng.uniform(-7.0, 7.0)))
        b = Pose2D(*rng.normal(0.0, 2.0, 2), float(rng.uniform(-4.0, 4.0)))
        assert bits(_glue._compose(*a, *b)) == bits(a @ b)
        assert bits(_glue._between(*a, *b)) == bits(a.between(b))
        assert _glue._se3(*a).tobytes() == a.to_se3().tobytes()
        th = float(rng.uniform(-20.0, 20.0))
        assert bits([_glue._wrap(th)]) == bits([(th + math.pi) % (2 * math.pi) - math.pi])
    for x in (0.0, -0.0, math.pi, -math.pi, 2 * math.pi, 1e-300, -1e-300):
        assert bits([_glue._wrap(x)]) == bits([(x + math.pi) % (2 * math.pi) - math.pi])
    for a, b in ((1.0, math.nan), (math.nan, 1.0), (0.0, -0.0), (-0.0, 0.0), (2.0, 1.0)):
        assert bits([_glue._py_max(a, b), _glue._py_min(a, b)]) == bits([max(a, b), min(a, b)])


@needs_numba
def test_information_eigen_is_the_reference():
    rng = np.random.default_rng(13)
    cases = [(0.0, 0.0, 0.0, 0), (5.0, 0.0, 5.0, 10), (1.0, 0.0, 0.0, 3), (0.0, 0.0, 1.0, 3),
             (2.0, 1e-13, 2.0, 4), (300.0, -0.0, 1e-9, 400), (1e-300, 0.0, 1e-300, 2)]
    for _ in range(3000):
        n = rng.normal(size=(int(rng.integers(3, 50)), 2))
        n /= np.hypot(n[:, 0], n[:, 1])[:, None]
        if rng.random() < 0.3:
            n[:, 1] *= 1e-4  # corridors
        cases.append((float(n[:, 0] @ n[:, 0]), float(n[:, 0] @ n[:, 1]), float(n[:, 1] @ n[:, 1]),
                      len(n)))
    for a, b, c, count in cases:
        lo, hi, e = information_eigen(a, b, c, count)
        assert bits(_glue.information_eigen_fast(a, b, c, count)) == bits([lo, hi, e[0], e[1]])


def glue_check(guess, T, step, info, gates):
    """``correct_step`` through ``glue_back``: the correction of the registration ``T`` from
    ``guess``, checked."""
    out = _glue.glue_back(T, *guess, *step, True, info[0], info[1], info[2][0], info[2][1],
                          _glue.back_gates(*gates), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return (out[0], out[1], out[2]), {0: (), 1: ("fallback_wheel",), 2: ("degenerate",)}[out[3]]


@needs_numba
@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), lateral=st.sampled_from([None, 0.0, 0.05]),
       full=st.sampled_from([None, 0.0, 0.02, 0.3]), along=st.sampled_from([1.0, 0.5, 0.0]),
       tw=st.sampled_from([1.0, 0.7]))
def test_glue_back_checks_as_correct_step(seed, lateral, full, along, tw):
    rng = np.random.default_rng(seed)
    step = Pose2D(*rng.normal(0.0, 0.1, 2), float(rng.normal(0.0, 0.05)))
    if seed % 7 == 0:
        step = Pose2D(0.0, 0.0, 0.0)
    e = rng.normal(size=2)
    e /= math.hypot(*e)
    lam_max = float(rng.uniform(0.0, 100.0)) if seed % 5 else 0.0
    info = (float(rng.uniform(0.0, 0.2)) * lam_max, lam_max, e)
    gates = (0.2, 0.5, 0.15, lateral, 0.05, full, along, tw)
    ref_gates = dict(gate_translation=0.2, gate_translation_rel=0.5, gate_rotation=0.15,
                     gate_lateral=lateral, degeneracy_full=full, degeneracy_ratio=0.05,
                     along_track_weight=along, translation_weight=tw)
    for scale in (0.01, 0.1, 0.5):
        guess = Pose2D(*rng.normal(0.0, 5.0, 2), float(rng.uniform(-4.0, 4.0)))
        T = (guess @ Pose2D(*rng.normal(0.0, scale, 2), float(rng.normal(0.0, scale)))).to_se3()
        c = guess.between(Pose2D.from_se3(T))  # (as the odometry makes the correction)
        ref = correct_step(c, step, info, **ref_gates)
        got, flags = glue_check(guess, T, step, info, gates)
        assert bits(got) == bits(ref.correction) and flags == ref.flags


@needs_numba
def test_transform_keys_is_numpys_matmul_and_the_keys():
    if not _glue.matmul_is_fma_chain():
        pytest.skip("this BLAS does not accumulate by fused multiply-adds: the odometry uses numpy")
    rng = np.random.default_rng(14)
    for n in (0, 2, 3, 7, 33, 701, 2049):
        points = np.column_stack((rng.uniform(-40.0, 40.0, (n, 2)), np.zeros(n)))
        T = Pose2D(*rng.uniform(-100.0, 100.0, 2), float(rng.uniform(-4.0, 4.0))).to_se3()
        keys = np.full(n + 3, -7, np.int64)
        world, ok = _glue.transform_keys(points, T, 0.1, keys)
        assert ok and world.tobytes() == _glue.transform_reference(points, T).tobytes()
        assert keys[:n].tolist() == voxel_keys_reference(world, 0.1).tolist()
        assert (keys[n:] == -7).all()  # nothing written past the points
    far = np.array([[0.0, 0.0, 0.0], [2e5, 0.0, 0.0]])
    assert not _glue.transform_keys(far, np.eye(4), 0.1, np.zeros(2, np.int64))[1]
    assert _glue.transform_keys(far, np.eye(4), 0.1, np.zeros(0, np.int64))[1]  # no keys asked


@needs_numba
def test_hit_transformed_is_hit_of_the_transformed_points():
    if not _glue.matmul_is_fma_chain():
        pytest.skip("this BLAS does not accumulate by fused multiply-adds: the odometry uses numpy")
    rng = np.random.default_rng(15)
    fast, ref = HitClock(0.1), HitClock(0.1)
    for k in range(60):
        n = int(rng.integers(0, 300)) if k % 10 else k % 20 // 10  # (0 and 1 points too)
        points = np.column_stack((rng.uniform(-20.0, 20.0, (n, 2)), np.zeros(n)))
        T = Pose2D(*rng.uniform(-5.0, 5.0, 2), float(rng.uniform(-4.0, 4.0))).to_se3()
        world = fast.hit_transformed(points, T, 0.1 * k)
        ref.hit(_glue.transform_reference(points, T), 0.1 * k)
        assert world.tobytes() == _glue.transform_reference(points, T).tobytes()
        if k % 20 == 19:
            assert fast.recent(0.1 * k, 1.0).tolist() == ref.recent(0.1 * k, 1.0).tolist()
            assert fast._last.tobytes() == ref._last.tobytes() and fast.expired == ref.expired
    with pytest.raises(OdometryError, match="field 'clock'"):
        fast.hit_transformed(np.zeros((1, 3)), np.eye(4), 0.0)
    # bad points are reported by recent, as hit reports them
    bad = np.array([[np.nan, 0.0, 0.0]])
    fast.hit_transformed(bad, np.eye(4), 10.0)
    ref.hit(bad, 10.0)
    for hc in (fast, ref):
        with pytest.raises(OdometryError, match="field 'points'.*not finite"):
            hc.recent(10.0, 1.0)


# -- whole runs: fast against the reference steps ----------------------------------------------

def arc_frames(room_frames, n=40, odometry="drift", seed=3):
    truth, p = [], (0.0, 0.0, 0.0)
    for _ in range(n):
        truth.append(p)
        p = (p[0] + 0.08 * math.cos(p[2]), p[1] + 0.08 * math.sin(p[2]), p[2] + 0.03)
    if odometry == "drift":
        odo = [(1.06 * x, 1.06 * y, th + 0.01 * i) for i, (x, y, th) in enumerate(truth)]
    elif odometry == "stale":  # each reading repeated for two or three scans, then catching up
        odo = [(1.06 * truth[i - i % 3][0], 1.06 * truth[i - i % 3][1], truth[i - i % 3][2])
               for i in range(n)]
    else:
        odo = None
    return room_frames(truth, odometry=odo, noise=0.005, seed=seed)


def run(frames, fast, config=None, masks=None, monkeypatch=None):
    monkeypatch.setattr(LaserOdometry, "fast", fast)
    odo = LaserOdometry("kiss", config)
    assert odo._fast == (fast and not odo.config.deskew)
    out = []
    for i, f in enumerate(frames):
        r = odo.register(f, exclude=None if masks is None else masks[i])
        d = odo.diagnostics
        out.append((bits(r.pose), r.flags, d.n_points, bits(d.correction),
                    bits([d.lambda_min, d.lambda_max, d.velocity_weight]),
                    odo._kiss.last_pose.tobytes(), odo._kiss.last_delta.tobytes(),
                    bits(odo._last_step), None if odo._ref is None else bits(odo._ref)))
    out.append(odo._kiss.local_map.point_cloud().tobytes())
    out.append((odo.forgotten, odo.pruned, odo._map_updates))
    return out


CONFIGS = {
    "default": OdometryConfig(),
    "no fusion, no forgetting": OdometryConfig(velocity_fusion=False, map_forget_after=0.0),
    "adaptive threshold": OdometryConfig(fixed_threshold=None),
    "gates": OdometryConfig(gate_lateral=0.01, degeneracy_full=0.2, along_track_weight=0.5,
                            translation_weight=0.9, degeneracy_ratio=0.2),
    "degenerate": OdometryConfig(degeneracy_ratio=0.6, degeneracy_full=0.9),
    "tight gates": OdometryConfig(gate_translation=0.005, gate_translation_rel=0.0,
                                  gate_rotation=0.004),
    "remove every frame, prune": OdometryConfig(map_remove_distance=0.0, map_prune_interval=5,
                                                map_prune_hits=1),
    "source = every point": OdometryConfig(source_voxel=0.0),
    "forget fast": OdometryConfig(map_forget_after=0.5, map_forget_interval=0.5),
    "deskew (falls back)": OdometryConfig(deskew=True),
}


@needs_numba
@pytest.mark.parametrize("name", list(CONFIGS))
def test_fast_runs_are_the_reference_bit_for_bit(room_frames, name, monkeypatch):
    frames = arc_frames(room_frames)
    config = CONFIGS[name]
    assert run(frames, True, config, monkeypatch=monkeypatch) == \
        run(frames, False, config, monkeypatch=monkeypatch)


@needs_numba
@pytest.mark.parametrize("odometry", ["stale", "none"])
def test_fast_runs_with_stale_or_no_odometry(room_frames, odometry, monkeypatch):
    frames = arc_frames(room_frames, n=30, odometry=odometry)
    fast = run(frames, True, monkeypatch=monkeypatch)
    assert fast == run(frames, False, monkeypatch=monkeypatch)
    flags = {fl for row in fast[:-2] for fl in row[1]}
    assert ("odometry_stale" in flags) == (odometry == "stale")
    assert ("no_odometry" in flags) == (odometry == "none")


@needs_numba
def test_fast_runs_with_masks_few_points_and_gaps(room_frames, monkeypatch):
    frames = arc_frames(room_frames, n=30)
    rng = np.random.default_rng(16)
    masks = []
    for k, f in enumerate(frames):
        n = len(f.merged())
        masks.append(np.ones(n, bool) if k in (4, 5, 17) else
                     None if k % 3 == 0 else rng.random(n) < 0.3)  # frames 4, 5, 17: no points
    fast = run(frames, True, masks=masks, monkeypatch=monkeypatch)
    assert fast == run(frames, False, masks=masks, monkeypatch=monkeypatch)
    assert "few_points" in fast[4][1] and "few_points" in fast[17][1]
    assert any("fallback_wheel" in row[1] or "degenerate" in row[1] for row in
               run(frames, True, CONFIGS["tight gates"], masks, monkeypatch)[:-2])


@needs_numba
def test_a_reference_hit_clock_swapped_in_takes_the_numpy_transform(room_frames):
    """``bench_forget`` swaps ``HitClockReference`` in: it has no ``hit_transformed``, so the
    map update gives it numpy's points, and the poses stay those of the compiled clock."""
    from odometry.forget import HitClockReference

    frames = arc_frames(room_frames, n=40)
    config = CONFIGS["forget fast"]
    fast, ref = LaserOdometry("kiss", config), LaserOdometry("kiss", config)
    ref._hits = HitClockReference(config.voxel_size)
    for f in frames:
        assert bits(fast.register(f).pose) == bits(ref.register(f).pose)
    assert fast.forgotten == ref.forgotten > 0
