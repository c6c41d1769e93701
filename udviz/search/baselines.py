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
from udviz.search.core import Cancelled, Constraint, Evaluator, _common, _finish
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
    frames: list[pd.DataFrame] = []
    cancelled = ev.stage(frames, 1, K) is None
    info = {"method": kind, "budget": budget, "seed": seed}
    return _finish(problem, frames, constraints, info, t0, t_design, ev, cancelled)


def random_search(problem: Problem, budget: int, *, seed: int = 0,
                  constraints: Sequence[str | Constraint] | None = None,
                  executor: Any = None, chunk: int = 128, on_progress: Callable | None = None,
                  on_chunk: Callable | None = None,
                  cancel: threading.Event | None = None) -> SearchResult:
    """Uniform random gains over the ranges (``numpy.random.default_rng(seed)``)."""
    return _sampled("random", problem, budget, seed, constraints, executor, chunk,
                    on_progress, on_chunk, cancel)


def lhs_search(problem: Problem, budget: int, *, seed: int = 0,
               constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
               chunk: int = 128, on_progress: Callable | None = None,
               on_chunk: Callable | None = None,
               cancel: threading.Event | None = None) -> SearchResult:
    """A Latin hypercube sample (``scipy.stats.qmc.LatinHypercube``)."""
    return _sampled("lhs", problem, budget, seed, constraints, executor, chunk,
                    on_progress, on_chunk, cancel)


def sobol_search(problem: Problem, budget: int, *, seed: int = 0,
                 constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
                 chunk: int = 128, on_progress: Callable | None = None,
                 on_chunk: Callable | None = None,
                 cancel: threading.Event | None = None) -> SearchResult:
    """A scrambled Sobol sequence (``scipy.stats.qmc.Sobol``), first ``budget`` points."""
    return _sampled("sobol", problem, budget, seed, constraints, executor, chunk,
                    on_progress, on_chunk, cancel)


class _Budget(Exception):
    pass


def de_search(problem: Problem, budget: int, *, seed: int = 0, popsize: int = 15,
              constraints: Sequence[str | Constraint] | None = None, executor: Any = None,
              chunk: int = 128, on_progress: Callable | None = None,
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
        out = ev.stage(frames, state["gen"], take)
        if out is None:
            raise Cancelled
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
    seed, constraints = _common(problem, seed, constraints)
    budget = check_int("budget", budget, minimum=2)
    population = check_int("population", population, minimum=2, maximum=budget)
    bits = check_int("bits", bits, minimum=2, maximum=52)
    for name, v in (("k1", k1), ("k2", k2), ("k3", k3), ("k4", k4), ("floor", floor)):
        check_real(name, v)
        if not 0 <= v <= 1:
            raise ValueError(f"{name} must be in [0, 1], got {v}")
    rng = np.random.default_rng(seed)
    lows, highs = problem.space.lows, problem.space.highs
    s = problem.space.s
    weights = 2.0 ** np.arange(bits - 1, -1, -1)
    ev = Evaluator(problem, budget, executor=executor, chunk=chunk, on_progress=on_progress,
                   on_chunk=on_chunk, cancel=cancel, constraints=constraints)
    frames: list[pd.DataFrame] = []
    t0 = time.perf_counter()

    def decode(B: np.ndarray) -> np.ndarray:
        ints = B.reshape(len(B), s, bits) @ weights
        return lows + (highs - lows) * ints / (2.0**bits - 1)

    shift = [0.0]  # lowest cost seen, if negative: fitness needs J - shift >= 0

    def fitness(out: pd.DataFrame) -> np.ndarray:
        cost = out["cost"].to_numpy(dtype=float)
        ok = np.isfinite(cost)
        for c in constraints:
            ok &= c.holds(out)
        if ok.any():
            shift[0] = min(shift[0], float(cost[ok].min()))
        return np.where(ok, 1.0 / (1.0 + np.where(ok, cost - shift[0], 0.0)), 0.0)

    def adaptive(f: np.ndarray, f_max: float, f_avg: float, ka: float, kb: float):
        spread = f_max - f_avg
        if spread <= 0:
            return np.where(f >= f_max, 0.0, kb)
        return np.where(f >= f_avg, ka * (f_max - f) / spread, kb)

    cancelled, used, gen = False, 0, 1
    try:
        B = rng.random((population, s * bits)) < 0.5
        out = ev.stage(frames, gen, decode(B))
        if out is None:
            raise Cancelled
        used = population
        F = fitness(out)
        while used < budget:
            gen += 1
            f_max, f_avg = float(F.max()), float(F.mean())
            prob = F / F.sum() if F.sum() > 0 else np.full(population, 1 / population)
            pairs = rng.choice(population, size=(-(-population // 2), 2), p=prob)
            children, parent_f = [], []
            for a, b in pairs:
                pc = float(adaptive(np.array([max(F[a], F[b])]), f_max, f_avg, k1, k3)[0])
                c1, c2 = B[a].copy(), B[b].copy()
                if rng.random() < pc:
                    cut = int(rng.integers(1, s * bits))
                    c1[cut:], c2[cut:] = B[b, cut:], B[a, cut:]
                children += [c1, c2]
                parent_f += [F[a], F[b]]
            C = np.array(children[:population])
            pm = np.maximum(adaptive(np.array(parent_f[:population]), f_max, f_avg, k2, k4),
                            floor)
            C ^= rng.random(C.shape) < pm[:, None]
            C = C[: budget - used]
            out = ev.stage(frames, gen, decode(C))
            if out is None:
                raise Cancelled
            used += len(C)
            Fc = fitness(out)
            if len(C) < population:
                break
            best_old = int(np.argmax(F))
            if F[best_old] > Fc.max():  # keep the best individual
                worst = int(np.argmin(Fc))
                C[worst], Fc[worst] = B[best_old], F[best_old]
            B, F = C, Fc
    except Cancelled:
        cancelled = True
    info = {"method": "ga", "budget": budget, "population": population, "bits": bits,
            "k": [k1, k2, k3, k4], "floor": floor, "generations": gen, "seed": seed}
    return _finish(problem, frames, constraints, info, t0, 0.0, ev, cancelled)
