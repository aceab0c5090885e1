"""The QFTR model (paper §4, Eq. 9–14, 25–26; DESIGN §5).

* :mod:`detection.qftr.model` — rules (:class:`Rule`, :class:`RuleArrays`), trapezoids and
  the proportional quantifier;
* :mod:`detection.qftr.dof` — the degree of fulfilment of every rule on every segment
  (:func:`dof_matrix`, compiled);
* :mod:`detection.qftr.inference` — rule base inference (:func:`infer`, Eq. 25–26);
* :mod:`detection.qftr.classifier` — :class:`QFTRClassifier` (a rule base with its method)
  and :func:`load_classifier`.

The plain loops straight from the equations that these are tested against live in
``tests/detection/oracles.py``.
"""

from detection.qftr.classifier import Classification, QFTRClassifier, load_classifier
from detection.qftr.dof import dof_matrix
from detection.qftr.inference import infer
from detection.qftr.model import (CLASS_LABELS, MP, SLOPE, SO, SP, Rule, RuleArrays,
                                      proportional, trapezoid)

__all__ = ["CLASS_LABELS", "Classification", "MP", "QFTRClassifier", "Rule", "RuleArrays",
           "SLOPE", "SO", "SP", "dof_matrix", "infer", "load_classifier", "proportional",
           "trapezoid"]
