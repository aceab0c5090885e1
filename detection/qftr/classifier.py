"""The QFTR classifier (paper §4; DESIGN §5): a rule base with its inference method, segments
in, class / DOF / ψ out; :func:`load_classifier` makes one from a rule file."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from detection.errors import DetectionError
from detection.patterns import SegmentBatch
from detection.qftr.dof import dof_matrix, dof_pairs, kernel_rules, segments_view
from detection.qftr.inference import check_method, check_min_psi, infer_pairs
from detection.qftr.model import SLOPE, RuleArrays

__all__ = ["Classification", "QFTRClassifier", "load_classifier"]


@dataclass(frozen=True)
class Classification:
    """The classifier's output for n segments."""

    cls: np.ndarray  # (n,) int class codes (0 so, 1 mp, 2 sp)
    dof: np.ndarray  # (n,) DOF of the best rule of the chosen class (0 for so)
    psi: np.ndarray  # (n, 3) soundness degree ψ per class code


@dataclass(eq=False)
class QFTRClassifier:
    """A rule base with its inference method: segments in, class / DOF / ψ out.

    ``rules`` is a :class:`RuleArrays` or a :class:`detection.rules.RuleBase` (whose method
    options are used unless ``weights`` / ``aggregation`` / ``min_psi`` are given). Defaults:
    weights ``"W"``, aggregation ``"A"`` (the paper's best method, TAW), ``min_psi`` the rule
    base's threshold (0 for bare :class:`RuleArrays`, see :func:`detection.qftr.infer`).
    """

    rules: Any
    weights: str | None = None
    aggregation: str | None = None
    slope: float | None = None
    min_psi: float | None = None
    rule_arrays: RuleArrays = field(init=False)

    def __post_init__(self) -> None:
        base = self.rules
        if isinstance(base, RuleArrays):
            arrays, w, a, s, t = base, "W", "A", SLOPE, 0.0
        else:  # a RuleBase
            arrays, w, a, s, t = base.rules, base.weights, base.aggregation, base.slope, base.min_psi
        self.rule_arrays = arrays
        self.weights = self.weights or w
        self.aggregation = self.aggregation or a
        self.slope = float(self.slope if self.slope is not None else s)
        self.min_psi = check_min_psi(self.min_psi if self.min_psi is not None else t)
        check_method(self.weights, self.aggregation)
        # the kernels' arguments, made once (the rules are not changed in place)
        self._kernel_rules: dict[int, Any] = {}  # lags -> the rules' kernel view
        self._delta = np.ascontiguousarray(np.ones(len(arrays)) if self.weights == "N"
                                           else arrays.confidence, np.float64)
        self._codes = np.ascontiguousarray(arrays.cls, np.int64)
        self._windows = int(arrays.window.max()) + 1 if len(arrays) else 0

    def dof_matrix(self, batch: SegmentBatch) -> np.ndarray:
        """(R, n) DOF of every rule on every segment of ``batch``."""
        return dof_matrix(self._rules_for(batch.lags), batch, slope=float(self.slope))

    def _rules_for(self, lags: int) -> Any:
        if lags not in self._kernel_rules:
            self._kernel_rules[lags] = kernel_rules(self.rule_arrays, lags)
        return self._kernel_rules[lags]

    def classify(self, batch: SegmentBatch) -> Classification:
        """Classify every segment of ``batch``: :func:`detection.qftr.infer` of
        :func:`detection.qftr.dof_matrix` (Eq. 10–14, 25–26), the matrix in sparse form."""
        if self._windows > batch.windows:
            raise ValueError(f"the rule base needs {self._windows} windows, the batch's "
                             f"patterns have {batch.windows}")
        n = len(batch)
        cls, best, psi = np.zeros(n, np.int64), np.zeros(n), np.zeros((n, 3))
        if n and len(self._codes):
            start, rule, dof = dof_pairs(segments_view(batch), self._rules_for(batch.lags),
                                         self.slope)
            infer_pairs(start, rule, dof, self._delta, self._codes, self.aggregation == "A",
                        self.min_psi, cls, best, psi)
        return Classification(cls=cls, dof=best, psi=psi)


def load_classifier(rules: str | os.PathLike[str] | None,
                    config: Any) -> tuple[QFTRClassifier | None, str | None]:
    """(classifier or None, rule file used or None) for a :class:`DetectionConfig`.

    ``rules`` None = the shipped default (:func:`detection.rules.default_rules_path`);
    ``"none"`` = no classifier. The rule base must be made for the config's lags and windows
    (a :class:`DetectionError` names the file and the field otherwise)."""
    from detection.rules import default_rules_path, load_rules

    if rules is not None and str(rules).lower() == "none":
        return None, None
    path = Path(rules) if rules is not None else default_rules_path()
    base = load_rules(path)
    for name in ("lags", "windows"):
        have, want = getattr(base, name), getattr(config, name)
        if int(have) != int(want):
            raise DetectionError(f"{path}: field {name!r}: the rule base expects {have}, the "
                                 f"detection config has {want}")
    return QFTRClassifier(base), str(path)
