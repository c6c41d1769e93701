"""Batched RK4 in numpy for a user's closed-loop right-hand side.

The same scheme as the compiled simulator (:mod:`udviz.sim.compiled`): classical RK4 at a
fixed step, the divergence guard ``|x| <= bound`` after each step, and every metric
accumulated at each step by :func:`udviz.metrics.acc_step_batch`.

Every value the user's callables return is checked at every call: the right-hand side
must return real numbers of shape exactly (runs, states), each output and input (runs,)
and each reference a real number; anything else (a shape numpy would broadcast, a
complex or non-numeric value, a numpy masked array) raises :class:`ValueError` naming
the callable, the shape
and dtype it returned and the shape expected. Non-finite values are not errors: they make
the run diverge.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from udviz._validation import check_steps
from udviz.metrics import N_ACC, RISE_LEVELS, SETTLING_BAND, acc_start_batch, acc_step_batch

__all__ = ["simulate_rhs"]


def _real(value: object, what: str, shape: tuple[int, ...], label: str = "") -> np.ndarray:
    """``value`` as an array after checking it holds real numbers of shape ``shape``.

    A numpy masked array is refused: its mask would be ignored.
    """
    if isinstance(value, np.ma.MaskedArray):
        raise ValueError(f"{what} must return a plain array, got a numpy masked array "
                         f"({int(np.ma.count_masked(value))} masked values) of shape "
                         f"{np.shape(value)}; fill the masked entries (or return NaN to "
                         "mark a run diverged)")
    arr = np.asarray(value)
    if arr.shape != shape or arr.dtype.kind not in "iuf":
        kind = {"c": "complex", "b": "boolean"}.get(arr.dtype.kind, "non-numeric")
        got = (f"shape {arr.shape}" if arr.dtype.kind in "iuf"
               else f"{kind} values (dtype {arr.dtype}) of shape {arr.shape}")
        want = ("a real number (shape ())" if shape == ()
                else f"real numbers of shape {label} = {shape}")
        raise ValueError(f"{what} must return {want}, got {got}")
    return arr


def simulate_rhs(rhs: Callable, x0: np.ndarray, K: np.ndarray,
                 outputs: Sequence[Callable], references: Sequence[Callable],
                 inputs: Sequence[Callable], *, dt: float, horizon: float, bound: float,
                 store: bool, output_names: Sequence[str] | None = None,
                 input_names: Sequence[str] | None = None,
                 ) -> tuple[np.ndarray, np.ndarray, tuple | None]:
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
    output_names, input_names : sequences of str, optional
        Names of the outputs and inputs, for messages (default: their positions).

    Returns
    -------
    acc : numpy.ndarray, shape (runs, outputs, udviz.metrics.N_ACC)
        Accumulator rows (NaN for diverged runs).
    diverged : numpy.ndarray of bool, shape (runs,)
    samples : (t, outputs, references, inputs) or None
        With ``store``: arrays shaped like :class:`~udviz.sim.Trajectories`' fields.

    Raises
    ------
    ValueError
        If a callable returns a value of the wrong shape or type (see the module's text).
    """
    horizon, dt, n_steps = check_steps(horizon, dt)
    runs, ny = K.shape[0], len(outputs)
    X = np.tile(x0, (runs, 1))
    x_shape, run_shape = X.shape, (runs,)
    y_names = list(output_names) if output_names is not None else list(range(ny))
    u_names = list(input_names) if input_names is not None else list(range(len(inputs)))
    y_what = [f"outputs[{n!r}](t, X)" for n in y_names]
    r_what = [f"references[{n!r}](t)" for n in y_names]
    u_what = [f"inputs[{n!r}](t, X, K)" for n in u_names]

    def f(t: float, X: np.ndarray) -> np.ndarray:
        return _real(rhs(t, X, K), "rhs(t, X, K)", x_shape, "(runs, states)")

    def u_at(t: float, X: np.ndarray) -> np.ndarray:
        return np.column_stack([_real(g(t, X, K), w, run_shape, "(runs,)")
                                for g, w in zip(inputs, u_what, strict=True)])
    alive = np.ones(runs, dtype=bool)
    acc = np.empty((runs, ny, N_ACC))
    low, high = RISE_LEVELS

    def observe(t: float, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y = np.column_stack([_real(g(t, X), w, run_shape, "(runs,)")
                             for g, w in zip(outputs, y_what, strict=True)])
        r = np.column_stack([np.broadcast_to(_real(g(t), w, ()), run_shape)
                             for g, w in zip(references, r_what, strict=True)])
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
                us[alive, i] = u_at(t, X)[alive]
            k1 = f(t, X)
            k2 = f(t + h2, X + h2 * k1)
            k3 = f(t + h2, X + h2 * k2)
            k4 = f(t + dt, X + dt * k3)
            X = X + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            alive &= np.all(np.abs(X) <= bound, axis=1)  # NaN compares False
            y1, r1 = observe(t + dt, X)
            acc_step_batch(acc, t, dt, y, r, y1, r1, low, high, SETTLING_BAND)
            y, r = y1, r1
            if store:
                ys[alive, i + 1], rs[alive, i + 1] = y[alive], r[alive]
        if store and inputs:
            us[alive, n_steps] = u_at(horizon, X)[alive]
    acc[~alive] = np.nan
    samples = (np.arange(m) * dt, ys, rs, us) if store else None
    return acc, ~alive, samples
