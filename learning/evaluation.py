"""Evaluation of rules and rule bases (paper §5.4–§5.6, Eq. 21–27, DESIGN §6).

Class codes: 0 so (negatives: score false positives, not counted in ``n_ex``), 1 mp, 2 sp.
All functions take a dense degree-of-fulfilment matrix ``dof`` of shape (R, n): rules ×
example-set rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detection.patterns import SegmentBatch
from detection.qftr import RuleArrays

__all__ = ["RuleStats", "cheap_cover", "dof_rows", "rule_stats", "token_competition",
           "fitness", "evaluate_population", "classify", "soundness", "decide", "best_threshold", "errors", "fitness_pop"]


@dataclass(frozen=True, eq=False)
class RuleStats:
    """Per-rule quantities of §5.4 (arrays of shape (R,))."""

    n_tp: np.ndarray  # #tp
    tpd: np.ndarray
    tp: np.ndarray  # #tp + tpd/#tp
    n_fp: np.ndarray  # #fp (negatives included)
    fpd: np.ndarray
    fp: np.ndarray  # #fp + fpd/#fp
    fn: np.ndarray  # n_ex^{C_j} − #tp
    confidence: np.ndarray  # Eq. 21
    support: np.ndarray  # Eq. 22
    fitness_raw: np.ndarray  # Eq. 23
    covered: np.ndarray  # covered_ex: every row with DOF > 0 (negatives included)


def cheap_cover(rules: RuleArrays, batch: SegmentBatch) -> np.ndarray:
    """(R, n) bool: rows inside the supports ``[a, d]`` of F_gap, F_nPoints and F_width.

    A superset of the pairs with DOF > 0 (the three cheap propositions of Eq. 5–7); the
    quantified temporal proposition need only be evaluated there (DESIGN §6 speed notes).
    """
    ok = np.ones((len(rules), len(batch)), bool)
    for trap, x in ((rules.gap, batch.gap), (rules.n_points, batch.n_points),
                    (rules.width, batch.width)):
        x = np.asarray(x, float)[None, :]
        ok &= (x >= trap[:, 0:1]) & (x <= trap[:, 3:4])
    return ok


def dof_rows(rules: RuleArrays, batch: SegmentBatch) -> np.ndarray:
    """(R, n) DOF of every rule on every row (:func:`detection.qftr.dof_matrix`, Eq. 10–14).

    ``dof_matrix`` evaluates the cheap propositions first and the quantified temporal one
    only where they are non-zero.
    """
    from detection.qftr import dof_matrix

    if len(rules) == 0:
        return np.zeros((0, len(batch)))
    return dof_matrix(rules, batch)


def rule_stats(dof: np.ndarray, rule_cls: np.ndarray, ex_cls: np.ndarray) -> RuleStats:
    """tp, fp, fn, confidence, support and fitness_raw of each rule (Eq. 21–23).

    ``#tp`` counts rows of the rule's class with DOF > 0, ``#fp`` rows of any other class
    (the other person class and the negatives), ``#fn = n_ex^{C_j} − #tp``.
    """
    ex_cls = np.asarray(ex_cls)
    rule_cls = np.asarray(rule_cls)
    fired = dof > 0
    same = rule_cls[:, None] == ex_cls[None, :]
    d_same = np.where(same, dof, 0.0)
    n_tp = np.count_nonzero(fired & same, axis=1).astype(float)
    tpd = d_same.sum(axis=1)
    n_fp = np.count_nonzero(fired & ~same, axis=1).astype(float)
    fpd = dof.sum(axis=1) - tpd
    with np.errstate(invalid="ignore", divide="ignore"):
        tp = np.where(n_tp > 0, n_tp + tpd / np.maximum(n_tp, 1), 0.0)
        fp = np.where(n_fp > 0, n_fp + fpd / np.maximum(n_fp, 1), 0.0)
    n_class = np.array([np.count_nonzero(ex_cls == c) for c in range(3)], float)
    fn = n_class[rule_cls] - n_tp
    confidence = 10.0 ** (-fp)
    denom = tp + fn
    support = np.where(denom > 0, tp / np.where(denom > 0, denom, 1.0), 0.0)
    return RuleStats(n_tp, tpd, tp, n_fp, fpd, fp, fn, confidence, support,
                     confidence * support, n_tp + n_fp)


def token_competition(dof: np.ndarray, rule_cls: np.ndarray, ex_cls: np.ndarray,
                      fitness_raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Token competition (§5.4, DESIGN §6 Decision).

    Every positive row has a token, seized by the rule with the highest fitness_raw among
    the rules *of its class* that cover it (DOF > 0); ties go to the lower rule index.
    Negatives have no token.

    Returns
    -------
    seized : (R,) number of tokens each rule seized.
    owner : (n,) index of the rule holding each row's token, −1 for none.
    """
    R, n = dof.shape
    owner = np.full(n, -1, np.int64)
    if R == 0 or n == 0:
        return np.zeros(R, np.int64), owner
    order = np.argsort(-fitness_raw, kind="stable")
    rank = np.empty(R, np.int64)
    rank[order] = np.arange(R)
    eligible = (dof > 0) & (np.asarray(rule_cls)[:, None] == np.asarray(ex_cls)[None, :])
    key = np.where(eligible, rank[:, None], R)
    best = key.min(axis=0)
    has = best < R
    owner[has] = order[best[has]]
    seized = np.bincount(owner[has], minlength=R)
    return seized, owner


