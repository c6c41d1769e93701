"""Performance indices of sampled responses, on batches.

Every function takes a time vector ``t`` of shape (m,) and signals of shape (runs, m) (a
single response of shape (m,) also works and gives scalars) and returns one value per run.
Integrals use the trapezoidal rule on the samples. A run whose samples contain NaN (for
example one stopped by the simulator's divergence guard) gets NaN, silently.

Step-response metrics (:func:`overshoot`, :func:`rise_time`, :func:`settling_time`) measure
the step from the initial output ``y[:, 0]`` to the reference ``r`` (a constant per run).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "iae",
    "ise",
    "itae",
    "itse",
    "overshoot",
    "peak",
    "rise_time",
    "settling_time",
    "steady_state_error",
    "step_info",
]


def _prepare(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    single = y.ndim == 1
    y2 = y[None, :] if single else y
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be a 1-D array of at least 2 samples, got shape {t.shape}")
    if y2.ndim != 2 or y2.shape[1] != t.size:
        raise ValueError(f"signal must have shape (runs, {t.size}) to match t, got {y.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("t must be finite and strictly increasing")
    return t, y2, single


def _out(values: np.ndarray, single: bool) -> np.ndarray | float:
    return float(values[0]) if single else values


def _integral(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    dt = np.diff(t)
    return np.sum(0.5 * (f[:, 1:] + f[:, :-1]) * dt, axis=1)


def ise(t: np.ndarray, e: np.ndarray) -> np.ndarray | float:
    """Integral of squared error, ``int e^2 dt``.

    Parameters
    ----------
    t : array_like, shape (m,)
        Sample times, seconds, strictly increasing.
    e : array_like, shape (runs, m) or (m,)
        Error samples.

    Returns
    -------
    numpy.ndarray or float
        One value per run (a float for a single signal).
    """
    t, e, single = _prepare(t, e)
    return _out(_integral(t, e * e), single)


def iae(t: np.ndarray, e: np.ndarray) -> np.ndarray | float:
    """Integral of absolute error, ``int |e| dt`` (see :func:`ise` for the arguments)."""
    t, e, single = _prepare(t, e)
    return _out(_integral(t, np.abs(e)), single)


def itae(t: np.ndarray, e: np.ndarray) -> np.ndarray | float:
    """Integral of time-weighted absolute error, ``int t |e| dt`` (the paper's eq. 7)."""
    t, e, single = _prepare(t, e)
    return _out(_integral(t, t * np.abs(e)), single)


def itse(t: np.ndarray, e: np.ndarray) -> np.ndarray | float:
    """Integral of time-weighted squared error, ``int t e^2 dt``."""
    t, e, single = _prepare(t, e)
    return _out(_integral(t, t * e * e), single)


def _step(y: np.ndarray, r: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    r = np.broadcast_to(np.asarray(r, dtype=float), (y.shape[0],))
    y0 = y[:, 0]
    return r, r - y0


def peak(t: np.ndarray, y: np.ndarray, r: np.ndarray | float) -> np.ndarray | float:
    """Largest excursion of the output in the step's direction (the peak value)."""
    t, y, single = _prepare(t, y)
    r, size = _step(y, r)
    sign = np.where(size < 0, -1.0, 1.0)
    with np.errstate(invalid="ignore"):
        out = sign * np.max(sign[:, None] * y, axis=1)
    return _out(out, single)


def overshoot(t: np.ndarray, y: np.ndarray, r: np.ndarray | float) -> np.ndarray | float:
    """Percent overshoot: ``100 max(0, peak - r) / |r - y0|`` in the step's direction.

    Parameters
    ----------
    t : array_like, shape (m,)
        Sample times, seconds.
    y : array_like, shape (runs, m) or (m,)
        Output samples; ``y[:, 0]`` is the initial value.
    r : float or array_like, shape (runs,)
        Constant reference.

    Returns
    -------
    numpy.ndarray or float
        Overshoot in percent (0 if the output never passes the reference; NaN for a zero
        step or a run with NaN samples).
    """
    t, y, single = _prepare(t, y)
    r, size = _step(y, r)
    sign = np.where(size < 0, -1.0, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        excess = np.max(sign[:, None] * (y - r[:, None]), axis=1)
        out = 100.0 * np.maximum(excess, 0.0) / np.abs(size)
    out = np.where(size == 0, np.nan, out)
    return _out(out, single)


def _first_crossing(t: np.ndarray, frac: np.ndarray, level: float) -> np.ndarray:
    """Time at which ``frac`` (runs, m) first reaches ``level``, linearly interpolated."""
    above = frac >= level
    idx = np.argmax(above, axis=1)
    ok = above[np.arange(frac.shape[0]), idx]
    out = np.full(frac.shape[0], np.nan)
    for k in np.flatnonzero(ok):
        i = idx[k]
        if i == 0:
            out[k] = t[0]
            continue
        f0, f1 = frac[k, i - 1], frac[k, i]
        out[k] = t[i - 1] + (level - f0) / (f1 - f0) * (t[i] - t[i - 1])
    return out


def rise_time(t: np.ndarray, y: np.ndarray, r: np.ndarray | float, *,
              low: float = 0.1, high: float = 0.9) -> np.ndarray | float:
    """Rise time from ``low`` to ``high`` of the step (10-90 % by default), seconds.

    NaN where the output never reaches ``high`` of the step.
    """
    t, y, single = _prepare(t, y)
    if not 0 <= low < high <= 1:
        raise ValueError(f"need 0 <= low < high <= 1, got low={low}, high={high}")
    r, size = _step(y, r)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = (y - y[:, :1]) / size[:, None]
    frac = np.where(np.isnan(frac), -np.inf, frac)
    out = _first_crossing(t, frac, high) - _first_crossing(t, frac, low)
    out[np.isnan(y).any(axis=1) | (size == 0)] = np.nan
    return _out(out, single)


def settling_time(t: np.ndarray, y: np.ndarray, r: np.ndarray | float, *,
                  band: float = 0.02) -> np.ndarray | float:
    """Time after which the output stays within ``band`` of the step around ``r``, seconds.

    Linearly interpolated at the last exit from the band; ``inf`` if the output is outside
    the band at the last sample, NaN for runs with NaN samples.
    """
    t, y, single = _prepare(t, y)
    if not 0 < band < 1:
        raise ValueError(f"band must be in (0, 1), got {band}")
    r, size = _step(y, r)
    with np.errstate(invalid="ignore", divide="ignore"):
        dev = np.abs(y - r[:, None]) / np.abs(size)[:, None]
    outside = dev > band
    out = np.full(y.shape[0], np.nan)
    for k in range(y.shape[0]):
        if np.isnan(dev[k]).any() or size[k] == 0:
            continue
        idx = np.flatnonzero(outside[k])
        if idx.size == 0:
            out[k] = t[0]
        elif idx[-1] == t.size - 1:
            out[k] = np.inf
        else:
            i = idx[-1]
            d0, d1 = dev[k, i], dev[k, i + 1]
            out[k] = t[i] + (d0 - band) / (d0 - d1) * (t[i + 1] - t[i])
    return _out(out, single)


def steady_state_error(t: np.ndarray, y: np.ndarray,
                       r: np.ndarray | float) -> np.ndarray | float:
    """``r - y`` at the last sample."""
    t, y, single = _prepare(t, y)
    r, _ = _step(y, r)
    return _out(r - y[:, -1], single)


def step_info(t: np.ndarray, y: np.ndarray, r: np.ndarray | float) -> dict[str, np.ndarray]:
    """All step metrics at once, python-control style: a dict of arrays (one per run)."""
    return {
        "overshoot": overshoot(t, y, r),
        "peak": peak(t, y, r),
        "rise_time": rise_time(t, y, r),
        "settling_time": settling_time(t, y, r),
        "steady_state_error": steady_state_error(t, y, r),
    }
