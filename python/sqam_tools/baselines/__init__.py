"""Baselines of the paper's benchmark (sec. 4, Table 1, Fig. 5) behind one interface:
``run(method, problem, seed, **options) -> Result``; evaluate with ``common.evaluate``."""
from .common import Problem, Result, evaluate, make_problem

__all__ = ["Problem", "Result", "evaluate", "make_problem"]
