"""Scan-based occlusion reasoning: ScanView, the miss likelihood, the negative-information
update (against a plain per-sample reference) and the tracker with ``scan=``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tracker import LegMeasurement, MultiTargetTracker, TrackerConfig, TrackerError
from tracker.motion import CVMotion, IMMMotion
from tracker.motion_batch import miss_update_many
from tracker.visibility import (ScanView, hidden_fraction, miss_likelihood, negative_update,
                                whitened_samples)


def ring_view(origin=(0.0, 0.0), radius=10.0, n=720, blocks=()):
    """A full-circle scan of a round room of ``radius``; ``blocks``: (bearing_lo, bearing_hi,
    range) sectors where something closer returns."""
    b = -math.pi + np.arange(n) * 2 * math.pi / n
    r = np.full(n, radius)
    for lo, hi, rng in blocks:
        r[(b >= lo) & (b <= hi)] = rng
    return ScanView.from_polar(origin, b, r)


def reference_likelihood(view, p, p_detect, margin, half_width, n_rays=5):
    """ℓ and h of one point, beam by beam with plain loops (the oracle)."""
    dx, dy = p[0] - view.origin[0], p[1] - view.origin[1]
    r = math.hypot(dx, dy)
    free = hidden = 0
    for off in np.linspace(-half_width, half_width, n_rays):
        phi = math.atan2(dy, dx) + math.atan2(off, r)
        gaps = [abs(math.remainder(b - phi, 2 * math.pi)) for b in view.bearing]
        k = int(np.argmin(gaps))
        rho = view.ranges[k] if gaps[k] <= view.max_gap else math.nan
        if not math.isnan(rho):
            free += rho > r + margin
            hidden += rho < r - margin
    return 1.0 - p_detect * free / n_rays, hidden / n_rays


def reference_update(x, P, view, samples, p_detect, margin, half_width):
    """The moment-matched miss posterior of one Gaussian, sample by sample."""
    w, V = np.linalg.eigh(P)
    L = V * np.sqrt(np.clip(w, 0, None))
    weights, hid = [], []
    for u in samples:
        ell, h = reference_likelihood(view, x + L @ u, p_detect, margin, half_width)
        weights.append(ell)
        hid.append(h)
    weights = np.array(weights)
    wn = weights / weights.sum()
    mu = wn @ samples
    C = sum(wi * np.outer(u - mu, u - mu) for wi, u in zip(wn, samples))
    return x + L @ mu, L @ C @ L.T, weights.mean(), float(wn @ np.array(hid))


def test_scan_view_sorts_wraps_and_marks_no_return():
    v = ScanView.from_polar((1.0, 2.0), [3.0, 3 * math.pi / 2, -0.5], [1.0, np.inf, -1.0])
    assert np.all(np.diff(v.bearing) >= 0)
    assert np.all((v.bearing >= -math.pi) & (v.bearing < math.pi))
    assert np.isclose(v.bearing[0], -math.pi / 2)  # 3π/2 wrapped
    assert np.isnan(v.ranges[0]) and np.isnan(v.ranges[1])  # inf and negative: no return
    assert v.ranges[2] == 1.0


@pytest.mark.parametrize("args, match", [
    (((0.0,), [0.0], [1.0]), "scan.origin"),
    (((0.0, np.nan), [0.0], [1.0]), "scan.origin"),
    (((0.0, 0.0), [0.0, 1.0], [1.0]), "scan.ranges"),
    (((0.0, 0.0), [np.nan], [1.0]), "scan.bearing"),
])
def test_scan_view_bad_input(args, match):
    with pytest.raises(TrackerError, match=match):
        ScanView.from_polar(*args)


def test_from_merged_rotates_into_the_world():
    class Merged:
        bearing = np.array([0.0, 0.5])
        ranges = np.array([2.0, 3.0])
        valid = np.array([True, False])

    v = ScanView.from_merged(Merged(), (1.0, -1.0, 0.25))
    assert np.allclose(v.origin, (1.0, -1.0))
    assert np.allclose(v.bearing, (0.25, 0.75))
    assert v.ranges[0] == 2.0 and np.isnan(v.ranges[1])


def test_the_nearest_beam_says_free_and_outside_the_field_of_view_nothing():
    b = np.radians(np.arange(-90, 91, 1.0))  # a 180° laser looking along +x
    r = np.arange(b.size, dtype=float)  # beam k returns at k m
    r[135] = 1.0  # bearing +45°: something at 1 m
    v = ScanView.from_polar((0, 0), b, r)
    pts = np.array([[5.0, 0.0], [0.0, 3.0], [-4.0, 0.0], [2.0, 2.0]])
    ell, hid = miss_likelihood(v, pts, 0.8, 0.25, 0.0, n_rays=1)
    np.testing.assert_allclose(ell, [0.2, 0.2, 1.0, 1.0])  # beams 90 and 180 pass beyond
    np.testing.assert_allclose(hid, [0.0, 0.0, 0.0, 1.0])  # behind: nothing; at 45°: hidden

def test_miss_likelihood_free_hidden_and_unknown():
    v = ring_view(blocks=[(-0.2, 0.2, 2.0)])  # something at 2 m straight ahead
    pts = np.array([[5.0, 0.0],    # behind it: hidden
                    [0.0, 5.0],    # in plain view, beams pass to the wall: free
                    [1.0, 9.9]])  # at the wall: the beams return at it, no information
    ell, hid = miss_likelihood(v, pts, 0.9, 0.25, 0.15)
    assert np.allclose(ell, [1.0, 0.1, 1.0])
    assert np.allclose(hid, [1.0, 0.0, 0.0])
    nan_view = ScanView.from_polar((0, 0), v.bearing, np.full(v.bearing.size, np.nan))
    ell, hid = miss_likelihood(nan_view, pts, 0.9, 0.25, 0.15)
    assert np.all(ell == 1.0) and np.all(hid == 0.0)


def test_whitened_samples_are_exactly_standard():
    u = whitened_samples(64)
    assert u.shape == (64, 4)
    assert np.allclose(u.mean(axis=0), 0, atol=1e-12)
    assert np.allclose(u.T @ u / 64, np.eye(4), atol=1e-12)
    assert np.array_equal(u, whitened_samples(64))  # seeded: reproducible


def test_negative_update_no_information_leaves_the_gaussian():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((3, 4, 4))
    P = A @ A.swapaxes(1, 2) * 0.05 + np.eye(4) * 0.01
    x = rng.standard_normal((3, 4))
    v = ScanView.from_polar((0, 0), [0.0], [np.nan])  # no return anywhere
    xn, Pn, like, hid = negative_update(x, P, v, whitened_samples(64), 0.9, 0.25, 0.15)
    assert np.allclose(xn, x, atol=1e-12) and np.allclose(Pn, P, atol=1e-12)
    assert np.allclose(like, 1.0) and np.allclose(hid, 0.0)


def test_negative_update_matches_the_reference():
    rng = np.random.default_rng(11)
    v = ring_view(n=360, blocks=[(-0.3, 0.1, 2.5), (1.0, 1.3, 4.0)])
    samples = whitened_samples(32, seed=5)
    x = np.array([[4.0, 0.2, 1.0, 0.0], [3.0, 4.0, -0.5, 0.3], [0.0, -6.0, 0.0, 1.0]])
    A = rng.standard_normal((3, 4, 4)) * 0.3
    P = A @ A.swapaxes(1, 2) + np.eye(4) * 0.05
    xn, Pn, like, hid = negative_update(x, P, v, samples, np.array([0.9, 0.5, 0.9]), 0.25, 0.15)
    for k, pd in enumerate((0.9, 0.5, 0.9)):
        rx, rP, rl, rh = reference_update(x[k], P[k], v, samples, pd, 0.25, 0.15)
        assert np.allclose(xn[k], rx, atol=1e-10)
        assert np.allclose(Pn[k], rP, atol=1e-10)
        assert np.isclose(like[k], rl) and np.isclose(hid[k], rh)
        assert np.all(np.linalg.eigvalsh(Pn[k]) > -1e-12)


def test_negative_update_moves_a_half_visible_track_into_the_shadow():
    # an occluder at 3 m covers bearings >= 0: the upper half of the prediction is hidden
    v = ring_view(blocks=[(0.0, math.pi / 2, 3.0)])
    x = np.array([[6.0, 0.0, 0.0, 0.0]])
    P = np.diag([0.05, 0.3, 0.2, 0.2])[None]
    P[0, 1, 3] = P[0, 3, 1] = 0.15  # y and vy correlated
    xn, Pn, like, hid = negative_update(x, P, v, whitened_samples(256), 0.9, 0.25, 0.15)
    assert xn[0, 1] > 0.2  # moved into the shadow (y > 0)
    assert xn[0, 3] > 0.05  # and the correlated velocity with it
    assert Pn[0, 1, 1] < 0.3  # the visible half is cut away
    assert 0.1 < like[0] < 1.0 and hid[0] > 0.8


@pytest.mark.parametrize("kind", ["cv", "imm"])
def test_miss_update_many_updates_modes_and_mode_probabilities(kind):
    z, R = np.array([6.0, 0.0]), np.eye(2) * 0.2
    mo = (CVMotion(z, R, 1.5, 1.0) if kind == "cv" else
          IMMMotion(z, R, 1.5, 0.05, 0.1, 1.0, p_cv=0.5))
    if kind == "imm":
        mo.static.P = np.diag([0.01, 0.01, 0.01, 0.01])  # static mode sure it is in plain view
        mo.static.x = np.array([[6.0], [-0.5], [0.0], [0.0]])
    v = ring_view(blocks=[(0.0, math.pi / 2, 3.0)])
    like, hid = miss_update_many([mo], v, whitened_samples(128), 0.9, 0.25, 0.15)
    assert like.shape == (1,) and 0 < like[0] <= 1
    assert mo.x[1] > 0.0  # the combined estimate moved into the shadow
    if kind == "imm":
        assert np.isclose(mo.imm.mu.sum(), 1.0)
        assert mo.p_cv > 0.5  # the mode that could be hidden gains
        assert np.allclose(mo.imm.x[:, 0], mo.imm.mu @ np.stack((mo.cv.x[:, 0], mo.static.x[:, 0])))


def test_hidden_fraction():
    v = ring_view(blocks=[(-0.2, 0.2, 2.0)])
    c = np.array([[5.0, 0.0], [0.0, 5.0]])
    P = np.broadcast_to(np.eye(2) * 0.01, (2, 2, 2))
    h = hidden_fraction(v, c, P, whitened_samples(64), 0.5, 0.15)
    assert h[0] > 0.95 and h[1] == 0.0
    assert hidden_fraction(v, np.zeros((0, 2)), np.zeros((0, 2, 2)), whitened_samples(8),
                           0.5, 0.15).shape == (0,)


def walker_legs(t: float, x0: float = -3.0, y: float = 5.0, speed: float = 1.0):
    cx = x0 + speed * t
    s = 0.15 * math.sin(2 * math.pi * t)
    return [LegMeasurement(cx + s, y + 0.1, "mp", 1.0), LegMeasurement(cx - s, y - 0.1, "mp", 1.0)]


def scenario(hide_with_occluder: bool, config: TrackerConfig, use_scan: bool = True):
    """A walker along y = 5 m, unseen for 1 s from t = 3 s: behind a pillar at 2 m (its
    shadow covers the walker) or in plain view (the beams pass to the wall at 10 m)."""
    tracker = MultiTargetTracker(config)
    ids, flags = [], []
    for k in range(60):
        t = k * 0.1
        hidden = 3.0 <= t < 4.0
        legs = [] if hidden else walker_legs(t)
        cx = -3.0 + t
        bearing = math.atan2(5.0, cx)
        blocks = [(bearing - 0.15, bearing + 0.15, 2.0)] if hidden and hide_with_occluder else []
        view = ring_view(blocks=blocks)
        tracks = tracker.step(legs, t, sensor=(0.0, 0.0), scan=view if use_scan else None)
        confirmed = [tr for tr in tracks if tr.confirmed]
        ids.append([tr.id for tr in confirmed])
        flags.append([tr.flags for tr in confirmed])
    return ids, flags


@pytest.mark.parametrize("leg_association", [True, False])
def test_walker_behind_a_pillar_keeps_its_identity(leg_association):
    cfg = TrackerConfig(leg_association=leg_association)
    ids, flags = scenario(True, cfg)
    assert ids[10] == [1] and ids[-1] == [1]  # one identity through the occlusion
    assert all(i == [1] for i in ids[10:])
    assert any("occluded" in f[0] for f in flags[35:40])  # the scan said it was hidden
    # without the scan nothing hides it: it dies after max_misses and comes back as a new id
    ids_blind, _ = scenario(True, cfg, use_scan=False)
    assert ids_blind[-1] != [1]


def test_walker_gone_in_plain_view_is_dropped_sooner():
    cfg = TrackerConfig(max_misses_seen_empty=2, max_misses=5)
    ids, flags = scenario(False, cfg)
    assert ids[29] == [1]
    assert 1 not in ids[32]  # seen empty twice → deleted
    assert not any("occluded" in f for fr in flags[30:40] for f in fr)
    ids5, _ = scenario(False, TrackerConfig(max_misses_seen_empty=5, max_misses=5))
    assert 1 in ids5[32]


def test_step_refuses_a_scan_that_is_not_a_view():
    with pytest.raises(TrackerError, match="field 'scan'"):
        MultiTargetTracker().step([], 0.0, scan=np.zeros((3, 2)))


@pytest.mark.parametrize("field, value, match", [
    ("scan_p_detect", 1.5, "scan_p_detect"),
    ("p_leg_hidden", -0.1, "p_leg_hidden"),
    ("scan_margin", 0.0, "scan_margin"),
    ("scan_samples", 0, "scan_samples"),
    ("max_misses_seen_empty", 0, "max_misses_seen_empty"),
    ("negative_information", 1, "negative_information"),
])
def test_config_bad_scan_fields(field, value, match):
    with pytest.raises(TrackerError, match=match):
        TrackerConfig(**{field: value})
