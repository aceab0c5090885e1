"""Rule evaluation (Eq. 21–27) and token competition on hand-made cases."""

import numpy as np
import pytest

from detection.qftr import RuleArrays, infer
from tests.detection.oracles import infer_reference
from learning.evaluation import (classify, errors, evaluate_population, fitness_pop,
                                 rule_stats, token_competition)


def test_rule_stats_by_hand():
    # rows: classes mp, mp, sp, so
    ex = np.array([1, 1, 2, 0])
    dof = np.array([[1.0, 0.5, 0.0, 0.2],   # mp rule: 2 tp, 1 fp (negative)
                    [0.0, 0.0, 0.8, 0.0]])  # sp rule: 1 tp, nothing else
    st = rule_stats(dof, np.array([1, 2]), ex)
    assert st.n_tp.tolist() == [2, 1]
    assert st.tp[0] == pytest.approx(2 + 1.5 / 2)
    assert st.fp[0] == pytest.approx(1 + 0.2)
    assert st.fp[1] == 0.0
    assert st.fn.tolist() == [0, 0]
    assert st.confidence[0] == pytest.approx(10 ** -1.2)
    assert st.support[0] == pytest.approx(1.0)
    assert st.fitness_raw[1] == pytest.approx(1.0)
    assert st.covered.tolist() == [3, 1]


def test_fn_counts_missed_examples_of_the_rule_class():
    ex = np.array([1, 1, 1, 2])
    st = rule_stats(np.array([[0.5, 0.0, 0.0, 0.0]]), np.array([1]), ex)
    assert st.fn[0] == 2
    assert st.support[0] == pytest.approx(1.5 / 3.5)


def test_token_competition_hand_made():
    # 4 mp rows, 1 sp row, 1 negative
    ex = np.array([1, 1, 1, 1, 2, 0])
    rule_cls = np.array([1, 1, 2, 1])
    dof = np.array([[1, 1, 0, 0, 1, 1],    # r0 strongest mp: seizes rows 0, 1 (not the sp row)
                    [0, 1, 1, 0, 0, 0],    # r1: row 1 taken by r0, seizes row 2
                    [1, 0, 0, 0, 1, 0],    # r2 (sp): can only seize the sp row 4
                    [0, 0, 0, 0, 0, 1]],   # r3: covers only the negative: no token
                   dtype=float)
    raw = np.array([0.9, 0.5, 0.7, 0.3])
    seized, owner = token_competition(dof, rule_cls, ex, raw)
    assert seized.tolist() == [2, 1, 1, 0]
    assert owner.tolist() == [0, 0, 1, -1, 2, -1]
    st, fit, own = evaluate_population(dof, rule_cls, ex)
    # fitness = raw · seized / covered (covered counts negatives and other classes too)
    seized2 = np.bincount(own[own >= 0], minlength=4)
    np.testing.assert_allclose(fit, st.fitness_raw * seized2 / st.covered)
    assert fit[3] == 0.0  # a rule covering only negatives seizes nothing


def test_token_ties_go_to_lower_index():
    ex = np.array([1, 1])
    dof = np.ones((2, 2))
    seized, owner = token_competition(dof, np.array([1, 1]), ex, np.array([0.5, 0.5]))
    assert owner.tolist() == [0, 0] and seized.tolist() == [2, 0]


def _rules(cls, conf):
    R = len(cls)
    t = np.tile([0.0, 0.0, 1.0, 1.0], (R, 1))
    return RuleArrays(t, t, t, np.zeros(R, np.int64), t, np.zeros(R), np.zeros(R), t,
                      np.asarray(cls), np.asarray(conf, float))


