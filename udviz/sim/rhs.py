"""Batched RK4 in numpy for a user's closed-loop right-hand side.

The same scheme as the compiled simulator (:mod:`udviz.sim.compiled`): classical RK4 at a
fixed step, the divergence guard ``|x| <= bound`` after each step, and every metric
accumulated at each step by :func:`udviz.metrics.acc_step_batch`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from udviz._validation import check_steps
from udviz.metrics import N_ACC, RISE_LEVELS, SETTLING_BAND, acc_start_batch, acc_step_batch

__all__ = ["simulate_rhs"]


def simulate_rhs(rhs: Callable, x0: np.ndarray, K: np.ndarray,
                 outputs: Sequence[Callable], references: Sequence[Callable],
                 inputs: Sequence[Callable], *, dt: float, horizon: float, bound: float,
                 store: bool) -> tuple[np.ndarray, np.ndarray, tuple | None]:
    """Integrate ``dX/dt = rhs(t, X, K)`` for every row of ``K`` at once.

    Parameters
    ----------
    rhs : callable
        ``rhs(t, X, K) -> dX`` with ``X`` of shape (runs, states).
    x0 : numpy.ndarray, shape (states,)
        Initial state of every run.
    K : numpy.ndarray, shape (runs, s)
        Gains.
    outputs, references, inputs : sequences of callables
        ``y(t, X) -> (runs,)``, ``r(t) -> float`` and ``u(t, X, K) -> (runs,)``.
    dt, horizon : float
        Step and horizon, s (a whole number of steps).
    bound : float
        Divergence bound on ``|x|``.
    store : bool
        Keep every sample.

    Returns
    -------
    acc : numpy.ndarray, shape (runs, outputs, udviz.metrics.N_ACC)
        Accumulator rows (NaN for diverged runs).
    diverged : numpy.ndarray of bool, shape (runs,)
    samples : (t, outputs, references, inputs) or None
        With ``store``: arrays shaped like :class:`~udviz.sim.Trajectories`' fields.
    """
    horizon, dt, n_steps = check_steps(horizon, dt)
    runs, ny = K.shape[0], len(outputs)
    X = np.tile(x0, (runs, 1))
    alive = np.ones(runs, dtype=bool)
    acc = np.empty((runs, ny, N_ACC))
    low, high = RISE_LEVELS

    def observe(t: float, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y = np.column_stack([np.broadcast_to(f(t, X), (runs,)) for f in outputs])
        r = np.column_stack([np.broadcast_to(np.asarray(g(t), float), (runs,))
                             for g in references])
        return np.ascontiguousarray(y, dtype=float), np.ascontiguousarray(r, dtype=float)

    y, r = observe(0.0, X)
    acc_start_batch(acc, y, r)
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
            y1, r1 = observe(t + dt, X)
            acc_step_batch(acc, t, dt, y, r, y1, r1, low, high, SETTLING_BAND)
            y, r = y1, r1
            if store:
                ys[alive, i + 1], rs[alive, i + 1] = y[alive], r[alive]
        if store and inputs:
            us[alive, n_steps] = np.column_stack([f(horizon, X, K) for f in inputs])[alive]
    acc[~alive] = np.nan
    samples = (np.arange(m) * dt, ys, rs, us) if store else None
    return acc, ~alive, samples
