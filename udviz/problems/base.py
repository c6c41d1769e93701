"""The Problem: a parameter space and a batch evaluator of gain vectors.

``evaluate(K)`` returns one row per gain vector, in order, with ``cost``, ``diverged`` and
metrics named ``<metric>_<output>`` (``itae_ele``, ``overshoot_pit``, ...; the list is
:attr:`Problem.metrics`, known without simulating). A diverged run has cost ``inf`` and
NaN metrics.

Three kinds of evaluator stand behind a Problem: the compiled simulator of the built-in
closed loops (:mod:`udviz.problems.builtin`), the numpy integrator of a user's right-hand
side (:meth:`Problem.from_rhs`) and any black-box function (:meth:`Problem.from_function`).
The first two accumulate the same metrics with the same code (:mod:`udviz.metrics`).

Every argument is checked when the problem is made (and a black-box function's return
when it is first evaluated); a bad one raises :class:`ValueError`, for a wrong type as
for a wrong value. Names that become result columns (gains, metrics, outputs, inputs)
follow :func:`udviz.space.check_name`.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from udviz._validation import (
    check_bool,
    check_choice,
    check_gain_matrix,
    check_real,
    check_steps,
)
from udviz.metrics import INDICES, INTEGRAL_INDICES, columns, metric_names
from udviz.sim import Trajectories, simulate_metrics, simulate_rhs, simulate_trajectories
from udviz.space import ParameterSpace, check_names

__all__ = ["INDICES", "Problem", "Signal"]


@dataclass(frozen=True)
class Signal:
    """An output or an input of a closed loop.

    Attributes
    ----------
    name : str
        Its name, as used in metric columns (``itae_<name>``).
    unit : str
        Its unit (``"rad"``, ``"V"``, ``""`` if none).
    step : bool
        For outputs: whether its reference is a step (constant), so that it also has an
        overshoot, a rise and a settling time.
    """

    name: str
    unit: str = ""
    step: bool = False


@dataclass
class Problem:
    """A parameter space and a batch evaluator of gain vectors.

    Attributes
    ----------
    name : str
        Short name (``"helicopter"``, ``"quadrotor"``, or the user's).
    space : ParameterSpace
        The gains, in the column order of ``K``.
    strict : bool
        Refuse gains outside the space's ranges.
    options : dict
        Everything needed to rebuild the problem (for reports).
    outputs : tuple of Signal
        The outputs the metrics are computed on, with units (empty for a black-box
        function).
    inputs : tuple of Signal
        The plant inputs recorded in trajectories.
    metrics : tuple of str or None
        The metric columns of :meth:`evaluate` after ``cost`` and ``diverged``; None for a
        black-box function that did not declare them.
    params : object or None
        The plant parameters (e.g. :class:`~udviz.plants.HelicopterParams`), or None.
    machine : str or None
        Key of the 3D machine that draws this problem's runs (:mod:`udviz.viz`), or None.
    horizon, dt : float or None
        Simulated time and step, s (None for a black-box function).
    uncertainty : Uncertainty or None
        For a robust problem (:meth:`robust`): the uncertain plant parameters, their
        variants and the aggregate; None for a nominal one.
    """

    name: str
    space: ParameterSpace
    # the batch evaluator: columns(K) -> dict of result columns (the from_* constructors
    # and compiled_problem make it)
    _evaluate: Any = field(repr=False)
    _simulate: Callable[[np.ndarray], Trajectories] | None = field(default=None, repr=False)
    strict: bool = True
    options: dict[str, Any] = field(default_factory=dict)
    outputs: tuple[Signal, ...] = ()
    inputs: tuple[Signal, ...] = ()
    metrics: tuple[str, ...] | None = None
    params: Any = None
    machine: str | None = None
    horizon: float | None = None
    dt: float | None = None
    uncertainty: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.space, ParameterSpace):
            raise ValueError(f"space must be a ParameterSpace, got {self.space!r} "
                             f"({type(self.space).__name__})")
        self.strict = check_bool("strict", self.strict)
        if self.metrics is not None:
            clash = [m for m in self.metrics if m in self.space.names]
            if clash:
                raise ValueError(f"metrics {clash} of problem {self.name!r} have the names "
                                 f"of its gains {self.space.names}; rename the gains or "
                                 "the outputs")

    @property
    def step_outputs(self) -> list[str]:
        """Names of the outputs that follow a step (they have an overshoot)."""
        return [o.name for o in self.outputs if o.step]

    @property
    def indices(self) -> tuple[str, ...]:
        """The indices a cost of this problem can be built from."""
        if not self.outputs:
            return ()
        steps = all(o.step for o in self.outputs)
        return INDICES if steps else INTEGRAL_INDICES

    def check_gains(self, K: np.ndarray) -> np.ndarray:
        """``K`` as a float array (runs, s) after checking shape, finiteness and ranges.

        An array is read by position (columns in ``space.names`` order); a DataFrame, a
        Series or a mapping of columns by name (see
        :func:`udviz._validation.check_gain_matrix`).
        """
        K = check_gain_matrix(K, self.space.s, self.space.names)
        if self.strict:
            span = self.space.highs - self.space.lows
            tol = 1e-12 * span
            out = (K < self.space.lows - tol) | (K > self.space.highs + tol)
            if out.any():
                r, c = np.argwhere(out)[0]
                f = self.space.factors[c]
                raise ValueError(f"gain {f.name} = {K[r, c]:g} in row {r} is outside its "
                                 f"range [{f.low:g}, {f.high:g}] (strict problem; pass "
                                 "strict=False to allow it)")
        return K

    def evaluate(self, K: np.ndarray) -> pd.DataFrame:
        """Score a batch of gain vectors.

        Parameters
        ----------
        K : array_like, shape (runs, s), or DataFrame or mapping of columns
            One gain vector per row: an array's columns in ``space.names`` order; a
            DataFrame's (or a mapping's) columns by name, in any order, exactly the
            gains.

        Returns
        -------
        pandas.DataFrame
            One row per gain vector, in order: ``cost``, ``diverged`` and the metrics.
        """
        return pd.DataFrame(self.evaluate_columns(K))

    def evaluate_columns(self, K: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`evaluate` as a dict of 1-D numpy columns (no DataFrame made).

        What the searches call: a DataFrame costs about half a millisecond to make,
        which matters for small batches of a fast simulator.

        Parameters
        ----------
        K : array_like, shape (runs, s), or DataFrame or mapping of columns
            As for :meth:`evaluate`.

        Returns
        -------
        dict of str to numpy.ndarray
            ``cost``, ``diverged`` and the metrics, each of shape (runs,).
        """
        return self._evaluate.columns(self.check_gains(K))

    def simulate(self, K: np.ndarray) -> Trajectories:
        """Full trajectories (time, outputs, references, inputs) for a few gain vectors.

        For a robust problem, on the nominal plant (:meth:`simulate_variants` gives the
        others).
        """
        if self._simulate is None:
            raise ValueError(f"problem {self.name!r} has no trajectories (black-box function)")
        return self._simulate(self.check_gains(K))

    def robust(self, uncertain: Mapping[str, Sequence[float]], *, samples: int = 16,
               aggregate: str | float = "worst", relative: bool = True) -> Problem:
        """The problem on plant variants: each gain vector is scored on all of them.

        See :func:`udviz.problems.robust` (this method calls it).

        Parameters
        ----------
        uncertain : mapping name -> (low, high)
            The uncertain plant parameters (names of :attr:`params`) and their ranges,
            factors of the nominal value (``relative``) or absolute values.
        samples : int
            Number of plant variants, ``2 <= samples <= udviz.design.MAX_RUNS``.
        aggregate : {"mean", "worst"} or float
            How the variants' costs become the cost: mean, largest, or a quantile in
            (0, 1) (see :func:`udviz.problems.parse_aggregate`).
        relative : bool
            Whether the ranges are factors of the nominal values.

        Returns
        -------
        Problem
            The robust problem (its :attr:`uncertainty` describes the variants).

        Raises
        ------
        ValueError
            For a problem not on the compiled simulator or already robust, or an
            argument not as above (see :func:`udviz.problems.robust`).
        """
        from udviz.problems.robust import robust

        return robust(self, uncertain, samples=samples, aggregate=aggregate,
                      relative=relative)

    def simulate_variants(self, K: np.ndarray) -> Trajectories:
        """Trajectories of every gain vector on every plant variant of a robust problem.

        Runs are ordered gain by gain: run ``i * samples + j`` is gain vector ``i`` on
        variant ``j`` (``uncertainty.variants[j]``).

        Parameters
        ----------
        K : array_like, shape (runs, s), or DataFrame, Series or mapping of columns
            The gain vectors, as for :meth:`evaluate`; ``len(K) * samples`` must be at
            most :data:`udviz.problems.robust.MAX_VARIANT_TRAJECTORIES` (1000).

        Returns
        -------
        Trajectories
            ``len(K) * samples`` runs, in the order above.

        Raises
        ------
        ValueError
            If the problem is not robust, ``K`` is not valid gains (:meth:`check_gains`),
            or ``len(K) * samples`` exceeds the limit (the message names ``samples``).
        """
        if self.uncertainty is None:
            raise ValueError(f"problem {self.name!r} has no plant variants; make one with "
                             "problem.robust(...)")
        return self._evaluate.simulate_variants(self.check_gains(K))

    # ------------------------------------------------------------------ user problems

    @classmethod
    def from_function(cls, func: Callable, space: ParameterSpace, *, name: str = "function",
                      vectorized: bool = False, strict: bool = True) -> Problem:
        """A Problem from a black-box function of the gains.

        Parameters
        ----------
        func : callable
            ``func(k) -> float`` (cost of one gain vector, a 1-D array) or, with
            ``vectorized``, ``func(K) -> array (runs,)``. It may also return a mapping of
            metrics with a ``"cost"`` entry (per run; with ``vectorized``, a mapping of
            arrays (runs,) or a DataFrame). Every value must be a real number: ``None``,
            booleans, complex numbers, strings and integers too large for a float are
            refused when it is evaluated, and so is a mapping whose entries differ from
            those of another row. A non-finite cost marks the run diverged (cost
            ``inf``). Metric names follow :func:`udviz.space.check_name` and must differ
            from the gain names; they are checked at each evaluation.
        space : ParameterSpace
            The gains.
        name : str
            Problem name.
        vectorized : bool
            ``func`` takes the whole batch.
        strict : bool
            Refuse gains outside the space.

        Returns
        -------
        Problem

        Raises
        ------
        ValueError
            If ``func`` is not callable or another argument is of the wrong kind.
        """
        if not callable(func):
            raise ValueError(f"func must be callable, got {func!r} ({type(func).__name__})")
        _check_space(space)
        vectorized = check_bool("vectorized", vectorized)
        return cls(name, space, _FunctionEvaluator(func, vectorized, tuple(space.names)),
                   None, strict, {"kind": "function"})

    @classmethod
    def from_rhs(cls, rhs: Callable, x0: Sequence[float], space: ParameterSpace, *,
                 outputs: Mapping[str, Callable], references: Mapping[str, Callable | float],
                 inputs: Mapping[str, Callable] | None = None, name: str = "user",
                 horizon: float = 10.0, dt: float = 0.01, index: str = "itae",
                 weights: Mapping[str, float] | None = None, bound: float = 1e6,
                 units: Mapping[str, str] | None = None, strict: bool = True) -> Problem:
        """A Problem from a user's closed loop, as a vectorised right-hand side.

        It is integrated by the same fixed-step RK4 scheme as the built-in problems and
        gets the same metrics (:mod:`udviz.metrics`).

        Parameters
        ----------
        rhs : callable
            ``rhs(t, X, K) -> dX`` with ``X`` of shape (runs, states) and ``K`` (runs, s);
            ``dX`` must be real numbers of shape exactly (runs, states).
        x0 : sequence of float
            Initial state (the same for every run).
        space : ParameterSpace
            The gains.
        outputs : mapping name -> callable
            ``y(t, X) -> (runs,)`` for each output (shape exactly (runs,), real). Names
            follow :func:`udviz.space.check_name`; their metric columns
            (``itae_<name>``, ...) must differ from the gain names.
        references : mapping name -> callable or float
            For each output (same names as ``outputs``): a number, for a step reference
            (constant from t = 0; the output then also gets overshoot, rise and settling
            times), or ``r(t) -> float`` for a reference that varies in time (a real
            number, shape ()).
        inputs : mapping name -> callable, optional
            ``u(t, X, K) -> (runs,)`` to record plant inputs in trajectories. Names as
            for outputs, and distinct from them.
        name : str
            Problem name.
        horizon, dt : float
            Simulated time and fixed RK4 step, seconds.
        index : {"ise", "iae", "itae", "itse", "overshoot"}
            Index of the default cost: its weighted sum over the outputs ("overshoot"
            only when every reference is a step).
        weights : mapping name -> float, optional
            Weight of each output in the cost (default 1).
        bound : float
            Divergence bound on ``|x|``.
        units : mapping name -> str, optional
            Units of outputs and inputs, for plots.
        strict : bool
            Refuse gains outside the space.

        Returns
        -------
        Problem

        Raises
        ------
        ValueError
            If an argument is not as above (each message names it).
        """
        if not callable(rhs):
            raise ValueError(f"rhs must be callable, got {rhs!r} ({type(rhs).__name__})")
        _check_space(space)
        raw = x0
        try:
            x0 = np.asarray(x0)
        except (TypeError, ValueError):
            raise ValueError(f"x0 must be a 1-D sequence of numbers, got {raw!r}") from None
        if (x0.dtype.kind not in "iuf" or x0.ndim != 1 or x0.size < 1
                or not np.all(np.isfinite(x0))):
            raise ValueError(f"x0 must be a non-empty 1-D sequence of finite real numbers, "
                             f"got {raw!r}")
        x0 = x0.astype(float)
        for arg, value in (("outputs", outputs), ("references", references)):
            if not isinstance(value, Mapping):
                raise ValueError(f"{arg} must be a mapping name -> ..., got {value!r} "
                                 f"({type(value).__name__})")
        if inputs is None:
            inputs = {}
        if not isinstance(inputs, Mapping):
            raise ValueError(f"inputs must be a mapping name -> callable, got {inputs!r} "
                             f"({type(inputs).__name__})")
        names = check_names("output name", outputs)
        if not names:
            raise ValueError("outputs must name at least one output")
        check_names("input name", inputs, taken=names, taken_what="the output names")
        for arg, mapping in (("outputs", outputs), ("inputs", inputs)):
            for k, f in mapping.items():
                if not callable(f):
                    raise ValueError(f"{arg}[{k!r}] must be callable, got {f!r}")
        if set(references) != set(names):
            raise ValueError(f"references must name the same outputs as outputs: {names}, "
                             f"got {list(references)}")
        refs, steps = [], []
        for o in names:
            ref = references[o]
            if callable(ref):
                refs.append(ref)
                steps.append(False)
            elif isinstance(ref, numbers.Real) and not isinstance(ref, bool):
                refs.append(_Constant(check_real(f"references[{o!r}]", ref)))
                steps.append(True)
            else:
                raise ValueError(f"references[{o!r}] must be a number (a step) or a "
                                 f"callable r(t), got {ref!r}")
        inputs = dict(inputs)
        if units is None:
            units = {}
        if not isinstance(units, Mapping):
            raise ValueError(f"units must be a mapping name -> str, got {units!r} "
                             f"({type(units).__name__})")
        for k, v in units.items():
            if not isinstance(v, str):
                raise ValueError(f"units[{k!r}] must be a string, got {v!r}")
        unknown = sorted(set(units) - set(names) - set(inputs), key=str)
        if unknown:
            raise ValueError(f"units name unknown outputs or inputs {unknown}; outputs are "
                             f"{names}, inputs {list(inputs)}")
        out_sigs = tuple(Signal(o, units.get(o, ""), s) for o, s in zip(names, steps,
                                                                         strict=True))
        spec = _CostSpec.make(out_sigs, index, weights)
        horizon, dt, _ = check_steps(horizon, dt)
        bound = check_real("bound", bound, positive=True)
        strict = check_bool("strict", strict)
        ev = _RhsEvaluator(rhs, x0, tuple(outputs[o] for o in names), tuple(refs),
                           tuple(inputs.values()), tuple(inputs), spec, dt, horizon, bound,
                           tuple(units.get(i, "") for i in inputs))
        return cls(name, space, ev, ev.simulate, strict,
                   {"kind": "rhs", "horizon": horizon, "dt": dt, "index": index,
                    "weights": spec.weights},
                   outputs=out_sigs, inputs=tuple(Signal(i, units.get(i, "")) for i in inputs),
                   metrics=spec.metrics, horizon=horizon, dt=dt)


