"""Search methods: UD search (the paper's steps 1-4), sequential UD and baselines.

Every method takes a :class:`~udviz.problems.Problem` and returns a
:class:`~udviz.search.SearchResult`. Evaluation goes through one mechanism: batches of gain
vectors, split into chunks, evaluated in-process or on an executor, with a progress
callback and cooperative cancellation between chunks.
"""

from __future__ import annotations

import math
import re
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from udviz._validation import check_int, check_real
from udviz.design import uniform_design
from udviz.problems import Problem
from udviz.search.result import SearchResult
from udviz.space import Factor, ParameterSpace

__all__ = ["Constraint", "Evaluator", "parse_constraint", "sequential_ud", "ud_search"]

_CONSTRAINT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|<|>)\s*([-+0-9.eE]+)\s*$")


@dataclass(frozen=True)
class Constraint:
    """A bound on one metric, e.g. ``overshoot_pit <= 5``."""

    metric: str
    op: str
    bound: float

    def holds(self, frame: pd.DataFrame) -> np.ndarray:
        """Boolean per row; NaN (a diverged run) never holds."""
        if self.metric not in frame:
            raise ValueError(f"constraint metric {self.metric!r} is not a column of this "
                             f"problem's results; metrics are {list(frame.columns)}")
        v = frame[self.metric].to_numpy(dtype=float)
        with np.errstate(invalid="ignore"):
            return {"<=": v <= self.bound, "<": v < self.bound, ">=": v >= self.bound,
                    ">": v > self.bound}[self.op]

    def __str__(self) -> str:
        return f"{self.metric}{self.op}{self.bound:g}"


def parse_constraint(text: str | Constraint) -> Constraint:
    """Parse ``"metric<=value"`` (also ``<``, ``>=``, ``>``)."""
    if isinstance(text, Constraint):
        return text
    m = _CONSTRAINT.match(str(text))
    if not m:
        raise ValueError(f"constraint must look like 'overshoot_pit<=5' (metric, one of "
                         f"<= < >= >, a number), got {text!r}")
    bound = float(m.group(3))
    if not math.isfinite(bound):
        raise ValueError(f"constraint bound must be finite, got {text!r}")
    return Constraint(m.group(1), m.group(2), bound)


class Cancelled(Exception):
    """Raised inside a search when its cancel event is set; carries the rows done."""

    def __init__(self, partial: pd.DataFrame | None = None) -> None:
        super().__init__("cancelled")
        self.partial = partial if partial is not None else pd.DataFrame()


class Evaluator:
    """Evaluates batches of gains for a search: chunks, executor, progress, cancellation.

    Parameters
    ----------
    problem : Problem
        What to evaluate.
    total : int
        Runs the search will evaluate in all (for progress).
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where chunks go; anything with ``submit(fn, *args) -> future`` works. Default: in
        this process, batched.
    chunk : int
        Runs per chunk.
    on_progress : callable, optional
        ``on_progress(done, total, best_cost)`` after each chunk.
    on_chunk : callable, optional
        ``on_chunk(frame)`` with the rows of each chunk as they come.
    cancel : threading.Event, optional
        Set it to stop after the chunk in flight.
    constraints : sequence of Constraint
        Used for "best so far" in progress reports.
    """

    def __init__(self, problem: Problem, total: int, *, executor: Any = None,
                 chunk: int = 128, on_progress: Callable | None = None,
                 on_chunk: Callable | None = None, cancel: threading.Event | None = None,
                 constraints: Sequence[Constraint] = ()) -> None:
        self.problem = problem
        self.total = total
        self.executor = executor
        self.chunk = check_int("chunk", chunk, minimum=1)
        self.on_progress = on_progress
        self.on_chunk = on_chunk
        self.cancel = cancel
        self.constraints = tuple(constraints)
        self.done = 0
        self.best = math.inf
        self.seconds = 0.0

    def __call__(self, K: np.ndarray, stage: int = 1,
                 levels: np.ndarray | None = None) -> pd.DataFrame:
        """Evaluate ``K`` (runs, s); raises :class:`Cancelled` if cancelled meanwhile.

        ``on_chunk`` receives full rows (stage, run, levels, gains, metrics).
        """
        t0 = time.perf_counter()
        K = self.problem.check_gains(K)
        edges = list(range(0, len(K), self.chunk))
        parts = [K[a:a + self.chunk] for a in edges]

        def got(k: int, frame: pd.DataFrame) -> pd.DataFrame:
            a = edges[k]
            lev = None if levels is None else levels[a:a + len(frame)]
            return self._got(frame, stage, parts[k], lev)

        frames = []
        try:
            if self.executor is None:
                for k, part in enumerate(parts):
                    self._check_cancel()
                    frames.append(got(k, self.problem.evaluate(part)))
            else:
                futures = [self.executor.submit(self.problem.evaluate, part) for part in parts]
                try:
                    for k, fut in enumerate(futures):
                        self._check_cancel()
                        frames.append(got(k, fut.result()))
                finally:
                    for f in futures:
                        f.cancel()
        except Cancelled:
            raise Cancelled(pd.concat(frames, ignore_index=True) if frames else None) from None
        finally:
            self.seconds += time.perf_counter() - t0
        return pd.concat(frames, ignore_index=True)

    def _check_cancel(self) -> None:
        if self.cancel is not None and self.cancel.is_set():
            raise Cancelled

    def stage(self, frames: list[pd.DataFrame], stage: int, K: np.ndarray,
              levels: np.ndarray | None = None) -> pd.DataFrame | None:
        """Evaluate one stage and append its rows to ``frames``.

        Returns the stage's rows, or None if the search was cancelled (the rows done
        before the cancellation are appended all the same).
        """
        names = self.problem.space.names
        try:
            out = self(K, stage, levels)
        except Cancelled as exc:
            m = len(exc.partial)
            if m:
                frames.append(_stage_frame(stage, K[:m], names, exc.partial,
                                           None if levels is None else levels[:m]))
            return None
        frames.append(_stage_frame(stage, K, names, out, levels))
        return out

    def _got(self, frame: pd.DataFrame, stage: int, K: np.ndarray,
             levels: np.ndarray | None) -> pd.DataFrame:
        first = self.done + 1
        self.done += len(frame)
        ok = np.ones(len(frame), dtype=bool)
        for c in self.constraints:
            ok &= c.holds(frame)
        cost = frame["cost"].to_numpy()[ok]
        if cost.size:
            self.best = min(self.best, float(cost.min()))
        if self.on_chunk is not None:
            rows = _stage_frame(stage, K, self.problem.space.names, frame, levels)
            rows["run"] = np.arange(first, first + len(rows))
            self.on_chunk(rows)
        if self.on_progress is not None:
            self.on_progress(self.done, self.total, self.best)
        return frame


