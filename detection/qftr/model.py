"""The QFTR model (paper §4, Fig. 3–4, 6; DESIGN §5): rules, trapezoids, quantifiers.

A rule base is a struct of arrays, :class:`RuleArrays`, one row per rule (the chromosome of
paper Fig. 6). Trapezoids are ``(a, b, c, d)`` with ``a <= b <= c <= d`` (degenerate edges
allowed). ``window`` is the window half-size gene ``w`` (an index into the pattern's window
axis). ``q_tau`` follows DESIGN §5: 0 = existential (Eq. 13), 1 = universal (Eq. 14),
anything between = the proportional quantifier with ``q = q_tau`` (Eq. 12). ``f_tau`` is a
trapezoid on the lag axis ``λ = 1..Λ``. ``cls`` holds class codes (``recordings.CLASS_CODES``:
1 = mp, 2 = sp). ``confidence`` is Eq. 21's confidence, the weight δ of method W.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Sequence

import numpy as np

__all__ = ["SLOPE", "SO", "MP", "SP", "CLASS_LABELS", "Rule", "RuleArrays", "trapezoid",
           "proportional"]

SLOPE = 0.2
"""Fixed slope s of the proportional quantifiers (DESIGN §5 decision, paper Fig. 4c)."""

SO, MP, SP = 0, 1, 2
"""Class codes (``recordings.model.CLASS_CODES``)."""

CLASS_LABELS = {SO: "static object", MP: "moving person", SP: "static person"}

_TRAPEZOIDS = ("gap", "n_points", "width", "f_s", "f_tau")
_SCALARS = ("window", "q_s", "q_tau", "cls", "confidence")


# --------------------------------------------------------------------------------------------
# Rules
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Rule:
    """One QFTR (paper Fig. 3, the chromosome of Fig. 6) in readable form."""

    gap: tuple[float, float, float, float]
    n_points: tuple[float, float, float, float]
    width: tuple[float, float, float, float]
    window: int
    f_s: tuple[float, float, float, float]
    q_s: float
    q_tau: float
    f_tau: tuple[float, float, float, float]
    cls: int = MP
    confidence: float = 1.0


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

    @staticmethod
    def empty() -> "RuleArrays":
        """A rule base without rules (everything is classified ``so``)."""
        return RuleArrays.from_rules([])

    @staticmethod
    def from_rules(rules: Sequence[Rule]) -> "RuleArrays":
        """Stack :class:`Rule` records into arrays."""
        def trap(name: str) -> np.ndarray:
            return np.array([getattr(r, name) for r in rules], dtype=np.float64).reshape(-1, 4)

        def vec(name: str, dtype: type) -> np.ndarray:
            return np.array([getattr(r, name) for r in rules], dtype=dtype).reshape(-1)

        return RuleArrays(gap=trap("gap"), n_points=trap("n_points"), width=trap("width"),
                          window=vec("window", np.int64), f_s=trap("f_s"), q_s=vec("q_s", float),
                          q_tau=vec("q_tau", float), f_tau=trap("f_tau"),
                          cls=vec("cls", np.int64), confidence=vec("confidence", float))

    def rule(self, i: int) -> Rule:
        """Row ``i`` as a :class:`Rule`."""
        def t(a: np.ndarray) -> tuple[float, float, float, float]:
            return (float(a[i, 0]), float(a[i, 1]), float(a[i, 2]), float(a[i, 3]))

        return Rule(gap=t(self.gap), n_points=t(self.n_points), width=t(self.width),
                    window=int(self.window[i]), f_s=t(self.f_s), q_s=float(self.q_s[i]),
                    q_tau=float(self.q_tau[i]), f_tau=t(self.f_tau), cls=int(self.cls[i]),
                    confidence=float(self.confidence[i]))

    def rules(self) -> list[Rule]:
        """All rows as :class:`Rule` records."""
        return [self.rule(i) for i in range(len(self))]

    def take(self, rows: np.ndarray | Sequence[int]) -> "RuleArrays":
        """The rule base of the given rows (indices or boolean mask), as copies."""
        idx = np.asarray(rows)
        return RuleArrays(**{f.name: np.array(getattr(self, f.name)[idx]) for f in fields(self)})

    def copy(self) -> "RuleArrays":
        return RuleArrays(**{f.name: np.array(getattr(self, f.name)) for f in fields(self)})

    @staticmethod
    def concatenate(parts: Sequence["RuleArrays"]) -> "RuleArrays":
        """Stack rule bases row-wise."""
        if not parts:
            return RuleArrays.empty()
        return RuleArrays(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                             for f in fields(RuleArrays)})

    def problems(self, windows: int | None = None) -> list[tuple[int, str, str]]:
        """Every invalid value as ``(rule index, field, message)``; empty when valid.

        ``windows`` is the number of window half-sizes available (``W + 1``); when given,
        ``window`` must lie in ``0..windows-1``.
        """
        R = len(self)
        out: list[tuple[int, str, str]] = []
        for name in _TRAPEZOIDS:
            arr = np.asarray(getattr(self, name))
            if arr.shape != (R, 4):
                out.append((-1, name, f"shape {arr.shape}, expected ({R}, 4)"))
        for name in _SCALARS:
            arr = np.asarray(getattr(self, name))
            if arr.shape != (R,):
                out.append((-1, name, f"shape {arr.shape}, expected ({R},)"))
        if out:
            return out
        for i in range(R):
            for name in _TRAPEZOIDS:
                arr = getattr(self, name)
                a, b, c, d = (float(v) for v in arr[i])
                if not all(math.isfinite(v) for v in (a, b, c, d)):
                    out.append((i, name, f"trapezoid {_fmt4(arr[i])} has a non-finite value"))
                elif not a <= b <= c <= d:
                    out.append((i, name, f"trapezoid {_fmt4(arr[i])} out of order "
                                         "(need a <= b <= c <= d)"))
            w = int(self.window[i])
            if w < 0 or (windows is not None and w >= windows):
                top = "" if windows is None else f"..{windows - 1}"
                out.append((i, "window", f"window {w} out of range 0{top}"))
            for name in ("q_s", "q_tau", "confidence"):
                v = float(getattr(self, name)[i])
                if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                    out.append((i, name, f"{v!r} not in [0, 1]"))
            if int(self.cls[i]) not in (MP, SP):
                out.append((i, "cls", f"class code {int(self.cls[i])} is not mp (1) or sp (2)"))
        return out


def _fmt4(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(x):g}" for x in v) + ")"


# --------------------------------------------------------------------------------------------
# Membership functions and quantifiers
# --------------------------------------------------------------------------------------------

def trapezoid(x: np.ndarray | float, a: Any, b: Any, c: Any, d: Any) -> np.ndarray:
    """Trapezoidal membership μ(x; a, b, c, d), broadcasting (DESIGN §5).

    μ = 1 on ``b <= x <= c``, ``(x − a)/(b − a)`` on ``a < x < b``, ``(d − x)/(d − c)`` on
    ``c < x < d``, 0 elsewhere (NaN included). Degenerate edges are allowed: with ``a == b``
    the left edge is vertical and μ = 1 from ``b`` on (μ(b) = 1); likewise ``c == d``.
    """
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        # the same expressions as the piecewise definition: (x − a)/(b − a) is exactly 1 at
        # x = b and >= 1 beyond (IEEE subtraction and division are monotone), < 0 left of a;
        # a vertical edge gives ±inf, clipped; 0/0 only at a vertical edge's own point
        rise = (x - a) / np.subtract(b, a)
        fall = (np.subtract(d, x)) / np.subtract(d, c)
        mu = np.clip(np.fmin(rise, fall), 0.0, 1.0)
    nan = np.isnan(mu)
    if nan.any():  # x NaN (→ 0) or x = a = b = c = d (a crisp point, → 1)
        mu = np.where(nan, (x == b) & (x == c), mu)
    return mu


def proportional(p: np.ndarray | float, q: Any, slope: float = SLOPE) -> np.ndarray:
    """Proportional quantifier μ_Q(p) with parameter q and fixed slope s (paper Fig. 4c).

    0 for ``p <= q − s``, 1 for ``p >= q``, linear between.
    """
    return np.clip((np.asarray(p, dtype=np.float64) - (np.asarray(q) - slope)) / slope, 0.0, 1.0)
