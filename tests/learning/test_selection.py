"""Rule subset selection (§5.7): prefix rule bases and ILS on tiny rule bases."""

import itertools

import numpy as np
import pytest

from learning.evaluation import classify, fitness_pop
from learning.selection import SubsetScorer, ils, local_search, prefix_scores, select_subset


def _brute_best(dof, cls, ex, agg):
    R = dof.shape[0]
    best = -np.inf
    for bits in itertools.product([False, True], repeat=R):
        m = np.array(bits)
        f = fitness_pop(classify(dof[m], cls[m], np.ones(m.sum()), agg), ex)[0] if m.any() \
            else fitness_pop(np.zeros(len(ex), int), ex)[0]
        best = max(best, f)
    return best


def test_ils_finds_the_known_best_subset():
    # rows: 4 mp, 2 sp, 3 negatives. Good rules 0, 1, 3; rule 2 fires on negatives and on an
    # sp row; rule 4 duplicates rule 0 but also fires on a negative.
    ex = np.array([1, 1, 1, 1, 2, 2, 0, 0, 0])
    dof = np.array([
        [1, 1, 0, 0, 0, 0, 0, 0, 0],
        [0, 0, 1, 1, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 1, 0, 1, 1, 0],
        [0, 0, 0, 0, .5, 1, 0, 0, 0],
        [1, 1, 0, 0, 0, 0, 0, 0, 1]], float)
    cls = np.array([1, 1, 1, 2, 1])
    fit = np.array([0.9, 0.8, 0.7, 0.6, 0.5])
    keep, score = select_subset(dof, cls, np.ones(5), fit, "A", ex,
                                np.random.default_rng(0))
    assert keep.tolist() == [True, True, False, True, False]
    assert score == 1.0 == _brute_best(dof, cls, ex, "A")


def test_threshold_changes_the_best_subset():
    # rule 1 finds the third mp row (DOF 1) but also fires weakly (0.0005) on both negatives:
    # without a threshold those two fp cost more than the fn it saves, so ILS drops it; with
    # min_psi 1e-3 its weak firings do not count and the best subset keeps it.
    ex = np.array([1, 1, 1, 0, 0])
    dof = np.array([[1, 1, 0, 0, 0],
                    [0, 0, 1, .0005, .0005]], float)
    cls = np.array([1, 1])
    fit = np.array([0.9, 0.8])
    keep0, s0 = select_subset(dof, cls, np.ones(2), fit, "M", ex, np.random.default_rng(0))
    assert keep0.tolist() == [True, False] and s0 == pytest.approx(2 / 3)
    keep1, s1 = select_subset(dof, cls, np.ones(2), fit, "M", ex, np.random.default_rng(0),
                              min_psi=1e-3)
    assert keep1.tolist() == [True, True] and s1 == 1.0
    assert SubsetScorer(dof, cls, np.ones(2), "M", ex).score(np.ones(2, bool)) == \
        pytest.approx(1 / 3)


def test_neighbour_scores_match_full_evaluation():
    rng = np.random.default_rng(1)
    R, n = 8, 120
    dof = np.where(rng.random((R, n)) < 0.3, rng.random((R, n)), 0.0)
    cls = rng.choice([1, 2], R)
    ex = rng.choice([0, 1, 2], n)
    for agg, t in (("M", 0.0), ("A", 0.0), ("M", 0.4), ("A", 0.7)):
        sc = SubsetScorer(dof, cls, np.ones(R), agg, ex, min_psi=t)
        mask = rng.random(R) < 0.5
        wrong = sc.wrong(sc.predict(mask))
        for flips in [(0,), (3,), (2, 5)]:
            m2 = mask.copy()
            m2[list(flips)] ^= True
            assert np.isclose(sc.neighbour_score(mask, wrong, flips), sc.score(m2))


def test_prefix_scores_match_direct():
    rng = np.random.default_rng(2)
    R, n = 6, 80
    dof = np.where(rng.random((R, n)) < 0.3, rng.random((R, n)), 0.0)
    cls = rng.choice([1, 2], R)
    ex = rng.choice([0, 1, 2], n)
    order = rng.permutation(R)
    sc = SubsetScorer(dof, cls, np.ones(R), "M", ex, min_psi=0.3)
    got = prefix_scores(sc, order)
    for i in range(R):
        m = np.zeros(R, bool)
        m[order[:i + 1]] = True
        assert np.isclose(got[i], sc.score(m))


def test_local_search_reaches_a_local_optimum_and_ils_never_worsens():
    rng = np.random.default_rng(3)
    R, n = 10, 200
    dof = np.where(rng.random((R, n)) < 0.25, rng.random((R, n)), 0.0)
    cls = rng.choice([1, 2], R)
    ex = rng.choice([0, 1, 1, 2], n)
    sc = SubsetScorer(dof, cls, np.ones(R), "A", ex)
    m0 = np.ones(R, bool)
    m, s = local_search(sc, m0, sc.score(m0))
    for j in range(R):  # no single flip improves
        m2 = m.copy()
        m2[j] ^= True
        assert sc.score(m2) <= s + 1e-12
    m3, s3 = ils(sc, m0, np.random.default_rng(0), max_restarts=3)
    assert s3 >= s - 1e-12
