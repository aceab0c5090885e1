"""Quality band on a fixed seed: a small GA run's training %correct (Eq. 27) on a simulated
example set. The figures are those before issue 17's rewrite (the same rule bases); the band
(±1.5 points, about 8 of the 517 examples) allows a different numpy / numba build and
catches a change of the DOF, the inference or the GA."""

from __future__ import annotations

import pytest

from learning.config import LearningConfig
from learning.examples import build_examples
from learning.ga import QFTRLearner


@pytest.fixture(scope="module")
def office():
    return build_examples(["sim:office:1:5"], odometry="truth", w0=0)


@pytest.mark.parametrize("method, correct", [("TAW", 80.27), ("TMN+S", 79.30)])
def test_small_ga_run_training_correct(office, method, correct):
    assert office.n_ex == 517
    learner = QFTRLearner(method=method, max_iterations=15, population=40,
                          config=LearningConfig(w0=0), random_state=0).fit(office)
    assert learner.score(office) == pytest.approx(correct, abs=1.5)
    assert learner.fitness_pop_ == pytest.approx(correct / 100, abs=0.015)
    assert 20 <= len(learner.rule_arrays_) <= 40
