"""The GA end to end on seeded synthetic example sets, and the learner's conventions."""

import numpy as np
import pytest

from learning.errors import LearningError
from learning.ga import QFTRLearner
from learning.chromosome import domains_for, seed_rules, to_rules
from learning.config import LearningConfig, parse_method
from learning.evaluation import dof_rows
from learning.ga import learn_methods, run_ga

from .synthetic import synthetic_examples


@pytest.fixture(scope="module")
def data():
    return synthetic_examples(60, 40, 80, seed=0), synthetic_examples(60, 40, 80, seed=1)


def test_learner_reaches_stated_correct_and_generalises(data):
    train, test = data
    ln = QFTRLearner("TAW", max_iterations=25, population=60, random_state=0).fit(train)
    assert ln.score(train) >= 85.0
    assert ln.score(test) >= 75.0
    assert ln.score(train) == pytest.approx(100 * ln.fitness_pop_)
    assert len(ln.history_) == 26
    assert max(h["fitness_pop"] for h in ln.history_) == pytest.approx(ln.fitness_pop_)


def test_same_seed_same_rule_base(data):
    train, _ = data
    a = QFTRLearner("TMW+S", max_iterations=6, population=30, random_state=5).fit(train)
    b = QFTRLearner("TMW+S", max_iterations=6, population=30, random_state=5).fit(train)
    c = QFTRLearner("TMW+S", max_iterations=6, population=30, random_state=6).fit(train)
    for f in ("gap", "f_s", "f_tau", "q_s", "cls", "confidence"):
        np.testing.assert_array_equal(getattr(a.rule_arrays_, f), getattr(b.rule_arrays_, f))
    assert len(a.rule_arrays_) != len(c.rule_arrays_) or not np.array_equal(
        a.rule_arrays_.gap, c.rule_arrays_.gap)


def test_subset_selection_cuts_rules_and_never_lowers_training_fitness(data):
    train, _ = data
    cfg = LearningConfig(max_iterations=10, population=50)
    learned, _ = learn_methods(train, ["UAW", "UAW+S"], cfg, np.random.default_rng(1))
    assert len(learned["UAW+S"].rules) < len(learned["UAW"].rules)
    assert learned["UAW+S"].fitness_pop >= learned["UAW"].fitness_pop


def test_inference_threshold_in_learning(data):
    train, test = data
    assert LearningConfig().min_psi == 0.0  # the paper's inference by default
    ln = QFTRLearner("TAW+S", max_iterations=8, population=40, random_state=2,
                     config=LearningConfig(min_psi=0.05)).fit(train)
    assert ln.rules_.min_psi == 0.05 and ln.config_.min_psi == 0.05
    from learning.ga import evaluate_rules
    for ex in (train, test):
        r = evaluate_rules(ln.rule_arrays_, ex, "W", "A", 0.05)
        assert ln.score(ex) == pytest.approx(r["correct"])
    assert ln.score(train) == pytest.approx(100 * ln.fitness_pop_)
    with pytest.raises(LearningError, match="min_psi"):
        LearningConfig(min_psi=-0.1)
    with pytest.raises(LearningError, match="min_psi"):
        LearningConfig(min_psi=float("nan"))


def test_examples_population_is_triangle_seeded(data):
    train, _ = data
    cfg = LearningConfig()
    dom = domains_for(train, cfg)
    G, cls = seed_rules(train, cfg, dom)
    pos = np.flatnonzero(train.positive)
    assert G.shape[0] == train.n_ex and np.array_equal(cls, train.cls[pos])
    g = train.batch.gap[pos]
    np.testing.assert_allclose(G[:, 1], g)
    np.testing.assert_allclose(G[:, 2], g)
    np.testing.assert_allclose(G[:, 3] - G[:, 1], cfg.prec_gap)
    assert np.all(G[:, 18] == 0.0)  # Q_tau existential
    np.testing.assert_allclose(G[:, 17], train.q_s[pos])
    # the seeded rule fires on its own example's cheap propositions
    D = dof_rows(to_rules(G, cls), train.batch)
    assert D.shape == (train.n_ex, len(train))


def test_ga_keeps_population_bounded_and_history_monotone_best(data):
    train, _ = data
    cfg = LearningConfig(max_iterations=8, population=25)
    res = run_ga(train, "T", cfg, np.random.default_rng(2), ("AW", "MN"))
    assert all(h["n_rules"] <= 25 for h in res.history)
    for inf in ("AW", "MN"):
        assert res.best[inf].fitness_pop == pytest.approx(
            max(h["fitness_pop"][inf] for h in res.history))


