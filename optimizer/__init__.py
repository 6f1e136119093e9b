"""Inverse design: the constraint system of Eq. 5, Algorithms 1-3, baselines.

Objectives are plain callables `f(x) -> float` (or a dict with `"objective"`
and `"status"`) on the design vector in mm; this package never imports the
simulators that compute them.
"""

from optimizer.baselines import METHODS as BASELINES
from optimizer.baselines import Trace, sample_uniform
from optimizer.constraints import TOLERANCE, Constraints, SumGroup, paper_constraints
from optimizer.evaluation import (DaskExecutor, EvalResult, ProcessExecutor, SerialExecutor, evaluate_one,
                                  make_executor)
from optimizer.objectives import OBJECTIVES, PAPER_OPTIMUM, Synthetic, make_objective
from optimizer.random_search import (RandomSearchConfig, SearchResult, generate_candidate, minimize,
                                     remove_redundant)

__all__ = [
    "BASELINES", "Trace", "sample_uniform",
    "TOLERANCE", "Constraints", "SumGroup", "paper_constraints",
    "DaskExecutor", "EvalResult", "ProcessExecutor", "SerialExecutor", "evaluate_one", "make_executor",
    "OBJECTIVES", "PAPER_OPTIMUM", "Synthetic", "make_objective",
    "RandomSearchConfig", "SearchResult", "generate_candidate", "minimize", "remove_redundant",
]