def _rank(runs: pd.DataFrame, constraints: Sequence[Constraint]) -> pd.DataFrame:
    feasible = ~runs["diverged"].to_numpy(dtype=bool)
    for c in constraints:
        feasible &= c.holds(runs)
    runs["feasible"] = feasible
    order = np.lexsort((np.arange(len(runs)), runs["cost"].to_numpy(), ~feasible))
    rank = np.empty(len(runs), dtype=int)
    rank[order] = np.arange(1, len(runs) + 1)
    runs["rank"] = rank
    return runs


def _common(problem: Problem, seed: int, constraints) -> tuple[int, list[Constraint]]:
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be a udviz Problem, got {type(problem).__name__}")
    seed = check_int("seed", seed, minimum=0, maximum=2**63 - 1)
    return seed, [parse_constraint(c) for c in (constraints or [])]


def _finish(problem: Problem, frames: list[pd.DataFrame], constraints, info: dict,
            t_start: float, t_design: float, evaluator: Evaluator,
            cancelled: bool) -> SearchResult:
    from udviz import __version__

    runs = (pd.concat(frames, ignore_index=True) if frames
            else pd.DataFrame(columns=["stage", "run", *problem.space.names, "cost",
                                       "diverged"]))
    runs["run"] = np.arange(1, len(runs) + 1)
    runs = _rank(runs, constraints) if len(runs) else runs.assign(feasible=[], rank=[])
    info = {"problem": problem.name, "problem_options": problem.options,
            "ranges": {f.name: [f.low, f.high] for f in problem.space.factors},
            **info, "constraints": [str(c) for c in constraints],
            "udviz_version": __version__, "cancelled": cancelled, "runs": len(runs)}
    total = time.perf_counter() - t_start
    timings = {"design": t_design, "evaluation": evaluator.seconds, "total": total}
    return SearchResult(runs, problem.space.names, timings, info)


def _stage_frame(stage: int, K: np.ndarray, names: list[str], out: pd.DataFrame,
                 levels: np.ndarray | None) -> pd.DataFrame:
    cols: dict[str, Any] = {"stage": np.full(len(K), stage), "run": 0}
    if levels is not None:
        for i, n in enumerate(names):
            cols[f"level_{n}"] = levels[:, i]
    for i, n in enumerate(names):
        cols[n] = K[:, i]
    return pd.concat([pd.DataFrame(cols), out.reset_index(drop=True)], axis=1)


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
    seed, constraints = _common(problem, seed, constraints)
    n = check_int("n", n, minimum=2)
    if n < problem.space.s + 1:
        raise ValueError(f"n must be >= {problem.space.s + 1} (gains + 1) for "
                         f"{problem.space.s} gains, got {n}")
    t0 = time.perf_counter()
    d = uniform_design(n, problem.space.s, method=design, seed=seed)
    t_design = time.perf_counter() - t0
    K = problem.space.candidates(d).to_numpy()
    ev = Evaluator(problem, n, executor=executor, chunk=chunk, on_progress=on_progress,
                   on_chunk=on_chunk, cancel=cancel, constraints=constraints)
    frames: list[pd.DataFrame] = []
    cancelled = ev.stage(frames, 1, K, d.table) is None
    info = {"method": "ud", "n": n, "design": design, "design_method": d.method,
            "cd2_squared": d.cd2_squared, "seed": seed}
    return _finish(problem, frames, constraints, info, t0, t_design, ev, cancelled)