@dataclass(frozen=True)
class _Constant:
    """A constant reference ``r(t) = value`` (a class, so that it pickles)."""

    value: float

    def __call__(self, t: float) -> float:
        return self.value


@dataclass(frozen=True)
class _CostSpec:
    """The outputs, the index and the weights that make a cost, and the result columns."""

    outputs: tuple[Signal, ...]
    index: str
    weights: dict[str, float]

    @classmethod
    def make(cls, outputs: tuple[Signal, ...], index: str,
             weights: Mapping[str, float] | None,
             default_weights: Mapping[str, float] | None = None) -> _CostSpec:
        index = check_choice("index", index, INDICES)
        names = [o.name for o in outputs]
        if index == "overshoot" and not all(o.step for o in outputs):
            raise ValueError("index 'overshoot' needs step references; this problem tracks "
                             f"time-varying references, choose one of {INTEGRAL_INDICES}")
        w = dict(default_weights or dict.fromkeys(names, 1.0))
        if weights is not None:
            if not isinstance(weights, Mapping):
                raise ValueError(f"weights must be a mapping output -> float (outputs "
                                 f"{names}), got {weights!r} ({type(weights).__name__})")
            unknown = sorted(set(weights) - set(names), key=str)
            if unknown:
                raise ValueError(f"weights name unknown outputs {unknown}; outputs are "
                                 f"{names}")
            for k, v in weights.items():
                w[k] = check_real(f"weights[{k!r}]", v)
                if w[k] < 0:
                    raise ValueError(f"weights[{k!r}] must be >= 0, got {v}")
        return cls(tuple(outputs), index, w)

    @property
    def metrics(self) -> tuple[str, ...]:
        return tuple(c for o in self.outputs for c in metric_names(o.name, step=o.step))

    def arrays(self, acc: np.ndarray,
               diverged: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The cost (``inf`` where diverged) and the metric columns of accumulator rows."""
        names = tuple(o.name for o in self.outputs)
        cols = columns(acc, names, tuple(o.step for o in self.outputs))
        cost = np.zeros(len(diverged))
        for o in names:
            cost = cost + self.weights[o] * cols[f"{self.index}_{o}"]
        return np.where(diverged | ~np.isfinite(cost), np.inf, cost), cols

    def columns(self, acc: np.ndarray, diverged: np.ndarray) -> dict[str, np.ndarray]:
        """``cost``, ``diverged`` and the metric columns of accumulator rows."""
        cost, cols = self.arrays(acc, diverged)
        return {"cost": cost, "diverged": diverged.astype(bool), **cols}


@dataclass(frozen=True)
class _RhsEvaluator:
    """Evaluator of a user's vectorised closed loop (pickles when its callables do)."""

    rhs: Callable
    x0: np.ndarray
    outputs: tuple[Callable, ...]
    references: tuple[Callable, ...]
    inputs: tuple[Callable, ...]
    input_names: tuple[str, ...]
    spec: _CostSpec
    dt: float
    horizon: float
    bound: float
    input_units: tuple[str, ...] = ()

    def _run(self, K: np.ndarray, store: bool):
        return simulate_rhs(self.rhs, self.x0, K, self.outputs, self.references, self.inputs,
                            dt=self.dt, horizon=self.horizon, bound=self.bound, store=store,
                            output_names=tuple(o.name for o in self.spec.outputs),
                            input_names=self.input_names)

    def __call__(self, K: np.ndarray) -> pd.DataFrame:
        return pd.DataFrame(self.columns(K))

    def columns(self, K: np.ndarray) -> dict[str, np.ndarray]:
        acc, diverged, _ = self._run(K, False)
        return self.spec.columns(acc, diverged)

    def simulate(self, K: np.ndarray) -> Trajectories:
        _, diverged, (t, ys, rs, us) = self._run(K, True)
        return Trajectories(t, ys, rs, us, tuple(o.name for o in self.spec.outputs),
                            self.input_names, diverged,
                            output_units=tuple(o.unit for o in self.spec.outputs),
                            input_units=self.input_units or None)


_ALLOWED = ("func must return a cost (a real number, or with vectorized=True an array of "
            "one per run) or a mapping of such with a 'cost' entry")


def _check_space(space: object) -> None:
    if not isinstance(space, ParameterSpace):
        raise ValueError(f"space must be a ParameterSpace, got {space!r} "
                         f"({type(space).__name__})")


def _kind(value: object) -> str:
    """What a refused value is, for messages."""
    kind = np.asarray(value).dtype.kind if not isinstance(value, str) else "U"
    return {"c": "complex", "b": "boolean"}.get(kind, "non-numeric")


def _entry(key: str) -> str:
    return "cost" if key == "cost" else f"metric {key!r}"


@dataclass(frozen=True)
class _FunctionEvaluator:
    """Evaluator of a black-box function (a class, so that it pickles with ``func``)."""

    func: Callable
    vectorized: bool
    gains: tuple[str, ...] = ()

    def _keys(self, keys: list[object]) -> list[str]:
        """The metric names after checking them (``cost`` aside)."""
        metrics = [k for k in keys if k != "cost"]
        check_names("metric name of func", metrics)
        clash = [m for m in metrics if m in self.gains]
        if clash:
            raise ValueError(f"metric names of func {clash} are gain names "
                             f"{list(self.gains)}; rename the metrics")
        if "cost" not in keys:
            raise ValueError(f"{_ALLOWED}; got entries {keys} with no 'cost'")
        return metrics

    def _batch(self, K: np.ndarray) -> dict[str, np.ndarray]:
        runs = len(K)
        out = self.func(K)
        if isinstance(out, pd.DataFrame):
            data = {c: out[c].to_numpy() for c in out.columns}
        elif isinstance(out, Mapping):
            data = dict(out)
        else:
            data = {"cost": out}
        self._keys(list(data))
        cols = {}
        for key, value in data.items():
            if isinstance(value, np.ma.MaskedArray):
                raise ValueError(f"{_ALLOWED}; got a numpy masked array as the {_entry(key)} "
                                 f"({int(np.ma.count_masked(value))} masked values): its "
                                 "mask would be ignored; return NaN for a failed run")
            arr = np.asarray(value)
            if arr.dtype.kind not in "iuf":
                raise ValueError(f"{_ALLOWED}; got {_kind(value)} {_entry(key)} {value!r}")
            if arr.shape != (runs,):
                raise ValueError(f"{_ALLOWED}; the {_entry(key)} must have shape "
                                 f"({runs},), one per gain vector, got shape {arr.shape}")
            cols[key] = arr.astype(np.float64)  # as the row path: one dtype for reports
        return cols

    def _rows(self, K: np.ndarray) -> dict[str, np.ndarray]:
        rows = []
        for i, k in enumerate(K):
            out = self.func(k)
            row = dict(out) if isinstance(out, Mapping) else {"cost": out}
            self._keys(list(row))
            for key, value in row.items():
                if isinstance(value, np.ndarray) and value.ndim == 0:
                    value = row[key] = value[()]
                if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
                    raise ValueError(f"{_ALLOWED}; got {_kind(value)} {_entry(key)} "
                                     f"{value!r} ({type(value).__name__}) for row {i} of K")
                try:
                    row[key] = float(value)
                except OverflowError:
                    text = repr(value)
                    text = text if len(text) <= 40 else f"{text[:20]}...{text[-10:]}"
                    raise ValueError(f"{_ALLOWED}; got {_entry(key)} {text} "
                                     f"({type(value).__name__}) for row {i} of K, too large "
                                     "for a float (at most about 1.8e308)") from None
            if rows and set(row) != set(rows[0]):
                missing = [k for k in rows[0] if k not in row]
                extra = [k for k in row if k not in rows[0]]
                raise ValueError(f"func must return the same entries for every gain vector: "
                                 f"row {i} of K gave {list(row)}, row 0 gave "
                                 f"{list(rows[0])} (missing {missing}, extra {extra})")
            rows.append(row)
        return {k: np.array([row[k] for row in rows], dtype=float) for k in rows[0]}

    def __call__(self, K: np.ndarray) -> pd.DataFrame:
        return pd.DataFrame(self.columns(K))

    def columns(self, K: np.ndarray) -> dict[str, np.ndarray]:
        cols = self._batch(K) if self.vectorized else self._rows(K)
        cost = cols.pop("cost").astype(float)
        diverged = ~np.isfinite(cost)
        return {"cost": np.where(diverged, np.inf, cost), "diverged": diverged, **cols}


@dataclass(frozen=True)
class CompiledEvaluator:
    """Evaluator and simulator of a built-in closed loop (plain data: it pickles).

    Attributes
    ----------
    kind : str
        The closed loop (a key of :data:`udviz.sim.LOOPS`).
    params, settings, x0, bounds : numpy.ndarray
        What the compiled simulator reads.
    spec : _CostSpec
        Outputs, index and weights.
    dt, horizon : float
        Step and horizon, s.
    inputs : tuple of Signal
        The plant inputs.
    """

    kind: str
    params: np.ndarray
    settings: np.ndarray
    x0: np.ndarray
    bounds: np.ndarray
    spec: _CostSpec
    dt: float
    horizon: float
    inputs: tuple[Signal, ...]

    def __call__(self, K: np.ndarray) -> pd.DataFrame:
        return pd.DataFrame(self.columns(K))

    def columns(self, K: np.ndarray) -> dict[str, np.ndarray]:
        acc, diverged = simulate_metrics(self.kind, K, self.params, self.settings, self.x0,
                                         self.bounds, dt=self.dt, horizon=self.horizon)
        return self.spec.columns(acc, diverged)

    def simulate(self, K: np.ndarray) -> Trajectories:
        outs = self.spec.outputs
        return simulate_trajectories(
            self.kind, K, self.params, self.settings, self.x0, self.bounds, dt=self.dt,
            horizon=self.horizon, output_names=tuple(o.name for o in outs),
            input_names=tuple(i.name for i in self.inputs),
            output_units=tuple(o.unit for o in outs),
            input_units=tuple(i.unit for i in self.inputs))


def compiled_problem(name: str, kind: str, space: ParameterSpace, params: Any,
                     settings: np.ndarray, x0: np.ndarray, bounds: np.ndarray,
                     spec: _CostSpec, *, dt: float, horizon: float,
                     inputs: tuple[Signal, ...], strict: bool, options: dict,
                     machine: str | None) -> Problem:
    """A Problem on the compiled simulator (how the built-in problems are made)."""
    ev = CompiledEvaluator(kind, params.as_array(), settings, x0, bounds, spec, dt, horizon,
                           inputs)
    return Problem(name, space, ev, ev.simulate, strict, options, outputs=spec.outputs,
                   inputs=inputs, metrics=spec.metrics, params=params, machine=machine,
                   horizon=horizon, dt=dt)
