"""The tuning dashboard's state: form values, validation, and the search it runs.

Pure ``param``: no Panel import, so it is tested without a browser or a server. One
``TuneState`` per browser session.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import pandas as pd
import param

from udviz.design.tables import stored_sizes
from udviz.problems import INDICES, PROBLEMS, Problem, problem_names, problem_spec
from udviz.search import (
    METHODS,
    SearchResult,
    SearchRun,
    method_names,
    method_spec,
    parse_constraint,
    start,
)

if TYPE_CHECKING:
    from udviz.viz import Replay

__all__ = ["TuneState", "method_labels"]

#: Largest n for which the dashboard builds a design that is not stored.
MAX_DASHBOARD_RUNS = 1001


def method_labels() -> dict[str, str]:
    """Registered search methods, name -> label, in registration order."""
    return {m: METHODS[m].label for m in method_names()}


class TuneState(param.Parameterized):
    """Form values and the state of the search they start."""

    problem = param.Selector(default="helicopter", objects=list(PROBLEMS),
                             doc="a registered problem (udviz.problems.PROBLEMS)")
    method = param.Selector(default="sequd", objects=list(METHODS),
                            doc="a registered search method (udviz.search.METHODS); "
                                "default the recommended one, sequential UD")
    n = param.Integer(default=301, doc="runs of a UD search")
    budget = param.Integer(default=601, doc="runs of the other methods")
    n_per_stage = param.Integer(default=0, doc="runs per stage of sequential UD (0: default)")
    index = param.Selector(default="itae", objects=list(INDICES))
    horizon = param.Number(default=20.0)
    constraints = param.String(default="", doc="comma-separated, e.g. overshoot_pit<=5")
    ranges = param.Dict(default={}, doc="gain -> [low, high]")
    seed = param.Integer(default=0)

    status = param.String(default="ready", doc="ready, running, done, cancelled, failed")
    message = param.String(default="")
    errors = param.List(default=[], doc="form errors; non-empty means Run is refused")
    progress = param.Tuple(default=(0, 0, math.inf), length=3)
    elapsed = param.Number(default=0.0)
    runs = param.DataFrame(default=None, allow_None=True, doc="rows so far")
    result = param.ClassSelector(class_=SearchResult, default=None, allow_None=True)
    compare_methods = param.ListSelector(default=["sequd", "cmaes", "nelder-mead", "ud", "ga"],
                                         objects=list(METHODS))
    comparison = param.Dict(default={}, doc="method -> SearchResult, same budget")
    comparing = param.Boolean(default=False)

    def __init__(self, **params: Any) -> None:
        # What is registered now (a problem or method registered after import included).
        self.param.problem.objects = problem_names()
        self.param.method.objects = list(method_names())
        self.param.compare_methods.objects = list(method_names())
        super().__init__(**params)
        self._run: SearchRun | None = None
        self._compare_run: SearchRun | None = None
        self._compare_queue: list[str] = []
        self._seen_chunks = 0
        if not self.ranges:
            self._reset_ranges()
        self.validate()

    # ------------------------------------------------------------------ the form

    @param.depends("problem", watch=True)
    def _reset_ranges(self) -> None:
        # A new problem: the last search (and one still running) belongs to the old one.
        if self.running:
            self._run.cancel()
        if self._run is not None or self.runs is not None:
            self._run = None
            self.param.update(result=None, runs=None, status="ready",
                              progress=(0, 0, math.inf), message="")
        spec = problem_spec(self.problem)
        self.ranges = {f.name: [f.low, f.high] for f in spec.space.factors}
        self.horizon = spec.horizon
        if self.index not in spec.indices:
            self.index = "itae" if "itae" in spec.indices else spec.indices[0]

    def step_outputs(self) -> list[str]:
        """Outputs of the current problem that follow steps (they have an overshoot)."""
        return problem_spec(self.problem).default.step_outputs

    def units(self) -> dict[str, str]:
        """Units of the current problem's gains."""
        return {f.name: f.unit for f in problem_spec(self.problem).space.factors}

    def size(self) -> int:
        """The run count of the chosen method: ``n`` for the UD methods, else the budget."""
        return self.n if method_spec(self.method).size == "n" else self.budget

    @param.depends("problem", "method", "n", "budget", "n_per_stage", "index", "horizon",
                   "constraints", "ranges", watch=True)
    def validate(self) -> list[str]:
        """Check the form; the messages (empty when fine) are kept in :attr:`errors`."""
        errors = []
        problem = None
        try:
            problem = self.make_problem()
        except (ValueError, TypeError) as exc:
            errors.append(str(exc))
        s = len(self.ranges)
        spec = method_spec(self.method)
        size = self.size()
        options = self._method_options()
        if size is None:
            errors.append(f"{spec.size} must be given")
        elif problem is not None:
            try:
                spec.check(problem.space, size, **options)
            except ValueError as exc:
                errors.append(str(exc))
            else:
                if spec.size == "n" and size > MAX_DASHBOARD_RUNS and \
                        stored_sizes().get((size, s)) is None:
                    errors.append(f"{spec.size} = {size} has no stored design for {s} gains "
                                  "and building one takes minutes; use at most "
                                  f"{MAX_DASHBOARD_RUNS} here (or the library)")
        for text in self._constraint_texts():
            try:
                parse_constraint(text)
            except ValueError as exc:
                errors.append(str(exc))
        self.errors = errors
        return errors

    def _constraint_texts(self) -> list[str]:
        return [c.strip() for c in self.constraints.split(",") if c.strip()]

    def _method_options(self) -> dict[str, Any]:
        if self.n_per_stage and "n_per_stage" in method_spec(self.method).options:
            return {"n_per_stage": self.n_per_stage}
        return {}

    def make_problem(self) -> Problem:
        """The Problem the form describes (raises ValueError for bad values)."""
        for name, rng in self.ranges.items():
            low, high = rng
            if low is None or high is None or (isinstance(low, float) and math.isnan(low)) \
                    or (isinstance(high, float) and math.isnan(high)):
                raise ValueError(f"range of {name} is incomplete: give both min and max")
        return problem_spec(self.problem).make(
            ranges={k: tuple(v) for k, v in self.ranges.items()}, index=self.index,
            horizon=self.horizon)

    # ------------------------------------------------------------------ running

    @property
    def running(self) -> bool:
        """Whether a search is going on."""
        return self._run is not None and not self._run.done()

    def run(self) -> bool:
        """Start the search the form describes; False (with a message) if refused."""
        if self.running:
            self.message = "a search is already running: cancel it first"
            return False
        if self.validate():
            self.status = "ready"
            self.message = "fix the form first: " + "; ".join(self.errors)
            return False
        problem = self.make_problem()
        size = self.size()
        self.result = None
        self.runs = None
        self._seen_chunks = 0
        self.progress = (0, size, math.inf)
        self.status = "running"
        self.message = f"{method_spec(self.method).label} on the {self.problem}, {size} runs"
        self._started = time.monotonic()
        self._problem = problem
        self._run = start(problem, self.method, size, seed=self.seed,
                          constraints=self._constraint_texts() or None,
                          **self._method_options())
        return True

    def cancel(self) -> None:
        """Ask the running search, and a running comparison, to stop (runs done are kept)."""
        if self.running:
            self._run.cancel()
            self.message = "cancelling..."
        if self.comparing:
            self._compare_queue = []
            if self._compare_run is not None:
                self._compare_run.cancel()

    def poll(self) -> None:
        """Pull progress and new rows from the background run (call it periodically)."""
        run = self._run
        if run is None:
            return
        finished = run.done()  # read before the progress, so the progress is final
        update: dict[str, Any] = {"progress": run.progress, "elapsed": run.elapsed}
        chunks = run.chunks()
        if len(chunks) > self._seen_chunks:
            self._seen_chunks = len(chunks)
            update["runs"] = pd.concat(chunks, ignore_index=True)
        if finished and self.status == "running":
            if run.status == "failed":
                update["status"] = "failed"
                update["message"] = (f"the search failed: {type(run.error).__name__}: "
                                     f"{run.error}")
            else:
                result = run.result()
                best = result.best if len(result.runs) else None
                update.update(result=result, runs=result.runs, status=run.status,
                              message=f"{run.status}: {len(result.runs)} runs in "
                                      f"{result.timings['total']:.2f} s"
                                      + (f", best cost {best['cost']:.6g}" if best is not None
                                         else ""))
        self.param.update(**update)  # one batch: views see a consistent state

    def wait(self, timeout: float | None = None) -> None:
        """Block until the search ends, then :meth:`poll` (for tests and scripts)."""
        if self._run is not None:
            self._run.wait(timeout)
        self.poll()

    def compare(self) -> bool:
        """Run :attr:`compare_methods` one after another on the same budget, in the background.

        Each method runs through :func:`udviz.search.start` (the UD methods with
        ``n = budget``), at its default settings and :attr:`seed`. The results arrive in
        :attr:`comparison` as they finish (call :meth:`poll_comparison`).
        """
        if self.comparing or self.running:
            self.message = "wait for the running search or comparison to end"
            return False
        if self.validate():
            self.message = "fix the form first: " + "; ".join(self.errors)
            return False
        self._compare_problem, budget = self.make_problem(), self.budget
        methods = list(self.compare_methods)
        self._compare_budget = budget
        self._compare_queue = methods
        self._compare_error: str | None = None
        self.comparison = {}
        self.comparing = True
        self.message = f"comparing {', '.join(methods)} at a budget of {budget} runs"
        self._next_comparison()
        return True

    def _next_comparison(self) -> None:
        if not self._compare_queue:
            self._compare_run = None
            return
        m, self._compare_queue = self._compare_queue[0], self._compare_queue[1:]
        self._compare_method = m
        self._compare_run = start(self._compare_problem, m, self._compare_budget,
                                  seed=self.seed)

    def poll_comparison(self) -> None:
        """Pull finished comparison results and start the next method (call it periodically)."""
        if not self.comparing:
            return
        run = self._compare_run
        update: dict[str, Any] = {}
        if run is not None and run.done():
            if run.status == "failed":
                self._compare_error = f"{type(run.error).__name__}: {run.error}"
                self._compare_queue = []
            else:
                update["comparison"] = {**self.comparison,
                                        self._compare_method: run.result()}
            self._next_comparison()
        if self._compare_run is None:
            update["comparing"] = False
            update["message"] = (f"comparison failed: {self._compare_error}"
                                 if self._compare_error else "comparison done")
        if update:
            self.param.update(**update)

    def wait_comparison(self, timeout: float | None = None) -> bool:
        """Block until the comparison ends (for tests and scripts); False on timeout."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.comparing:
            run = self._compare_run
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return False
            if run is not None:
                run.wait(left)
            self.poll_comparison()
        return True

    def comparison_table(self) -> pd.DataFrame:
        """Best cost, runs and seconds of each compared method."""
        rows = [{"method": METHODS[m].label, "best cost": float(r.best["cost"]),
                 "runs": len(r.runs), "seconds": r.timings["total"]}
                for m, r in self.comparison.items() if len(r.runs)]
        return pd.DataFrame(rows, columns=["method", "best cost", "runs", "seconds"])

    def replay(self, rows: list[int]) -> Replay:
        """A 3D :class:`~udviz.viz.Replay` of the given 0-based rows of :attr:`runs`."""
        from udviz.viz import Replay

        if self.runs is None or not rows:
            raise ValueError("no runs to replay: run a search first")
        best = self.result.runs["rank"].idxmin() if self.result is not None else None
        labels = [f"run {int(self.runs.iloc[r]['run'])}" + (" (best)" if r == best else "")
                  for r in rows]
        return Replay.from_problem(self._problem, self._gains(rows), labels)

    def table_columns(self, runs: pd.DataFrame) -> list[str]:
        """The columns the run table shows: run, rank, cost, gains and the key metrics.

        Design levels and the other metrics are left to the CSV report (a table of 60-odd
        columns is slow to draw and hard to read).
        """
        gains = list(self.ranges)
        keep_prefix = (f"{self.index}_", "overshoot_", "max_error_")
        head = [c for c in ("stage", "run", "rank", "cost", "diverged", "feasible")
                if c in runs]
        metrics = [c for c in runs.columns if c.startswith(keep_prefix) and c not in head]
        return head + [g for g in gains if g in runs] + metrics

    def simulate_runs(self, rows: list[int]) -> Any:
        """Trajectories of the given 0-based rows of :attr:`runs` (for the response view)."""
        if self.runs is None or not rows:
            return None
        return self._problem.simulate(self._gains(rows))

    def _gains(self, rows: list[int]) -> Any:
        # The gains of the problem that made the runs (the form may have moved on).
        return self.runs.iloc[rows][list(self._problem.space.names)].to_numpy()
