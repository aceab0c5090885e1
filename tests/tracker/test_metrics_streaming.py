"""The evaluator folds its motmetrics events into counts every few frames (bounded memory):
the figures must be those motmetrics computes on the whole run at once."""

from __future__ import annotations

from dataclasses import dataclass

import motmetrics as mm
import numpy as np
import pytest

from tracker.app.metrics import TrackingEvaluator


@dataclass
class _Track:
    id: int
    x: float
    y: float
    moving: bool
    confirmed: bool = True


def _random_run(seed: int, frames: int = 90):
    rng = np.random.default_rng(seed)
    people = {i: rng.uniform(-3, 3, 2) for i in range(5)}
    label = {i: 100 + i for i in people}
    next_id = 200
    run = []
    for k in range(frames):
        truth, tracks = [], []
        for pid, pos in people.items():
            pos += rng.normal(0, 0.05, 2)
            if rng.random() < 0.9:
                truth.append((pid, float(pos[0]), float(pos[1]), bool(pid % 2)))
            if rng.random() < 0.05:  # identity switch of the track following this person
                label[pid] = next_id
                next_id += 1
            if rng.random() < 0.85:
                q = pos + rng.normal(0, 0.15, 2)
                tracks.append(_Track(label[pid], float(q[0]), float(q[1]), bool(pid % 2) ^ (rng.random() < 0.1)))
        if rng.random() < 0.3:  # a false track
            q = rng.uniform(-3, 3, 2)
            tracks.append(_Track(next_id + 1000, float(q[0]), float(q[1]), True))
        run.append((truth, tracks))
    return run


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_folded_counts_equal_motmetrics_on_the_whole_run(seed):
    run = _random_run(seed)
    folded = TrackingEvaluator(compact_every=7)
    whole = TrackingEvaluator(compact_every=10 ** 6)
    acc = mm.MOTAccumulator(auto_id=True)
    for truth, tracks in run:
        folded.add_frame(truth, tracks)
        whole.add_frame(truth, tracks)
        X = np.array([t[1:3] for t in truth]).reshape(-1, 2)
        Y = np.array([(t.x, t.y) for t in tracks]).reshape(-1, 2)
        D = np.linalg.norm(X[:, None] - Y[None], axis=2) if len(X) and len(Y) else np.zeros((len(X), len(Y)))
        acc.update([t[0] for t in truth], [t.id for t in tracks], np.where(D <= 0.5, D, np.nan))
    ref = mm.metrics.create().compute(acc, metrics=["mota", "motp", "idf1", "num_switches",
                                                    "num_false_positives", "num_misses",
                                                    "mostly_tracked", "mostly_lost",
                                                    "num_unique_objects"], name="r").iloc[0]
    a, b = folded.summary(), whole.summary()
    assert a.id_switches > 0
    for m in (a, b):
        assert m.mota == pytest.approx(ref["mota"], abs=1e-12)
        assert m.motp == pytest.approx(ref["motp"], abs=1e-12)
        assert m.idf1 == pytest.approx(ref["idf1"], abs=1e-12)
        assert m.id_switches == ref["num_switches"]
        assert m.false_positives == ref["num_false_positives"] and m.misses == ref["num_misses"]
        assert m.mostly_tracked == ref["mostly_tracked"] and m.mostly_lost == ref["mostly_lost"]
        assert m.objects == ref["num_unique_objects"]
    assert a.state_accuracy == pytest.approx(b.state_accuracy) and a.state_matches == b.state_matches
    assert a.ospa == pytest.approx(b.ospa) and a.gospa == pytest.approx(b.gospa)
