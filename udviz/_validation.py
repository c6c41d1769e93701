"""Argument checks shared by the public API.

Every check raises :class:`ValueError` (for a wrong type as well as a wrong value, so that
callers catch one exception) whose message names the argument, the value it got and what
is allowed; nothing is clamped or coerced.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

#: Most time steps one simulated run may take (:func:`check_steps`). A helicopter run of
#: 2e6 steps takes about 0.3 s, so a batch at the limit takes seconds to minutes, while a
#: mistyped horizon or step (``--horizon 1e6``, ``dt=1e-8``) that would run for hours is
#: refused at once.
MAX_STEPS = 10_000_000


def check_int(name: str, value: object, *, minimum: int | None = None,
              maximum: int | None = None) -> int:
    """Return ``value`` as an ``int`` after checking it is an integer in range.

    Booleans and floats (even integral ones such as ``5.0``) are refused: a float where a
    count is expected is usually a mistake upstream.
    """
    if type(value) is not int:  # the common case skips the abstract-class check
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ValueError(f"{name} must be an integer, got {value!r} "
                             f"({type(value).__name__})")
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


def _refuse_masked(name: str, value: object) -> None:
    """Refuse a numpy masked array (its mask would be ignored by a plain conversion)."""
    if isinstance(value, np.ma.MaskedArray):
        n = int(np.ma.count_masked(value))
        raise ValueError(f"{name} must be a plain array, got a numpy masked array ({n} "
                         "masked values); fill or drop the masked entries first "
                         "(e.g. value.filled(...) or value.compressed())")


def _kind_of(x: object) -> str:
    """What an entry that is not a real number is, for messages."""
    if isinstance(x, bool | np.bool_):
        return "boolean"
    if isinstance(x, numbers.Complex):
        return "complex"
    return "non-numeric"


def _object_reals(raw: np.ndarray) -> tuple[np.ndarray | None, str]:
    """An object array as float64 if every entry is a real number; else why not.

    A row of a mixed-type DataFrame (``result.best[gains]``) is an object Series of
    numbers: it is read as such. Booleans, complex numbers, strings, None and anything
    else that is not a :class:`numbers.Real` are refused, as in a typed array.

    Returns
    -------
    tuple
        ``(array, "")`` on success; ``(None, what)`` with what the first refused entry is
        (``"boolean"``, ``"complex"``, ``"non-numeric"``) otherwise, or ``(None, "large")``
        for an integer too large for a float.
    """
    for x in raw.flat:
        if isinstance(x, bool | np.bool_) or not isinstance(x, numbers.Real):
            return None, _kind_of(x)
    try:
        return np.array(raw.tolist() if raw.ndim else raw[()], dtype=np.float64), ""
    except OverflowError:
        return None, "large"


def _real_entries(raw: np.ndarray) -> tuple[np.ndarray | None, str]:
    """``raw`` with real entries (object arrays of reals converted), or why it has none.

    Returns ``(array, "")``, or ``(None, what)`` with ``what`` one of ``"large"``,
    ``"boolean"``, ``"complex"``, ``"non-numeric"``: what the callers name in their
    messages.
    """
    if raw.dtype == object:
        converted, what = _object_reals(raw)
        if converted is None:
            return None, what
        raw = converted
    if raw.dtype.kind not in "iuf":
        return None, {"c": "complex", "b": "boolean"}.get(raw.dtype.kind, "non-numeric")
    return raw, ""


def check_real_array(name: str, value: object, *, finite: bool = True) -> np.ndarray:
    """``value`` as a float64 array of real numbers, refusing what would be coerced.

    Parameters
    ----------
    name : str
        How the argument is called in messages.
    value : object
        The array-like.
    finite : bool
        Also refuse NaN and inf.

    Returns
    -------
    numpy.ndarray
        A C-contiguous float64 array of the same shape.

    Raises
    ------
    ValueError
        For a masked array, a ragged (inhomogeneous) nesting, complex, boolean or
        non-numeric entries, or (with ``finite``) NaN or inf. An object array (a row of
        a mixed-type DataFrame, say) is accepted when every entry is a real number
        (:class:`numbers.Real`, not a bool).
    """
    _refuse_masked(name, value)
    if isinstance(value, str | bytes):
        raise ValueError(f"{name} must be an array of real numbers, got a string {value!r}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of real numbers of a regular shape (not "
                         f"ragged), got {value!r:.80}") from None
    real, what = _real_entries(raw)
    if what == "large":
        raise ValueError(f"{name} holds a number too large for a float")
    if real is None:
        raise ValueError(f"{name} must be an array of real numbers, got {what} entries "
                         f"(dtype {raw.dtype})")
    raw = real
    try:
        arr = np.array(raw, dtype=np.float64)
    except OverflowError:
        raise ValueError(f"{name} holds a number too large for a float") from None
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values (found NaN or inf)")
    return np.ascontiguousarray(arr)


def check_points(name: str, points: object) -> np.ndarray:
    """Return a C-contiguous float64 array of shape (n, s) with entries in [0, 1].

    Parameters
    ----------
    name : str
        How the argument is called in messages.
    points : array_like, shape (n, s)
        The points.

    Returns
    -------
    numpy.ndarray
        The points as a C-contiguous float64 array.

    Raises
    ------
    ValueError
        For what :func:`check_real_array` refuses (complex, boolean or non-numeric
        entries, a masked array, a ragged nesting, NaN or inf), a shape other than
        (n, s) with n, s >= 1, or a value outside [0, 1].
    """
    arr = check_real_array(name, points, finite=False)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must be a 2-D array of shape (n, s) with n, s >= 1, "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values (found NaN or inf)")
    if arr.min() < 0.0 or arr.max() > 1.0:
        raise ValueError(f"{name} must lie in the unit cube [0, 1]^s, got values in "
                         f"[{arr.min():g}, {arr.max():g}]")
    return np.ascontiguousarray(arr)


def check_limit(name: str, value: object) -> float:
    """``value`` as a float limit: a real number > 0, ``inf`` allowed (no limit), NaN not.

    Parameters
    ----------
    name : str
        How the argument is called in messages.
    value : object
        The limit.

    Returns
    -------
    float
        ``value`` as a float (``inf`` for no limit).

    Raises
    ------
    ValueError
        If ``value`` is not a real number (a bool is not), or is not > 0 (NaN included).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number > 0 (inf for none), got {value!r} "
                         f"({type(value).__name__})")
    value = float(value)
    if not value > 0:
        raise ValueError(f"{name} must be > 0 (inf for none), got {value}")
    return value


