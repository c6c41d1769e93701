"""Search: UD search, sequential UD and baselines against the Problem interface.

Every method is a :class:`SearchMethod` (ask for a batch given the history, be told the
results) registered by name in :data:`METHODS`; :func:`search` runs any of them on a
problem, and :func:`start` runs a search in the background. Peer optimisers from other
libraries: :class:`CMAES` (pycma), :class:`NelderMead` and :class:`COBYQA` (scipy), and
:class:`OptunaTPE` and :class:`OptunaCmaEs` (optuna, optional). The functions
:func:`ud_search`, :func:`sequential_ud`, :func:`adaptive_ga`, :func:`random_search`,
:func:`lhs_search`, :func:`sobol_search` and :func:`de_search` are shorthands;
:func:`warm_up` compiles sequential UD's kernels once after installing.
"""

from udviz.search._region import warm_up
from udviz.search.analysis import INFLUENCE_METHODS, influence, main_effects, pareto_front
from udviz.search.baselines import adaptive_ga, de_search, lhs_search, random_search, sobol_search
from udviz.search.cmaes import CMAES
from udviz.search.cobyqa import COBYQA
from udviz.search.core import sequential_ud, ud_search
from udviz.search.de import DifferentialEvolution
from udviz.search.evaluation import Constraint, Evaluator, parse_constraint
from udviz.search.ga import AdaptiveGA
from udviz.search.neldermead import NelderMead
from udviz.search.optuna_samplers import OptunaCmaEs, OptunaTPE
from udviz.search.orchestrate import search
from udviz.search.protocol import (
    Batch,
    History,
    MissingDependencyError,
    Rows,
    SearchMethod,
    SizeKind,
)
from udviz.search.registry import (
    METHODS,
    MethodSpec,
    method_names,
    method_spec,
    register_method,
    unregister_method,
)
from udviz.search.result import SearchResult, read_report
from udviz.search.run import SearchRun, start
from udviz.search.sampling import QuasiRandom
from udviz.search.ud import SequentialUD, UniformDesignSearch

__all__ = [
    "CMAES",
    "COBYQA",
    "INFLUENCE_METHODS",
    "METHODS",
    "AdaptiveGA",
    "Batch",
    "Constraint",
    "DifferentialEvolution",
    "Evaluator",
    "History",
    "MethodSpec",
    "MissingDependencyError",
    "NelderMead",
    "OptunaCmaEs",
    "OptunaTPE",
    "QuasiRandom",
    "Rows",
    "SearchMethod",
    "SearchResult",
    "SearchRun",
    "SequentialUD",
    "SizeKind",
    "UniformDesignSearch",
    "adaptive_ga",
    "de_search",
    "influence",
    "lhs_search",
    "main_effects",
    "method_names",
    "method_spec",
    "pareto_front",
    "parse_constraint",
    "random_search",
    "read_report",
    "register_method",
    "search",
    "sequential_ud",
    "sobol_search",
    "start",
    "ud_search",
    "unregister_method",
    "warm_up",
]