def fitness(stats: RuleStats, seized: np.ndarray) -> np.ndarray:
    """fitness = fitness_raw · seized_ex / covered_ex (Eq. 24); 0 when nothing is covered."""
    cov = stats.covered
    return np.where(cov > 0, stats.fitness_raw * seized / np.maximum(cov, 1), 0.0)


def evaluate_population(dof: np.ndarray, rule_cls: np.ndarray,
                        ex_cls: np.ndarray) -> tuple[RuleStats, np.ndarray, np.ndarray]:
    """Stats, fitness (Eq. 24) and token owners of a population."""
    st = rule_stats(dof, rule_cls, ex_cls)
    seized, owner = token_competition(dof, rule_cls, ex_cls, st.fitness_raw)
    return st, fitness(st, seized), owner


def soundness(dof: np.ndarray, rule_cls: np.ndarray, delta: np.ndarray,
              aggregation: str) -> tuple[np.ndarray, np.ndarray]:
    """ψ (3, n) per class (Eq. 25–26) and the best single φ per class (3, n).

    φ = DOF·δ; ψ_C = max (``"M"``) or sum (``"A"``) of φ over the rules of class C.
    """
    n = dof.shape[1]
    phi = dof * np.asarray(delta, float)[:, None]
    psi = np.zeros((3, n))
    top = np.zeros((3, n))
    for c in (1, 2):
        rows = phi[np.asarray(rule_cls) == c]
        if rows.shape[0]:
            top[c] = rows.max(axis=0)
            psi[c] = top[c] if aggregation == "M" else rows.sum(axis=0)
    return psi, top


def classify(dof: np.ndarray, rule_cls: np.ndarray, delta: np.ndarray,
             aggregation: str, min_psi: float = 0.0) -> np.ndarray:
    """Rule-base inference (Eq. 25–26, DESIGN §5): class codes (n,).

    φ = DOF·δ; ψ_C = max (``"M"``) or sum (``"A"``) of φ over the rules of class C; the class
    is argmax ψ, ``so`` (0) when every ψ is 0; a tie goes to the class whose best single
    rule has the higher φ, a remaining tie to mp. ``min_psi`` is the inference threshold of
    :func:`detection.qftr.infer` (``so`` unless max ψ ≥ min_psi; 0 is the paper's inference).
    """
    psi, top = soundness(dof, rule_cls, delta, aggregation)
    return decide(psi, top, min_psi)


