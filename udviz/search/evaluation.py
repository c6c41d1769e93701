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
from collections.abc import Callable, Mapping, Sequence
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

    def holds(self, frame: pd.DataFrame | Mapping[str, np.ndarray]) -> np.ndarray:
        """Boolean per row of a frame (or mapping of columns); NaN never holds."""
        if self.metric not in frame:
            raise ValueError(f"constraint metric {self.metric!r} is not a column of this "
                             f"problem's results; metrics are {list(frame)}")
        v = np.asarray(frame[self.metric], dtype=float)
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
    """Raised inside a search when its cancel event is set; carries the rows done.

    ``partial`` holds them as full rows, one numpy array per column (empty if none).
    """

    def __init__(self, partial: dict[str, np.ndarray] | None = None) -> None:
        super().__init__("cancelled")
        self.partial: dict[str, np.ndarray] = partial if partial is not None else {}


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
        """Evaluate ``K`` (runs, s): the problem's columns (``cost``, ``diverged``, metrics).

        Raises :class:`Cancelled` if cancelled meanwhile. ``on_chunk`` receives full rows
        (stage, run, levels, gains, metrics, feasible).
        """
        K = self.problem.check_gains(K)
        rows = join_columns(self._chunks(K, stage, levels))
        names = self.problem.space.names
        report = {"stage", "run", "feasible", *names, *(f"level_{n}" for n in names)}
        return pd.DataFrame({c: v for c, v in rows.items() if c not in report})

    def _chunks(self, K: np.ndarray, stage: int, levels: np.ndarray | None,
                ) -> list[dict[str, np.ndarray]]:
        """Full rows of ``K``, chunk by chunk; raises :class:`Cancelled` with those done."""
        edges = list(range(0, len(K), self.chunk))
        parts = [K[a:a + self.chunk] for a in edges]
        frames: list[dict[str, np.ndarray]] = []

        def got(k: int, out: dict[str, np.ndarray]) -> None:
            a = edges[k]
            lev = None if levels is None else levels[a:a + len(out["cost"])]
            frames.append(self._got(out, stage, parts[k], lev))

        try:
            if self.executor is None:
                for k, part in enumerate(parts):
                    self._check_cancel()
                    got(k, self._timed(self.problem.evaluate_columns, part))
            else:
                futures = [self.executor.submit(self.problem.evaluate_columns, part)
                           for part in parts]
                try:
                    for k, fut in enumerate(futures):
                        self._check_cancel()
                        got(k, self._timed(fut.result))
                finally:
                    for f in futures:
                        f.cancel()
        except Cancelled:
            raise Cancelled(join_columns(frames) if frames else None) from None
        return frames

    def _timed(self, fn: Callable, *args: Any) -> dict[str, np.ndarray]:
        """``fn(*args)``, its wall time added to :attr:`seconds` (the evaluation's time)."""
        t0 = time.perf_counter()
        try:
            return fn(*args)
        finally:
            self.seconds += time.perf_counter() - t0

    def _check_cancel(self) -> None:
        if self.cancel is not None and self.cancel.is_set():
            raise Cancelled

    def stage(self, frames: list[dict[str, np.ndarray]], stage: int, K: np.ndarray,
              levels: np.ndarray | None = None) -> dict[str, np.ndarray] | None:
        """Evaluate one stage and append its rows to ``frames``.

        Returns the stage's full rows (stage, run, levels, gains, cost, diverged, metrics,
        feasible: what is appended), one numpy array per column, or None if the search
        was cancelled (the rows done before the cancellation are appended all the same).
        Columns, not a DataFrame: a search of many small stages would spend as long
        building frames as simulating; the report is one DataFrame made at the end.
        """
        try:
            parts = self._chunks(self.problem.check_gains(K), stage, levels)
        except Cancelled as exc:
            if exc.partial:
                frames.append(exc.partial)
            return None
        frames.append(join_columns(parts))
        return frames[-1]

    def _got(self, out: dict[str, np.ndarray], stage: int, K: np.ndarray,
             levels: np.ndarray | None) -> dict[str, np.ndarray]:
        """The full rows of one evaluated chunk; progress and ``on_chunk`` told."""
        first = self.done + 1
        self.done += len(K)
        rows = _stage_columns(stage, first, K, self.problem.space.names, out, levels,
                              self.constraints)
        cost = out["cost"][rows["feasible"]]
        if cost.size:
            self.best = min(self.best, float(cost.min()))
        if self.on_chunk is not None:
            self.on_chunk(pd.DataFrame(rows))
        if self.on_progress is not None:
            self.on_progress(self.done, self.total, self.best)
        return rows


