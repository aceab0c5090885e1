"""The genetic algorithm that learns QFTR rule bases (paper §5, Fig. 7; DESIGN §6).

:func:`run_ga` is the loop of Fig. 7, one stage per line::

    examples population (§5.1) → initial population → repeat maxIterations:
        selection (§5.2) → crossover / mutation (§5.3) → evaluation with the former
        population (§5.4) → resize and refill (§5.5) → check best population (§5.6)

The evolution itself does not depend on the inference method (M/A, N/W): that only decides
which population is remembered as the best (Eq. 27). So one run tracks the best population
of several inference methods at once, and the experiments run one GA per selection scheme,
fold and run for all eight methods that share it (the paper's Tables 3–4 show the shared
trajectories: TMW and TAW have identical training columns).

**Decision** (DESIGN §6, ``LearningConfig.learn_min_psi``, off by default = the paper): the
inference threshold of :func:`detection.qftr.infer` is learned with the rules. At every
check of the best population, fitness_pop (Eq. 27) is taken at the ψ threshold that
maximises it on the training rows (:func:`learning.evaluation.best_threshold`); the best
population keeps that threshold, +S searches its subsets at it and then re-learns it for the
kept rules, and the rule base stores it (``RuleBase.min_psi``). Why: with W weights a rule
that covers f training negatives still decides alone with δ = 10^−f; on the simulated office
these low-confidence votes were most of the test false positives.

:class:`QFTRLearner` is the scikit-learn-style face: ``fit(examples)`` returns ``self``;
``rules_`` (a :class:`detection.rules.RuleBase`), ``rule_arrays_``, ``history_``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from detection.qftr import RuleArrays
from learning.chromosome import domains_for, seed_rules, to_rules
from learning.config import METHODS, LearningConfig, Method, parse_method
from learning.errors import LearningError
from learning.evaluation import (best_threshold, classify, dof_rows, evaluate_population,
                                 fitness_pop, soundness)
from learning.examples import ExampleSet
from learning.operators import breed, select
from learning.selection import select_subset

__all__ = ["BestPopulation", "GAResult", "run_ga", "learn_methods", "LearnedRules",
           "QFTRLearner", "evaluate_rules", "error_sources", "to_rule_base"]

INFERENCES = ("MN", "MW", "AN", "AW")


@dataclass(eq=False)
class BestPopulation:
    """The best population of one inference method (§5.6)."""

    genes: np.ndarray  # (R, 23)
    cls: np.ndarray  # (R,)
    fitness: np.ndarray  # (R,) Eq. 24
    confidence: np.ndarray  # (R,) Eq. 21
    dof: np.ndarray  # (R, n) on the training rows
    fitness_pop: float
    iteration: int
    min_psi: float = 0.0  # the inference threshold fitness_pop was taken at


@dataclass(eq=False)
class GAResult:
    """Output of :func:`run_ga`."""

    best: dict[str, BestPopulation]  # inference "MN"/"MW"/"AN"/"AW" -> best population
    history: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0
    dof_evaluations: int = 0  # rule × row pairs handed to dof_matrix


def run_ga(train: ExampleSet, selection: str, config: LearningConfig,
           rng: np.random.Generator, inferences: Sequence[str] = INFERENCES,
           callback: Callable[[dict[str, Any]], None] | None = None) -> GAResult:
    """Run the GA of Fig. 7 on ``train``; remember the best population per inference."""
    t0 = time.perf_counter()
    ex_cls = train.cls
    n_rows = len(train)
    dom = domains_for(train, config)
    # examples population (§5.1): one triangle-seeded rule per example, evaluated once
    EG, EC = seed_rules(train, config, dom)
    ED = dof_rows(to_rules(EG, EC), train.batch)
    evaluations = EG.shape[0] * n_rows
    # initial population: pop_maxSize random picks
    pick = rng.choice(EG.shape[0], size=min(config.population, EG.shape[0]), replace=False)
    G, C, D = EG[pick], EC[pick], ED[pick]
    st, fit, owner = evaluate_population(D, C, ex_cls)
    result = GAResult(best={})

    def check_best(iteration: int) -> None:  # §5.6, Eq. 27
        entry: dict[str, Any] = {"iteration": iteration, "n_rules": int(G.shape[0]),
                                 "fitness_pop": {}}
        for inf in inferences:
            delta = st.confidence if inf[1] == "W" else np.ones(G.shape[0])
            t = config.min_psi
            if config.learn_min_psi:
                t, f, _, _ = best_threshold(*soundness(D, C, delta, inf[0]), ex_cls,
                                            config.min_psi)
            else:
                f, _, _ = fitness_pop(classify(D, C, delta, inf[0], t), ex_cls)
            entry["fitness_pop"][inf] = f
            b = result.best.get(inf)
            if b is None or f > b.fitness_pop:
                result.best[inf] = BestPopulation(G.copy(), C.copy(), fit.copy(),
                                                  st.confidence.copy(), D, f, iteration, t)
        result.history.append(entry)
        if callback is not None:
            callback(entry)

    check_best(0)
    for it in range(config.max_iterations):
        # selection (§5.2) and crossover / mutation (§5.3)
        chosen = select(selection, fit, G.shape[0], rng)
        OG, OC = breed(G, C, chosen, dom, p_crossover=config.p_crossover, alpha=config.alpha,
                       iteration=it, max_iterations=config.max_iterations, nu=config.nu,
                       rng=rng)
        # evaluation with the former population (§5.4): only the offspring are new
        OD = dof_rows(to_rules(OG, OC), train.batch)
        evaluations += OG.shape[0] * n_rows
        G2, C2, D2 = np.vstack([G, OG]), np.concatenate([C, OC]), np.vstack([D, OD])
        _, fit2, _ = evaluate_population(D2, C2, ex_cls)
        # resize (§5.5): drop null fitness, keep the best pop_maxSize
        alive = np.flatnonzero(fit2 > 0)
        keep = alive[np.argsort(-fit2[alive], kind="stable")][:config.population]
        G, C, D = G2[keep], C2[keep], D2[keep]
        st, fit, owner = evaluate_population(D, C, ex_cls)
        # refill from the examples population with rules covering unseized examples
        deficit = config.population - G.shape[0]
        if deficit > 0:
            unseized = np.flatnonzero((ex_cls > 0) & (owner < 0))
            if unseized.size:
                covers = (ED[:, unseized] > 0) & (EC[:, None] == ex_cls[unseized][None, :])
                cand = np.flatnonzero(covers.any(axis=1))
                if cand.size:
                    add = rng.choice(cand, size=min(deficit, cand.size), replace=False)
                    G, C, D = np.vstack([G, EG[add]]), np.concatenate([C, EC[add]]), np.vstack([D, ED[add]])
                    st, fit, owner = evaluate_population(D, C, ex_cls)
        check_best(it + 1)
    result.seconds = time.perf_counter() - t0
    result.dof_evaluations = evaluations
    return result


@dataclass(eq=False)
class LearnedRules:
    """The rule base one method learned, in decreasing order of rule fitness (Eq. 24)."""

    method: str
    rules: RuleArrays
    fitness: np.ndarray  # (R,) Eq. 24
    fitness_pop: float  # on the training set, Eq. 27
    iteration: int  # the GA iteration of the best population
    ga_rules: int  # #R before the subset selection
    min_psi: float = 0.0  # inference threshold (config.min_psi, or learned on training)


def learn_methods(train: ExampleSet, methods: Sequence[str | Method], config: LearningConfig,
                  rng: np.random.Generator,
                  callback: Callable[[dict[str, Any]], None] | None = None
                  ) -> tuple[dict[str, LearnedRules], GAResult]:
    """Learn rule bases for several methods sharing one selection scheme (one GA run)."""
    ms = [parse_method(m) if isinstance(m, str) else m for m in methods]
    if not ms:
        raise LearningError("no methods given")
    sel = {m.selection for m in ms}
    if len(sel) != 1:
        raise LearningError(f"learn_methods: methods {[m.name for m in ms]} mix selection "
                            f"schemes; run one GA per scheme")
    train.validate_for_learning("training examples")
    infs = sorted({m.inference for m in ms}, key=INFERENCES.index)
    ga = run_ga(train, ms[0].selection, config, rng, infs, callback)
    base = int(rng.integers(0, 2**63 - 1))
    out: dict[str, LearnedRules] = {}
    for m in ms:
        b = ga.best[m.inference]
        keep = np.ones(b.genes.shape[0], bool)
        fit_pop = b.fitness_pop
        t = b.min_psi
        if m.subset:
            mrng = np.random.default_rng([base, METHODS.index(m.name)])
            delta = b.confidence if m.weights == "W" else np.ones(b.genes.shape[0])
            keep, fit_pop = select_subset(b.dof, b.cls, delta, b.fitness, m.aggregation,
                                          train.cls, mrng, radius=config.radius_nbhood,
                                          max_restarts=config.max_restarts,
                                          flips=config.ils_flips, min_psi=t)
            if config.learn_min_psi and keep.any():  # the threshold of the kept rules
                t2, f2, _, _ = best_threshold(*soundness(b.dof[keep], b.cls[keep],
                                                         delta[keep], m.aggregation),
                                              train.cls, config.min_psi)
                if f2 > fit_pop + 1e-12:
                    t, fit_pop = t2, f2
        idx = np.flatnonzero(keep)
        idx = idx[np.argsort(-b.fitness[idx], kind="stable")]
        out[m.name] = LearnedRules(m.name, to_rules(b.genes[idx], b.cls[idx], b.confidence[idx]),
                                   b.fitness[idx], float(fit_pop), b.iteration,
                                   int(b.genes.shape[0]), float(t))
    return out, ga


def evaluate_rules(rules: RuleArrays, examples: ExampleSet, weights: str,
                   aggregation: str, min_psi: float = 0.0) -> dict[str, float]:
    """#R, #fp, #fn and %correct (Eq. 27) of a rule base on an example set.

    ``min_psi`` is the inference threshold of :func:`detection.qftr.infer` (DESIGN §5): a row
    is ``so`` unless its largest ψ reaches it; 0 is the paper's inference.
    """
    from detection.qftr import dof_matrix, infer

    if len(rules):
        pred, _, _ = infer(dof_matrix(rules, examples.batch), rules, weights, aggregation,
                           min_psi)
    else:
        pred = np.zeros(len(examples), np.int64)
    f, n_fp, n_fn = fitness_pop(pred, examples.cls)
    return {"n_rules": len(rules), "fp": n_fp, "fn": n_fn, "correct": 100.0 * f,
            "n_ex": examples.n_ex, "errors": error_sources(pred, examples.cls)}


def error_sources(pred: np.ndarray, ex_cls: np.ndarray) -> dict[str, int]:
    """Where the errors of a rule base come from (the terms of #fp + #fn, Eq. 27).

    ``fp_neg``: negatives (so) called a person; ``fn_mp`` / ``fn_sp``: persons left as so;
    ``mp_as_sp`` / ``sp_as_mp``: the other person class. #fp = fp_neg + mp_as_sp + sp_as_mp,
    #fn = fn_mp + fn_sp.
    """
    pred, c = np.asarray(pred), np.asarray(ex_cls)
    return {"fp_neg": int(np.count_nonzero((c == 0) & (pred > 0))),
            "fn_mp": int(np.count_nonzero((c == 1) & (pred == 0))),
            "fn_sp": int(np.count_nonzero((c == 2) & (pred == 0))),
            "mp_as_sp": int(np.count_nonzero((c == 1) & (pred == 2))),
            "sp_as_mp": int(np.count_nonzero((c == 2) & (pred == 1)))}


def to_rule_base(learned: LearnedRules, examples: ExampleSet, provenance: dict[str, Any],
                 min_psi: float = 0.0) -> Any:
    """A :class:`detection.rules.RuleBase` of the learned rules with their method options
    (and inference threshold ``min_psi``) and the lag/window settings of the examples they
    were learned from."""
    from detection.rules import RuleBase

    m = parse_method(learned.method)
    return RuleBase(rules=learned.rules, weights=m.weights, aggregation=m.aggregation,
                    lags=examples.batch.lags, windows=examples.batch.windows - 1,
                    provenance=provenance, min_psi=float(min_psi))


class QFTRLearner:
    """Learns a QFTR rule base with the GA of paper §5 (scikit-learn conventions).

    Parameters
    ----------
    method : one of the 16 methods, e.g. ``"TAW+S"`` (selection T|U, aggregation M|A,
        weights N|W, +S rule subset selection).
    max_iterations, population : override the paper's maxIterations (100), pop_maxSize (200).
    config : a :class:`LearningConfig` for every other parameter.
    random_state : seed (int), ``numpy.random.Generator`` or None.
    """

    def __init__(self, method: str = "TAW+S", max_iterations: int | None = None,
                 population: int | None = None, config: LearningConfig | None = None,
                 random_state: int | np.random.Generator | None = None) -> None:
        self.method = method
        self.max_iterations = max_iterations
        self.population = population
        self.config = config
        self.random_state = random_state

    def _config(self) -> LearningConfig:
        cfg = self.config or LearningConfig()
        return cfg.replace(max_iterations=self.max_iterations, population=self.population)

    def fit(self, examples: ExampleSet, y: None = None,
            callback: Callable[[dict[str, Any]], None] | None = None) -> "QFTRLearner":
        """Learn from an :class:`ExampleSet` (its ``cls`` are the labels); returns self."""
        if not isinstance(examples, ExampleSet):
            raise LearningError(f"fit: expected an ExampleSet, got {type(examples).__name__}")
        m = parse_method(self.method)
        cfg = self._config()
        rng = np.random.default_rng(self.random_state)
        learned, ga = learn_methods(examples, [m], cfg, rng, callback)
        lr = learned[m.name]
        self.method_ = m
        self.config_ = cfg
        self.learned_ = lr
        self.rule_arrays_ = lr.rules
        self.history_ = [{"iteration": h["iteration"], "n_rules": h["n_rules"],
                          "fitness_pop": h["fitness_pop"][m.inference]} for h in ga.history]
        self.fitness_pop_ = lr.fitness_pop
        self.ga_seconds_ = ga.seconds
        self.n_iter_ = cfg.max_iterations
        self.rules_ = to_rule_base(lr, examples, {
            "method": m.name, "config": cfg.to_dict(),
            "random_state": self.random_state if isinstance(self.random_state, int) else None,
            "training": {"n_ex": examples.n_ex, "rows": len(examples),
                         "fitness_pop": lr.fitness_pop,
                         "sources": examples.provenance.get("sources", [])}},
            min_psi=lr.min_psi)
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "rule_arrays_"):
            raise LearningError("this QFTRLearner is not fitted yet: call fit(examples) first")

    def predict(self, examples: ExampleSet) -> np.ndarray:
        """Class codes (0 so, 1 mp, 2 sp) of every row."""
        from detection.qftr import dof_matrix, infer

        self._check_fitted()
        if len(self.rule_arrays_) == 0:
            return np.zeros(len(examples), np.int64)
        pred, _, _ = infer(dof_matrix(self.rule_arrays_, examples.batch), self.rule_arrays_,
                           self.method_.weights, self.method_.aggregation,
                           self.learned_.min_psi)
        return pred

    def score(self, examples: ExampleSet) -> float:
        """%correct (Eq. 27) on an example set."""
        self._check_fitted()
        f, _, _ = fitness_pop(self.predict(examples), examples.cls)
        return 100.0 * f
