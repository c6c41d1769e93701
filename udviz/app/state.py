"""The tuning dashboard's state: form values, validation, and the search it runs.

Pure ``param``: no Panel import, so it is tested without a browser or a server. One
``TuneState`` per browser session.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import param

from udviz.design.tables import stored_sizes
from udviz.problems import (
    INDICES,
    PROBLEMS,
    ROBUST_COLUMNS,
    Problem,
    problem_names,
    problem_spec,
)
from udviz.problems.robust import parse_aggregate
from udviz.search import (
    INFLUENCE_METHODS,
    METHODS,
    SearchResult,
    SearchRun,
    influence,
    main_effects,
    method_names,
    method_spec,
    parse_constraint,
    start,
)
from udviz.sim import Trajectories

if TYPE_CHECKING:
    from udviz.viz import Replay

__all__ = ["Envelope", "TuneState", "envelope", "method_labels", "plant_parameters"]

#: Largest n for which the dashboard builds a design that is not stored.
MAX_DASHBOARD_RUNS = 1001
#: Most plant variants of a robust search in the dashboard (the designs up to this are
#: stored; more take seconds to build at every change of the form, and multiply each
#: run's cost).
MAX_DASHBOARD_SAMPLES = 100
#: Most columns of the run table (it then fits the page at 1280 px).
MAX_TABLE_COLUMNS = 16
#: The run table's columns of whole numbers (the rank is empty while the search runs).
WHOLE_COLUMNS = ("stage", "run", "rank", "worst_variant", "diverged_variants")
#: Default range of an uncertain plant parameter, factors of its nominal value.
DEFAULT_FACTORS = (0.8, 1.2)
#: Niceness of the searches the dashboard starts (``udviz.search.run.start``'s ``nice``):
#: the server's event loop, which answers every session's page, takes the CPU first.
SEARCH_NICE = 10


def method_labels() -> dict[str, str]:
    """Registered search methods, name -> label, in registration order."""
    return {m: METHODS[m].label for m in method_names()}


def plant_parameters(problem: str) -> list[str]:
    """Names of a registered problem's plant parameters (empty when it has none).

    The parameters of ``problem.params`` (a dataclass), in order: those a robust search
    can vary.
    """
    params = problem_spec(problem).default.params
    return [f.name for f in fields(params)] if params is not None else []


@dataclass(frozen=True)
class Envelope:
    """Lowest and highest value, sample by sample, of a few runs over every plant.

    For each gain vector, the minimum and maximum over the plant variants of a robust
    problem and the nominal plant (the nominal plant is no variant, so its response can
    leave the variants' band; the envelope includes it). A variant that diverged counts
    up to the sample where it diverged (its values are NaN after).

    Attributes
    ----------
    t : numpy.ndarray, shape (m,)
        Sample times, s.
    outputs_low, outputs_high : numpy.ndarray, shape (runs, m, outputs)
    inputs_low, inputs_high : numpy.ndarray, shape (runs, m, inputs)
    diverged_variants : numpy.ndarray of int, shape (runs,)
        How many variants of each run diverged.
    samples : int
        Variants per run.
    """

    t: np.ndarray
    outputs_low: np.ndarray
    outputs_high: np.ndarray
    inputs_low: np.ndarray
    inputs_high: np.ndarray
    diverged_variants: np.ndarray
    samples: int


def envelope(nominal: Trajectories, variants: Trajectories) -> Envelope:
    """The :class:`Envelope` of runs on the nominal plant and on every variant.

    Parameters
    ----------
    nominal : Trajectories
        ``problem.simulate(K)``: one run per gain vector.
    variants : Trajectories
        ``problem.simulate_variants(K)``: run ``i * samples + j`` is gain vector ``i`` on
        variant ``j``.

    Returns
    -------
    Envelope
    """
    runs = nominal.runs
    if runs == 0 or variants.runs % runs:
        raise ValueError(f"variants must hold a whole number of runs per gain vector "
                         f"({runs}), got {variants.runs}")
    samples = variants.runs // runs

    def bounds(nom: np.ndarray, var: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        var = var.reshape(runs, samples, *var.shape[1:])
        # fmin / fmax skip NaN (a diverged run's samples) unless every value is NaN
        low = np.fmin(np.fmin.reduce(var, axis=1), nom)
        high = np.fmax(np.fmax.reduce(var, axis=1), nom)
        return low, high

    out_lo, out_hi = bounds(nominal.outputs, variants.outputs)
    in_lo, in_hi = bounds(nominal.inputs, variants.inputs)
    div = np.asarray(variants.diverged, dtype=bool).reshape(runs, samples).sum(axis=1)
    return Envelope(nominal.t, out_lo, out_hi, in_lo, in_hi, div, samples)


def _take(traj: Trajectories, runs: list[int]) -> Trajectories:
    """Some runs of a :class:`Trajectories`, in the order given."""
    return Trajectories(traj.t, traj.outputs[runs], traj.references[runs], traj.inputs[runs],
                        traj.output_names, traj.input_names,
                        np.asarray(traj.diverged)[runs], traj.output_units, traj.input_units)


def _stack(a: Trajectories, b: Trajectories) -> Trajectories:
    """The runs of ``a``, then those of ``b`` (same times, names and units)."""
    return Trajectories(a.t, np.concatenate([a.outputs, b.outputs]),
                        np.concatenate([a.references, b.references]),
                        np.concatenate([a.inputs, b.inputs]), a.output_names, a.input_names,
                        np.concatenate([a.diverged, b.diverged]), a.output_units,
                        a.input_units)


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
    uncertain = param.ListSelector(default=[], objects=[],
                                   doc="uncertain plant parameters; any: a robust search")
    uncertain_ranges = param.Dict(default={}, doc="plant parameter -> [low, high], factors "
                                                  "of its nominal value")
    samples = param.Integer(default=16, doc="plant variants of a robust search")
    aggregate = param.String(default="worst", doc="mean, worst or a quantile like 0.9")
    ghost_worst = param.Boolean(default=False, doc="the 3D replay ghosts each run's worst "
                                                   "plant variant")

    # What the views show (no widgets here: the dashboard makes them from these)
    colour_by = param.Selector(default="cost", objects=["cost", "stage"],
                               doc="the design's points coloured by cost (log scale) or by "
                                   "the stage of a sequential search")
    order_by = param.Selector(default="value", objects=["value", "run"],
                              doc="the bars of each metric sorted by value, or in run order")
    influence_method = param.Selector(default="main_effect", objects=list(INFLUENCE_METHODS),
                                      doc="how the gains are ranked (udviz.search.influence)")
    pareto_x = param.Selector(default=None, objects=[], allow_None=True,
                              doc="the trade-off view's x metric (default the first "
                                  "output's index)")
    pareto_y = param.Selector(default=None, objects=[], allow_None=True,
                              doc="its y metric (default that output's overshoot, else its "
                                  "largest error)")
    picked = param.List(default=[], item_type=int,
                        doc="run numbers ticked in any view (the table included)")

    status = param.String(default="ready", doc="ready, running, done, cancelled, failed")
    message = param.String(default="")
    errors = param.List(default=[], doc="form errors; non-empty means Run is refused")
    progress = param.Tuple(default=(0, 0, math.inf), length=3)
    elapsed = param.Number(default=0.0)
    runs = param.DataFrame(default=None, allow_None=True, doc="rows so far")
    result = param.ClassSelector(class_=SearchResult, default=None, allow_None=True)
    compare_methods = param.ListSelector(
        default=["sequd", "cmaes", "nelder-mead", "cobyqa", "ud", "ga"], objects=list(METHODS))
    comparison = param.Dict(default={}, doc="method -> SearchResult, same budget")
    comparing = param.Boolean(default=False)

    def __init__(self, **params: Any) -> None:
        # What is registered now (a problem or method registered after import included).
        self.param.problem.objects = problem_names()
        self.param.method.objects = list(method_names())
        self.param.compare_methods.objects = list(method_names())
        uncertain = params.pop("uncertain", None)
        super().__init__(**params)
        # per session (set on the instance: the class's list is shared by every session)
        self.param.uncertain.objects = plant_parameters(self.problem)
        if uncertain is not None:
            self.uncertain = uncertain
        self._run: SearchRun | None = None
        self._compare_run: SearchRun | None = None
        self._compare_queue: list[str] = []
        self._seen_chunks = 0
        self._robust_note = ""  # what the status says of a robust search's variants
        self._cache: dict[str, tuple] = {}  # name -> (runs, key, value), see _of_runs
        if not self.ranges:
            self._reset_ranges()
        if not self.uncertain_ranges:
            self.uncertain_ranges = {n: list(DEFAULT_FACTORS) for n in self.plant_parameters()}
        self._reset_pareto()
        self.validate()

    # ------------------------------------------------------------------ the form

    @param.depends("problem", watch=True)
    def _reset_ranges(self) -> None:
        # A new problem: the last search (and one still running) belongs to the old one.
        if self.running:
            self._run.cancel()
        if self._run is not None or self.runs is not None:
            self._run = None
            self.param.update(result=None, runs=None, status="ready", picked=[],
                              progress=(0, 0, math.inf), message="")
        spec = problem_spec(self.problem)
        self.ranges = {f.name: [f.low, f.high] for f in spec.space.factors}
        self.horizon = spec.horizon
        if self.index not in spec.indices:
            self.index = "itae" if "itae" in spec.indices else spec.indices[0]
        self._reset_pareto()

    @param.depends("index", "uncertain", watch=True)
    def _reset_pareto(self) -> None:
        # The trade-off's metrics: those of the current problem, default index / overshoot.
        names = self.metric_names()
        x, y = self.default_pareto()
        self.param.pareto_x.objects = names
        self.param.pareto_y.objects = names
        self.param.update(pareto_x=x, pareto_y=y)

    @param.depends("problem", watch=True)
    def _reset_uncertainty(self) -> None:
        # The plant parameters of the current problem, none ticked, each at +-20 %.
        names = plant_parameters(self.problem)
        self.param.uncertain.objects = names
        self.param.update(uncertain=[],
                          uncertain_ranges={n: list(DEFAULT_FACTORS) for n in names})

    def plant_parameters(self) -> list[str]:
        """The current problem's plant parameters (those that can be uncertain)."""
        return list(self.param.uncertain.objects)

    @property
    def robust(self) -> bool:
        """Whether the form describes a robust search (some plant parameter is ticked)."""
        return bool(self.uncertain)

    def output_names(self) -> list[str]:
        """Outputs of the current problem, in order."""
        return [o.name for o in problem_spec(self.problem).default.outputs]

    def metric_names(self) -> list[str]:
        """The metrics of a run of the form's search.

        The cost (with a robust search's nominal and worst cost), then every index and
        step metric of each output.
        """
        metrics = [m for m in problem_spec(self.problem).default.metrics or ()]
        robust = ["cost_nominal", "cost_worst"] if self.robust else []
        return ["cost", *robust, *metrics]

    def default_pareto(self) -> tuple[str, str]:
        """The trade-off view's default metrics.

        The first output's index, against its overshoot where it follows a step, else its
        largest error.
        """
        names = self.metric_names()
        outputs = self.output_names()
        if not outputs:
            return names[0], names[0]
        first = outputs[0]
        x = f"{self.index}_{first}"
        y = f"overshoot_{first}" if first in self.step_outputs() else f"max_error_{first}"
        return (x if x in names else names[0]), (y if y in names else names[0])

    def metric_views(self) -> list[tuple[str, str, bool]]:
        """The bar views of the Results tab: ``(column, title, log scale)``.

        The cost, then the chosen index of each output, then the overshoot of each output
        that follows a step.
        """
        views = [("cost", "cost", True)]
        views += [(f"{self.index}_{o}", f"{self.index.upper()} of {o}", True)
                  for o in self.output_names()]
        views += [(f"overshoot_{o}", f"overshoot of {o} (%)", False)
                  for o in self.step_outputs()]
        return views

    def _of_runs(self, name: str, compute: Callable[[], Any], *key: Any) -> Any:
        """``compute()`` once per rows table (and ``key``): the views ask more than once."""
        cached = self._cache.get(name)
        if cached is not None and cached[0] is self.runs and cached[1] == key:
            return cached[2]
        value = compute()
        self._cache[name] = (self.runs, key, value)
        return value

    def influence_table(self) -> pd.DataFrame | None:
        """The gains ranked by :attr:`influence_method` over the runs so far.

        None while there are too few runs with a finite cost.
        """
        runs = self.runs
        if runs is None or runs.empty:
            return None

        def compute() -> pd.DataFrame | None:
            try:
                return influence(runs, list(self._problem.space.names),
                                 method=self.influence_method)
            except ValueError:  # too few usable runs yet
                return None

        return self._of_runs("influence", compute, self.influence_method)

    def trends(self) -> dict[str, pd.DataFrame]:
        """The main-effect trend of log cost for each gain, over the runs so far."""
        runs = self.runs
        if runs is None or runs.empty:
            return {}
        return self._of_runs("trends", lambda: main_effects(
            runs, list(self._problem.space.names)))

    def picked_rows(self) -> list[int]:
        """0-based rows of :attr:`runs` of the :attr:`picked` run numbers, in table order."""
        if self.runs is None or not self.picked:
            return []
        return np.flatnonzero(self.runs["run"].isin(self.picked).to_numpy()).tolist()

    def best_row(self) -> int | None:
        """0-based row of :attr:`runs` of the best run (None before the first result)."""
        if self.result is None or not len(self.result.runs):
            return None
        best = self.result.runs["rank"].idxmin()
        return int(np.flatnonzero(self.result.runs.index == best)[0])

    def constraint_objects(self) -> list:
        """The form's constraints, parsed (those that do not parse are left out)."""
        out = []
        for text in self._constraint_texts():
            with contextlib.suppress(ValueError):  # the form's errors say why
                out.append(parse_constraint(text))
        return out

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
                   "constraints", "ranges", "uncertain", "uncertain_ranges", "samples",
                   "aggregate", watch=True)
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
        problem = problem_spec(self.problem).make(
            ranges={k: tuple(v) for k, v in self.ranges.items()}, index=self.index,
            horizon=self.horizon)
        if not self.uncertain:
            return problem
        return problem.robust(self.uncertainty_ranges(), samples=self._checked_samples(),
                              aggregate=parse_aggregate(self.aggregate.strip()))

    def uncertainty_ranges(self) -> dict[str, tuple[float, float]]:
        """The ticked plant parameters' ranges, factors of their nominal values.

        Raises
        ------
        ValueError
            For a range left incomplete (the library checks the rest: 0 < low < high).
        """
        out = {}
        for name in self.uncertain:
            low, high = self.uncertain_ranges.get(name, [None, None])
            if any(v is None or (isinstance(v, float) and math.isnan(v)) for v in (low, high)):
                raise ValueError(f"uncertainty range of {name} is incomplete: give both "
                                 "low and high factors")
            out[name] = (low, high)
        return out

    def _checked_samples(self) -> int:
        if self.samples is not None and self.samples > MAX_DASHBOARD_SAMPLES:
            raise ValueError(f"samples = {self.samples} plant variants is more than the "
                             f"dashboard builds ({MAX_DASHBOARD_SAMPLES}); use the library "
                             "for more")
        return self.samples

    # ------------------------------------------------------------------ running

    @property
    def running(self) -> bool:
        """Whether a search is going on."""
        return self._run is not None and not self._run.done()

    def run(self, *, on_done: Callable[[SearchRun], None] | None = None) -> bool:
        """Start the search the form describes; False (with a message) if refused.

        ``on_done(run)`` is called in the search's thread when it ends (the dashboard
        uses it to show the result at once instead of at its next poll).
        """
        if self.running:
            self.message = "a search is already running: cancel it first"
            return False
        if self.validate():
            self.status = "ready"
            self.message = "fix the form first: " + "; ".join(self.errors)
            return False
        problem = self.make_problem()
        size = self.size()
        u = problem.uncertainty
        self._robust_note = "" if u is None else (
            f", each on {u.samples} plant variants ({', '.join(u.ranges)} uncertain, cost: "
            f"{u.aggregate})")
        # The search starts first: the views clear the last one's runs while it runs (its
        # first rows wait for the next poll, on this same thread, so none is lost).
        run = start(problem, self.method, size, seed=self.seed,
                    constraints=self._constraint_texts() or None,
                    on_done=on_done, nice=SEARCH_NICE, **self._method_options())
        self._run, self._seen_chunks, self._problem = run, 0, problem
        self.param.update(result=None, runs=None, picked=[], progress=(0, size, math.inf),
                          status="running",
                          message=f"{method_spec(self.method).label} on the {self.problem}, "
                                  f"{size} runs" + self._robust_note)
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
        done, total, best = run.progress
        if total == 0:  # the search has not reported yet: keep the size it was started with
            total = self.progress[1]
        update: dict[str, Any] = {"progress": (done, total, best), "elapsed": run.elapsed}
        chunks = run.chunks()
        if len(chunks) > self._seen_chunks:
            # only the new chunks are joined to the rows so far (not every chunk each poll)
            new = chunks[self._seen_chunks:]
            self._seen_chunks = len(chunks)
            head = [] if self.runs is None else [self.runs]
            update["runs"] = pd.concat([*head, *new], ignore_index=True)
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
                                         else "") + self._robust_note
                                      + (f" ({result.info['stopped']})"
                                         if result.info.get("stopped") else "")
                                      + (f"; {result.bounds_note()}"
                                         if len(result.runs) and result.bounds_note()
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
                                  seed=self.seed, nice=SEARCH_NICE)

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
        """A 3D :class:`~udviz.viz.Replay` of the given 0-based rows of :attr:`runs`.

        With :attr:`ghost_worst` and a robust search, each row's run on its worst plant
        variant (highest cost) follows its nominal runs, and the first row's is ghosted.
        """
        from udviz.viz import Replay, machine_for_problem

        if self.runs is None or not rows:
            raise ValueError("no runs to replay: run a search first")
        best = self.result.runs["rank"].idxmin() if self.result is not None else None
        labels = [f"run {int(self.runs.iloc[r]['run'])}" + (" (best)" if r == best else "")
                  for r in rows]
        if not (self.ghost_worst and self._problem.uncertainty is not None):
            return Replay.from_problem(self._problem, self._gains(rows), labels)
        traj, worst = self.worst_variants(rows)
        u = self._problem.uncertainty
        frame = u.variants_frame()
        labels += [f"run {int(self.runs.iloc[r]['run'])}, worst plant (variant {j}: "
                   + ", ".join(f"{n} = {frame.loc[j, n]:.4g}" for n in u.ranges) + ")"
                   for r, j in zip(rows, worst, strict=True)]
        # the first row's worst variant is the ghost (the viewer's panel picks others)
        return Replay(traj, labels, machine=machine_for_problem(self._problem),
                      ghost=len(rows))

    def worst_variants(self, rows: list[int]) -> tuple[Trajectories, list[int]]:
        """Nominal runs of the given rows, then their runs on their worst plant variant.

        Parameters
        ----------
        rows : list of int
            0-based rows of :attr:`runs`, of a robust search.

        Returns
        -------
        traj : Trajectories
            ``2 len(rows)`` runs: the rows on the nominal plant, then each on its worst
            variant.
        worst : list of int
            Each row's worst variant (a row of ``uncertainty.variants``).
        """
        problem = self._problem
        if problem.uncertainty is None:
            raise ValueError("the search was not robust: it has no plant variants")
        K = self._gains(rows)
        worst = [int(self.runs["worst_variant"].iloc[r]) for r in rows]
        v = problem.uncertainty.samples
        picked = _take(problem.simulate_variants(K), [i * v + j for i, j in enumerate(worst)])
        return _stack(problem.simulate(K), picked), worst

    def table_columns(self) -> list[str]:
        """The columns the run table shows, so that it fits the page without scrolling.

        The stage (of the methods that run in stages: all but the paper's one-shot UD),
        run, rank, cost, feasible, a robust search's nominal and worst cost, worst variant
        and diverged variants, the gains, then the chosen index and the overshoot of each
        output while the table stays within :data:`MAX_TABLE_COLUMNS` columns. Design
        levels and the other metrics are left to the CSV report (a table of 60-odd
        columns is slow to draw and hard to read), as are the metrics of problems with
        many gains and outputs (the Results bars show each output's index).

        They follow from the form alone (the problem, the method, the index, the
        uncertainty), not from the runs: the table's columns are made before a search
        starts and stay while its runs come in (a column made anew is a new model on
        the page). A column the runs lack (the rank while the search runs) is empty.
        """
        gains = list(self.ranges)
        head = ["run", "rank", "cost", "feasible", *(ROBUST_COLUMNS if self.robust else ())]
        if self.method != "ud":
            head.insert(0, "stage")
        metrics = [c for c, _, _ in self.metric_views()[1:] if c not in head]
        room = max(0, MAX_TABLE_COLUMNS - len(head) - len(gains))
        return head + gains + metrics[:room]

    def table_frame(self) -> pd.DataFrame:
        """The run table with no rows: :meth:`table_columns`, each of the runs' kind.

        The flag ``feasible`` is boolean, the counts and numbers of :data:`WHOLE_COLUMNS`
        integers, the others floats (the page's table makes its columns' sorting and
        formats from their kinds: rows of another kind would make it anew).
        """
        return pd.DataFrame({c: pd.Series(dtype=bool if c == "feasible" else
                                          "int64" if c in WHOLE_COLUMNS else float)
                             for c in self.table_columns()})

    def simulate_runs(self, rows: list[int]) -> Any:
        """Trajectories of the given 0-based rows of :attr:`runs` (for the response view)."""
        if self.runs is None or not rows:
            return None
        return self._problem.simulate(self._gains(rows))

    def simulate_envelope(self, rows: list[int],
                          nominal: Trajectories | None = None) -> Envelope | None:
        """The :class:`Envelope` of the given rows over every plant of a robust search.

        ``nominal``: the rows' trajectories on the nominal plant when already simulated
        (:meth:`simulate_runs`), so they are not simulated twice. None when there are no
        rows or the search was not robust.
        """
        if self.runs is None or not rows or self._problem.uncertainty is None:
            return None
        K = self._gains(rows)
        if nominal is None:
            nominal = self._problem.simulate(K)
        return envelope(nominal, self._problem.simulate_variants(K))

    def _gains(self, rows: list[int]) -> Any:
        # The gains of the problem that made the runs (the form may have moved on).
        return self.runs.iloc[rows][list(self._problem.space.names)].to_numpy()
