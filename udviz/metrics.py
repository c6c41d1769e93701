"""Performance indices: their definitions, and the accumulator every simulation path calls.

This module owns what udviz means by each index:

* the integral indices of the error ``e = r - y`` (ISE, IAE, ITAE, ITSE), by the
  trapezoidal rule on the samples;
* for outputs that follow a step, measured from the initial output ``y0`` towards the
  reference (step ``S = r(0) - y0``): the overshoot (largest signed excursion past the
  reference in the step's direction, in percent of ``|S|``), the rise time between the
  levels :data:`RISE_LEVELS` of the step, and the settling time into the band
  :data:`SETTLING_BAND` of ``|S|`` around the reference (last entry, ``inf`` if outside at
  the end);
* the largest ``|e|`` and the final ``e``.

All of them are accumulated sample by sample by :func:`acc_start` and :func:`acc_step`
(compiled with numba): the compiled simulator calls them inside its kernel, the numpy
integrator of user right-hand sides through :func:`acc_step_batch`, and the functions on
sampled signals below (:func:`itae`, :func:`overshoot`, ...) by streaming their samples
through the same two functions. Crossing times are interpolated linearly between samples.

The functions on sampled signals take a time vector ``t`` of shape (m,) and signals of
shape (runs, m) (a single response of shape (m,) gives scalars). A run whose samples
contain NaN (for example one stopped by the simulator's divergence guard) gets NaN,
silently. Complex, boolean and non-numeric samples, masked arrays, ragged nestings and
shapes that do not match ``t`` raise :class:`ValueError`, as does a reference ``r`` that is
not a real number (or an array of one per run); nothing is converted.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from numba import njit, prange

from udviz._validation import check_bool, check_real, check_real_array
from udviz.space import check_name

__all__ = [
    "ACCUMULATED",
    "INDICES",
    "RISE_LEVELS",
    "SETTLING_BAND",
    "STEP_METRICS",
    "acc_start",
    "acc_step",
    "acc_step_batch",
    "columns",
    "iae",
    "ise",
    "itae",
    "itse",
    "metric_names",
    "overshoot",
    "peak",
    "rise_time",
    "settling_time",
    "steady_state_error",
    "step_info",
]

#: Indices a cost can be built from (a weighted sum of one of them over the outputs).
INDICES = ("ise", "iae", "itae", "itse", "overshoot")
#: The integral indices among them (those defined for any reference, not only steps).
INTEGRAL_INDICES = ("ise", "iae", "itae", "itse")
#: Settling band, as a fraction of the initial step.
SETTLING_BAND = 0.02
#: Rise-time levels, as fractions of the initial step (10 % to 90 %).
RISE_LEVELS = (0.1, 0.9)
#: What the accumulator holds per output, in order (its first ``len(ACCUMULATED)`` slots).
ACCUMULATED = ("ise", "iae", "itae", "itse", "peak_excess", "max_abs_error", "final_error",
               "t_low", "t_high", "settling_time")
#: Result columns per output that exist only for outputs following a step.
STEP_METRICS = ("overshoot", "rise_time", "settling_time")

# Slots of an accumulator row (one per output of one run). The last three are its state.
ISE, IAE, ITAE, ITSE, PEAK_EXCESS, MAX_ABS_ERROR, FINAL_ERROR, T_LOW, T_HIGH, SETTLE = range(10)
_STEP, _Y0, _SIGN = 10, 11, 12
#: Length of an accumulator row.
N_ACC = 13


@njit(cache=True, nogil=True, error_model="numpy")
def acc_start(m, y, r):  # pragma: no cover - compiled
    """Start the accumulator row ``m`` (length :data:`N_ACC`) at the first sample ``y, r``."""
    e = r - y
    m[_STEP] = e
    m[_Y0] = y
    m[_SIGN] = -1.0 if e < 0.0 else 1.0
    for q in range(4):
        m[q] = 0.0
    m[PEAK_EXCESS] = -m[_SIGN] * e
    m[MAX_ABS_ERROR] = abs(e)
    m[FINAL_ERROR] = e
    m[T_LOW] = np.nan
    m[T_HIGH] = np.nan
    m[SETTLE] = np.inf if e != 0.0 else np.nan
    if not (math.isfinite(y) and math.isfinite(r)):
        for q in range(N_ACC):
            m[q] = np.nan


@njit(cache=True, nogil=True, error_model="numpy")
def acc_step(m, t, dt, y0, r0, y1, r1, low, high, band):  # pragma: no cover - compiled
    """Add the interval from ``(t, y0, r0)`` to ``(t + dt, y1, r1)`` to the row ``m``.

    ``low, high`` are the rise levels and ``band`` the settling band (fractions of the
    step). A non-finite sample makes every entry NaN from then on.
    """
    step = m[_STEP]
    if math.isnan(step):
        return  # a run already marked dead
    e0, e1 = r0 - y0, r1 - y1
    if not math.isfinite(e1):
        for q in range(N_ACC):
            m[q] = np.nan
        return
    h2 = 0.5 * dt
    t1 = t + dt
    a0, a1 = abs(e0), abs(e1)
    m[ISE] += h2 * (e0 * e0 + e1 * e1)
    m[IAE] += h2 * (a0 + a1)
    m[ITAE] += h2 * (t * a0 + t1 * a1)
    m[ITSE] += h2 * (t * e0 * e0 + t1 * e1 * e1)
    excess = -m[_SIGN] * e1
    if excess > m[PEAK_EXCESS]:
        m[PEAK_EXCESS] = excess
    if a1 > m[MAX_ABS_ERROR]:
        m[MAX_ABS_ERROR] = a1
    m[FINAL_ERROR] = e1
    if step == 0.0:
        return
    f0 = (y0 - m[_Y0]) / step
    f1 = (y1 - m[_Y0]) / step
    if math.isnan(m[T_LOW]) and f1 >= low:
        m[T_LOW] = t + (low - f0) / (f1 - f0) * dt if f0 < low else t
    if math.isnan(m[T_HIGH]) and f1 >= high:
        m[T_HIGH] = t + (high - f0) / (f1 - f0) * dt if f0 < high else t
    d0, d1 = a0 / abs(step), a1 / abs(step)
    if d1 > band:
        m[SETTLE] = np.inf
    elif d0 > band:
        m[SETTLE] = t + (d0 - band) / (d0 - d1) * dt


@njit(cache=True, nogil=True, error_model="numpy")
def acc_start_batch(A, Y, R):  # pragma: no cover - compiled
    """:func:`acc_start` for every run and output: ``A`` (runs, outputs, N_ACC)."""
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            acc_start(A[i, j], Y[i, j], R[i, j])


@njit(cache=True, nogil=True, error_model="numpy")
def acc_step_batch(A, t, dt, Y0, R0, Y1, R1, low, high, band):  # pragma: no cover
    """:func:`acc_step` for every run and output, with ``Y, R`` of shape (runs, outputs)."""
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            acc_step(A[i, j], t, dt, Y0[i, j], R0[i, j], Y1[i, j], R1[i, j], low, high, band)


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _accumulate_samples(t, Y, R, low, high, band):  # pragma: no cover - compiled
    runs, m = Y.shape
    A = np.empty((runs, N_ACC))
    for i in prange(runs):
        acc_start(A[i], Y[i, 0], R[i, 0])
        for k in range(m - 1):
            acc_step(A[i], t[k], t[k + 1] - t[k], Y[i, k], R[i, k], Y[i, k + 1],
                     R[i, k + 1], low, high, band)
    return A


def metric_names(output: str, *, step: bool) -> list[str]:
    """The result columns of one output, in order (``itae_<output>``, ...).

    Parameters
    ----------
    output : str
        The output's name (see :func:`udviz.space.check_name`).
    step : bool
        Whether the output follows a step (then it also has overshoot, rise and settling
        times).

    Returns
    -------
    list of str

    Raises
    ------
    ValueError
        If ``output`` is not a valid name or ``step`` not a bool.
    """
    output = check_name("output", output)
    step = check_bool("step", step)
    names = [f"{m}_{output}" for m in INTEGRAL_INDICES]
    if step:
        names += [f"{m}_{output}" for m in STEP_METRICS]
    return [*names, f"max_error_{output}", f"final_error_{output}"]


def columns(acc: np.ndarray, outputs: tuple[str, ...],
            steps: tuple[bool, ...]) -> dict[str, np.ndarray]:
    """Result columns from accumulator rows ``acc`` of shape (runs, outputs, N_ACC).

    Overshoot is ``100 max(0, peak_excess) / |S|`` (NaN for a zero step), the rise time
    ``t_high - t_low``; see :func:`metric_names` for the names and their order.
    """
    cols: dict[str, np.ndarray] = {}
    for j, (o, is_step) in enumerate(zip(outputs, steps, strict=True)):
        for q, m in enumerate(INTEGRAL_INDICES):
            cols[f"{m}_{o}"] = acc[:, j, q]
        if is_step:
            size = np.abs(acc[:, j, _STEP])
            with np.errstate(invalid="ignore", divide="ignore"):
                os_ = 100.0 * np.maximum(acc[:, j, PEAK_EXCESS], 0.0) / size
            cols[f"overshoot_{o}"] = np.where(size == 0, np.nan, os_)
            cols[f"rise_time_{o}"] = acc[:, j, T_HIGH] - acc[:, j, T_LOW]
            cols[f"settling_time_{o}"] = acc[:, j, SETTLE]
        cols[f"max_error_{o}"] = acc[:, j, MAX_ABS_ERROR]
        cols[f"final_error_{o}"] = acc[:, j, FINAL_ERROR]
    return cols


# ---------------------------------------------------------------- sampled signals


def _prepare(t: object, y: object, what: str) -> tuple[np.ndarray, np.ndarray, bool]:
    """``t`` (m,) and the signal ``y`` as (runs, m) float arrays, checked; ``what``: its name."""
    t = check_real_array("t", t, finite=False)
    y = check_real_array(what, y, finite=False)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be a 1-D array of at least 2 samples, got shape {t.shape}")
    single = y.ndim == 1
    y2 = y[None, :] if single else y
    if y2.ndim != 2 or y2.shape[1] != t.size:
        raise ValueError(f"{what} must have shape (runs, {t.size}) or ({t.size},) to match t "
                         f"of shape {t.shape}, got shape {y.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("t must be finite and strictly increasing")
    return t, np.ascontiguousarray(y2), single


def _out(values: np.ndarray, single: bool) -> np.ndarray | float:
    return float(values[0]) if single else values


def _reference(y: np.ndarray, r: object) -> np.ndarray:
    """The reference ``r`` (a real number, or one per run) as an array like ``y``."""
    if isinstance(r, np.ndarray) and r.ndim == 0 and not isinstance(r, np.ma.MaskedArray):
        r = r[()]
    if isinstance(r, numbers.Number) or r is None or isinstance(r, str | bytes):
        rr = np.full(y.shape[0], check_real("r", r))
    else:
        rr = check_real_array("r", r)
        if rr.ndim != 1 or rr.shape[0] not in (1, y.shape[0]):
            raise ValueError(f"r must be a real number or an array of one per run "
                             f"(shape ({y.shape[0]},)), got shape {rr.shape}")
        rr = np.broadcast_to(rr, (y.shape[0],))
    return np.ascontiguousarray(np.repeat(rr[:, None], y.shape[1], axis=1))


def _acc(t: np.ndarray, y: np.ndarray, r: np.ndarray, *, low: float = RISE_LEVELS[0],
         high: float = RISE_LEVELS[1], band: float = SETTLING_BAND) -> np.ndarray:
    return _accumulate_samples(t, y, r, low, high, band)


def _of_error(t: np.ndarray, e: np.ndarray, slot: int) -> np.ndarray | float:
    t, e, single = _prepare(t, e, "e")
    return _out(_acc(t, -e, np.zeros_like(e))[:, slot], single)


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

    Raises
    ------
    ValueError
        If ``t`` or ``e`` is not an array of real numbers, ``t`` is not 1-D, finite and
        strictly increasing, or the shapes do not match.
    """
    return _of_error(t, e, ISE)


