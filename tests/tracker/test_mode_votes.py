"""The legs' class votes inside the IMM (TrackerConfig.mode_vote_accuracy): a vote
likelihood multiplied into the predicted mode probabilities before each update."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tracker import LegMeasurement, MultiTargetTracker, TrackerConfig, TrackerError


def _walk(config: TrackerConfig, cls: str | None, frames: int = 20, speed: float = 1.0,
          score: float = 1.0) -> MultiTargetTracker:
    """One person walking along x at ``speed``, both legs seen, voted ``cls``."""
    tracker = MultiTargetTracker(config)
    for k in range(frames):
        x = speed * 0.1 * k
        tracker.step([LegMeasurement(x - 0.1, 0.1, cls, score),
                      LegMeasurement(x + 0.1, -0.1, cls, score)], 0.1 * k)
    return tracker


def _reference_mu(cbar: np.ndarray, likelihood: np.ndarray, vm: float, vs: float,
                  a: float) -> np.ndarray:
    """μ ∝ c̄ · P(votes | mode) · Λ, with P(mp | CV) = P(sp | static) = a (straight from the
    definition, one factor per vote)."""
    vote = np.array([a ** vm * (1 - a) ** vs, (1 - a) ** vm * a ** vs])
    mu = cbar * vote * likelihood
    return mu / mu.sum()


@pytest.mark.parametrize("vm, vs", [(2.0, 0.0), (0.0, 1.5), (0.7, 0.2), (0.0, 0.0)])
def test_vote_prior_is_the_vote_likelihood_times_the_predicted_modes(vm, vs):
    a = 0.8
    tracker = _walk(TrackerConfig(mode_vote_accuracy=a), None, frames=8)
    imm = tracker._tracks[0].motion.imm
    cbar = imm.cbar.copy()
    tracker._vote_prior(np.array([vm]), np.array([vs]))
    # with a flat likelihood Λ the update leaves μ = c̄ · vote (normalised)
    np.testing.assert_allclose(imm.cbar, _reference_mu(cbar, np.ones(2), vm, vs, a), atol=1e-12)


def test_votes_off_at_one_half_change_nothing():
    tracker = _walk(TrackerConfig(mode_vote_accuracy=0.5), "sp", frames=8)
    imm = tracker._tracks[0].motion.imm
    cbar = imm.cbar.copy()
    tracker._vote_prior(np.array([3.0]), np.array([0.0]))
    np.testing.assert_array_equal(imm.cbar, cbar)


@pytest.mark.parametrize("association", ["jpda", "gnn"])
@pytest.mark.parametrize("leg_association", [True, False])
def test_update_takes_the_vote_likelihood(association, leg_association):
    """The posterior mode odds with votes are the odds without them times (a / (1 − a)) to
    the expected net vote (two legs of score 0.6, both with the track)."""
    a = 0.9
    kw = dict(association=association, leg_association=leg_association)
    on = _walk(TrackerConfig(mode_vote_accuracy=a, **kw), None, frames=10)
    off = _walk(TrackerConfig(mode_vote_accuracy=0.5, **kw), None, frames=10)
    legs = [LegMeasurement(0.9, 0.1, "sp", 0.6), LegMeasurement(1.1, -0.1, "sp", 0.6)]
    for tr in (on, off):
        tr.step(legs, 1.0)
    mu_on, mu_off = on._tracks[0].motion.imm.mu, off._tracks[0].motion.imm.mu
    ratio = math.log(mu_on[1] / mu_on[0]) - math.log(mu_off[1] / mu_off[0])
    expected = 1.2 * math.log(a / (1 - a))  # both legs are taken with β ≈ 1
    assert ratio == pytest.approx(expected, rel=0.02)


def test_a_voted_walker_keeps_little_static_weight():
    voted = _walk(TrackerConfig(mode_vote_accuracy=0.75), "mp", speed=0.3)
    plain = _walk(TrackerConfig(mode_vote_accuracy=0.5), "mp", speed=0.3)
    p_voted, p_plain = voted._tracks[0].motion.p_cv, plain._tracks[0].motion.p_cv
    assert p_voted > p_plain
    assert p_voted > 0.99


def test_a_person_voted_static_turns_static_sooner():
    """A person stops after 2 s; its legs are voted ``sp`` from then on: with the votes in
    the filter the static mode takes over in fewer frames."""
    def frames_to_static(config):
        tracker = MultiTargetTracker(config)
        for k in range(40):
            x = 0.1 * min(k, 20)
            cls = "mp" if k < 20 else "sp"
            tracks = tracker.step([LegMeasurement(x - 0.1, 0.1, cls),
                                   LegMeasurement(x + 0.1, -0.1, cls)], 0.1 * k)
            if k >= 20 and tracks[0].mode_probability < 0.5:
                return k - 20
        return 99

    assert frames_to_static(TrackerConfig(mode_vote_accuracy=0.75)) < \
        frames_to_static(TrackerConfig(mode_vote_accuracy=0.5))


def test_votes_are_on_by_default():
    assert TrackerConfig().mode_vote_accuracy > 0.5


@pytest.mark.parametrize("bad", [0.4, 1.0, -1.0, float("nan")])
def test_bad_vote_accuracy(bad):
    with pytest.raises(TrackerError, match="mode_vote_accuracy"):
        TrackerConfig(mode_vote_accuracy=bad)
