"""The orchestrator: one loop that drives any :class:`SearchMethod` on a Problem."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from udviz._validation import check_int
from udviz.problems import Problem
from udviz.search.evaluation import Constraint, Evaluator, _rank, join_columns, parse_constraint
from udviz.search.protocol import MAX_BUDGET, Batch, History, SearchMethod
from udviz.search.registry import MethodSpec, method_spec
from udviz.search.result import SearchResult

__all__ = ["search"]


def search(problem: Problem, method: str | MethodSpec | SearchMethod, size: int, *,
           seed: int = 0, constraints: Sequence[str | Constraint] | None = None,
           executor: Any = None, chunk: int = 128, on_progress: Callable | None = None,
           on_chunk: Callable | None = None, cancel: threading.Event | None = None,
           **options: Any) -> SearchResult:
    """Run a search method on a problem: ask for batches, evaluate them, tell the results.

    The orchestrator owns what every method shares: it checks the problem, seed and
    constraints, never evaluates more than ``size`` runs (a batch that would overshoot is
    cut), evaluates in chunks (in this process or on ``executor``) with progress reports
    and cancellation between chunks, marks runs ``feasible`` (not diverged, every
    constraint kept), ranks them and builds the report.

    Parameters
    ----------
    problem : Problem
        What to evaluate.
    method : str, MethodSpec or SearchMethod
        A registered name (:func:`method_names`: ``"ud"``, ``"sequd"``, ``"ga"``,
        ``"random"``, ...), its spec, or a method instance (then ``options`` must be
        empty: the instance already has its options).
    size : int
        Runs in all: the UD's ``n`` or the budget, as the method's ``size`` says.
    seed : int
        Seed of the method's random choices.
    constraints : sequence of str or Constraint, optional
        Bounds such as ``"overshoot_pit<=5"``; a run breaking one ranks after every run
        that keeps all.
    executor, chunk, on_progress, on_chunk, cancel
        See :class:`Evaluator`. When ``cancel`` is set, the search stops after the chunk
        in flight and returns what it has, with ``info["cancelled"]`` True.
    **options
        The method's own options (e.g. ``n_per_stage=40`` for ``"sequd"``).

    Returns
    -------
    SearchResult
        Every run in evaluation order with ``feasible`` and ``rank``; ``info`` holds the
        problem, ``method``, ``n`` or ``budget``, the method's fields, ``seed``,
        constraints, version, ``cancelled``, ``runs`` and ``stopped`` (None when the
        budget was used or the search cancelled; else why and after how many runs the
        method stopped).

    Raises
    ------
    ValueError
        For a bad problem, seed, constraint, method name, option or size.
    """
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be a udviz Problem, got {type(problem).__name__}")
    seed = check_int("seed", seed, minimum=0, maximum=2**63 - 1)
    constraints = check_constraints(constraints)
    check_hooks(executor=executor, on_progress=on_progress, on_chunk=on_chunk, cancel=cancel)
    method = _resolve(method, options)
    try:
        size = check_int(method.size, size, minimum=1, maximum=MAX_BUDGET)
        method.start(problem.space, size, seed, constraints)
        t0 = time.perf_counter()
        ev = Evaluator(problem, size, executor=executor, chunk=chunk, on_progress=on_progress,
                       on_chunk=on_chunk, cancel=cancel, constraints=constraints)
        frames: list[dict[str, np.ndarray]] = []
        history = History(problem.space.s)
        cancelled = False
        while len(history) < size:
            batch = method.ask(history)
            if batch is None:
                break
            batch = _checked(batch, method, problem.space.s)
            if len(batch) > size - len(history):
                batch = batch.head(size - len(history))
            rows = ev.stage(frames, batch.stage, batch.K, batch.levels)
            if rows is None:
                cancelled = True
                break
            history.add(batch.K, rows["cost"], rows["feasible"],
                        batch.stage)
            method.tell(batch, rows)
        extra = method.info()
    finally:
        method.close()
    info = {"method": method.name, method.size: size, **extra}
    info.update({"method": method.name, method.size: size, "seed": seed})  # these win
    if "stages" in info:  # the stages evaluated (a cancelled search asked for one more)
        info["stages"] = max((int(f["stage"].max()) for f in frames if len(f["stage"])),
                             default=0)
    done = len(history)
    info["stopped"] = None if done >= size or cancelled else (
        f"{method.name} stopped after {done} of {size} runs: "
        + (extra.get("ended") or "it proposed no more runs"))
    return _finish(problem, frames, constraints, info, t0, method.design_seconds, ev,
                   cancelled)


def check_constraints(constraints: object) -> list[Constraint]:
    """``constraints`` as a list of :class:`Constraint`: None or a sequence of strings.

    A single string is refused (it would be read character by character): pass a list.
    """
    if constraints is None:
        return []
    if isinstance(constraints, str | Constraint):
        raise ValueError(f"constraints must be a list such as ['overshoot_pit<=5'], got "
                         f"the single {type(constraints).__name__} {str(constraints)!r}")
    try:
        items = list(constraints)
    except TypeError:
        raise ValueError(f"constraints must be a list of strings such as "
                         f"['overshoot_pit<=5'], got {constraints!r}") from None
    return [parse_constraint(c) for c in items]


def check_hooks(*, executor: Any = None, on_progress: Any = None, on_chunk: Any = None,
                cancel: Any = None) -> None:
    """Refuse a bad executor, callback or cancel event before a search starts.

    An executor needs ``submit()``, callbacks must be callable, and ``cancel`` needs
    ``is_set()`` (a threading.Event).
    """
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise ValueError(f"executor must be a concurrent.futures executor or a "
                         f"dask.distributed Client (something with submit()), got "
                         f"{executor!r}")
    for name, hook in (("on_progress", on_progress), ("on_chunk", on_chunk)):
        if hook is not None and not callable(hook):
            raise ValueError(f"{name} must be callable or None, got {hook!r}")
    if cancel is not None and not callable(getattr(cancel, "is_set", None)):
        raise ValueError(f"cancel must be a threading.Event (or None), got {cancel!r}")


def _resolve(method: str | MethodSpec | SearchMethod, options: dict[str, Any]) -> SearchMethod:
    if isinstance(method, SearchMethod):
        if options:
            raise ValueError(f"options {sorted(options)} are for a method given by name; "
                             f"pass them to the {type(method).__name__} constructor")
        return method
    if isinstance(method, str):
        method = method_spec(method)
    if not isinstance(method, MethodSpec):
        raise ValueError(f"method must be a registered name, a MethodSpec or a SearchMethod, "
                         f"got {type(method).__name__}")
    return method.create(**options)


def _checked(batch: Batch, method: SearchMethod, s: int) -> Batch:
    if not isinstance(batch, Batch):
        raise TypeError(f"{type(method).__name__}.ask() must return a Batch or None, got "
                        f"{type(batch).__name__}")
    if batch.K.shape[1] != s or len(batch) == 0:
        raise ValueError(f"{type(method).__name__}.ask() returned a batch of shape "
                         f"{batch.K.shape}; it must be (m, {s}) with m >= 1 (return None "
                         "to finish)")
    return batch


def _finish(problem: Problem, frames: list[dict[str, np.ndarray]],
            constraints: list[Constraint],
            info: dict, t_start: float, t_design: float, evaluator: Evaluator,
            cancelled: bool) -> SearchResult:
    from udviz import __version__

    runs = (pd.DataFrame(join_columns(frames)) if frames
            else pd.DataFrame(columns=["stage", "run", *problem.space.names, "cost",
                                       "diverged"]))
    runs["run"] = np.arange(1, len(runs) + 1)
    runs = _rank(runs) if len(runs) else runs.assign(feasible=[], rank=[])
    info = {"problem": problem.name, "problem_options": problem.options,
            "ranges": {f.name: [f.low, f.high] for f in problem.space.factors},
            **(problem.uncertainty.describe() if problem.uncertainty is not None else {}),
            **info, "constraints": [str(c) for c in constraints],
            "udviz_version": __version__, "cancelled": cancelled, "runs": len(runs)}
    total = time.perf_counter() - t_start
    timings = {"design": t_design, "evaluation": evaluator.seconds, "total": total}
    return SearchResult(runs, problem.space.names, timings, info)
