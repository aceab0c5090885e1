"""Configuration of the genetic algorithm (paper §5–§6, DESIGN §6).

The defaults are the paper's parameters (§6): maxIterations 100, pop_maxSize 200, p_c 0.9,
α 1 (PCBLX), ν 5 (Eq. 20), maxRestarts 2 and radius_nbhood 1 (Fig. 8). The precisions
``prec_*`` are the smallest meaningful change of each variable (§5.1); they set the width of
the triangles that seed the examples population.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from recordings.configs import dataclass_from_mapping, toml_table

from learning.errors import LearningError

__all__ = ["LearningConfig", "METHODS", "parse_method", "Method"]


@dataclass(frozen=True)
class LearningConfig:
    """Parameters of the GA and the rule subset selection."""

    max_iterations: int = 100  # maxIterations
    population: int = 200  # pop_maxSize
    p_crossover: float = 0.9  # p_c
    alpha: float = 1.0  # PCBLX α
    nu: float = 5.0  # ν of Eq. 20
    max_restarts: int = 2  # ILS maxRestarts (Fig. 8)
    radius_nbhood: int = 1  # ILS neighbourhood radius (Hamming)
    ils_flips: int = 3  # positions flipped by ILS mutate() (Decision, the paper is silent)
    # precisions prec_i (§5.1) of the chromosome's variables
    prec_gap: float = 0.05  # m
    prec_n_points: float = 1.0  # points
    prec_width: float = 0.03  # m
    prec_pnew: float = 0.15  # F_s axis, [0, 1]
    prec_lag: float = 1.0  # F_τ axis, lags
    # window of the summary values and of the seed rules (DESIGN §6 said 3; docs/decisions.md
    # §6). The paper gives each example its own size_w^l (Eq. 15) without saying how it is
    # chosen. The learning commands take it from the example sets (``qftrack examples --w0``,
    # default 0); bench_learning.py chooses it per test fold by an inner cross-validation on
    # the training folds only (--w0 auto). Why 0: a static leg's sway (1.5 cm) shows only at
    # w = 0 and the largest lags (ROC AUC of sp legs vs leg-sized negatives of
    # max_h P[w, Λ, h]: 0.73 at w = 0, 0.53 at w = 1, 0.52 at w = 3). The GA still mutates
    # each rule's window, and every rule carries its own window to the detector.
    w0: int = 0
    # inference threshold (DESIGN §5 Decision, not the paper): a row is so unless its largest
    # ψ reaches min_psi; used by fitness_pop (best population, +S) and saved in the rule base.
    # 0 = the paper's inference (any ψ > 0 fires).
    min_psi: float = 0.0
    # learn the inference threshold on the training set (DESIGN §6 Decision, not the paper):
    # each population's fitness_pop (Eq. 27) is taken at the ψ threshold that maximises it on
    # the training rows; the best population keeps its threshold, +S rescales it, and the
    # rule base stores it (``min_psi`` is then only a floor). False = the fixed ``min_psi``.
    learn_min_psi: bool = False
    # seeding of F_s (§5.1): "eq18" (default; DESIGN §6 Decision, docs/decisions.md §6): the
    # side of average_pnew that Eq. 18's Q_s counts is kept, F_s = (avg − prec, avg, 1, 1)
    # for mp and (0, 0, avg, avg + prec) for sp, so that the seeded rule covers its own
    # example (Q_s^l is the share of points at or over / under the average, and the paper's
    # triangle would give the points far over / under it no membership); see
    # chromosome.seed_rules. "triangle": the paper's literal triangle centred on
    # average_pnew. Office TAW test %correct (full-lag set, w0 = 0, 5 × 2): 86.31 vs 82.80.
    seed_fs: str = "eq18"

    def __post_init__(self) -> None:
        checks = [
            ("max_iterations", self.max_iterations >= 1),
            ("population", self.population >= 2),
            ("p_crossover", 0.0 <= self.p_crossover <= 1.0),
            ("alpha", 0.0 <= self.alpha <= 1.0),
            ("nu", self.nu > 0),
            ("max_restarts", self.max_restarts >= 0),
            ("radius_nbhood", self.radius_nbhood in (1, 2)),
            ("ils_flips", self.ils_flips >= 1),
            ("prec_gap", self.prec_gap > 0), ("prec_n_points", self.prec_n_points > 0),
            ("prec_width", self.prec_width > 0), ("prec_pnew", self.prec_pnew > 0),
            ("prec_lag", self.prec_lag > 0), ("w0", self.w0 >= 0),
            ("min_psi", isinstance(self.min_psi, (int, float))
             and not isinstance(self.min_psi, bool) and 0.0 <= self.min_psi < float("inf")),
            ("learn_min_psi", isinstance(self.learn_min_psi, bool)),
            ("seed_fs", self.seed_fs in ("triangle", "eq18")),
        ]
        for name, ok in checks:
            if not ok:
                raise LearningError(f"LearningConfig: field {name!r} has a bad value "
                                    f"{getattr(self, name)!r}")

    def replace(self, **changes: Any) -> "LearningConfig":
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<config>") -> "LearningConfig":
        return dataclass_from_mapping(cls, data, LearningError, f"{source}: learning config")

    @classmethod
    def from_toml(cls, path: str | Path) -> "LearningConfig":
        """Read the ``[learning]`` table (or the whole file) of a TOML file."""
        return cls.from_dict(toml_table(path, "learning", LearningError), source=str(path))


@dataclass(frozen=True)
class Method:
    """One of the paper's 16 methods, e.g. ``TAW+S``."""

    selection: str  # "T" binary tournament | "U" uniform
    aggregation: str  # "M" maximum | "A" addition
    weights: str  # "N" none | "W" confidence
    subset: bool  # +S: rule subset selection with ILS

    @property
    def name(self) -> str:
        return f"{self.selection}{self.aggregation}{self.weights}" + ("+S" if self.subset else "")

    @property
    def inference(self) -> str:
        """The inference part ``MN``, ``MW``, ``AN`` or ``AW``."""
        return self.aggregation + self.weights


METHODS = tuple(f"{s}{a}{w}{x}" for x in ("", "+S") for s in "TU" for a in "MA" for w in "NW")


def parse_method(text: str) -> Method:
    """Parse ``TAW``, ``TAW+S`` (spaces ignored, case-insensitive)."""
    t = text.replace(" ", "").upper()
    subset = t.endswith("+S")
    core = t[:-2] if subset else t
    if len(core) != 3 or core[0] not in "TU" or core[1] not in "MA" or core[2] not in "NW":
        raise LearningError(f"method {text!r}: expected selection T|U, aggregation M|A, "
                            f"weights N|W and optional +S, e.g. 'TAW+S'")
    return Method(core[0], core[1], core[2], subset)
