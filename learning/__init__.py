"""Learning QFTR rule bases with a genetic algorithm (paper §5–§6, DESIGN §6).

* :mod:`learning.examples` — example sets from labelled runs (Eq. 15–18), saved as .npz.
* :mod:`learning.ga` — the GA of Fig. 7 and :class:`QFTRLearner` (scikit-learn style).
* :mod:`learning.operators` — selection, PCBLX crossover, non-uniform mutation (Eq. 19–20).
* :mod:`learning.evaluation` — tp/fp/fn, confidence, support, token competition (Eq. 21–27).
* :mod:`learning.selection` — rule subset selection with iterated local search (§5.7).
* :mod:`learning.experiment` — k-fold × runs experiments, Tables 3–4, results.jsonl.
"""

from learning.config import METHODS, LearningConfig, Method, parse_method
from learning.errors import LearningError
from learning.examples import ExampleSet, build_examples, load_examples, load_many, save_examples
from learning.ga import QFTRLearner, learn_methods, run_ga

__all__ = ["METHODS", "LearningConfig", "Method", "parse_method", "LearningError",
           "ExampleSet", "build_examples", "load_examples", "load_many", "save_examples",
           "QFTRLearner", "learn_methods", "run_ga"]
