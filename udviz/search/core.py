"""Search methods: UD search (the paper's steps 1-4), sequential UD and baselines.

Every method takes a :class:`~udviz.problems.Problem` and returns a
:class:`~udviz.search.SearchResult`. Evaluation goes through one mechanism: batches of gain
vectors, split into chunks, evaluated in-process or on an executor, with a progress
callback and cooperative cancellation between chunks.

The functions here are thin wrappers of :func:`udviz.search.search` with the methods of
:mod:`udviz.search.ud`; the evaluation machinery lives in :mod:`udviz.search.evaluation`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

from udviz.problems import Problem
from udviz.search.evaluation import Constraint
from udviz.search.orchestrate import search
from udviz.search.result import SearchResult
from udviz.search.ud import SequentialUD, UniformDesignSearch

__all__ = ["sequential_ud", "ud_search"]


def ud_search(problem: Problem, n: int, *, design: str = "auto", seed: int = 0,
              constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
              chunk: int = 128, on_progress: Callable | None = None,
              on_chunk: Callable | None = None,
              cancel: threading.Event | None = None) -> SearchResult:
    """The paper's UD search: a U_n(n^s) table over the ranges, every row simulated.

    Steps 1-4 of the paper: levels ``a_ij = low_i + (high_i - low_i)(j - 1)/(n - 1)``, the
    design table of ``n`` runs, the gains ``k_i = a_{i, M(j, i)}`` of each row, and the row
    of least cost (feasible rows first when ``constraints`` are given) is the answer.

    Parameters
    ----------
    problem : Problem
        What to evaluate.
    n : int
        Runs (and levels per gain).
    design : {"auto", "glp", "glp-loo", "optimized"}
        How the table is made (:func:`udviz.uniform_design`).
    seed : int
        Seed of the design optimiser (the table is the only random part).
    constraints : sequence of str or Constraint, optional
        Bounds such as ``"overshoot_pit<=5"``; a run breaking one ranks after every run
        that keeps all.
    executor, chunk, on_progress, on_chunk, cancel
        See :class:`Evaluator`.

    Returns
    -------
    SearchResult
    """
    return search(problem, UniformDesignSearch(design=design), n, seed=seed,
                  constraints=constraints, executor=executor, chunk=chunk,
                  on_progress=on_progress, on_chunk=on_chunk, cancel=cancel)


def sequential_ud(problem: Problem, budget: int, *, n_first: int | None = None,
                  n_per_stage: int | None = None, radius: float = 0.1, shrink: float = 0.5,
                  regions: int = 2, probe: bool = True, design: str = "auto",
                  polish: float = 0.3, seed: int = 0,
                  constraints: Sequence[str | Constraint] | None = None,
                  executor: Any = None, chunk: int = 128, on_progress: Callable | None = None,
                  on_chunk: Callable | None = None,
                  cancel: threading.Event | None = None) -> SearchResult:
    """Sequential uniform design: a UD over the ranges, then UD trust regions with a metamodel.

    ``search(problem, SequentialUD(...), budget, ...)``; the algorithm and its options are
    described in :class:`~udviz.search.SequentialUD`.

    Parameters
    ----------
    problem : Problem
        What to evaluate.
    budget : int
        Total runs.
    n_first, n_per_stage, radius, shrink, regions, probe, design, polish
        Options of :class:`~udviz.search.SequentialUD`.
    seed, constraints, executor, chunk, on_progress, on_chunk, cancel
        As for :func:`ud_search`; the seed reflects and permutes the later stages' tables.

    Returns
    -------
    SearchResult
    """
    return search(problem, SequentialUD(n_first=n_first, n_per_stage=n_per_stage,
                                        radius=radius, shrink=shrink, regions=regions,
                                        probe=probe, design=design, polish=polish),
                  budget, seed=seed, constraints=constraints, executor=executor, chunk=chunk,
                  on_progress=on_progress, on_chunk=on_chunk, cancel=cancel)