def check_pair(name: str, value: object) -> tuple[object, object]:
    """``value`` unpacked as ``(low, high)``: only an ordered pair of two is a pair.

    The one owner of this rule for numeric pairs (:func:`check_interval`, the ranges of
    :func:`udviz.problems.robust`). The two entries are returned as they are: the caller
    checks their values.

    Parameters
    ----------
    name : str
        How the argument is called in messages.
    value : object
        A tuple, a list, a 1-D numpy array or a pandas Series of two entries.

    Returns
    -------
    tuple
        ``(low, high)``, unchecked.

    Raises
    ------
    ValueError
        For anything else: a set (it has no order), a mapping, a string or bytes, an
        array that is not 1-D, or a sequence of other than two entries.
    """
    return unpack_pair(value, f"{name} must be a pair (low, high) of numbers, got {value!r} "
                              f"({type(value).__name__}); a tuple, list, 1-D array or pandas "
                              "Series of two numbers is allowed")


def unpack_pair(value: object, message: str, *, series: bool = True) -> tuple[Any, Any]:
    """``value`` unpacked as ``(low, high)`` when it is an ordered pair, else ValueError.

    An ordered pair is a tuple, a list, a 1-D array or (with ``series``) a pandas Series
    of two entries; a set (no order), a mapping or a string unpacks too, but is refused.
    ``message`` is the error's text. Their values are the caller's to check.
    """
    arrays = (np.ndarray, pd.Series) if series else (np.ndarray,)
    if isinstance(value, arrays):
        if value.ndim != 1:
            raise ValueError(message)
        value = list(value)
    elif isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise ValueError(message)
    try:
        lo, hi = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise ValueError(message) from None
    return lo, hi


