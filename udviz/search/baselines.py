"""Baselines on the same Problem and budget.

Random, Latin hypercube, Sobol, differential evolution (scipy) and the adaptive GA of
Srinivas and Patnaik (1994).

All are seeded and run at their authors' recommended settings. The functions here are
thin wrappers of :func:`udviz.search.search` with the methods of
:mod:`udviz.search.sampling`, :mod:`udviz.search.de` and :mod:`udviz.search.ga`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

from udviz.problems import Problem
from udviz.search.de import DifferentialEvolution
from udviz.search.evaluation import Constraint
from udviz.search.ga import AdaptiveGA
from udviz.search.orchestrate import search
from udviz.search.result import SearchResult
from udviz.search.sampling import QuasiRandom

__all__ = ["adaptive_ga", "de_search", "lhs_search", "random_search", "sobol_search"]


def random_search(problem: Problem, budget: int, *, seed: int = 0,
                  constraints: Sequence[str | Constraint] | None = None,
                  executor: Any = None, chunk: int = 128, on_progress: Callable | None = None,
                  on_chunk: Callable | None = None,
                  cancel: threading.Event | None = None) -> SearchResult:
    """Uniform random gains over the ranges (``numpy.random.default_rng(seed)``)."""
    return search(problem, QuasiRandom(engine="random"), budget, seed=seed,
                  constraints=constraints, executor=executor, chunk=chunk,
                  on_progress=on_progress, on_chunk=on_chunk, cancel=cancel)


def lhs_search(problem: Problem, budget: int, *, seed: int = 0,
               constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
               chunk: int = 128, on_progress: Callable | None = None,
               on_chunk: Callable | None = None,
               cancel: threading.Event | None = None) -> SearchResult:
    """A Latin hypercube sample (``scipy.stats.qmc.LatinHypercube``)."""
    return search(problem, QuasiRandom(engine="lhs"), budget, seed=seed,
                  constraints=constraints, executor=executor, chunk=chunk,
                  on_progress=on_progress, on_chunk=on_chunk, cancel=cancel)


def sobol_search(problem: Problem, budget: int, *, seed: int = 0,
                 constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
                 chunk: int = 128, on_progress: Callable | None = None,
                 on_chunk: Callable | None = None,
                 cancel: threading.Event | None = None) -> SearchResult:
    """A scrambled Sobol sequence (``scipy.stats.qmc.Sobol``), first ``budget`` points."""
    return search(problem, QuasiRandom(engine="sobol"), budget, seed=seed,
                  constraints=constraints, executor=executor, chunk=chunk,
                  on_progress=on_progress, on_chunk=on_chunk, cancel=cancel)


def de_search(problem: Problem, budget: int, *, seed: int = 0, popsize: int = 15,
              constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
              chunk: int = 128, on_progress: Callable | None = None,
              on_chunk: Callable | None = None,
              cancel: threading.Event | None = None) -> SearchResult:
    """Differential evolution (scipy's, ``vectorized=True``), stopped at the budget.

    Defaults as scipy recommends (``best1bin``, ``popsize=15``, mutation (0.5, 1),
    recombination 0.7), no final polish (it would spend runs outside the budget), Latin
    hypercube initialisation. Diverged runs get cost ``1e30`` inside DE (it needs finite
    values) and constraint-breaking runs ``1e15`` more; the report keeps the real costs.
    See :class:`~udviz.search.DifferentialEvolution`.
    """
    return search(problem, DifferentialEvolution(popsize=popsize), budget, seed=seed,
                  constraints=constraints, executor=executor, chunk=chunk,
                  on_progress=on_progress, on_chunk=on_chunk, cancel=cancel)


def adaptive_ga(problem: Problem, budget: int, *, seed: int = 0, population: int = 50,
                bits: int = 16, k1: float = 1.0, k2: float = 0.5, k3: float = 1.0,
                k4: float = 0.5, floor: float = 0.005,
                constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
                chunk: int = 128, on_progress: Callable | None = None,
                on_chunk: Callable | None = None,
                cancel: threading.Event | None = None) -> SearchResult:
    """The adaptive genetic algorithm of Srinivas and Patnaik (IEEE Trans. SMC 24(4), 1994).

    Binary-coded as in the article: each gain is a ``bits``-bit integer mapped linearly
    onto its range. Fitness ``f = 1 / (1 + J)`` of the cost ``J`` (0 for a diverged or
    constraint-breaking run; costs are shifted by the lowest seen when that is negative).
    Each generation: roulette-wheel selection of parent pairs; single-point crossover
    with probability ``p_c = k1 (f_max - f') / (f_max - f_avg)`` if
    ``f' >= f_avg`` else ``k3`` (``f'``: the fitter parent); then every bit of each child
    flips with probability ``p_m = k2 (f_max - f) / (f_max - f_avg)`` if ``f >= f_avg``
    else ``k4``, with ``f`` the fitness of the parent it came from, and at least ``floor``
    (the default mutation rate the article adds so that a converged population can still
    move). Where ``f_max = f_avg`` the fittest get ``p = 0`` and the others ``k3``/``k4``.
    The article's recommended ``k1 = k3 = 1.0`` and ``k2 = k4 = 0.5``; the best individual
    then has ``p_c = 0`` and survives (kept explicitly if every child is worse).
    Population 50 (the article uses 30 to 100); generations until the budget is spent.
    """
    method = AdaptiveGA(population=population, bits=bits, k1=k1, k2=k2, k3=k3, k4=k4,
                        floor=floor)
    return search(problem, method, budget, seed=seed,
                  constraints=constraints, executor=executor, chunk=chunk,
                  on_progress=on_progress, on_chunk=on_chunk, cancel=cancel)
