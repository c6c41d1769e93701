"""Search: UD search, sequential UD and baselines against the Problem interface."""

from udviz.search.baselines import adaptive_ga, de_search, lhs_search, random_search, sobol_search
from udviz.search.core import Constraint, Evaluator, parse_constraint, sequential_ud, ud_search
from udviz.search.result import SearchResult, read_report
from udviz.search.run import SearchRun, start

METHODS = {
    "ud": ud_search,
    "sequd": sequential_ud,
    "ga": adaptive_ga,
    "random": random_search,
    "lhs": lhs_search,
    "sobol": sobol_search,
    "de": de_search,
}

__all__ = [
    "METHODS",
    "Constraint",
    "Evaluator",
    "SearchResult",
    "SearchRun",
    "adaptive_ga",
    "de_search",
    "lhs_search",
    "parse_constraint",
    "random_search",
    "read_report",
    "sequential_ud",
    "sobol_search",
    "start",
    "ud_search",
]
