"""Rule base inference (paper Eq. 25–26; DESIGN §5): the class of every segment from the
DOF matrix of a rule base."""

from __future__ import annotations

import math

import numba
import numpy as np

from detection.qftr.model import MP, SP, RuleArrays

__all__ = ["check_method", "check_min_psi", "infer", "infer_pairs"]


def check_method(weights: str, aggregation: str) -> None:
    if weights not in ("N", "W"):
        raise ValueError(f"weights must be 'N' or 'W', not {weights!r}")
    if aggregation not in ("M", "A"):
        raise ValueError(f"aggregation must be 'M' or 'A', not {aggregation!r}")


def check_min_psi(min_psi: float) -> float:
    v = float(min_psi)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"min_psi must be a finite number >= 0, not {min_psi!r}")
    return v


def infer(dof: np.ndarray, rules: RuleArrays, weights: str = "N",
          aggregation: str = "M", min_psi: float = 0.0
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rule base inference (Eq. 25–26, DESIGN §5), compiled.

    φ_i = DOF_i · δ_i with δ_i = 1 (``weights="N"``) or confidence_i (``"W"``); ψ_C = max
    (``aggregation="M"``) or sum (``"A"``) of φ over the rules of class C; the class is
    argmax ψ; ``so`` when every ψ is 0. Ties between mp and sp go to the class whose best
    single rule has the higher φ, a remaining tie to mp.

    ``min_psi`` is the inference threshold (DESIGN §5 Decision, not in the paper): a segment
    is ``so`` unless its largest ψ reaches ``min_psi`` (max ψ ≥ min_psi). The default 0 is
    the paper's behaviour (any ψ > 0 fires). ``psi`` is returned unthresholded.

    Returns
    -------
    cls : (n,) int64 class codes (0 so, 1 mp, 2 sp)
    dof_best : (n,) float64, the DOF of the rule with the highest φ of the chosen class
        (the first such rule; 0 for so)
    psi : (n, 3) float64, ψ per class code (column 0, so, is always 0)
    """
    check_method(weights, aggregation)
    min_psi = check_min_psi(min_psi)
    dof = np.asarray(dof, dtype=np.float64)
    R = len(rules)
    if dof.ndim != 2 or dof.shape[0] != R:
        raise ValueError(f"DOF matrix has shape {dof.shape}, expected ({R}, n)")
    n = dof.shape[1]
    delta = np.ones(R) if weights == "N" else np.asarray(rules.confidence, dtype=np.float64)
    cls = np.zeros(n, np.int64)
    dof_best = np.zeros(n)
    psi = np.zeros((n, 3))
    seg, rule = np.nonzero(dof.T)  # the pairs with a DOF, segment by segment in rule order
    start = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(seg, minlength=n), out=start[1:])
    infer_pairs(start, rule.astype(np.int64), dof[rule, seg], np.ascontiguousarray(delta, np.float64),
                np.ascontiguousarray(rules.cls, np.int64), aggregation == "A", min_psi, cls,
                dof_best, psi)
    return cls, dof_best, psi


@numba.njit(cache=True)
def infer_pairs(start, rule, dof, delta, rule_cls, add, min_psi, cls, dof_best,
                psi):  # pragma: no cover - compiled
    """:func:`infer` of a DOF matrix in sparse form (:func:`detection.qftr.dof.dof_pairs`:
    segment i's rules ``rule[start[i]:start[i + 1]]`` in order, the others' DOF 0): per
    segment, in rule order, φ = DOF·δ (Eq. 25) folded into ψ of the rule's class (Eq. 26:
    the max, or with ``add`` the sum) and the class's best rule (the first with the largest
    φ); then argmax ψ, ties to the class whose best rule has the higher φ, then mp; so unless
    the largest ψ is > 0 and >= ``min_psi``. ``psi`` is (n, 3), zero on entry."""
    best_phi = np.zeros(3)
    best_dof = np.zeros(3)
    for i in range(start.shape[0] - 1):
        best_phi[:] = 0.0
        best_dof[:] = 0.0
        for p in range(start[i], start[i + 1]):
            c = rule_cls[rule[p]]
            if c != MP and c != SP:
                continue
            phi = dof[p] * delta[rule[p]]
            psi[i, c] = psi[i, c] + phi if add else max(psi[i, c], phi)
            if phi > best_phi[c]:
                best_phi[c], best_dof[c] = phi, dof[p]
        pm, ps = psi[i, MP], psi[i, SP]
        c = MP if (pm > ps or (pm == ps and best_phi[MP] >= best_phi[SP])) else SP
        if max(pm, ps) > 0 and max(pm, ps) >= min_psi:
            cls[i], dof_best[i] = c, best_dof[c]