def check_interval(name: str, value: object) -> tuple[float, float]:
    """``value`` as a pair ``(low, high)`` of real numbers, ``low < high``; ends may be inf.

    Parameters
    ----------
    name : str
        How the argument is called in messages (``"u1_limits"``, ...).
    value : object
        An ordered pair (:func:`check_pair`): a tuple, list, 1-D array or pandas Series
        of two real numbers.

    Returns
    -------
    tuple of float
        ``(low, high)``.

    Raises
    ------
    ValueError
        If ``value`` is not an ordered pair (a set, a mapping and a string are not), an
        entry is not a real number (a bool is not) or is NaN, or ``low >= high``.
    """
    lo, hi = check_pair(name, value)
    for v in (lo, hi):
        if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Real):
            raise ValueError(f"{name} must be a pair (low, high) of numbers, got {value!r}")
    lo, hi = float(lo), float(hi)
    if math.isnan(lo) or math.isnan(hi):
        raise ValueError(f"{name} must be a pair (low, high) of numbers, not NaN, got "
                         f"{(lo, hi)}")
    if not lo < hi:
        raise ValueError(f"{name} must be (low, high) with low < high, got {(lo, hi)}")
    return lo, hi


def check_steps(horizon: object, dt: object) -> tuple[float, float, int]:
    """``(horizon, dt, steps)`` after checking the horizon is a whole number of steps.

    The one owner of this rule: problems, the compiled simulator and the numpy integrator
    all call it. At most :data:`MAX_STEPS` steps are allowed per run.

    Raises
    ------
    ValueError
        If ``horizon`` or ``dt`` is not a finite number > 0, the horizon is not a whole
        number of steps, or it takes more than :data:`MAX_STEPS` steps (also when
        ``horizon / dt`` overflows).
    """
    horizon = check_real("horizon", horizon, positive=True)
    dt = check_real("dt", dt, positive=True)
    q = horizon / dt
    if not math.isfinite(q) or q > MAX_STEPS + 0.5:
        raise ValueError(f"horizon / dt = {horizon:g} / {dt:g} = {q:g} time steps per run; "
                         f"at most {MAX_STEPS} (udviz._validation.MAX_STEPS) are allowed: "
                         "shorten the horizon or lengthen dt")
    n = round(q)
    if n < 1 or not math.isclose(n * dt, horizon, rel_tol=1e-9):
        raise ValueError(f"horizon ({horizon} s) must be a whole number of time steps "
                         f"dt ({dt} s)")
    return horizon, dt, n


def _by_name(K: object, names: list[str] | None) -> object:
    """A DataFrame, Series or mapping of columns as a 2-D array in ``names`` order."""
    if isinstance(K, pd.DataFrame):
        given, kind = list(K.columns), "columns"
    elif isinstance(K, pd.Series):
        given, kind = list(K.index), "index labels"
    else:
        given, kind = list(K), "keys"  # type: ignore[call-overload]
    if names is None:
        raise ValueError(f"K is a {type(K).__name__}, read by its {kind}, but no gain names "
                         "are known here; pass an array (runs, s)")
    dupes = sorted({str(c) for c in given if given.count(c) > 1})
    missing = [n for n in names if n not in given]
    unknown = [c for c in given if c not in names]
    if dupes or missing or unknown:
        raise ValueError(f"K's {kind} must be the gain names {names} (any order), got "
                         f"{given}: missing {missing}, unknown {unknown}"
                         + (f", duplicated {dupes}" if dupes else ""))
    if isinstance(K, pd.DataFrame):
        return K[names].to_numpy()
    if isinstance(K, pd.Series):
        return K[names].to_numpy()[None, :]
    for n in names:
        _refuse_masked(f"K[{n!r}]", K[n])  # type: ignore[index]
    cols = [np.asarray(K[n]) for n in names]  # type: ignore[index]
    if any(c.ndim > 1 for c in cols) or len({c.shape for c in cols}) > 1:
        raise ValueError(f"K's values must be numbers or 1-D columns of one length, got "
                         f"shapes {dict(zip(names, [c.shape for c in cols], strict=True))}")
    return np.stack(cols, axis=-1)


