"""The tuning dashboard's state: form values, validation, and the search it runs.

Pure ``param``: no Panel import, so it is tested without a browser or a server. One
``TuneState`` per browser session.
"""

from __future__ import annotations

import math
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import param

from udviz.design.tables import stored_sizes
from udviz.problems import INDICES, Problem, helicopter_pid, quadrotor_backstepping
from udviz.search import METHODS, SearchResult, SearchRun, parse_constraint, start

if TYPE_CHECKING:
    from udviz.viz import Replay

__all__ = ["PROBLEMS", "TuneState"]

PROBLEMS = {"helicopter": helicopter_pid, "quadrotor": quadrotor_backstepping}
#: Largest n for which the dashboard builds a design that is not stored.
MAX_DASHBOARD_RUNS = 1001
_STEP_OUTPUTS: dict[str, list[str]] = {}  # problem -> outputs with an overshoot (memo)
_DEFAULT_HORIZON = {"helicopter": 20.0, "quadrotor": 50.0}
METHOD_LABELS = {"ud": "UD (the paper)", "sequd": "Sequential UD", "ga": "Adaptive GA",
                 "de": "Differential evolution", "random": "Random", "lhs": "Latin hypercube",
                 "sobol": "Sobol"}


class TuneState(param.Parameterized):
    """Form values and the state of the search they start."""

    problem = param.Selector(default="helicopter", objects=list(PROBLEMS))
    method = param.Selector(default="ud", objects=list(METHOD_LABELS))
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
    compare_methods = param.ListSelector(default=["ud", "sequd", "ga"],
                                         objects=list(METHOD_LABELS))
    comparison = param.Dict(default={}, doc="method -> SearchResult, same budget")
    comparing = param.Boolean(default=False)

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self._run: SearchRun | None = None
        self._seen_chunks = 0
        self._lock = threading.Lock()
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
        space = PROBLEMS[self.problem]().space
        self.ranges = {f.name: [f.low, f.high] for f in space.factors}
        self.horizon = _DEFAULT_HORIZON[self.problem]
        if self.problem == "quadrotor" and self.index == "overshoot":
            self.index = "itae"

    def step_outputs(self) -> list[str]:
        """Outputs of the current problem that follow steps (they have an overshoot)."""
        if self.problem not in _STEP_OUTPUTS:
            problem = PROBLEMS[self.problem]()
            mid = np.array([[(f.low + f.high) / 2 for f in problem.space.factors]])
            _STEP_OUTPUTS[self.problem] = [c[10:] for c in problem.evaluate(mid).columns
                                           if c.startswith("overshoot_")]
        return list(_STEP_OUTPUTS[self.problem])

    def units(self) -> dict[str, str]:
        """Units of the current problem's gains."""
        return {f.name: f.unit for f in PROBLEMS[self.problem]().space.factors}

    @param.depends("problem", "method", "n", "budget", "n_per_stage", "index", "horizon",
                   "constraints", "ranges", watch=True)
    def validate(self) -> list[str]:
        """Check the form; the messages (empty when fine) are kept in :attr:`errors`."""
        errors = []
        try:
            self.make_problem()
        except (ValueError, TypeError) as exc:
            errors.append(str(exc))
        s = len(self.ranges)
        size = self.n if self.method == "ud" else self.budget
        label = "n" if self.method == "ud" else "budget"
        if size is None or size < s + 1:
            errors.append(f"{label} must be at least {s + 1} for {s} gains, got {size}")
        elif self.method == "ud" and size > MAX_DASHBOARD_RUNS and \
                stored_sizes().get((size, s)) is None:
            errors.append(f"{label} = {size} has no stored design for {s} gains and building "
                          f"one takes minutes; use at most {MAX_DASHBOARD_RUNS} here (or the "
                          "library)")
        if self.method == "sequd" and self.n_per_stage and not (
                s + 1 <= self.n_per_stage <= (self.budget or 0)):
            errors.append(f"runs per stage must be between {s + 1} and the budget, "
                          f"got {self.n_per_stage}")
        for text in self._constraint_texts():
            try:
                parse_constraint(text)
            except ValueError as exc:
                errors.append(str(exc))
        self.errors = errors
        return errors

    def _constraint_texts(self) -> list[str]:
        return [c.strip() for c in self.constraints.split(",") if c.strip()]

    def make_problem(self) -> Problem:
        """The Problem the form describes (raises ValueError for bad values)."""
        for name, rng in self.ranges.items():
            low, high = rng
            if low is None or high is None or (isinstance(low, float) and math.isnan(low)) \
                    or (isinstance(high, float) and math.isnan(high)):
                raise ValueError(f"range of {name} is incomplete: give both min and max")
            if not low < high:
                raise ValueError(f"range of {name}: min ({low:g}) must be below max ({high:g})")
        return PROBLEMS[self.problem](ranges={k: tuple(v) for k, v in self.ranges.items()},
                                      index=self.index, horizon=self.horizon)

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
        kwargs: dict[str, Any] = {"seed": self.seed,
                                  "constraints": self._constraint_texts() or None}
        if self.method == "ud":
            args: tuple = (self.n,)
        else:
            args = (self.budget,)
            if self.method == "sequd" and self.n_per_stage:
                kwargs["n_per_stage"] = self.n_per_stage
        self.result = None
        self.runs = None
        self._seen_chunks = 0
        self.progress = (0, args[0], math.inf)
        self.status = "running"
        self.message = f"{METHOD_LABELS[self.method]} on the {self.problem}, {args[0]} runs"
        self._started = time.monotonic()
        self._problem = problem
        self._run = start(METHODS[self.method], problem, *args, **kwargs)
        return True

    def cancel(self) -> None:
        """Ask the running search, and a running comparison, to stop (runs done are kept)."""
        if self.running:
            self._run.cancel()
            self.message = "cancelling..."
        if self.comparing:
            self._compare_cancel.set()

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

        UD uses ``n = budget``; the others their default settings and :attr:`seed`. The
        results arrive in :attr:`comparison` as they finish (call :meth:`poll`).
        """
        if self.comparing or self.running:
            self.message = "wait for the running search or comparison to end"
            return False
        if self.validate():
            self.message = "fix the form first: " + "; ".join(self.errors)
            return False
        problem, budget = self.make_problem(), self.budget
        methods = list(self.compare_methods)
        self._compare_cancel = threading.Event()
        self._compare_results: dict[str, SearchResult] = {}
        self.comparison = {}
        self._compare_done = False
        self._compare_error: BaseException | None = None

        def work() -> None:
            try:
                for m in methods:
                    if self._compare_cancel.is_set():
                        break
                    r = METHODS[m](problem, budget, seed=self.seed,
                                   cancel=self._compare_cancel)
                    with self._lock:
                        self._compare_results[m] = r
            except Exception as exc:  # shown as a message by poll()
                self._compare_error = exc
            finally:
                self._compare_done = True

        self._compare_thread = threading.Thread(target=work, daemon=True)
        self._compare_thread.start()
        self.comparing = True
        self.message = f"comparing {', '.join(methods)} at a budget of {budget} runs"
        return True

    def poll_comparison(self) -> None:
        """Pull finished comparison results (call it periodically)."""
        if not self.comparing:
            return
        with self._lock:
            results = dict(self._compare_results)
        update: dict[str, Any] = {}
        if len(results) != len(self.comparison):
            update["comparison"] = results
        if self._compare_done:
            update["comparing"] = False
            update["message"] = (f"comparison failed: {self._compare_error}"
                                 if self._compare_error else "comparison done")
        if update:
            self.param.update(**update)

    def comparison_table(self) -> pd.DataFrame:
        """Best cost, runs and seconds of each compared method."""
        rows = [{"method": METHOD_LABELS[m], "best cost": float(r.best["cost"]),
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