def sequential_ud(problem: Problem, budget: int, *, n_per_stage: int | None = None,
                  n_first: int | None = None, shrink: float = 0.6, design: str = "auto",
                  seed: int = 0,
                  constraints: Sequence[str | Constraint] | None = None,
                  executor: Any = None, chunk: int = 128, on_progress: Callable | None = None,
                  on_chunk: Callable | None = None,
                  cancel: threading.Event | None = None) -> SearchResult:
    """Sequential uniform design: after each UD, zoom in around the best run so far.

    Stage 1 is a UD of ``n_first`` runs over the full ranges. Each later stage lays a new
    UD of ``n_per_stage`` runs over a box centred on the best run so far (feasible runs
    first), each half-width ``shrink`` times the previous one, cut to the original ranges
    (so that a best run near a bound gets a box that crowds that bound, where PID optima
    often lie). Gain vectors already run are not run again. Stages continue until
    ``budget`` runs are spent; a remainder smaller than gains + 1 joins the last stage.

    Parameters
    ----------
    problem : Problem
        What to evaluate.
    budget : int
        Total runs.
    n_per_stage : int, optional
        Runs per stage; default a quarter of the budget, at most 100 (and at least the
        number of gains + 1).
    n_first : int, optional
        Runs of the first stage; default ``n_per_stage``.
    shrink : float
        Box half-width factor per stage, in (0, 1); default 0.6.
    design, seed, constraints, executor, chunk, on_progress, on_chunk, cancel
        As for :func:`ud_search`; stage ``k`` uses ``seed + k - 1`` (for sizes with no
        stored table, each stage then gets its own optimised table).

    Returns
    -------
    SearchResult
    """
    seed, constraints = _common(problem, seed, constraints)
    budget = check_int("budget", budget, minimum=problem.space.s + 1)
    if n_per_stage is None:
        n_per_stage = max(problem.space.s + 1, min(100, budget // 4))
    n_per_stage = check_int("n_per_stage", n_per_stage, minimum=problem.space.s + 1,
                            maximum=budget)
    n_first = n_per_stage if n_first is None else check_int("n_first", n_first, minimum=2,
                                                            maximum=budget)
    shrink = check_real("shrink", shrink, positive=True)
    if shrink >= 1:
        raise ValueError(f"shrink must be in (0, 1), got {shrink}")
    space = problem.space
    lows, highs = space.lows, space.highs
    center, half = (lows + highs) / 2, (highs - lows) / 2
    ev = Evaluator(problem, budget, executor=executor, chunk=chunk, on_progress=on_progress,
                   on_chunk=on_chunk, cancel=cancel, constraints=constraints)
    t0 = time.perf_counter()
    t_design, frames, seen, cancelled = 0.0, [], set(), False
    stage, used, cd2_first = 0, 0, None
    while used < budget and not cancelled:
        if np.all(half <= 1e-9 * (highs - lows)):
            break  # the box has shrunk to a point: nothing new can be run
        stage += 1
        n = min(n_first if stage == 1 else n_per_stage, budget - used)
        if budget - used - n < max(2, space.s + 1):
            n = budget - used  # a remainder too small for a stage of its own joins this one
        lo = np.maximum(lows, center - half)
        hi = np.minimum(highs, center + half)
        sub = ParameterSpace(Factor(f.name, a, b, f.unit)
                             for f, a, b in zip(space.factors, lo, hi, strict=True))
        td = time.perf_counter()
        d = uniform_design(n, space.s, method=design, seed=(seed + stage - 1) % 2**63)
        t_design += time.perf_counter() - td
        if cd2_first is None:
            cd2_first = d.cd2_squared
        K = np.clip(sub.candidates(d).to_numpy(), lows, highs)
        keys = [tuple(np.round(k, 12)) for k in K]
        fresh = np.array([k not in seen for k in keys])
        seen.update(keys)
        K, levels = K[fresh], d.table[fresh]
        if len(K) == 0:
            half = half * shrink
            continue
        if ev.stage(frames, stage, K, levels) is None:
            cancelled = True
            break
        used += len(K)
        ranked = _rank(pd.concat(frames, ignore_index=True), constraints)
        best_row = ranked.loc[ranked["rank"].idxmin()]
        center = best_row[space.names].to_numpy(dtype=float)
        half = half * shrink
    info = {"method": "sequd", "budget": budget, "n_per_stage": n_per_stage,
            "shrink": shrink, "stages": stage, "design": design, "cd2_squared": cd2_first,
            "seed": seed}
    return _finish(problem, frames, constraints, info, t0, t_design, ev, cancelled)
