"""Batched fixed-step simulation of the built-in closed loops (compiled with numba).

Every run of a batch is integrated independently with the classical fourth-order
Runge-Kutta method at a fixed step ``dt``, in parallel over the runs. Performance indices
are accumulated on the fly at every step by :func:`udviz.metrics.acc_step` (the same code
as every other path), so a batch of any size needs memory only for its gains and its
metrics; the batch is also processed in chunks. Full trajectories are kept only when
asked for (:func:`simulate_trajectories`).

Divergence guard: after each step, a run whose state is not finite or leaves its bound
(``|x_i| > bounds[i]``) is stopped and flagged; its metrics are NaN and the other runs go
on. No warning is raised.

The closed loops it knows are listed once, in :data:`LOOPS` (sizes of their arrays and
their default parameters); numba's cache needs the loops' compiled functions named in
``_run_one`` and the two small dispatchers ``_init`` and ``_outputs``.

Plant parameters may differ from run to run (``params`` of shape (runs, params)): runs on
plant variants are one flat batch. The controller's model parameters (``model``, what a
model-based law such as backstepping cancels with) are the same for every run: a
controller is built from the nominal model, whatever the plant it meets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import literally, njit, prange, typeof

from udviz._parallel import PARALLEL_LOCK
from udviz._validation import check_choice, check_gain_matrix, check_steps
from udviz.control import (
    backstepping_settings,
    helicopter_outputs,
    helicopter_pid_closed_loop,
    pid_settings,
    quadrotor_backstepping_closed_loop,
    quadrotor_init,
    quadrotor_outputs,
)
from udviz.metrics import ACCUMULATED, N_ACC, RISE_LEVELS, SETTLING_BAND, acc_start, acc_step
from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.sim.response import Trajectories

__all__ = ["LOOPS", "METRICS", "CompiledLoop", "simulate_metrics",
           "simulate_trajectories", "warm_up"]


@dataclass(frozen=True)
class CompiledLoop:
    """A closed loop of the compiled simulator: its id and the sizes of what it reads.

    Attributes
    ----------
    kid : int
        Its branch in the dispatchers.
    states, inputs, outputs : int
        Closed-loop states, plant inputs, outputs (each with a reference).
    gains, params, settings : int
        Lengths of the gain vector, the plant parameters (``as_array()``) and the
        controller settings.
    defaults : callable
        ``defaults() -> (params, settings)``: default arrays (for :func:`warm_up`).
    """

    kid: int
    states: int
    inputs: int
    outputs: int
    gains: int
    params: int
    settings: int
    defaults: Callable[[], tuple[np.ndarray, np.ndarray]]


#: The closed loops the compiled simulator knows, by name.
LOOPS: dict[str, CompiledLoop] = {
    "helicopter_pid": CompiledLoop(0, 8, 2, 2, 6, 7, 9,
                                   lambda: (HelicopterParams().as_array(), pid_settings())),
    "quadrotor_backstepping": CompiledLoop(
        1, 16, 4, 6, 12, 6, 7, lambda: (QuadrotorParams().as_array(), backstepping_settings())),
}
#: What :func:`simulate_metrics` returns per output (:data:`udviz.metrics.ACCUMULATED`).
METRICS = ACCUMULATED
_CHUNK = 4096
_LOW, _HIGH = RISE_LEVELS
_BAND = SETTLING_BAND


@njit(cache=True, nogil=True, error_model="numpy")
def _init(kind, x, K, pm, c):  # pragma: no cover - compiled
    """Controller states that depend on the gains (the quadrotor's command filters)."""
    if kind == 1:
        quadrotor_init(0.0, x, K, pm, c)


@njit(cache=True, nogil=True, error_model="numpy")
def _outputs(kind, t, x, c, y, r):  # pragma: no cover - compiled
    if kind == 0:
        helicopter_outputs(t, x, c, y, r)
    else:
        quadrotor_outputs(t, x, c, y, r)


@njit(cache=True, nogil=True, error_model="numpy")
def _run_one(kind, K, p, pm, c, x0, dt, n_steps, bounds, n_in, n_out, acc,
             store, ys, rs, us):  # pragma: no cover - compiled
    """Integrate one run; returns False if it diverged (metrics then NaN).

    ``p`` are the plant's parameters, ``pm`` those of the controller's model. Each call
    of the closed loop branches on ``kind`` where it is made: through a dispatching
    function (or a stage loop with one call) the compiled run is about twice as slow.
    """
    nx = x0.shape[0]
    x = x0.copy()
    _init(kind, x, K, pm, c)
    xs = np.empty(nx)
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    u = np.empty(n_in)
    ut = np.empty(n_in)
    y = np.empty(n_out)
    r = np.empty(n_out)
    _outputs(kind, 0.0, x, c, y, r)
    prev_y = y.copy()
    prev_r = r.copy()
    for j in range(n_out):
        acc_start(acc[j], y[j], r[j])
        if store:
            ys[0, j] = y[j]
            rs[0, j] = r[j]
    h2 = 0.5 * dt
    heli = kind == 0
    for i in range(n_steps):
        t = i * dt
        if heli:
            helicopter_pid_closed_loop(t, x, K, p, pm, c, k1, u)
        else:
            quadrotor_backstepping_closed_loop(t, x, K, p, pm, c, k1, u)
        if store:
            for q in range(n_in):
                us[i, q] = u[q]
        for q in range(nx):
            xs[q] = x[q] + h2 * k1[q]
        if heli:
            helicopter_pid_closed_loop(t + h2, xs, K, p, pm, c, k2, ut)
        else:
            quadrotor_backstepping_closed_loop(t + h2, xs, K, p, pm, c, k2, ut)
        for q in range(nx):
            xs[q] = x[q] + h2 * k2[q]
        if heli:
            helicopter_pid_closed_loop(t + h2, xs, K, p, pm, c, k3, ut)
        else:
            quadrotor_backstepping_closed_loop(t + h2, xs, K, p, pm, c, k3, ut)
        for q in range(nx):
            xs[q] = x[q] + dt * k3[q]
        if heli:
            helicopter_pid_closed_loop(t + dt, xs, K, p, pm, c, k4, ut)
        else:
            quadrotor_backstepping_closed_loop(t + dt, xs, K, p, pm, c, k4, ut)
        bad = False
        for q in range(nx):
            x[q] += dt / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
            if not (abs(x[q]) <= bounds[q]):  # also catches NaN
                bad = True
        if bad:
            acc[:, :] = np.nan
            if store:
                ys[i + 1:, :] = np.nan
                rs[i + 1:, :] = np.nan
                us[i:, :] = np.nan
            return False
        _outputs(kind, t + dt, x, c, y, r)
        for j in range(n_out):
            acc_step(acc[j], t, dt, prev_y[j], prev_r[j], y[j], r[j], _LOW, _HIGH, _BAND)
            prev_y[j] = y[j]
            prev_r[j] = r[j]
            if store:
                ys[i + 1, j] = y[j]
                rs[i + 1, j] = r[j]
    if store:
        if heli:
            helicopter_pid_closed_loop(n_steps * dt, x, K, p, pm, c, k1, u)
        else:
            quadrotor_backstepping_closed_loop(n_steps * dt, x, K, p, pm, c, k1, u)
        for q in range(n_in):
            us[n_steps, q] = u[q]
    return True


@njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def _run_batch(kind, K, P, pm, c, x0, dt, n_steps, bounds, n_in, n_out, acc,
               diverged):  # pragma: no cover - compiled
    """Every run of ``K`` on its plant ``P[run]``, the controller's model ``pm``."""
    literally(kind)  # one specialisation per closed loop: the other's branch is pruned
    dummy = np.empty((1, 1))
    for run in prange(K.shape[0]):
        ok = _run_one(kind, K[run], P[run], pm, c, x0, dt, n_steps, bounds, n_in, n_out,
                      acc[run], False, dummy, dummy, dummy)
        diverged[run] = not ok


def _kernel(kid: int, args: tuple) -> Any:
    """The compiled ``_run_batch`` for closed loop ``kid`` and these argument types, or None.

    ``literally`` makes numba's dispatcher retype every call (its first, non-literal
    attempt fails on purpose), which costs milliseconds a call; the compiled overload for
    the literal signature is looked up once per argument types and called directly.
    """
    types = tuple(typeof(a) for a in args)
    entry = _KERNELS.get((kid, types))
    if entry is None:
        for sig, cres in _run_batch.overloads.items():
            if getattr(sig[0], "literal_value", None) == kid and tuple(sig[1:]) == types:
                entry = _KERNELS[kid, types] = cres.entry_point
                break
    return entry


_KERNELS: dict[tuple[int, tuple], Any] = {}


def _check(kind: str, K: object, x0: np.ndarray, bounds: np.ndarray, dt: float,
           horizon: float, params: np.ndarray, settings: np.ndarray,
           model: np.ndarray | None) -> tuple[CompiledLoop, np.ndarray, int, np.ndarray,
                                               np.ndarray]:
    """Checked loop, gains, steps, per-run plant parameters (runs, params) and model."""
    loop = LOOPS[check_choice("kind", kind, tuple(LOOPS))]
    K = check_gain_matrix(K, loop.gains)
    runs = K.shape[0]
    if params.shape not in ((loop.params,), (runs, loop.params)):
        raise ValueError(f"params must have shape ({loop.params},) or (runs, {loop.params}) "
                         f"= ({runs}, {loop.params}) for {kind}, got {params.shape}")
    if model is None:
        if params.ndim == 2:
            raise ValueError("model (the controller's parameters) must be given when params "
                             "differ from run to run")
        model = params
    model = np.array(model, dtype=np.float64, order="C")
    if model.shape != (loop.params,) or not np.all(np.isfinite(model)):
        raise ValueError(f"model must be {loop.params} finite numbers for {kind}, got "
                         f"shape {model.shape}")
    if settings.shape != (loop.settings,):
        raise ValueError(f"settings must have shape ({loop.settings},) for {kind}, got "
                         f"{settings.shape}")
    if x0.shape != (loop.states,) or bounds.shape != (loop.states,):
        raise ValueError(f"x0 and bounds must have shape ({loop.states},) for {kind}, "
                         f"got {x0.shape} and {bounds.shape}")
    _, _, n_steps = check_steps(horizon, dt)
    # a writable C copy: a read-only view would be a second numba specialisation
    P = np.array(np.broadcast_to(params, (runs, loop.params)), dtype=np.float64, order="C")
    return loop, K, n_steps, P, model


def _arrays(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    return tuple(np.ascontiguousarray(a, dtype=np.float64) for a in arrays)


def simulate_metrics(kind: str, K: np.ndarray, params: np.ndarray, settings: np.ndarray,
                     x0: np.ndarray, bounds: np.ndarray, *, dt: float, horizon: float,
                     model: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Simulate a batch and return its accumulated metrics.

    Parameters
    ----------
    kind : str
        A key of :data:`LOOPS`.
    K : numpy.ndarray, shape (runs, gains)
        One gain vector per run.
    params : numpy.ndarray, shape (params,) or (runs, params)
        Plant parameters (``as_array()``), the same for every run or one row per run.
    settings : numpy.ndarray
        Controller settings.
    x0, bounds : numpy.ndarray, shape (states,)
        Initial closed-loop state and the divergence bound of each state.
    dt, horizon : float
        Time step and horizon, seconds; the horizon is a whole number of steps.
    model : numpy.ndarray, shape (params,), optional
        The parameters the controller is built from (a model-based law cancels them);
        default ``params`` (then 1-D): the controller knows the plant.

    Returns
    -------
    metrics : numpy.ndarray, shape (runs, outputs, udviz.metrics.N_ACC)
        Accumulator rows; their first ``len(METRICS)`` entries are :data:`METRICS`
        (:func:`udviz.metrics.columns` turns them into result columns). NaN for diverged
        runs.
    diverged : numpy.ndarray of bool, shape (runs,)
    """
    params, settings, x0, bounds = _arrays(params, settings, x0, bounds)
    loop, K, n_steps, P, model = _check(kind, K, x0, bounds, dt, horizon, params, settings,
                                        model)
    runs = K.shape[0]
    acc = np.empty((runs, loop.outputs, N_ACC))
    diverged = np.zeros(runs, dtype=np.bool_)
    for a in range(0, runs, _CHUNK):  # chunks keep the working set bounded
        b = min(a + _CHUNK, runs)
        args = (K[a:b], P[a:b], model, settings, x0, float(dt), n_steps, bounds, loop.inputs,
                loop.outputs, acc[a:b], diverged[a:b])
        with PARALLEL_LOCK:  # numba's parallel layers are not all safe for concurrent launches
            kernel = _kernel(loop.kid, args)
            if kernel is None:  # the first call compiles (or loads) the specialisation
                _run_batch(loop.kid, *args)
            else:
                kernel(loop.kid, *args)
    return acc, diverged


def simulate_trajectories(kind: str, K: np.ndarray, params: np.ndarray, settings: np.ndarray,
                          x0: np.ndarray, bounds: np.ndarray, *, dt: float, horizon: float,
                          output_names: tuple[str, ...], input_names: tuple[str, ...],
                          output_units: tuple[str, ...] | None = None,
                          input_units: tuple[str, ...] | None = None,
                          max_runs: int = 1000,
                          model: np.ndarray | None = None) -> Trajectories:
    """Simulate a few runs and keep every sample (see :func:`simulate_metrics`)."""
    params, settings, x0, bounds = _arrays(params, settings, x0, bounds)
    loop, K, n_steps, P, model = _check(kind, K, x0, bounds, dt, horizon, params, settings,
                                        model)
    if K.shape[0] > max_runs:
        raise ValueError(f"K has {K.shape[0]} runs; trajectories are kept for at most "
                         f"{max_runs} (use evaluate for metrics of large batches)")
    runs, m, ny, nu = K.shape[0], n_steps + 1, loop.outputs, loop.inputs
    ys = np.empty((runs, m, ny))
    rs = np.empty((runs, m, ny))
    us = np.empty((runs, m, nu))
    diverged = np.zeros(runs, dtype=bool)
    acc = np.empty((ny, N_ACC))
    for run in range(runs):
        diverged[run] = not _run_one(loop.kid, K[run], P[run], model, settings, x0, dt,
                                     n_steps, bounds, nu, ny, acc, True, ys[run], rs[run],
                                     us[run])
    return Trajectories(np.arange(m) * dt, ys, rs, us, tuple(output_names),
                        tuple(input_names), diverged, output_units=output_units,
                        input_units=input_units)


def warm_up() -> None:
    """Compile every kernel once so that later processes load them from numba's cache.

    ``make`` runs it after installing; without it the first call in a fresh install
    compiles (several seconds).
    """
    from udviz.metrics import step_info
    from udviz.sim.rhs import simulate_rhs

    for kind, loop in LOOPS.items():
        params, settings = loop.defaults()
        K = np.full((2, loop.gains), 0.5)
        x0, bounds = np.zeros(loop.states), np.full(loop.states, 1e9)
        simulate_metrics(kind, K, params, settings, x0, bounds, dt=0.01, horizon=0.02)
        simulate_trajectories(kind, K[:1], params, settings, x0, bounds, dt=0.01,
                              horizon=0.02, output_names=("y",) * loop.outputs,
                              input_names=("u",) * loop.inputs)
    t = np.linspace(0.0, 1.0, 5)
    step_info(t, 1.0 - np.exp(-t), 1.0)
    simulate_rhs(lambda t, X, K: -X, np.zeros(1), np.ones((2, 1)), [lambda t, X: X[:, 0]],
                 [lambda t: 1.0], [], dt=0.1, horizon=0.2, bound=1e6, store=False)
