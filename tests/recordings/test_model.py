"""The data model: a frame's merged scan is computed once, shared read-only, and not pickled."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from recordings.model import merge_scans
from recordings.simulate import simulate


@pytest.fixture(scope="module")
def frame():
    return next(iter(simulate("office", seed=3, duration=0.3)))


def test_merged_is_computed_once_and_equals_merge_scans(frame):
    first = frame.merged()
    assert frame.merged() is first
    fresh = merge_scans(frame.scans, frame.truth)
    for name, value in vars(fresh).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(getattr(first, name), value, err_msg=name)


def test_merged_arrays_are_read_only(frame):
    scan = frame.merged()
    with pytest.raises(ValueError, match="read-only"):
        scan.ranges[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        scan.valid[:] = False


def test_pickle_leaves_the_cache_behind(frame):
    frame.merged()
    copy = pickle.loads(pickle.dumps(frame))
    assert "_merged" not in vars(copy)
    np.testing.assert_array_equal(copy.merged().ranges, frame.merged().ranges)
    assert copy.stamp == frame.stamp and len(copy.scans) == len(frame.scans)
