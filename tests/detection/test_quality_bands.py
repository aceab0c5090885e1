"""Quality bands on fixed seeds: the shipped rule base on short simulated runs (true poses).

The figures are those of the detector before issue 17's rewrite (the same to the segment);
the bands are wide enough for a different numpy / numba build (a few segments whose class
sits at a tie) and tight enough to catch a change of behaviour (about 8 segments)."""

from __future__ import annotations

import pytest

from detection import DetectionConfig, PeopleDetector, load_classifier
from recordings.simulate import simulate

# scenario, seed: leg precision, leg recall, %correct of the candidates' classes
BANDS = {("office", 3): (0.950, 0.321, 86.22), ("hall", 5): (0.991, 0.535, 90.85)}


@pytest.mark.parametrize("scenario, seed", sorted(BANDS))
def test_shipped_rules_precision_recall_and_correct_classes(scenario, seed):
    det = PeopleDetector(classifier=load_classifier(None, DetectionConfig())[0])
    tp = fp = fn = correct = total = 0
    for f in simulate(scenario, seed=seed, duration=6.0):
        for s in det.detect(f, f.truth.robot_pose).segments:
            if not s.is_candidate or s.true_class is None:
                continue
            leg, said_leg = s.true_class in ("mp", "sp"), s.pred_class in ("mp", "sp")
            tp, fp, fn = tp + (leg and said_leg), fp + (said_leg and not leg), fn + (leg and not said_leg)
            correct += s.pred_class == s.true_class
            total += 1
    precision, recall, pct = BANDS[(scenario, seed)]
    assert total > 4000
    assert tp / (tp + fp) == pytest.approx(precision, abs=0.02)
    assert tp / (tp + fn) == pytest.approx(recall, abs=0.02)
    assert 100.0 * correct / total == pytest.approx(pct, abs=0.5)
