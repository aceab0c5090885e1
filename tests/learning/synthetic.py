"""Seeded synthetic example sets for the learning tests (hand-made, not the simulator).

Legs of moving people (mp) have high P_new at recent lags, legs of static people (sp) low
P_new, both with leg-like gap / nPoints / width; static objects (so) are mostly wider or
narrower with low P_new, and a few leg-like ones with some noise.
"""

from __future__ import annotations

import numpy as np

from detection.patterns import SegmentBatch
from learning.examples import ExampleSet, summary_values


def synthetic_examples(n_mp: int = 60, n_sp: int = 40, n_so: int = 80, *, seed: int = 0,
                       windows: int = 5, lags: int = 10, frames: int = 40) -> ExampleSet:
    rng = np.random.default_rng(seed)
    cls = np.concatenate([np.full(n_mp, 1), np.full(n_sp, 2), np.full(n_so, 0)]).astype(np.int64)
    n = cls.size
    H = 16
    leg = cls > 0
    n_points = np.where(leg, rng.integers(4, 12, n), rng.integers(2, 16, n)).astype(np.int64)
    width = np.where(leg, rng.uniform(0.08, 0.18, n), rng.choice([0.03, 0.4], n) + rng.uniform(0, 0.2, n))
    gap = np.where(leg, rng.uniform(0.3, 1.2, n), rng.uniform(0.0, 0.6, n))
    level = np.where(cls == 1, rng.uniform(0.6, 0.95, n), rng.uniform(0.0, 0.2, n))
    # a tenth of the static objects look like moving legs in P_new (noise)
    level = np.where((cls == 0) & (rng.random(n) < 0.1), rng.uniform(0.5, 0.9, n), level)
    lag_gain = np.linspace(1.0, 0.6, lags)
    pnew = np.full((n, windows, lags, H), np.nan)
    for i in range(n):
        k = n_points[i]
        base = level[i] * lag_gain[None, :, None] * (1 - 0.1 * np.arange(windows))[:, None, None]
        vals = np.clip(base + rng.normal(0, 0.08, (windows, lags, k)), 0, 1)
        pnew[i, :, :, :k] = vals
    batch = SegmentBatch.from_padded(gap, n_points, width, pnew)
    order = rng.permutation(n)
    frame = np.sort(rng.integers(0, frames, n))[np.argsort(order)]
    avg, tp, qs = summary_values(pnew, n_points, cls, 3)
    return ExampleSet(batch, cls, np.zeros(n, np.int64), frame, frame * 0.1, avg, tp, qs,
                      {"sources": [{"kind": "synthetic", "path": f"seed {seed}"}], "w0": 3})
