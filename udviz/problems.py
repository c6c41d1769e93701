"""Problems: a parameter space with a way to score a batch of gain vectors.

* :func:`helicopter_pid` and :func:`quadrotor_backstepping`: the paper's two examples,
  simulated by the compiled batch simulator (:mod:`udviz.sim`).
* :meth:`Problem.from_rhs`: a user's plant and controller as one vectorised closed-loop
  right-hand side, integrated by the same fixed-step RK4 scheme in numpy.
* :meth:`Problem.from_function`: any black-box function of the gains.

``evaluate(K)`` returns one row per gain vector, in order, with ``cost``, ``diverged`` and
metrics named ``<metric>_<output>`` (``itae_ele``, ``overshoot_pit``, ...). A diverged
run has cost ``inf`` and NaN metrics.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from udviz._validation import check_choice, check_real
from udviz.control import backstepping_settings, pid_settings
from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.sim import METRICS, Trajectories, simulate_metrics, simulate_trajectories
from udviz.space import Factor, ParameterSpace

__all__ = ["INDICES", "Problem", "helicopter_pid", "quadrotor_backstepping"]

#: Performance indices a cost can be built from.
INDICES = ("ise", "iae", "itae", "itse", "overshoot")
_INTEGRALS = ("ise", "iae", "itae", "itse")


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
    """

    name: str
    space: ParameterSpace
    _evaluate: Callable[[np.ndarray], pd.DataFrame] = field(repr=False)
    _simulate: Callable[[np.ndarray], Trajectories] | None = field(default=None, repr=False)
    strict: bool = True
    options: dict[str, Any] = field(default_factory=dict)

    def check_gains(self, K: np.ndarray) -> np.ndarray:
        """``K`` as a float array (runs, s) after checking shape, finiteness and ranges."""
        try:
            K = np.array(K, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("K must be a numeric array of shape (runs, "
                             f"{self.space.s})") from None
        if K.ndim == 1 and K.size == self.space.s:
            K = K[None, :]
        if K.ndim != 2 or K.shape[1] != self.space.s or K.shape[0] < 1:
            raise ValueError(f"K must have shape (runs, {self.space.s}) with columns "
                             f"{self.space.names}, got shape {K.shape}")
        if not np.all(np.isfinite(K)):
            rows = np.flatnonzero(~np.isfinite(K).all(axis=1))
            raise ValueError(f"K must be finite; rows {rows[:5].tolist()} hold NaN or inf")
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
        K : array_like, shape (runs, s)
            One gain vector per row, columns in ``space.names`` order.

        Returns
        -------
        pandas.DataFrame
            One row per gain vector, in order: ``cost``, ``diverged`` and the metrics.
        """
        return self._evaluate(self.check_gains(K))

    def simulate(self, K: np.ndarray) -> Trajectories:
        """Full trajectories (time, outputs, references, inputs) for a few gain vectors."""
        if self._simulate is None:
            raise ValueError(f"problem {self.name!r} has no trajectories (black-box function)")
        return self._simulate(self.check_gains(K))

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
            metrics with a ``"cost"`` entry (per run). A non-finite cost marks the run
            diverged (cost ``inf``).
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
        """
        return cls(name, space, _FunctionEvaluator(func, vectorized), None, strict,
                   {"kind": "function"})

    @classmethod
    def from_rhs(cls, rhs: Callable, x0: Sequence[float], space: ParameterSpace, *,
                 outputs: Mapping[str, Callable], references: Mapping[str, Callable],
                 inputs: Mapping[str, Callable] | None = None, name: str = "user",
                 horizon: float = 10.0, dt: float = 0.01, index: str = "itae",
                 weights: Mapping[str, float] | None = None, bound: float = 1e6,
                 strict: bool = True) -> Problem:
        """A Problem from a user's closed loop, as a vectorised right-hand side.

        Parameters
        ----------
        rhs : callable
            ``rhs(t, X, K) -> dX`` with ``X`` of shape (runs, states) and ``K`` (runs, s).
        x0 : sequence of float
            Initial state (the same for every run).
        space : ParameterSpace
            The gains.
        outputs : mapping name -> callable
            ``y(t, X) -> (runs,)`` for each output.
        references : mapping name -> callable
            ``r(t) -> float`` for each output (same names as ``outputs``).
        inputs : mapping name -> callable, optional
            ``u(t, X, K) -> (runs,)`` to record plant inputs in trajectories.
        name : str
            Problem name.
        horizon, dt : float
            Simulated time and fixed RK4 step, seconds.
        index : {"ise", "iae", "itae", "itse", "overshoot"}
            Index of the default cost: its weighted sum over the outputs.
        weights : mapping name -> float, optional
            Weight of each output in the cost (default 1).
        bound : float
            Divergence bound on ``|x|``.
        strict : bool
            Refuse gains outside the space.

        Returns
        -------
        Problem
        """
        try:
            x0 = np.asarray(x0, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"x0 must be a 1-D sequence of numbers, got {x0!r}") from None
        if x0.ndim != 1 or x0.size < 1 or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a non-empty 1-D array of finite numbers, got {x0!r}")
        names = list(outputs)
        if not names:
            raise ValueError("outputs must name at least one output")
        if set(references) != set(names):
            raise ValueError(f"references must name the same outputs as outputs: {names}")
        spec = _CostSpec.make(names, index, weights, steps=None)
        horizon, dt = _check_time(horizon, dt)
        bound = check_real("bound", bound, positive=True)
        inputs = dict(inputs or {})
        ev = _RhsEvaluator(rhs, x0, tuple(outputs[o] for o in names),
                           tuple(references[o] for o in names), tuple(inputs.values()),
                           tuple(inputs), spec, dt, horizon, bound)
        return cls(name, space, ev, ev.simulate, strict,
                   {"kind": "rhs", "horizon": horizon, "dt": dt, "index": index,
                    "weights": spec.weights})


@dataclass(frozen=True)
class _CostSpec:
    outputs: tuple[str, ...]
    index: str
    weights: dict[str, float]
    steps: tuple[float, ...] | None  # step sizes of step references (for overshoot)

    @classmethod
    def make(cls, outputs, index, weights, steps, default_weights=None) -> _CostSpec:
        index = check_choice("index", index, INDICES)
        if index == "overshoot" and steps is None:
            raise ValueError("index 'overshoot' needs step references; this problem tracks "
                             f"time-varying references, choose one of {_INTEGRALS}")
        w = dict(default_weights or dict.fromkeys(outputs, 1.0))
        if weights is not None:
            unknown = sorted(set(weights) - set(outputs))
            if unknown:
                raise ValueError(f"weights name unknown outputs {unknown}; outputs are "
                                 f"{list(outputs)}")
            for k, v in weights.items():
                w[k] = check_real(f"weights[{k!r}]", v)
                if w[k] < 0:
                    raise ValueError(f"weights[{k!r}] must be >= 0, got {v}")
        return cls(tuple(outputs), index, w, steps)

    def frame(self, metrics: np.ndarray, diverged: np.ndarray) -> pd.DataFrame:
        cols: dict[str, np.ndarray] = {}
        for j, o in enumerate(self.outputs):
            for q, m in enumerate(("ise", "iae", "itae", "itse")):
                cols[f"{m}_{o}"] = metrics[:, j, q]
            if self.steps is not None:
                with np.errstate(invalid="ignore", divide="ignore"):
                    cols[f"overshoot_{o}"] = (100.0 * np.maximum(metrics[:, j, 4], 0.0)
                                              / abs(self.steps[j]))
                cols[f"rise_time_{o}"] = metrics[:, j, 8] - metrics[:, j, 7]
                cols[f"settling_time_{o}"] = metrics[:, j, 9]
            cols[f"max_error_{o}"] = metrics[:, j, 5]
            cols[f"final_error_{o}"] = metrics[:, j, 6]
        cost = np.zeros(len(diverged))
        for o in self.outputs:
            cost = cost + self.weights[o] * cols[f"{self.index}_{o}"]
        cost = np.where(diverged | ~np.isfinite(cost), np.inf, cost)
        frame = pd.DataFrame({"cost": cost, "diverged": diverged.astype(bool), **cols})
        return frame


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

    def _run(self, K: np.ndarray, store: bool):
        return _numpy_rk4(self.rhs, self.x0, K, list(self.outputs), list(self.references),
                          list(self.inputs), dt=self.dt, horizon=self.horizon,
                          bound=self.bound, store=store)

    def __call__(self, K: np.ndarray) -> pd.DataFrame:
        metrics, diverged, _ = self._run(K, False)
        return self.spec.frame(metrics, diverged)

    def simulate(self, K: np.ndarray) -> Trajectories:
        _, diverged, (t, ys, rs, us) = self._run(K, True)
        return Trajectories(t, ys, rs, us, self.spec.outputs, self.input_names, diverged)


@dataclass(frozen=True)
class _FunctionEvaluator:
    """Evaluator of a black-box function (a class, so that it pickles with ``func``)."""

    func: Callable
    vectorized: bool

    def __call__(self, K: np.ndarray) -> pd.DataFrame:
        func = self.func
        allowed = ("func must return a cost (a number, or with vectorized=True an array of "
                   "one per run) or a mapping of such with a 'cost' entry")
        try:
            if self.vectorized:
                out = func(K)
                data = ({k: np.broadcast_to(np.asarray(v), (len(K),)) for k, v in out.items()}
                        if isinstance(out, Mapping) else {"cost": np.asarray(out)})
                frame = pd.DataFrame(data)
            else:
                frame = pd.DataFrame([dict(r) if isinstance(r, Mapping) else {"cost": r}
                                      for r in (func(k) for k in K)])
        except ValueError as exc:
            raise ValueError(f"{allowed}: {exc}") from None
        if "cost" not in frame or len(frame) != len(K):
            raise ValueError(f"{allowed}; one per gain vector ({len(K)}), got {len(frame)} "
                             f"rows with columns {list(frame.columns)}")
        if "diverged" in frame:
            raise ValueError(f"{allowed}; 'diverged' is udviz's own column (a non-finite "
                             "cost marks a diverged run)")
        try:
            cost = frame.pop("cost").to_numpy(dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{allowed}; got non-numeric costs") from None
        diverged = ~np.isfinite(cost)
        frame.insert(0, "diverged", diverged)
        frame.insert(0, "cost", np.where(diverged, np.inf, cost))
        return frame.reset_index(drop=True)


@dataclass(frozen=True)
class _CompiledEvaluator:
    """Evaluator and simulator of a built-in closed loop (plain data: it pickles)."""

    kind: str
    params: np.ndarray
    settings: np.ndarray
    x0: np.ndarray
    bounds: np.ndarray
    spec: _CostSpec
    dt: float
    horizon: float
    input_names: tuple[str, ...]

    def __call__(self, K: np.ndarray) -> pd.DataFrame:
        metrics, diverged = simulate_metrics(self.kind, K, self.params, self.settings,
                                             self.x0, self.bounds, dt=self.dt,
                                             horizon=self.horizon)
        return self.spec.frame(metrics, diverged)

    def simulate(self, K: np.ndarray) -> Trajectories:
        return simulate_trajectories(self.kind, K, self.params, self.settings, self.x0,
                                     self.bounds, dt=self.dt, horizon=self.horizon,
                                     output_names=self.spec.outputs,
                                     input_names=self.input_names)


def _compiled_problem(name: str, kind: str, space: ParameterSpace, params, settings,
                      x0: np.ndarray, bounds: np.ndarray, spec: _CostSpec, *, dt: float,
                      horizon: float, input_names: tuple[str, ...], strict: bool,
                      options: dict) -> Problem:
    ev = _CompiledEvaluator(kind, params.as_array(), settings, x0, bounds, spec, dt, horizon,
                            input_names)
    return Problem(name, space, ev, ev.simulate, strict, options)


def _check_time(horizon: float, dt: float) -> tuple[float, float]:
    horizon = check_real("horizon", horizon, positive=True)
    dt = check_real("dt", dt, positive=True)
    n = round(horizon / dt)
    if n < 1 or not math.isclose(n * dt, horizon, rel_tol=1e-9):
        raise ValueError(f"horizon ({horizon} s) must be a whole number of time steps "
                         f"dt ({dt} s)")
    return horizon, dt


def _check_rate(name: str, rate: float, dt: float, limit: float) -> None:
    """Refuse a filter whose bandwidth (rad/s) times the step exceeds what RK4 handles."""
    if rate * dt > limit:
        raise ValueError(f"{name} = {rate} rad/s is too fast for dt = {dt} s (RK4 needs "
                         f"{name} * dt <= {limit:g}); lower it or the step")


def _space_with(defaults: Mapping[str, tuple[float, float]], units: Mapping[str, str],
                ranges: Mapping[str, Sequence[float]] | None) -> ParameterSpace:
    ranges = dict(ranges or {})
    unknown = sorted(set(ranges) - set(defaults))
    if unknown:
        raise ValueError(f"ranges name unknown gains {unknown}; gains are {list(defaults)}")
    merged = {k: tuple(ranges.get(k, v)) for k, v in defaults.items()}
    return ParameterSpace([Factor(k, *v, units.get(k, "")) for k, v in merged.items()])


HELICOPTER_RANGES = {"k_ele_p": (0.0, 60.0), "k_ele_d": (0.0, 60.0), "k_ele_i": (0.0, 30.0),
                     "k_pit_p": (0.0, 60.0), "k_pit_d": (0.0, 60.0), "k_pit_i": (0.0, 6.0)}
HELICOPTER_UNITS = {"k_ele_p": "V/rad", "k_ele_d": "V s/rad", "k_ele_i": "V/(rad s)",
                    "k_pit_p": "V/rad", "k_pit_d": "V s/rad", "k_pit_i": "V/(rad s)"}


def helicopter_pid(*, ranges: Mapping[str, Sequence[float]] | None = None,
                   horizon: float = 20.0, dt: float = 0.01, index: str = "itae",
                   weights: Mapping[str, float] | None = None, r_ele: float = 0.4,
                   r_pit: float = 0.02, params: HelicopterParams | None = None,
                   derivative_filter: float = 0.0, motor_limit: float = math.inf,
                   u1_limits: tuple[float, float] = (-math.inf, math.inf),
                   u2_limits: tuple[float, float] = (-math.inf, math.inf),
                   anti_windup: bool = True, strict: bool = True) -> Problem:
    """The paper's Example 1: PID on the 3-DOF helicopter's elevation and pitch.

    Gains, in ``K``'s column order: ``k_ele_p, k_ele_d, k_ele_i, k_pit_p, k_pit_d,
    k_pit_i``. Default ranges: [0, 60] for the proportional and derivative gains,
    ``k_ele_i`` in [0, 30] and ``k_pit_i`` in [0, 6]: the paper's Table 2 swaps the two
    integral ranges (its Table 3 gains lie on the grid of these ranges, not of its own).

    The helicopter starts at rest at 0; references are constant from t = 0 (0.4 rad
    elevation, 0.02 rad pitch). The paper gives neither horizon nor time step: udviz
    simulates 20 s with RK4 at 0.01 s. Default cost: ``ITAE_ele / 0.4 + ITAE_pit / 0.02``
    (each axis's index divided by its step; a plain sum is ruled by elevation and lets
    gains with 75 % pitch overshoot win). The paper's ITAE figures are about 100 times the
    SI integral (a sum over 0.01 s samples without the dt): compare rankings, not values.

    Parameters
    ----------
    ranges : mapping gain -> (low, high), optional
        Ranges replacing the defaults.
    horizon, dt : float
        Simulated time and RK4 step, s.
    index : {"ise", "iae", "itae", "itse", "overshoot"}
        Index summed (weighted) over the two axes for the cost.
    weights : mapping {"ele", "pit"} -> float, optional
        Weights of the axes (default 1 / step size for the integral indices, 1 for
        overshoot).
    r_ele, r_pit : float
        Step references, rad.
    params : HelicopterParams, optional
        Plant parameters (default: the paper's Table 1).
    derivative_filter, motor_limit, u1_limits, u2_limits, anti_windup
        PID options, see :func:`udviz.control.pid_settings` (all off by default).
    strict : bool
        Refuse gains outside the ranges.

    Returns
    -------
    Problem
    """
    horizon, dt = _check_time(horizon, dt)
    _check_rate("derivative_filter", derivative_filter, dt, 2.0)
    space = _space_with(HELICOPTER_RANGES, HELICOPTER_UNITS, ranges)
    settings = pid_settings(r_ele=r_ele, r_pit=r_pit, derivative_filter=derivative_filter,
                            u1_limits=u1_limits, u2_limits=u2_limits,
                            motor_limit=motor_limit, anti_windup=anti_windup)
    steps = (float(r_ele), float(r_pit))
    if index == "overshoot" and 0.0 in steps:
        raise ValueError(f"index 'overshoot' needs non-zero steps, got r_ele={r_ele}, "
                         f"r_pit={r_pit}")
    default_w = ({"ele": 1.0, "pit": 1.0} if index == "overshoot"
                 else {"ele": 1.0 / abs(r_ele) if r_ele else 1.0,
                       "pit": 1.0 / abs(r_pit) if r_pit else 1.0})
    spec = _CostSpec.make(("ele", "pit"), index, weights, steps, default_w)
    x0 = np.zeros(8)
    bounds = np.array([10.0, 100.0, 10.0, 100.0, 1e4, 1e4, 10.0, 10.0])
    options = {"problem": "helicopter", "horizon": horizon, "dt": dt, "index": index,
               "weights": spec.weights, "r_ele": r_ele, "r_pit": r_pit,
               "derivative_filter": derivative_filter, "motor_limit": motor_limit,
               "u1_limits": list(u1_limits), "u2_limits": list(u2_limits),
               "anti_windup": anti_windup,
               "params": (params or HelicopterParams()).__dict__}
    return _compiled_problem("helicopter", "helicopter_pid", space,
                             params or HelicopterParams(), settings, x0, bounds, spec,
                             dt=dt, horizon=horizon, input_names=("u1", "u2"),
                             strict=strict, options=options)


QUADROTOR_RANGES = {f"k{i}": (0.5, 25.0) for i in range(1, 13)}


def quadrotor_backstepping(*, ranges: Mapping[str, Sequence[float]] | None = None,
                           horizon: float = 50.0, dt: float = 0.005, index: str = "itae",
                           weights: Mapping[str, float] | None = None,
                           params: QuadrotorParams | None = None, radius: float = 0.5,
                           period: float = 50.0, climb: float = 1 / 6,
                           filter_bandwidth: float = 20.0, filter_damping: float = 1.0,
                           thrust_limit: float = math.inf, torque_limit: float = math.inf,
                           strict: bool = True) -> Problem:
    """The paper's Example 2: backstepping with 12 gains on a quadrotor.

    Gains ``k1..k12`` pair up as (phi: k1, k2), (theta: k3, k4), (psi: k5, k6),
    (x: k7, k8), (y: k9, k10), (z: k11, k12); the paper gives no ranges, udviz's default
    is [0.5, 25] for each. References: a climbing circle ``x_d = 0.5 sin(pi t / 25)``,
    ``y_d = 0.5 cos(pi t / 25)``, ``z_d = t / 6``, ``psi_d = 0``. The paper does not give
    the initial state: udviz starts at rest on the reference, (x, y, z) = (0, 0.5, 0), level.
    Default horizon 50 s, RK4 at 0.005 s (at 0.01 s the attitude loops with gains near 25
    put ITAE off the exact integral by up to 0.3 %; at 0.005 s by under 0.05 %). Default
    cost: the sum of the ITAE of the six tracking errors (phi and theta against their
    command-filtered desired values, see :func:`udviz.control.backstepping_settings`).

    Parameters
    ----------
    ranges : mapping gain -> (low, high), optional
        Ranges replacing the defaults.
    horizon, dt : float
        Simulated time and RK4 step, s.
    index : {"ise", "iae", "itae", "itse"}
        Index summed over the six outputs.
    weights : mapping output -> float, optional
        Weights of ``phi, theta, psi, x, y, z`` (default 1).
    params : QuadrotorParams, optional
        Plant parameters (default OS4).
    radius, period, climb, filter_bandwidth, filter_damping, thrust_limit, torque_limit
        See :func:`udviz.control.backstepping_settings`.
    strict : bool
        Refuse gains outside the ranges.

    Returns
    -------
    Problem
    """
    horizon, dt = _check_time(horizon, dt)
    _check_rate("filter_bandwidth", filter_bandwidth, dt, 1.0)
    space = _space_with(QUADROTOR_RANGES, {}, ranges)
    settings = backstepping_settings(radius=radius, period=period, climb=climb,
                                     filter_bandwidth=filter_bandwidth,
                                     filter_damping=filter_damping,
                                     thrust_limit=thrust_limit, torque_limit=torque_limit)
    outputs = ("phi", "theta", "psi", "x", "y", "z")
    spec = _CostSpec.make(outputs, index, weights, None)
    x0 = np.zeros(16)
    x0[8] = radius
    bounds = np.array([math.pi / 2, 100.0, math.pi / 2, 100.0, math.pi, 100.0,
                       100.0, 100.0, 100.0, 100.0, 100.0, 100.0, math.pi, 1e3, math.pi, 1e3])
    options = {"problem": "quadrotor", "horizon": horizon, "dt": dt, "index": index,
               "weights": spec.weights, "radius": radius, "period": period, "climb": climb,
               "filter_bandwidth": filter_bandwidth, "filter_damping": filter_damping,
               "thrust_limit": thrust_limit, "torque_limit": torque_limit,
               "params": (params or QuadrotorParams()).__dict__}
    return _compiled_problem("quadrotor", "quadrotor_backstepping", space,
                             params or QuadrotorParams(), settings, x0, bounds, spec, dt=dt,
                             horizon=horizon, input_names=("U1", "U2", "U3", "U4"),
                             strict=strict, options=options)


def _numpy_rk4(rhs, x0, K, outputs, references, inputs, *, dt, horizon, bound, store):
    """Batched RK4 in numpy with the compiled simulator's metrics and divergence guard."""
    n_steps = round(horizon / dt)
    if not math.isclose(n_steps * dt, horizon, rel_tol=1e-9) or n_steps < 1:
        raise ValueError(f"horizon ({horizon} s) must be a whole number of steps dt ({dt} s)")
    runs, ny = K.shape[0], len(outputs)
    X = np.tile(x0, (runs, 1))
    alive = np.ones(runs, dtype=bool)
    metrics = np.zeros((runs, ny, len(METRICS)))

    def observe(t, X):
        y = np.column_stack([np.broadcast_to(f(t, X), (runs,)) for f in outputs])
        r = np.column_stack([np.broadcast_to(np.asarray(g(t), float), (runs,))
                             for g in references])
        return y, r

    y, r = observe(0.0, X)
    e_prev = r - y
    sign = np.where(e_prev < 0, -1.0, 1.0)
    metrics[:, :, 4] = -sign * e_prev
    metrics[:, :, 5] = np.abs(e_prev)
    m = n_steps + 1
    if store:
        ys, rs = np.full((runs, m, ny), np.nan), np.full((runs, m, ny), np.nan)
        us = np.full((runs, m, len(inputs)), np.nan)
        ys[:, 0], rs[:, 0] = y, r
    h2 = 0.5 * dt
    with np.errstate(all="ignore"):
        for i in range(n_steps):
            t = i * dt
            if store and inputs:
                us[alive, i] = np.column_stack([f(t, X, K) for f in inputs])[alive]
            k1 = rhs(t, X, K)
            k2 = rhs(t + h2, X + h2 * k1, K)
            k3 = rhs(t + h2, X + h2 * k2, K)
            k4 = rhs(t + dt, X + dt * k3, K)
            X = X + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            alive &= np.all(np.abs(X) <= bound, axis=1)  # NaN compares False
            t1 = t + dt
            y, r = observe(t1, X)
            e = r - y
            a0, a1 = np.abs(e_prev), np.abs(e)
            metrics[:, :, 0] += h2 * (e_prev**2 + e**2)
            metrics[:, :, 1] += h2 * (a0 + a1)
            metrics[:, :, 2] += h2 * (t * a0 + t1 * a1)
            metrics[:, :, 3] += h2 * (t * e_prev**2 + t1 * e**2)
            metrics[:, :, 4] = np.maximum(metrics[:, :, 4], -sign * e)
            metrics[:, :, 5] = np.maximum(metrics[:, :, 5], a1)
            e_prev = e
            if store:
                ys[alive, i + 1], rs[alive, i + 1] = y[alive], r[alive]
        if store and inputs:
            us[alive, n_steps] = np.column_stack([f(horizon, X, K) for f in inputs])[alive]
    metrics[:, :, 6] = e_prev
    metrics[:, :, 7:] = np.nan  # rise and settling times: only for built-in step problems
    metrics[~alive] = np.nan
    traj = (np.arange(m) * dt, ys, rs, us) if store else None
    return metrics, ~alive, traj
