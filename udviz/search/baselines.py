"""Baselines on the same Problem and budget.

Random, Latin hypercube, Sobol, differential evolution (scipy) and the adaptive GA of
Srinivas and Patnaik (1994).

All are seeded and run at their authors' recommended settings.
"""

from __future__ import annotations

import threading
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from udviz._validation import check_int, check_real
from udviz.problems import Problem
from udviz.search.core import (
    Cancelled,
    Constraint,
    Evaluator,
    _common,
    _finish,
    _stage_frame,
)
from udviz.search.result import SearchResult

__all__ = ["adaptive_ga", "de_search", "lhs_search", "random_search", "sobol_search"]


def _sampled(kind: str, problem: Problem, budget: int, seed: int, constraints, executor,
             chunk, on_progress, on_chunk, cancel) -> SearchResult:
    seed, constraints = _common(problem, seed, constraints)
    budget = check_int("budget", budget, minimum=1)
    t0 = time.perf_counter()
    s = problem.space.s
    if kind == "random":
        x = np.random.default_rng(seed).random((budget, s))
    elif kind == "lhs":
        x = qmc.LatinHypercube(d=s, rng=np.random.default_rng(seed)).random(budget)
    else:
        with warnings.catch_warnings():  # balance warning for n not a power of 2
            warnings.simplefilter("ignore", UserWarning)
            x = qmc.Sobol(d=s, scramble=True, rng=np.random.default_rng(seed)).random(budget)
    t_design = time.perf_counter() - t0
    K = problem.space.scale(x)
    ev = Evaluator(problem, budget, executor=executor, chunk=chunk, on_progress=on_progress,
                   on_chunk=on_chunk, cancel=cancel, constraints=constraints)
    frames, cancelled = [], False
    try:
        frames.append(_stage_frame(1, K, problem.space.names, ev(K), None))
    except Cancelled:
        cancelled = True
    info = {"method": kind, "budget": budget, "seed": seed}
    return _finish(problem, frames, constraints, info, t0, t_design, ev, cancelled)


def random_search(problem: Problem, budget: int, *, seed: int = 0,
                  constraints: Sequence[str | Constraint] | None = None,
                  executor: Any = None, chunk: int = 256, on_progress: Callable | None = None,
                  on_chunk: Callable | None = None,
                  cancel: threading.Event | None = None) -> SearchResult:
    """Uniform random gains over the ranges (``numpy.random.default_rng(seed)``)."""
    return _sampled("random", problem, budget, seed, constraints, executor, chunk,
                    on_progress, on_chunk, cancel)


def lhs_search(problem: Problem, budget: int, *, seed: int = 0,
               constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
               chunk: int = 256, on_progress: Callable | None = None,
               on_chunk: Callable | None = None,
               cancel: threading.Event | None = None) -> SearchResult:
    """A Latin hypercube sample (``scipy.stats.qmc.LatinHypercube``)."""
    return _sampled("lhs", problem, budget, seed, constraints, executor, chunk,
                    on_progress, on_chunk, cancel)


def sobol_search(problem: Problem, budget: int, *, seed: int = 0,
                 constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
                 chunk: int = 256, on_progress: Callable | None = None,
                 on_chunk: Callable | None = None,
                 cancel: threading.Event | None = None) -> SearchResult:
    """A scrambled Sobol sequence (``scipy.stats.qmc.Sobol``), first ``budget`` points."""
    return _sampled("sobol", problem, budget, seed, constraints, executor, chunk,
                    on_progress, on_chunk, cancel)


class _Budget(Exception):
    pass


