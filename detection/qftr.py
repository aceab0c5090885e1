"""The QFTR model (paper §4, Eq. 9–14, 25–26; DESIGN §5).

Starting point written by the lead: the rule representation shared by the classifier and
the genetic algorithm. The QFTR helper owns this module and extends it.

A rule base is a struct of arrays, :class:`RuleArrays`, one row per rule (the chromosome of
paper Fig. 6). Trapezoids are ``(a, b, c, d)`` with ``a <= b <= c <= d`` (degenerate edges
allowed). ``window`` is the window half-size gene ``w`` (an index into the pattern's window
axis). ``q_tau`` follows DESIGN §5: 0 = existential (Eq. 13), 1 = universal (Eq. 14),
anything between = the proportional quantifier with ``q = q_tau``. ``f_tau`` is a trapezoid on
the lag axis ``λ = 1..Λ``. ``cls`` holds class codes (``recordings.CLASS_CODES``: 1 = mp,
2 = sp). ``confidence`` is Eq. 21's confidence, the weight δ of method W.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RuleArrays"]


@dataclass(eq=False)
class RuleArrays:
    """R rules as a struct of arrays (the GA population and the classifier's rule base)."""

    gap: np.ndarray  # (R, 4) trapezoid, m
    n_points: np.ndarray  # (R, 4) trapezoid, points
    width: np.ndarray  # (R, 4) trapezoid, m
    window: np.ndarray  # (R,) int, window half-size w
    f_s: np.ndarray  # (R, 4) trapezoid on [0, 1] (the P_new label, e.g. "high")
    q_s: np.ndarray  # (R,) spatial proportional quantifier parameter q in [0, 1]
    q_tau: np.ndarray  # (R,) temporal quantifier gene in [0, 1] (0 ∃, 1 ∀)
    f_tau: np.ndarray  # (R, 4) trapezoid on the lag axis 1..Λ
    cls: np.ndarray  # (R,) int class code (1 mp, 2 sp)
    confidence: np.ndarray  # (R,) float weight δ (Eq. 21), 1 when unknown

    def __len__(self) -> int:
        return int(self.cls.shape[0])