def check_gain_matrix(K: object, s: int, names: list[str] | None = None) -> np.ndarray:
    """``K`` as a float64 array (runs, s) of finite values; a single vector becomes one row.

    The one owner of K's shape and finiteness (problems and the simulator call it). An
    array is read by position, columns in ``names`` order. A :class:`pandas.DataFrame` (or
    a Series, or a mapping name -> column) is read by name: its columns are put in
    ``names`` order, and missing, unknown or duplicated names are refused. Complex, boolean
    and non-numeric entries are refused, not converted, and so is a numpy masked array
    (its mask would be ignored). An object array or Series (a row of a mixed-type
    DataFrame such as ``result.best[gains]``) is read when every entry is a real number
    (:class:`numbers.Real`, not a bool).

    Raises
    ------
    ValueError
        For any K that is not as above.
    """
    if (type(K) is np.ndarray and K.dtype == np.float64 and K.ndim == 2
            and K.shape[1] == s and K.shape[0] >= 1 and np.isfinite(K).all()):
        return np.array(K, order="C")  # the common case, checked as below but quicker
    _refuse_masked("K", K)
    if isinstance(K, pd.DataFrame | pd.Series | Mapping):
        K = _by_name(K, names)
    try:
        raw = np.asarray(K)
    except (TypeError, ValueError):
        raise ValueError(f"K must be a numeric array of shape (runs, {s})") from None
    real, what = _real_entries(raw)
    if what == "large":
        raise ValueError(f"K must be a numeric array of shape (runs, {s}) holding real "
                         "numbers, got a number too large for a float")
    if real is None:
        raise ValueError(f"K must be a numeric array of shape (runs, {s}) holding real "
                         f"numbers, got {what} entries (dtype {raw.dtype})")
    raw = real
    try:
        K = np.array(raw, dtype=np.float64)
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


def check_labels(labels: object, n: int, *, each: str = "run") -> list[str]:
    """``labels`` as a list of ``n`` distinct strings, one per ``each`` (a run, ...).

    The one owner of this rule: replays and :func:`udviz.problems.holdout` call it. A
    string is not a sequence of labels (it would be split into its characters).

    Parameters
    ----------
    labels : object
        A sequence, numpy array, pandas Index or pandas Series of strings.
    n : int
        How many labels there must be.
    each : str
        What one label names, for messages.

    Returns
    -------
    list of str
        The labels, in order.

    Raises
    ------
    ValueError
        If ``labels`` is a string, bytes or not a sequence (a set or a mapping), holds
        something other than strings, or is not ``n`` distinct strings.
    """
    if isinstance(labels, str | bytes) or not isinstance(labels, Sequence | np.ndarray
                                                             | pd.Index | pd.Series):
        raise ValueError(f"labels must be a sequence of {n} distinct strings, one per "
                         f"{each}, got {labels!r} ({type(labels).__name__})")
    out = list(labels)
    bad = [x for x in out if not isinstance(x, str)]
    if bad:
        raise ValueError(f"labels must be a sequence of {n} distinct strings, one per "
                         f"{each}, got {out!r}: {bad[0]!r} is a {type(bad[0]).__name__}")
    if len(out) != n or len(set(out)) != n:
        raise ValueError(f"labels must be {n} distinct names, one per {each}, got {out}")
    return out