def join_columns(parts: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Rows given as column mappings, joined in order into one mapping.

    Columns are kept in the order they first appear; a part without one of them (the
    later stages have no ``level_`` columns) gets NaN there, as ``pandas.concat`` does.
    """
    if len(parts) == 1:
        return dict(parts[0])
    names = list(dict.fromkeys(c for p in parts for c in p))
    sizes = [len(next(iter(p.values()))) if p else 0 for p in parts]
    out = {}
    for c in names:
        pieces, gap = [], 0  # consecutive parts without the column: one NaN block
        for p, m in zip(parts, sizes, strict=True):
            v = p.get(c)
            if v is None:
                gap += m
                continue
            if gap:
                pieces.append(np.full(gap, np.nan))
                gap = 0
            pieces.append(v)
        if gap:
            pieces.append(np.full(gap, np.nan))
        out[c] = np.concatenate(pieces)
    return out


Columns = pd.DataFrame | Mapping[str, np.ndarray]


def _holds(frame: Columns, constraints: Sequence[Constraint]) -> np.ndarray:
    """Boolean per row: every constraint holds (NaN, a diverged run, never does)."""
    ok = np.ones(len(frame["cost"]), dtype=bool)
    for c in constraints:
        ok &= c.holds(frame)
    return ok


def _feasible(frame: Columns, constraints: Sequence[Constraint]) -> np.ndarray:
    """Boolean per row: not diverged, and every constraint holds."""
    ok = ~np.asarray(frame["diverged"], dtype=bool)
    return ok & _holds(frame, constraints) if constraints else ok


def _order(cost: np.ndarray, feasible: np.ndarray) -> np.ndarray:
    """Run positions best first: feasible runs first, then by cost, then in run order."""
    return np.lexsort((np.arange(len(cost)), cost, ~np.asarray(feasible, dtype=bool)))


def _rank(runs: pd.DataFrame) -> pd.DataFrame:
    """Add ``rank`` to full rows (feasible first, then cost, then run order)."""
    order = _order(runs["cost"].to_numpy(), runs["feasible"].to_numpy())
    rank = np.empty(len(runs), dtype=int)
    rank[order] = np.arange(1, len(runs) + 1)
    runs["rank"] = rank
    return runs


def _stage_columns(stage: int, first: int, K: np.ndarray, names: list[str],
                   out: dict[str, np.ndarray], levels: np.ndarray | None,
                   constraints: Sequence[Constraint]) -> dict[str, np.ndarray]:
    """Full rows: stage, run (from ``first``), levels, gains, the problem's columns, feasible.

    One numpy array per column, in the report's column order.
    """
    m = len(K)
    cols: dict[str, np.ndarray] = {"stage": np.full(m, stage),
                                   "run": np.arange(first, first + m)}
    if levels is not None:
        for i, n in enumerate(names):
            cols[f"level_{n}"] = levels[:, i]
    for i, n in enumerate(names):
        cols[n] = K[:, i]
    if cols.keys() & out.keys() or "feasible" in out:
        clash = sorted((set(cols) | {"feasible"}) & set(out))
        raise ValueError(f"the problem's result columns {clash} have the names of gains or "
                         "report columns (stage, run, level_<gain>, feasible); rename them")
    cols.update(out)
    cols["feasible"] = _feasible(out, constraints)
    return cols