def iae(t: np.ndarray, e: np.ndarray) -> np.ndarray | float:
    """Integral of absolute error, ``int |e| dt`` (see :func:`ise` for the arguments)."""
    return _of_error(t, e, IAE)


def itae(t: np.ndarray, e: np.ndarray) -> np.ndarray | float:
    """Integral of time-weighted absolute error, ``int t |e| dt`` (the paper's eq. 7)."""
    return _of_error(t, e, ITAE)


def itse(t: np.ndarray, e: np.ndarray) -> np.ndarray | float:
    """Integral of time-weighted squared error, ``int t e^2 dt``."""
    return _of_error(t, e, ITSE)


def _step_acc(t: object, y: object, r: object,
              **levels: float) -> tuple[np.ndarray, bool, np.ndarray]:
    t, y, single = _prepare(t, y, "y")
    rr = _reference(y, r)
    return _acc(t, y, rr, **levels), single, rr[:, 0]


def peak(t: np.ndarray, y: np.ndarray, r: np.ndarray | float) -> np.ndarray | float:
    """Largest excursion of the output in the step's direction (the peak value)."""
    a, single, r = _step_acc(t, y, r)
    return _out(r + a[:, _SIGN] * a[:, PEAK_EXCESS], single)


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
    a, single, _ = _step_acc(t, y, r)
    return _out(columns(a[:, None, :], ("y",), (True,))["overshoot_y"], single)


