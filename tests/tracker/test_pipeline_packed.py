"""The pipeline's cheaper paths for the tracking process: the compiled people mask and the legs
packed straight from the segment values (the same values as the objects they replace)."""

from __future__ import annotations

import numpy as np
import pytest

from recordings.simulate import simulate
from tracker._pipeline_kernels import people_mask, people_mask_numpy
from tracker.pipeline import Pipeline, _legs_of_values, _pack_legs, _pool_of_values

from .test_pipeline import _config


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_people_mask_is_the_numpy_loop(seed):
    rng = np.random.default_rng(seed)
    inside = 0
    for _ in range(200):
        n, k = int(rng.integers(0, 400)), int(rng.integers(0, 7))
        x, y = rng.normal(0, 2, n), rng.normal(0, 2, n)
        x[rng.random(n) < 0.1] = np.nan  # no return
        valid = rng.random(n) < 0.9
        legs = rng.normal(0, 2, (k, 2))
        if n and k:  # a beam exactly on the radius, one just outside
            legs[0] = (x[0] if np.isfinite(x[0]) else 0.0, 0.0)
            y[0] = 0.35
            if n > 1:
                x[1], y[1] = legs[0, 0], np.nextafter(0.35, 1.0)
        want = people_mask_numpy(x, y, valid, legs, 0.35 ** 2)
        got = people_mask(x, y, valid, legs, 0.35 ** 2)
        if not want.any():
            assert got is None
        else:
            assert got is not None and np.array_equal(got, want)
            inside += int(want.sum())
    assert inside > 50


def test_legs_and_aid_pool_from_segment_values_are_the_packed_objects():
    """``Pipeline.detect(pack=True)`` sends the legs made of the segment values; the tracking
    process makes the aid pool of them: the same tuples as packing the objects."""
    pipe = Pipeline(_config())
    packed = Pipeline(_config())
    legs = pool = 0
    for frame in simulate("hall", seed=36, duration=3):
        f = pipe.front(frame)
        g = packed.front(frame, pack=True)
        assert g.measurements is None and g.aid_pool is None
        assert _legs_of_values(g.values) == g.packed == _pack_legs(f.measurements)
        assert _pool_of_values(g.values, pipe.config.pipeline) == _pack_legs(f.aid_pool)
        assert np.array_equal(pipe._legs[-1], packed._legs[-1])
        legs, pool = legs + len(f.measurements), pool + len(f.aid_pool)
        pipe.tracking.step(f.measurements, f.aid_pool, frame.stamp, f.pose[:2])
    assert legs > 20 and pool > 5
    assert _pool_of_values(g.values, _config(aid_radius=0.0).pipeline) == []