def best_threshold(psi: np.ndarray, top: np.ndarray, ex_cls: np.ndarray,
                   floor: float = 0.0) -> tuple[float, float, int, int]:
    """The inference threshold that maximises fitness_pop (Eq. 27) on these rows.

    **Decision** (DESIGN §6, learned threshold): a row is a person only if its largest ψ
    reaches the threshold ``t`` (:func:`decide`). Every cut between two consecutive distinct
    values of max ψ over the rows is tried (and ``t = floor``, the fixed threshold); a cut is
    placed at the geometric mean of the two values around it (ψ spans decades: δ = 10^−fp),
    so that it lies inside the gap the training rows leave. Ties go to the lowest threshold
    (the closest to the paper's inference).

    Returns
    -------
    t, fitness_pop, #fp, #fn at that threshold.
    """
    ex_cls = np.asarray(ex_cls)
    n_ex = int(np.count_nonzero(ex_cls > 0))
    base = decide(psi, top, 0.0)  # the class each row gets if it passes the threshold
    m = np.maximum(psi[1], psi[2])
    fires = base > 0
    wrong_if_fire = (base != ex_cls) & fires  # a negative or the other person class
    wrong_if_not = ex_cls > 0  # a positive left as so is a false negative
    live = fires & (m >= floor)
    # rows below the floor never fire
    fixed_wrong = int(np.count_nonzero(wrong_if_not & ~live))
    mv = m[live]
    order = np.argsort(mv, kind="stable")
    mv = mv[order]
    wf = wrong_if_fire[live][order].astype(np.int64)
    wn = wrong_if_not[live][order].astype(np.int64)
    # cut k: rows order[:k] do not fire, order[k:] fire (k = 0: all live rows fire)
    fn_below = np.concatenate([[0], np.cumsum(wn)])  # positives that do not fire
    fp_above = np.concatenate([np.cumsum(wf[::-1])[::-1], [0]])  # wrong rows that fire
    err = fn_below + fp_above
    valid = np.ones(mv.size + 1, bool)  # a cut must fall between distinct values
    valid[1:-1] = mv[1:] > mv[:-1]
    err = np.where(valid, err, np.iinfo(np.int64).max)
    k = int(np.argmin(err))  # first minimum: the lowest threshold
    if k == 0:
        t = float(floor)
    elif k == mv.size:
        t = float(mv[-1]) * 2.0 + 1e-300  # nothing fires
    else:
        t = float(np.sqrt(mv[k - 1] * mv[k]))
        if not t > mv[k - 1]:  # underflow of the product: the upper value still fires
            t = float(mv[k])
    n_fp, n_fn = int(fp_above[k]), int(fn_below[k]) + fixed_wrong
    return t, (1.0 - (n_fp + n_fn) / n_ex if n_ex else 0.0), n_fp, n_fn


def decide(psi: np.ndarray, top: np.ndarray, min_psi: float = 0.0) -> np.ndarray:
    """Class codes from ψ (3, n) and the best single φ per class (3, n) (DESIGN §5 ties);
    ``so`` when every ψ is 0 or the largest ψ is below ``min_psi`` (DESIGN §5 threshold)."""
    p1, p2 = psi[1], psi[2]
    out = np.where(p1 > p2, 1, np.where(p2 > p1, 2, np.where(top[2] > top[1], 2, 1)))
    m = np.maximum(p1, p2)
    return np.where((m <= 0) | (m < min_psi), 0, out).astype(np.int64)


def errors(pred: np.ndarray, ex_cls: np.ndarray) -> tuple[int, int]:
    """(#fp, #fn) of a rule base (DESIGN §6): a positive counts once when wrong — #fn if it
    fell to the default class, #fp if it got the other person class; a negative counts #fp
    when it gets a person class."""
    pos = ex_cls > 0
    n_fn = int(np.count_nonzero(pos & (pred == 0)))
    n_fp = int(np.count_nonzero(pos & (pred > 0) & (pred != ex_cls))
               + np.count_nonzero(~pos & (pred > 0)))
    return n_fp, n_fn


def fitness_pop(pred: np.ndarray, ex_cls: np.ndarray) -> tuple[float, int, int]:
    """fitness_pop = 1 − (#fp + #fn)/n_ex (Eq. 27), with #fp and #fn."""
    n_ex = int(np.count_nonzero(ex_cls > 0))
    n_fp, n_fn = errors(pred, ex_cls)
    return (1.0 - (n_fp + n_fn) / n_ex if n_ex else 0.0), n_fp, n_fn