def rise_time(t: np.ndarray, y: np.ndarray, r: np.ndarray | float, *,
              low: float = RISE_LEVELS[0], high: float = RISE_LEVELS[1]) -> np.ndarray | float:
    """Rise time from ``low`` to ``high`` of the step (10-90 % by default), seconds.

    NaN where the output never reaches ``high`` of the step.
    """
    low = check_real("low", low)
    high = check_real("high", high)
    if not 0 <= low < high <= 1:
        raise ValueError(f"low and high must satisfy 0 <= low < high <= 1 (fractions of the "
                         f"step), got low={low}, high={high}")
    a, single, _ = _step_acc(t, y, r, low=low, high=high)
    return _out(a[:, T_HIGH] - a[:, T_LOW], single)


def settling_time(t: np.ndarray, y: np.ndarray, r: np.ndarray | float, *,
                  band: float = SETTLING_BAND) -> np.ndarray | float:
    """Time after which the output stays within ``band`` of the step around ``r``, seconds.

    Linearly interpolated at the last entry into the band; ``inf`` if the output is
    outside the band at the last sample, NaN for runs with NaN samples or a zero step.
    """
    band = check_real("band", band)
    if not 0 < band < 1:
        raise ValueError(f"band must be in (0, 1) (a fraction of the step), got {band}")
    a, single, _ = _step_acc(t, y, r, band=band)
    return _out(a[:, SETTLE], single)


def steady_state_error(t: np.ndarray, y: np.ndarray,
                       r: np.ndarray | float) -> np.ndarray | float:
    """``r - y`` at the last sample."""
    a, single, _ = _step_acc(t, y, r)
    return _out(a[:, FINAL_ERROR], single)


def step_info(t: np.ndarray, y: np.ndarray, r: np.ndarray | float) -> dict[str, np.ndarray]:
    """All step metrics at once, python-control style: a dict of arrays (one per run)."""
    return {
        "overshoot": overshoot(t, y, r),
        "peak": peak(t, y, r),
        "rise_time": rise_time(t, y, r),
        "settling_time": settling_time(t, y, r),
        "steady_state_error": steady_state_error(t, y, r),
    }
