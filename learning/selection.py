"""Rule subset selection (paper §5.7, Eq. 28, Fig. 8).

The rules of the GA's best population, ranked by their fitness (Eq. 24), give the prefix
rule bases ``RB_i`` (the best ``i`` rules, Eq. 28); the best prefix is refined by iterated
local search: best-neighbour search within Hamming radius ``radius_nbhood``, a mutation
that flips ``flips`` random positions, and ``maxRestarts`` failures before stopping.
Everything is scored with fitness_pop (Eq. 27) under the method's inference.
"""

from __future__ import annotations

import itertools

import numpy as np

from learning.evaluation import decide, errors

__all__ = ["SubsetScorer", "prefix_scores", "local_search", "ils", "select_subset"]


class SubsetScorer:
    """fitness_pop of rule subsets (boolean masks over R rules), with incremental updates.

    A flip of a few rules changes the prediction only of the rows those rules cover, so a
    neighbour is scored on those rows alone.
    """

    def __init__(self, dof: np.ndarray, rule_cls: np.ndarray, delta: np.ndarray,
                 aggregation: str, ex_cls: np.ndarray, min_psi: float = 0.0) -> None:
        self.min_psi = float(min_psi)
        self.phi = dof * np.asarray(delta, float)[:, None]
        self.cls = np.asarray(rule_cls)
        self.agg = aggregation
        self.ex_cls = np.asarray(ex_cls)
        self.n_ex = int(np.count_nonzero(self.ex_cls > 0))
        self.cover = [np.flatnonzero(row > 0) for row in self.phi]
        self.evaluations = 0

    def predict(self, mask: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray:
        phi = self.phi[mask] if cols is None else self.phi[np.ix_(mask, cols)]
        cls = self.cls[mask]
        n = phi.shape[1]
        psi = np.zeros((3, n))
        top = np.zeros((3, n))
        for c in (1, 2):
            rows = phi[cls == c]
            if rows.shape[0]:
                top[c] = rows.max(axis=0)
                psi[c] = top[c] if self.agg == "M" else rows.sum(axis=0)
        return decide(psi, top, self.min_psi)

    def wrong(self, pred: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray:
        ex = self.ex_cls if cols is None else self.ex_cls[cols]
        return np.where(ex > 0, pred != ex, pred > 0)

    def score(self, mask: np.ndarray) -> float:
        """fitness_pop (Eq. 27) of the subset ``mask``."""
        self.evaluations += 1
        n_fp, n_fn = errors(self.predict(mask), self.ex_cls)
        return 1.0 - (n_fp + n_fn) / self.n_ex if self.n_ex else 0.0

    def neighbour_score(self, mask: np.ndarray, base_wrong: np.ndarray,
                        flips: tuple[int, ...]) -> float:
        """fitness_pop of ``mask`` with ``flips`` toggled, given the wrong-row mask of ``mask``."""
        self.evaluations += 1
        cols = np.unique(np.concatenate([self.cover[f] for f in flips]))
        new = mask.copy()
        new[list(flips)] ^= True
        n_wrong = int(np.count_nonzero(base_wrong))
        if cols.size:
            w = self.wrong(self.predict(new, cols), cols)
            n_wrong += int(np.count_nonzero(w)) - int(np.count_nonzero(base_wrong[cols]))
        return 1.0 - n_wrong / self.n_ex if self.n_ex else 0.0


def prefix_scores(scorer: SubsetScorer, order: np.ndarray) -> np.ndarray:
    """fitness_pop of every prefix rule base RB_1..RB_R of the ranked rules (Eq. 28)."""
    phi = scorer.phi[order]
    cls = scorer.cls[order]
    R, n = phi.shape
    out = np.empty(R)
    psi = np.zeros((3, n))
    top = np.zeros((3, n))
    for i in range(R):
        c = cls[i]
        top[c] = np.maximum(top[c], phi[i])
        psi[c] = top[c] if scorer.agg == "M" else psi[c] + phi[i]
        n_fp, n_fn = errors(decide(psi, top, scorer.min_psi), scorer.ex_cls)
        out[i] = 1.0 - (n_fp + n_fn) / scorer.n_ex if scorer.n_ex else 0.0
    return out


def local_search(scorer: SubsetScorer, mask: np.ndarray, score: float,
                 radius: int = 1) -> tuple[np.ndarray, float]:
    """Best-neighbour hill climbing within Hamming distance ``radius`` (Fig. 8 localSearch)."""
    R = mask.size
    mask = mask.copy()
    while True:
        base_wrong = scorer.wrong(scorer.predict(mask))
        best, best_flips = score, None
        for k in range(1, radius + 1):
            for flips in itertools.combinations(range(R), k):
                s = scorer.neighbour_score(mask, base_wrong, flips)
                if s > best + 1e-12:
                    best, best_flips = s, flips
        if best_flips is None:
            return mask, score
        mask[list(best_flips)] ^= True
        score = best


def ils(scorer: SubsetScorer, mask0: np.ndarray, rng: np.random.Generator, *,
        radius: int = 1, max_restarts: int = 2, flips: int = 3) -> tuple[np.ndarray, float]:
    """Iterated local search (Fig. 8) from ``mask0``."""
    mask, score = local_search(scorer, mask0, scorer.score(mask0), radius)
    restarts = 0
    R = mask.size
    while restarts < max_restarts and R > 0:
        m1 = mask.copy()
        pos = rng.choice(R, size=min(flips, R), replace=False)
        m1[pos] ^= True
        m2, s2 = local_search(scorer, m1, scorer.score(m1), radius)
        if s2 > score + 1e-12:
            mask, score = m2, s2
        else:
            restarts += 1
    return mask, score


def select_subset(dof: np.ndarray, rule_cls: np.ndarray, delta: np.ndarray,
                  rule_fitness: np.ndarray, aggregation: str, ex_cls: np.ndarray,
                  rng: np.random.Generator, *, radius: int = 1, max_restarts: int = 2,
                  flips: int = 3, min_psi: float = 0.0) -> tuple[np.ndarray, float]:
    """§5.7: best prefix rule base of the fitness-ranked rules, refined by ILS.

    Returns the boolean mask of the kept rules (over the input order) and its fitness_pop
    (scored with the inference threshold ``min_psi``, 0 the paper's inference).
    """
    R = dof.shape[0]
    if R == 0:
        return np.zeros(0, bool), 0.0
    scorer = SubsetScorer(dof, rule_cls, delta, aggregation, ex_cls, min_psi)
    order = np.argsort(-np.asarray(rule_fitness), kind="stable")
    scores = prefix_scores(scorer, order)
    i = int(np.argmax(scores))  # first best: the fewest rules
    mask0 = np.zeros(R, bool)
    mask0[order[:i + 1]] = True
    return ils(scorer, mask0, rng, radius=radius, max_restarts=max_restarts, flips=flips)
