"""Evaluation shared by every search: constraints, the batch evaluator and the ranking.

Evaluation goes through one mechanism: batches of gain vectors, split into chunks,
evaluated in-process or on an executor, with a progress callback and cooperative
cancellation between chunks.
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

from udviz._validation import check_int
from udviz.problems import Problem

__all__ = ["Cancelled", "Constraint", "Evaluator", "parse_constraint"]

_CONSTRAINT = re.compile(r"[ \t]*([A-Za-z_][A-Za-z0-9_]*)[ \t]*(<=|>=|<|>)[ \t]*"
                         r"([-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)[ \t]*")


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
    if not isinstance(text, str):
        raise ValueError(f"a constraint must be a string such as 'overshoot_pit<=5' or a "
                         f"Constraint, got {text!r} ({type(text).__name__})")
    m = _CONSTRAINT.fullmatch(text)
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

        Returns the stage's full rows (stage, run, levels, gains, cost, metrics: what is
        appended), or None if the search was cancelled (the rows done before the
        cancellation are appended all the same).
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
        return frames[-1]

    def _got(self, frame: pd.DataFrame, stage: int, K: np.ndarray,
             levels: np.ndarray | None) -> pd.DataFrame:
        first = self.done + 1
        self.done += len(frame)
        cost = frame["cost"].to_numpy()[_holds(frame, self.constraints)]
        if cost.size:
            self.best = min(self.best, float(cost.min()))
        if self.on_chunk is not None:
            rows = _stage_frame(stage, K, self.problem.space.names, frame, levels)
            rows["run"] = np.arange(first, first + len(rows))
            self.on_chunk(rows)
        if self.on_progress is not None:
            self.on_progress(self.done, self.total, self.best)
        return frame


def _holds(frame: pd.DataFrame, constraints: Sequence[Constraint]) -> np.ndarray:
    """Boolean per row: every constraint holds (NaN, a diverged run, never does)."""
    ok = np.ones(len(frame), dtype=bool)
    for c in constraints:
        ok &= c.holds(frame)
    return ok


def _feasible(frame: pd.DataFrame, constraints: Sequence[Constraint]) -> np.ndarray:
    """Boolean per row: not diverged, and every constraint holds."""
    return ~frame["diverged"].to_numpy(dtype=bool) & _holds(frame, constraints)


def _order(cost: np.ndarray, feasible: np.ndarray) -> np.ndarray:
    """Run positions best first: feasible runs first, then by cost, then in run order."""
    return np.lexsort((np.arange(len(cost)), cost, ~np.asarray(feasible, dtype=bool)))


def _rank(runs: pd.DataFrame, constraints: Sequence[Constraint]) -> pd.DataFrame:
    """Add ``feasible`` and ``rank`` (feasible first, then cost, then run order)."""
    feasible = _feasible(runs, constraints)
    runs["feasible"] = feasible
    order = _order(runs["cost"].to_numpy(), feasible)
    rank = np.empty(len(runs), dtype=int)
    rank[order] = np.arange(1, len(runs) + 1)
    runs["rank"] = rank
    return runs


def _stage_frame(stage: int, K: np.ndarray, names: list[str], out: pd.DataFrame,
                 levels: np.ndarray | None) -> pd.DataFrame:
    cols: dict[str, Any] = {"stage": np.full(len(K), stage), "run": 0}
    if levels is not None:
        for i, n in enumerate(names):
            cols[f"level_{n}"] = levels[:, i]
    for i, n in enumerate(names):
        cols[n] = K[:, i]
    clash = sorted(set(cols) & set(out.columns))
    if clash:
        raise ValueError(f"the problem's result columns {clash} have the names of gains or "
                         "report columns (stage, run, level_<gain>); rename them")
    for c in out.columns:  # one frame built from columns: cheaper than a concat per stage
        cols[c] = out[c].to_numpy()
    return pd.DataFrame(cols)
