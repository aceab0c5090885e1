"""Example sets: summary values (Eq. 16–18), files, folds, bad input."""

import numpy as np
import pytest

from detection.patterns import SegmentBatch
from learning.errors import LearningError
from learning.examples import load_examples, load_many, save_examples
from learning.examples import ExampleSet, parse_source, summary_values

from .synthetic import synthetic_examples


def _summary_reference(P, n, c, w0):
    """Eq. 16–18 with loops."""
    best, arg = -1.0, 0
    for j in range(P.shape[1]):
        vals = P[w0, j, :n]
        if np.all(np.isnan(vals)):
            continue
        s = float(np.nansum(vals))
        if s > best:
            best, arg = s, j
    avg = best / n
    at = P[w0, arg, :n]
    q = np.mean(at >= avg) if c != 2 else np.mean(at <= avg)
    return avg, arg + 1, q


def test_summary_values_match_reference():
    rng = np.random.default_rng(0)
    n, W1, L, H = 30, 5, 10, 9
    npts = rng.integers(1, H + 1, n)
    P = np.full((n, W1, L, H), np.nan)
    for i in range(n):
        P[i, :, :, :npts[i]] = rng.random((W1, L, npts[i]))
        P[i, :, :rng.integers(0, 3)] = np.nan  # first lags missing
    cls = rng.choice([1, 2], n)
    avg, tp, qs = summary_values(P, npts, cls, 3)
    for i in range(n):
        a, t, q = _summary_reference(P[i], npts[i], cls[i], 3)
        assert avg[i] == pytest.approx(a) and tp[i] == t and qs[i] == pytest.approx(q)


def test_round_trip(tmp_path):
    ex = synthetic_examples(10, 5, 7, seed=3)
    path = save_examples(tmp_path / "ex.npz", ex)
    back = load_examples(path)
    assert back.n_ex == 15 and len(back) == 22
    np.testing.assert_array_equal(back.cls, ex.cls)
    np.testing.assert_allclose(back.batch.pnew, ex.batch.pnew.astype(np.float32), equal_nan=True)
    assert back.provenance["sources"] == ex.provenance["sources"]
    both = load_many([path, path])
    assert both.n_ex == 30 and both.run.max() == 1


def test_folds_are_contiguous_time_blocks():
    ex = synthetic_examples(60, 40, 50, seed=4, frames=50)
    folds = ex.folds(5)
    order = ex.time_order()
    assert np.all(np.diff(folds[order]) >= 0)  # non-decreasing in time
    sizes = [np.count_nonzero((folds == f) & ex.positive) for f in range(5)]
    assert min(sizes) > 0.5 * ex.n_ex / 5
    # a frame never straddles two folds
    for fr in np.unique(ex.frame):
        assert len(set(folds[ex.frame == fr].tolist())) == 1


def test_bad_input(tmp_path):
    ex = synthetic_examples(5, 5, 5, seed=5)
    other = ExampleSet(SegmentBatch(ex.batch.gap, ex.batch.n_points, ex.batch.width,
                                    ex.batch.values[:, :, :6]), ex.cls, ex.run, ex.frame,
                       ex.stamp, ex.average_pnew, ex.t_pnew, ex.q_s, ex.provenance)
    with pytest.raises(LearningError, match="different lag/window settings"):
        ExampleSet.concatenate([ex, other], ["a.npz", "b.npz"])
    with pytest.raises(LearningError, match="no example sets"):
        ExampleSet.concatenate([])
    bad = tmp_path / "x.npz"
    np.savez(bad, gap=np.zeros(2))
    with pytest.raises(LearningError, match="missing field"):
        load_examples(bad)
    with pytest.raises(LearningError, match="cannot read"):
        load_examples(tmp_path / "missing.npz")
    with pytest.raises(LearningError, match="field 'cls'"):
        ExampleSet(ex.batch, ex.cls + 5, ex.run, ex.frame, ex.stamp, ex.average_pnew,
                   ex.t_pnew, ex.q_s)
    with pytest.raises(LearningError, match="cannot make 5 folds"):
        ex.take(np.flatnonzero(ex.frame == ex.frame[0])).folds(5)
    with pytest.raises(LearningError, match="sim:SCENARIO"):
        parse_source("sim:office:x")
    assert parse_source("sim:hall:3:20").seed == 3
    assert parse_source("neg:/a/b.bag").negatives_only


def test_negative_only_runs_are_spread_over_every_fold():
    a = synthetic_examples(40, 20, 30, seed=6, frames=30)
    b = synthetic_examples(0, 0, 50, seed=7, frames=25)
    both = ExampleSet.concatenate([a, b])
    folds = both.folds(5)
    neg_run = both.run == 1
    assert sorted(set(folds[neg_run].tolist())) == [0, 1, 2, 3, 4]
    order = np.flatnonzero(neg_run)[np.argsort(both.frame[neg_run], kind="stable")]
    assert np.all(np.diff(folds[order]) >= 0)
