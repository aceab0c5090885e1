"""The compiled beam lookup of :func:`tracker.visibility.miss_likelihood` against the
definition, ray by ray (:func:`tests.tracker.oracles.miss_likelihood`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from recordings.simulate import simulate
from tracker.visibility import ScanView, miss_likelihood

from . import oracles


@pytest.fixture(scope="module")
def hall_views():
    rng = np.random.default_rng(11)
    views = []
    for k, f in enumerate(simulate("hall", seed=5, duration=3.0)):
        if k % 10 == 0:
            pose = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
            views.append(ScanView.from_merged(f.merged(), pose))
    return views


def _same(view, pts, *args):
    got = miss_likelihood(view, pts, *args)
    for u, v in zip(got, oracles.miss_likelihood(view, pts, *args)):
        np.testing.assert_allclose(u, v, atol=1e-12)
    return got


@pytest.mark.parametrize("n_rays", [1, 2, 5, 9])
def test_fractions_on_hall_scans(hall_views, n_rays):
    rng = np.random.default_rng(n_rays)
    for view in hall_views:
        pts = np.concatenate([rng.uniform(-15, 15, (150, 2)), view.origin[None, :]])
        ell, hid = _same(view, pts, 0.85, 0.3, 0.2, n_rays)
        assert np.all((0 <= hid) & (hid <= 1)) and np.all(ell <= 1)
    assert (hid > 0).any() and (ell < 1).any()  # both fractions are exercised


def test_fractions_near_the_wrap_and_beyond_the_field_of_view():
    # beams every 1 deg over half the circle (a field of view with a gap behind), points near
    # beams, at ±pi and beyond the gap
    b = np.radians(np.arange(-90.0, 90.0, 1.0))
    r = np.where(np.arange(b.size) % 7 == 0, np.nan, 5.0 + np.sin(b))
    view = ScanView.from_polar((0.5, -0.25), b + 0.3, r)
    ang = np.concatenate([view.bearing, view.bearing + math.radians(0.3), [math.pi, -math.pi, 2.0, 3.1]])
    for rad in (0.5, 4.0, 7.0):
        pts = view.origin + rad * np.column_stack((np.cos(ang), np.sin(ang)))
        _same(view, pts, np.full(len(pts), 0.9), 0.25, 0.15, 5)


def test_an_empty_view_and_no_points():
    empty = ScanView.from_polar((0.0, 0.0), np.zeros(0), np.zeros(0))
    ell, hid = _same(empty, np.ones((4, 2)), 0.9, 0.3, 0.2)
    np.testing.assert_array_equal(ell, 1.0)
    np.testing.assert_array_equal(hid, 0.0)
    view = ScanView.from_polar((0.0, 0.0), np.linspace(-3, 3, 50), np.full(50, 4.0))
    ell, hid = _same(view, np.zeros((0, 2)), 0.9, 0.3, 0.2)
    assert ell.shape == hid.shape == (0,)