def de_search(problem: Problem, budget: int, *, seed: int = 0, popsize: int = 15,
              constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
              chunk: int = 256, on_progress: Callable | None = None,
              on_chunk: Callable | None = None,
              cancel: threading.Event | None = None) -> SearchResult:
    """Differential evolution (scipy's, ``vectorized=True``), stopped at the budget.

    Defaults as scipy recommends (``best1bin``, ``popsize=15``, mutation (0.5, 1),
    recombination 0.7), no final polish (it would spend runs outside the budget), Latin
    hypercube initialisation. Diverged runs get cost ``1e30`` inside DE (it needs finite
    values); the report keeps ``inf``.
    """
    seed, constraints = _common(problem, seed, constraints)
    budget = check_int("budget", budget, minimum=1)
    popsize = check_int("popsize", popsize, minimum=1)
    s = problem.space.s
    ev = Evaluator(problem, budget, executor=executor, chunk=chunk, on_progress=on_progress,
                   on_chunk=on_chunk, cancel=cancel, constraints=constraints)
    frames: list[pd.DataFrame] = []
    state = {"used": 0, "gen": 0}
    t0 = time.perf_counter()

    def objective(X: np.ndarray) -> np.ndarray:
        K = np.atleast_2d(X.T)
        left = budget - state["used"]
        if left <= 0:
            raise _Budget
        take = K[:left]
        state["gen"] += 1
        out = ev(take)
        frames.append(_stage_frame(state["gen"], take, problem.space.names, out, None))
        state["used"] += len(take)
        cost = out["cost"].to_numpy(dtype=float)
        ok = np.ones(len(out), dtype=bool)
        for c in constraints:
            ok &= c.holds(out)
        cost = np.where(np.isfinite(cost), cost, 1e30) + np.where(ok, 0.0, 1e15)
        full = np.full(len(K), 1e30)
        full[: len(take)] = cost
        if len(take) < len(K):
            raise _Budget
        return full

    cancelled = False
    try:
        differential_evolution(objective, list(zip(problem.space.lows, problem.space.highs,
                                                   strict=True)),
                               popsize=popsize, maxiter=max(1, budget // (popsize * s)) + 1,
                               tol=0, atol=0, polish=False, vectorized=True, updating="deferred",
                               rng=np.random.default_rng(seed), init="latinhypercube")
    except _Budget:
        pass
    except Cancelled:
        cancelled = True
    info = {"method": "de", "budget": budget, "popsize": popsize, "seed": seed}
    return _finish(problem, frames, constraints, info, t0, 0.0, ev, cancelled)


def adaptive_ga(problem: Problem, budget: int, *, seed: int = 0, population: int = 50,
                k1: float = 1.0, k2: float = 0.5, k3: float = 1.0, k4: float = 0.5,
                constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
                chunk: int = 256, on_progress: Callable | None = None,
                on_chunk: Callable | None = None,
                cancel: threading.Event | None = None) -> SearchResult:
    """The adaptive genetic algorithm of Srinivas and Patnaik (IEEE Trans. SMC 24(4), 1994).

    Real-coded over the ranges. Fitness ``f = 1 / (1 + J)`` of the cost ``J`` (0 for a
    diverged or constraint-breaking run). Each generation: roulette-wheel selection of
    parent pairs; crossover with probability ``p_c = k1 (f_max - f') / (f_max - f_avg)``
    if ``f' >= f_avg`` else ``k3`` (``f'``: the fitter parent), arithmetic blend with a
    uniform weight per gain; then each child gene is reset uniformly in its range with
    probability ``p_m = k2 (f_max - f) / (f_max - f_avg)`` if ``f >= f_avg`` else ``k4``.
    Where ``f_max = f_avg`` (no spread) the fittest get ``p = 0`` and the others ``k3`` or
    ``k4``. The paper's recommended ``k1 = k3 = 1.0``, ``k2 = k4 = 0.5``; with them the
    best individual has ``p_c = p_m = 0`` and survives unchanged (the paper's elitism).
    Population 50 (the article uses 30 to 100); generations until the budget is spent.
    """
    seed, constraints = _common(problem, seed, constraints)
    budget = check_int("budget", budget, minimum=2)
    population = check_int("population", population, minimum=2, maximum=budget)
    for name, v in (("k1", k1), ("k2", k2), ("k3", k3), ("k4", k4)):
        check_real(name, v)
        if not 0 <= v <= 1:
            raise ValueError(f"{name} must be in [0, 1], got {v}")
    rng = np.random.default_rng(seed)
    lows, highs = problem.space.lows, problem.space.highs
    s = problem.space.s
    ev = Evaluator(problem, budget, executor=executor, chunk=chunk, on_progress=on_progress,
                   on_chunk=on_chunk, cancel=cancel, constraints=constraints)
    frames: list[pd.DataFrame] = []
    t0 = time.perf_counter()

    def fitness(out: pd.DataFrame) -> np.ndarray:
        cost = out["cost"].to_numpy(dtype=float)
        ok = np.isfinite(cost)
        for c in constraints:
            ok &= c.holds(out)
        return np.where(ok, 1.0 / (1.0 + np.where(ok, cost, 0.0)), 0.0)

    def adaptive(f: np.ndarray, f_max: float, f_avg: float, ka: float, kb: float):
        spread = f_max - f_avg
        if spread <= 0:
            return np.where(f >= f_max, 0.0, kb)
        return np.where(f >= f_avg, ka * (f_max - f) / spread, kb)

    cancelled, used, gen = False, 0, 1
    try:
        P = lows + (highs - lows) * rng.random((population, s))
        out = ev(P)
        frames.append(_stage_frame(gen, P, problem.space.names, out, None))
        used = population
        F = fitness(out)
        while used < budget:
            gen += 1
            f_max, f_avg = float(F.max()), float(F.mean())
            prob = F / F.sum() if F.sum() > 0 else np.full(population, 1 / population)
            pairs = rng.choice(population, size=(population // 2 + 1, 2), p=prob)
            children, parents_f = [], []
            for a, b in pairs:
                fa, fb = F[a], F[b]
                pc = float(adaptive(np.array([max(fa, fb)]), f_max, f_avg, k1, k3)[0])
                if rng.random() < pc:
                    w = rng.random(s)
                    c1 = w * P[a] + (1 - w) * P[b]
                    c2 = (1 - w) * P[a] + w * P[b]
                else:
                    c1, c2 = P[a].copy(), P[b].copy()
                children += [c1, c2]
                parents_f += [fa, fb]
            C = np.array(children[:population])
            pf = np.array(parents_f[:population])
            pm = adaptive(pf, f_max, f_avg, k2, k4)
            mutate = rng.random((population, s)) < pm[:, None]
            C = np.where(mutate, lows + (highs - lows) * rng.random((population, s)), C)
            take = C[: budget - used]
            out = ev(take)
            frames.append(_stage_frame(gen, take, problem.space.names, out, None))
            used += len(take)
            Fc = fitness(out)
            if len(take) < population:
                break
            # Generational replacement; the best of the old population is kept if it beats
            # every child (it would have p_c = p_m = 0 with the recommended constants).
            best_old = int(np.argmax(F))
            if F[best_old] > Fc.max():
                worst = int(np.argmin(Fc))
                take[worst], Fc[worst] = P[best_old], F[best_old]
            P, F = take, Fc
    except Cancelled:
        cancelled = True
    info = {"method": "ga", "budget": budget, "population": population,
            "k": [k1, k2, k3, k4], "generations": gen, "seed": seed}
    return _finish(problem, frames, constraints, info, t0, 0.0, ev, cancelled)
