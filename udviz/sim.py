"""Batched fixed-step simulation of the built-in closed loops (compiled with numba).

Every run of a batch is integrated independently with the classical fourth-order
Runge-Kutta method at a fixed step ``dt``, in parallel over the runs. Performance indices
are accumulated on the fly at every step (trapezoidal rule on the samples, the same rule as
:mod:`udviz.metrics`), so a batch of any size needs memory only for its gains and its
metrics; the batch is also processed in chunks. Full trajectories are kept only when
asked for (:func:`simulate_trajectories`).

Divergence guard: after each step, a run whose state is not finite or leaves its bound
(``|x_i| > bounds[i]``) is stopped and flagged; its metrics are NaN and the other runs go
on. No warning is raised.

Accumulated per output ``j`` (``METRICS``): ISE, IAE, ITAE, ITSE of ``e = r - y``, the
largest signed excursion past the reference in the initial step's direction
(``peak_excess``, for the overshoot), the largest ``|e|``, the final ``e``, and for step
responses the times at which ``y`` first reaches 10 % and 90 % of the initial step
``S = r(0) - y(0)`` and the 2 % settling time (last entry into ``|e| <= 0.02 |S|``,
``inf`` if outside at the end), all linearly interpolated between samples as in
:mod:`udviz.metrics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import literally, njit, prange

from udviz._parallel import PARALLEL_LOCK
from udviz.control import (
    helicopter_outputs,
    helicopter_pid_closed_loop,
    quadrotor_backstepping_closed_loop,
    quadrotor_init,
    quadrotor_outputs,
)

__all__ = ["KINDS", "METRICS", "Trajectories", "simulate_metrics", "simulate_trajectories",
           "warm_up"]

#: Closed loops the compiled simulator knows: name -> (kind id, states, inputs, outputs).
KINDS = {"helicopter_pid": (0, 8, 2, 2), "quadrotor_backstepping": (1, 16, 4, 6)}
#: Sizes of the gain, parameter and settings vectors each closed loop reads.
_SIZES = {"helicopter_pid": (6, 7, 9), "quadrotor_backstepping": (12, 6, 7)}
METRICS = ("ise", "iae", "itae", "itse", "peak_excess", "max_abs_error", "final_error",
           "t10", "t90", "settling_time")
#: Settling band, as a fraction of the initial step.
SETTLING_BAND = 0.02
_CHUNK = 4096


@njit(cache=True, nogil=True, error_model="numpy")
def _closed_loop(kind, t, x, K, p, c, dx, u):  # pragma: no cover - compiled
    if kind == 0:
        helicopter_pid_closed_loop(t, x, K, p, c, dx, u)
    else:
        quadrotor_backstepping_closed_loop(t, x, K, p, c, dx, u)


@njit(cache=True, nogil=True, error_model="numpy")
def _init(kind, x, K, p, c):  # pragma: no cover - compiled
    """Controller states that depend on the gains (the quadrotor's command filters)."""
    if kind == 1:
        quadrotor_init(0.0, x, K, p, c)


@njit(cache=True, nogil=True, error_model="numpy")
def _outputs(kind, t, x, c, y, r):  # pragma: no cover - compiled
    if kind == 0:
        helicopter_outputs(t, x, c, y, r)
    else:
        quadrotor_outputs(t, x, c, y, r)


@njit(cache=True, nogil=True, error_model="numpy")
def _crossings(m, t, dt, f0, f1, d0, d1):  # pragma: no cover - compiled
    """Update rise (10 %, 90 %) and settling times from the step between t and t + dt.

    ``f`` is the output as a fraction of the step, ``d`` the error over the step size.
    """
    if np.isnan(m[7]) and f1 >= 0.1:
        m[7] = t + (0.1 - f0) / (f1 - f0) * dt if f0 < 0.1 else t
    if np.isnan(m[8]) and f1 >= 0.9:
        m[8] = t + (0.9 - f0) / (f1 - f0) * dt if f0 < 0.9 else t
    band = SETTLING_BAND
    if d1 > band:
        m[9] = np.inf
    elif d0 > band:
        m[9] = t + (d0 - band) / (d0 - d1) * dt


@njit(cache=True, nogil=True, error_model="numpy")
def _run_one(kind, K, p, c, x0, dt, n_steps, bounds, n_in, n_out, metrics,
             store, ys, rs, us):  # pragma: no cover - compiled
    """Integrate one run; returns False if it diverged (metrics then NaN)."""
    nx = x0.shape[0]
    x = x0.copy()
    _init(kind, x, K, p, c)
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
    sign = np.empty(n_out)
    prev_e = np.empty(n_out)
    y0 = y.copy()
    prev_y = y.copy()
    step = np.empty(n_out)
    for j in range(n_out):
        e = r[j] - y[j]
        sign[j] = -1.0 if e < 0.0 else 1.0
        prev_e[j] = e
        step[j] = e
        for q in range(7):
            metrics[j, q] = 0.0
        metrics[j, 4] = -sign[j] * e
        metrics[j, 5] = abs(e)
        metrics[j, 7] = np.nan
        metrics[j, 8] = np.nan
        metrics[j, 9] = np.inf if e != 0.0 else np.nan
        if store:
            ys[0, j] = y[j]
            rs[0, j] = r[j]
    h2 = 0.5 * dt
    for i in range(n_steps):
        t = i * dt
        _closed_loop(kind, t, x, K, p, c, k1, u)
        if store:
            for q in range(n_in):
                us[i, q] = u[q]
        for q in range(nx):
            xs[q] = x[q] + h2 * k1[q]
        _closed_loop(kind, t + h2, xs, K, p, c, k2, ut)
        for q in range(nx):
            xs[q] = x[q] + h2 * k2[q]
        _closed_loop(kind, t + h2, xs, K, p, c, k3, ut)
        for q in range(nx):
            xs[q] = x[q] + dt * k3[q]
        _closed_loop(kind, t + dt, xs, K, p, c, k4, ut)
        bad = False
        for q in range(nx):
            x[q] += dt / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
            if not (abs(x[q]) <= bounds[q]):  # also catches NaN
                bad = True
        if bad:
            metrics[:, :] = np.nan
            if store:
                ys[i + 1:, :] = np.nan
                rs[i + 1:, :] = np.nan
                us[i:, :] = np.nan
            return False
        t1 = t + dt
        _outputs(kind, t1, x, c, y, r)
        for j in range(n_out):
            e = r[j] - y[j]
            a0, a1 = abs(prev_e[j]), abs(e)
            metrics[j, 0] += h2 * (prev_e[j] * prev_e[j] + e * e)
            metrics[j, 1] += h2 * (a0 + a1)
            metrics[j, 2] += h2 * (t * a0 + t1 * a1)
            metrics[j, 3] += h2 * (t * prev_e[j] * prev_e[j] + t1 * e * e)
            if -sign[j] * e > metrics[j, 4]:
                metrics[j, 4] = -sign[j] * e
            if a1 > metrics[j, 5]:
                metrics[j, 5] = a1
            if step[j] != 0.0:
                _crossings(metrics[j], t, dt, (prev_y[j] - y0[j]) / step[j],
                           (y[j] - y0[j]) / step[j], a0 / abs(step[j]), a1 / abs(step[j]))
            prev_e[j] = e
            prev_y[j] = y[j]
            if store:
                ys[i + 1, j] = y[j]
                rs[i + 1, j] = r[j]
    for j in range(n_out):
        metrics[j, 6] = prev_e[j]
    if store:
        _closed_loop(kind, n_steps * dt, x, K, p, c, k1, u)
        for q in range(n_in):
            us[n_steps, q] = u[q]
    return True


@njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def _run_batch(kind, K, p, c, x0, dt, n_steps, bounds, n_in, n_out, metrics,
               diverged):  # pragma: no cover - compiled
    literally(kind)  # one specialisation per closed loop: the other's branch is pruned
    dummy = np.empty((1, 1))
    for run in prange(K.shape[0]):
        ok = _run_one(kind, K[run], p, c, x0, dt, n_steps, bounds, n_in, n_out,
                      metrics[run], False, dummy, dummy, dummy)
        diverged[run] = not ok


def _check(kind: str, K: np.ndarray, x0: np.ndarray, bounds: np.ndarray, dt: float,
           horizon: float, params: np.ndarray,
           settings: np.ndarray) -> tuple[int, int, int, int, int]:
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {sorted(KINDS)}, got {kind!r}")
    kid, nx, nu, ny = KINDS[kind]
    ns, npar, nset = _SIZES[kind]
    if K.ndim != 2 or K.shape[1] != ns:
        raise ValueError(f"K must have shape (runs, {ns}) for {kind}, got {K.shape}")
    if params.shape != (npar,) or settings.shape != (nset,):
        raise ValueError(f"params and settings must have shapes ({npar},) and ({nset},) for "
                         f"{kind}, got {params.shape} and {settings.shape}")
    if x0.shape != (nx,) or bounds.shape != (nx,):
        raise ValueError(f"x0 and bounds must have shape ({nx},) for {kind}, "
                         f"got {x0.shape} and {bounds.shape}")
    if K.ndim != 2:
        raise ValueError(f"K must be a 2-D array (runs, gains), got shape {K.shape}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite time step > 0 s, got {dt}")
    if not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be finite and > 0 s, got {horizon}")
    n_steps = round(horizon / dt)
    if n_steps < 1 or not math.isclose(n_steps * dt, horizon, rel_tol=1e-9):
        raise ValueError(f"horizon ({horizon} s) must be a whole number of steps dt ({dt} s)")
    return kid, nu, ny, n_steps, nx


def simulate_metrics(kind: str, K: np.ndarray, params: np.ndarray, settings: np.ndarray,
                     x0: np.ndarray, bounds: np.ndarray, *, dt: float,
                     horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """Simulate a batch and return its accumulated metrics.

    Parameters
    ----------
    kind : str
        A key of :data:`KINDS`.
    K : numpy.ndarray, shape (runs, gains)
        One gain vector per run.
    params, settings : numpy.ndarray
        Plant parameters (``as_array()``) and controller settings.
    x0, bounds : numpy.ndarray, shape (states,)
        Initial closed-loop state and the divergence bound of each state.
    dt, horizon : float
        Time step and horizon, seconds; the horizon is a whole number of steps.

    Returns
    -------
    metrics : numpy.ndarray, shape (runs, outputs, len(METRICS))
        NaN for diverged runs.
    diverged : numpy.ndarray of bool, shape (runs,)
    """
    K, params, settings, x0, bounds = (np.ascontiguousarray(a, dtype=np.float64)
                                       for a in (K, params, settings, x0, bounds))
    kid, nu, ny, n_steps, _ = _check(kind, K, x0, bounds, dt, horizon, params, settings)
    runs = K.shape[0]
    metrics = np.empty((runs, ny, len(METRICS)))
    diverged = np.zeros(runs, dtype=np.bool_)
    for a in range(0, runs, _CHUNK):  # chunks keep the working set bounded
        b = min(a + _CHUNK, runs)
        with PARALLEL_LOCK:  # numba's parallel layers are not all safe for concurrent launches
            _run_batch(kid, K[a:b], params, settings, x0, dt, n_steps, bounds, nu, ny,
                       metrics[a:b], diverged[a:b])
    return metrics, diverged


@dataclass(frozen=True)
class Trajectories:
    """Full trajectories of a few runs.

    Attributes
    ----------
    t : numpy.ndarray, shape (m,)
        Sample times, s.
    outputs, references : numpy.ndarray, shape (runs, m, outputs)
        Outputs and their references (NaN after a run diverged).
    inputs : numpy.ndarray, shape (runs, m, inputs)
        Plant inputs at each sample.
    output_names, input_names : tuple of str
    diverged : numpy.ndarray of bool, shape (runs,)
    """

    t: np.ndarray
    outputs: np.ndarray
    references: np.ndarray
    inputs: np.ndarray
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    diverged: np.ndarray

    def frame(self, run: int = 0):
        """One run as a DataFrame indexed by time: outputs, ``<name>_ref`` and inputs."""
        import pandas as pd

        data = {}
        for j, name in enumerate(self.output_names):
            data[name] = self.outputs[run, :, j]
            data[f"{name}_ref"] = self.references[run, :, j]
        for j, name in enumerate(self.input_names):
            data[name] = self.inputs[run, :, j]
        return pd.DataFrame(data, index=pd.Index(self.t, name="t"))


def simulate_trajectories(kind: str, K: np.ndarray, params: np.ndarray, settings: np.ndarray,
                          x0: np.ndarray, bounds: np.ndarray, *, dt: float, horizon: float,
                          output_names: tuple[str, ...], input_names: tuple[str, ...],
                          max_runs: int = 1000) -> Trajectories:
    """Simulate a few runs and keep every sample (see :func:`simulate_metrics`)."""
    K, params, settings, x0, bounds = (np.ascontiguousarray(a, dtype=np.float64)
                                       for a in (K, params, settings, x0, bounds))
    kid, nu, ny, n_steps, _ = _check(kind, K, x0, bounds, dt, horizon, params, settings)
    if K.shape[0] > max_runs:
        raise ValueError(f"K has {K.shape[0]} runs; trajectories are kept for at most "
                         f"{max_runs} (use evaluate for metrics of large batches)")
    runs, m = K.shape[0], n_steps + 1
    ys = np.empty((runs, m, ny))
    rs = np.empty((runs, m, ny))
    us = np.empty((runs, m, nu))
    diverged = np.zeros(runs, dtype=bool)
    metrics = np.empty((ny, len(METRICS)))
    for run in range(runs):
        diverged[run] = not _run_one(kid, K[run], params, settings, x0, dt, n_steps, bounds,
                                     nu, ny, metrics, True, ys[run], rs[run], us[run])
    return Trajectories(np.arange(m) * dt, ys, rs, us, tuple(output_names),
                        tuple(input_names), diverged)


def warm_up() -> None:
    """Compile every kernel once so that later processes load them from numba's cache.

    ``make`` runs it after installing; without it the first call in a fresh install
    compiles (several seconds).
    """
    from udviz.problems import helicopter_pid, quadrotor_backstepping

    for problem in (helicopter_pid(), quadrotor_backstepping(horizon=0.01)):
        K = problem.space.scale(np.full((2, problem.space.s), 0.5))
        problem.evaluate(K)
        problem.simulate(K[:1])
