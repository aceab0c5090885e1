"""The chromosome of paper Fig. 6 as a flat gene matrix, its domains and the seeding of §5.1.

The genetic operators work on a float matrix ``G`` of shape ``(R, 23)``, one row per rule,
with the genes in the order of Fig. 6::

    0:4  F_gap      4:8  F_nPoints   8:12  F_width   12  size_w (window, integer)
    13:17 F_s       17   Q_s         18    Q_τ       19:23 F_τ  (on the lag axis 1..Λ)

The class of each rule is kept beside the matrix (it is not a gene: it comes from the
seeding example and is inherited from the first parent, DESIGN §6). :func:`to_rules` and
:func:`from_rules` convert to and from :class:`detection.qftr.RuleArrays`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detection.qftr import RuleArrays
from learning.config import LearningConfig
from learning.examples import ExampleSet

__all__ = ["N_GENES", "TRAPEZOIDS", "WINDOW", "Q_S", "Q_TAU", "Domains", "domains_for",
           "seed_rules", "to_rules", "from_rules", "take_rules", "concat_rules"]

N_GENES = 23
TRAPEZOIDS = (slice(0, 4), slice(4, 8), slice(8, 12), slice(13, 17), slice(19, 23))
WINDOW, Q_S, Q_TAU = 12, 17, 18


@dataclass(frozen=True)
class Domains:
    """Per-gene domain ``[lo_i, hi_i]`` (the paper's ``[a_i, b_i]``)."""

    lo: np.ndarray  # (23,)
    hi: np.ndarray  # (23,)

    def to_dict(self) -> dict[str, list[float]]:
        return {"lo": self.lo.tolist(), "hi": self.hi.tolist()}


def _finite_max(x: np.ndarray, default: float) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else default


def domains_for(examples: ExampleSet, config: LearningConfig) -> Domains:
    """Domains of the variables from the example set (features' ranges, padded by prec_i)."""
    b = examples.batch
    gap_hi = _finite_max(b.gap, 1.0) + config.prec_gap
    np_hi = _finite_max(b.n_points, 10.0) + config.prec_n_points
    np_lo = max(float(np.min(b.n_points)) - config.prec_n_points, 0.0) if len(b) else 1.0
    w_hi = _finite_max(b.width, 1.0) + config.prec_width
    lags = float(b.lags)
    lo = np.array([0.0] * 4 + [np_lo] * 4 + [0.0] * 4 + [0.0] + [0.0] * 4 + [0.0, 0.0] + [1.0] * 4)
    hi = np.array([gap_hi] * 4 + [np_hi] * 4 + [w_hi] * 4 + [float(b.windows - 1)]
                  + [1.0] * 4 + [1.0, 1.0] + [lags] * 4)
    return Domains(lo, hi)


def _triangle(centre: np.ndarray, prec: float, lo: float, hi: float) -> np.ndarray:
    c = np.clip(np.nan_to_num(centre, nan=lo, posinf=hi, neginf=lo), lo, hi)
    return np.stack([np.maximum(c - prec, lo), c, c, np.minimum(c + prec, hi)], axis=1)


def seed_rules(examples: ExampleSet, config: LearningConfig,
               domains: Domains) -> tuple[np.ndarray, np.ndarray]:
    """The examples population (§5.1): one triangle-seeded rule per positive example.

    Each trapezoid is a triangle centred on the example's value with its feet at distance
    ``prec_i``; ``size_w`` is the summary window ``w0`` and ``Q_s`` the example's ``Q_s^l``
    (Eq. 18); ``Q_τ`` starts existential (0); ``F_s`` is centred on ``average_pnew`` (Eq. 16)
    and ``F_τ`` on ``t_pnew`` (Eq. 17).

    Returns
    -------
    G : (n_ex, 23) genes; cls : (n_ex,) class codes.
    """
    pos = np.flatnonzero(examples.positive)
    b = examples.batch
    lo, hi = domains.lo, domains.hi
    n = pos.size
    G = np.empty((n, N_GENES))
    G[:, 0:4] = _triangle(b.gap[pos], config.prec_gap, lo[0], hi[0])
    G[:, 4:8] = _triangle(b.n_points[pos].astype(float), config.prec_n_points, lo[4], hi[4])
    G[:, 8:12] = _triangle(b.width[pos], config.prec_width, lo[8], hi[8])
    G[:, WINDOW] = min(config.w0, b.windows - 1)
    G[:, 13:17] = _triangle(examples.average_pnew[pos], config.prec_pnew, 0.0, 1.0)
    if config.seed_fs == "eq18":  # keep the side of the average that Q_s^l counts (Eq. 18)
        mp = examples.cls[pos] == 1
        G[mp, 15:17] = 1.0
        G[~mp, 13:15] = 0.0
    G[:, Q_S] = examples.q_s[pos]
    G[:, Q_TAU] = 0.0
    G[:, 19:23] = _triangle(examples.t_pnew[pos].astype(float), config.prec_lag, lo[19], hi[19])
    return G, examples.cls[pos].astype(np.int64)


def to_rules(G: np.ndarray, cls: np.ndarray, confidence: np.ndarray | None = None) -> RuleArrays:
    """Gene matrix → :class:`RuleArrays`."""
    R = G.shape[0]
    conf = np.ones(R) if confidence is None else np.asarray(confidence, float)
    return RuleArrays(gap=G[:, 0:4].copy(), n_points=G[:, 4:8].copy(), width=G[:, 8:12].copy(),
                      window=np.rint(G[:, WINDOW]).astype(np.int64), f_s=G[:, 13:17].copy(),
                      q_s=G[:, Q_S].copy(), q_tau=G[:, Q_TAU].copy(), f_tau=G[:, 19:23].copy(),
                      cls=np.asarray(cls, np.int64).copy(), confidence=conf.copy())


def from_rules(rules: RuleArrays) -> tuple[np.ndarray, np.ndarray]:
    """:class:`RuleArrays` → (gene matrix, classes)."""
    G = np.concatenate([rules.gap, rules.n_points, rules.width,
                        np.asarray(rules.window, float)[:, None], rules.f_s,
                        np.asarray(rules.q_s, float)[:, None],
                        np.asarray(rules.q_tau, float)[:, None], rules.f_tau], axis=1)
    return G.astype(float), np.asarray(rules.cls, np.int64)


def take_rules(rules: RuleArrays, index: np.ndarray) -> RuleArrays:
    """The rules at ``index`` (indices or boolean mask)."""
    i = np.asarray(index)
    return RuleArrays(rules.gap[i], rules.n_points[i], rules.width[i], rules.window[i],
                      rules.f_s[i], rules.q_s[i], rules.q_tau[i], rules.f_tau[i],
                      rules.cls[i], rules.confidence[i])


def concat_rules(parts: list[RuleArrays]) -> RuleArrays:
    names = ("gap", "n_points", "width", "window", "f_s", "q_s", "q_tau", "f_tau", "cls",
             "confidence")
    return RuleArrays(*[np.concatenate([getattr(p, n) for p in parts]) for n in names])