@pytest.mark.parametrize("weights", ["N", "W"])
@pytest.mark.parametrize("aggregation", ["M", "A"])
def test_classify_matches_detection_infer(weights, aggregation):
    rng = np.random.default_rng(7)
    R, n = 9, 400
    dof = np.where(rng.random((R, n)) < 0.4, rng.choice([0.25, 0.5, 1.0], (R, n)), 0.0)
    cls = rng.choice([1, 2], R)
    conf = rng.choice([0.1, 0.5, 1.0], R)
    rules = _rules(cls, conf)
    delta = conf if weights == "W" else np.ones(R)
    mine = classify(dof, cls, delta, aggregation)
    np.testing.assert_array_equal(mine, infer(dof, rules, weights, aggregation)[0])
    np.testing.assert_array_equal(mine, infer_reference(dof, rules, weights, aggregation)[0])
    # with the inference threshold (0.25 and 0.5 are ψ levels: ties at the edge)
    for t in (0.25, 0.5, 1.0, 1.5):
        mine_t = classify(dof, cls, delta, aggregation, min_psi=t)
        np.testing.assert_array_equal(mine_t, infer(dof, rules, weights, aggregation, t)[0])
        np.testing.assert_array_equal(mine_t, infer_reference(dof, rules, weights,
                                                              aggregation, t)[0])
        assert np.count_nonzero(mine_t) <= np.count_nonzero(mine)
        assert np.all(mine_t[mine_t > 0] == mine[mine_t > 0])
        if t == 1.5:
            assert np.count_nonzero(mine_t) < np.count_nonzero(mine)


def test_fitness_pop_counts_as_design_says():
    ex = np.array([1, 1, 2, 2, 0, 0])
    pred = np.array([1, 0, 1, 2, 1, 0])  # one fn, one wrong person class, one negative fired
    assert errors(pred, ex) == (2, 1)
    f, n_fp, n_fn = fitness_pop(pred, ex)
    assert (n_fp, n_fn) == (2, 1)
    assert f == pytest.approx(1 - 3 / 4)


def _best_threshold_reference(psi, top, ex_cls, floor):
    """Brute force: every threshold among floor, the values of max ψ and midpoints."""
    from learning.evaluation import decide
    m = np.maximum(psi[1], psi[2])
    vals = np.unique(np.concatenate([[floor], m[m >= floor]]))
    cands = np.concatenate([vals, (vals[1:] + vals[:-1]) / 2, [vals[-1] * 2 + 1]])
    return max(fitness_pop(decide(psi, top, t), ex_cls)[0] for t in cands if t >= floor)


@pytest.mark.parametrize("seed", range(6))
def test_best_threshold_matches_brute_force(seed):
    from learning.evaluation import best_threshold, decide, soundness
    rng = np.random.default_rng(seed)
    R, n = 7, 60
    dof = np.where(rng.random((R, n)) < 0.3, rng.random((R, n)), 0.0)
    dof[:, :5] = dof[:, 5:10]  # repeated columns: ties between rows
    cls = rng.integers(1, 3, R)
    delta = 10.0 ** -rng.integers(0, 6, R).astype(float)
    ex = rng.integers(0, 3, n)
    for agg in "MA":
        psi, top = soundness(dof, cls, delta, agg)
        np.testing.assert_array_equal(classify(dof, cls, delta, agg), decide(psi, top))
        for floor in (0.0, 1e-3):
            t, f, n_fp, n_fn = best_threshold(psi, top, ex, floor)
            assert t >= floor
            assert f == pytest.approx(_best_threshold_reference(psi, top, ex, floor))
            assert (n_fp, n_fn) == errors(decide(psi, top, t), ex)
            assert f >= fitness_pop(decide(psi, top, floor), ex)[0]


def test_best_threshold_hand_made():
    from learning.evaluation import best_threshold, soundness
    # one mp rule; rows: positives with φ 0.9 and 0.5, negatives with φ 1e-4 and 0.01
    ex = np.array([1, 1, 0, 0])
    dof = np.array([[0.9, 0.5, 1e-4, 0.01]])
    psi, top = soundness(dof, np.array([1]), np.ones(1), "A")
    t, f, n_fp, n_fn = best_threshold(psi, top, ex)
    assert t == pytest.approx(np.sqrt(0.01 * 0.5))  # inside the gap, geometric mean
    assert (f, n_fp, n_fn) == (1.0, 0, 0)
    # no gap to exploit: the paper's inference (threshold 0) is kept
    t0, f0, _, _ = best_threshold(*soundness(np.array([[0.9, 0.5, 0.0, 0.0]]), np.array([1]),
                                             np.ones(1), "A"), ex)
    assert (t0, f0) == (0.0, 1.0)