def test_bad_input(data):
    train, _ = data
    with pytest.raises(LearningError, match="no examples of class mp or sp"):
        QFTRLearner("TAW", max_iterations=2, population=10).fit(train.take(np.flatnonzero(train.cls == 0)))
    with pytest.raises(LearningError, match="empty"):
        QFTRLearner("TAW").fit(train.take(np.zeros(0, np.int64)))
    with pytest.raises(LearningError, match="method 'TXW'"):
        QFTRLearner("TXW").fit(train)
    with pytest.raises(LearningError, match="not fitted"):
        QFTRLearner().score(train)
    with pytest.raises(LearningError, match="population"):
        LearningConfig(population=1)
    with pytest.raises(LearningError, match="mix selection"):
        learn_methods(train, ["TAW", "UAW"], LearningConfig(), np.random.default_rng(0))
    assert parse_method("taw + s").name == "TAW+S"


def test_learned_threshold_is_stored_and_used(data):
    train, test = data
    cfg = LearningConfig(max_iterations=8, population=40, learn_min_psi=True)
    ln = QFTRLearner("TAW+S", random_state=3, config=cfg).fit(train)
    t = ln.rules_.min_psi
    assert t == ln.learned_.min_psi >= 0.0
    from learning.ga import evaluate_rules
    for ex in (train, test):
        assert ln.score(ex) == pytest.approx(evaluate_rules(ln.rule_arrays_, ex, "W", "A", t)["correct"])
    assert ln.score(train) == pytest.approx(100 * ln.fitness_pop_)
    # the learned threshold is the best one for the training set: no fixed one does better
    from learning.evaluation import dof_rows
    for fixed in (0.0, 1e-6, 1e-3, 0.05, 0.5):
        assert ln.score(train) >= evaluate_rules(ln.rule_arrays_, train, "W", "A", fixed)["correct"] - 1e-9
    with pytest.raises(LearningError, match="learn_min_psi"):
        LearningConfig(learn_min_psi=1)
    with pytest.raises(LearningError, match="seed_fs"):
        LearningConfig(seed_fs="square")


def test_eq18_seeding_keeps_the_counted_side(data):
    train, _ = data
    cfg = LearningConfig(seed_fs="eq18")
    G, C = seed_rules(train, cfg, domains_for(train, cfg))
    pos = train.cls > 0
    avg = train.average_pnew[pos]
    mp, sp = C == 1, C == 2
    np.testing.assert_allclose(G[mp, 14], avg[mp])
    assert np.all(G[mp, 15:17] == 1.0)
    np.testing.assert_allclose(G[sp, 15], avg[sp])
    assert np.all(G[sp, 13:15] == 0.0)
    assert np.all(np.diff(G[:, 13:17], axis=1) >= 0)
    # every seeded rule covers its own example at least as well as the paper's triangle
    tri, _ = seed_rules(train, LearningConfig(), domains_for(train, cfg))
    ex = train.take(np.flatnonzero(pos))
    d18 = np.diag(dof_rows(to_rules(G, C), ex.batch))
    dtri = np.diag(dof_rows(to_rules(tri, C), ex.batch))
    assert np.all(d18 >= dtri - 1e-12)
    assert np.count_nonzero(d18 > 0) >= np.count_nonzero(dtri > 0)


def test_error_sources_add_up_to_fp_and_fn():
    from learning.evaluation import errors
    from learning.ga import error_sources

    rng = np.random.default_rng(5)
    cls = rng.integers(0, 3, 200)
    pred = rng.integers(0, 3, 200)
    e = error_sources(pred, cls)
    n_fp, n_fn = errors(pred, cls)
    assert e["fp_neg"] + e["mp_as_sp"] + e["sp_as_mp"] == n_fp
    assert e["fn_mp"] + e["fn_sp"] == n_fn
    assert e["fp_neg"] == int(np.sum((cls == 0) & (pred > 0)))
    assert error_sources(np.array([0, 2, 1]), np.array([1, 1, 2])) == {
        "fp_neg": 0, "fn_mp": 1, "fn_sp": 0, "mp_as_sp": 1, "sp_as_mp": 1}
