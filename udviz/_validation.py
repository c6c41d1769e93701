"""Argument checks shared by the public API.

Every check raises :class:`ValueError` whose message names the argument, the value it got
and what is allowed; nothing is clamped.
"""

from __future__ import annotations

import math
import numbers

import numpy as np


def check_int(name: str, value: object, *, minimum: int | None = None,
              maximum: int | None = None) -> int:
    """Return ``value`` as an ``int`` after checking it is an integer in range.

    Booleans and floats (even integral ones such as ``5.0``) are refused: a float where a
    count is expected is usually a mistake upstream.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r} ({type(value).__name__})")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {value}")
    return value


def check_real(name: str, value: object, *, positive: bool = False) -> float:
    """Return ``value`` as a finite ``float``; with ``positive``, also > 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    try:
        value = float(value)
    except OverflowError:
        raise ValueError(f"{name} must be finite, got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be > 0, got {value}")
    return value


def check_choice(name: str, value: object, allowed: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``allowed``."""
    if not isinstance(value, str) or value not in allowed:
        choices = ", ".join(repr(a) for a in allowed)
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def check_points(name: str, points: object) -> np.ndarray:
    """Return a C-contiguous float64 array of shape (n, s) with entries in [0, 1]."""
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape (n, s): {exc}") from None
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must be a 2-D array of shape (n, s) with n, s >= 1, "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values (found NaN or inf)")
    if arr.min() < 0.0 or arr.max() > 1.0:
        raise ValueError(f"{name} must lie in the unit cube [0, 1]^s, got values in "
                         f"[{arr.min():g}, {arr.max():g}]")
    return np.ascontiguousarray(arr)


def check_steps(horizon: object, dt: object) -> tuple[float, float, int]:
    """``(horizon, dt, steps)`` after checking the horizon is a whole number of steps.

    The one owner of this rule: problems, the compiled simulator and the numpy integrator
    all call it.
    """
    horizon = check_real("horizon", horizon, positive=True)
    dt = check_real("dt", dt, positive=True)
    n = round(horizon / dt)
    if n < 1 or not math.isclose(n * dt, horizon, rel_tol=1e-9):
        raise ValueError(f"horizon ({horizon} s) must be a whole number of time steps "
                         f"dt ({dt} s)")
    return horizon, dt, n


def check_gain_matrix(K: object, s: int, names: list[str] | None = None) -> np.ndarray:
    """``K`` as a float64 array (runs, s) of finite values; a single vector becomes one row.

    The one owner of K's shape and finiteness (problems and the simulator call it).
    """
    try:
        K = np.array(K, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"K must be a numeric array of shape (runs, {s})") from None
    if K.ndim == 1 and K.size == s:
        K = K[None, :]
    if K.ndim != 2 or K.shape[1] != s or K.shape[0] < 1:
        cols = f" with columns {names}" if names else ""
        raise ValueError(f"K must have shape (runs, {s}){cols}, got shape {K.shape}")
    if not np.all(np.isfinite(K)):
        rows = np.flatnonzero(~np.isfinite(K).all(axis=1))
        raise ValueError(f"K must be finite; rows {rows[:5].tolist()} hold NaN or inf")
    return np.ascontiguousarray(K)


def check_bool(name: str, value: object) -> bool:
    """``value`` as a bool; only ``True`` and ``False`` (numpy's too) are accepted."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise ValueError(f"{name} must be True or False, got {value!r}")
