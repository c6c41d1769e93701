"""What the runs of a search say: which gains matter, and the trade-off between two metrics.

Functions of a runs table (``SearchResult.runs`` or any DataFrame with the gains and a
metric as columns), used by :meth:`SearchResult.influence`, :meth:`SearchResult.pareto`,
the dashboard and the notebooks.

* :func:`influence` ranks the gains by how much of the spread of (log) cost each explains,
  in one of two ways (:data:`INFLUENCE_METHODS`): the *main effect* (the share of the
  variance of log cost explained by the gain alone, from the means over bins of that gain,
  which sees an optimum inside the range) or the *standardised regression coefficient*
  (signed, of a linear fit of log cost on all gains at once, with its R^2). MATLAB's
  Sensitivity Analyzer offers the same two kinds (variance-based and regression-based).
* :func:`main_effects` gives the binned means themselves, the trend lines drawn over cost
  against each gain.
* :func:`pareto_front` marks the runs that no other run beats on both of two metrics.

References
----------
.. [1] A. Saltelli et al., *Global Sensitivity Analysis: The Primer*, Wiley, 2008,
   ch. 1.2 (standardised regression coefficients) and ch. 4 (first-order indices).
.. [2] K.-T. Fang, R. Li and A. Sudjianto, *Design and Modeling for Computer Experiments*,
   Chapman & Hall, 2006, ch. 6 (main effects of a uniform design).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from udviz._validation import check_bool, check_int

__all__ = ["INFLUENCE_METHODS", "influence", "main_effects", "pareto_front"]

#: Influence measures, name -> what the view says of it.
INFLUENCE_METHODS = {
    "main_effect": "main effect: the share of the variance of log cost explained by the "
                   "gain alone (between-bin variance of the mean log cost over equal-count "
                   "bins of the gain, corrected for the bins' sampling noise; 0 = none, "
                   "1 = all). It sees an optimum inside the range.",
    "src": "standardised regression coefficient of log cost on all gains (linear fit; "
           "sign: + cost rises with the gain). It misses an optimum inside the range; "
           "R^2 says how much of log cost the line explains.",
}


def _usable(runs: pd.DataFrame, gains: Sequence[str], column: str,
            log: bool) -> tuple[np.ndarray, np.ndarray]:
    """Gains (rows, gains) and the (log) values of the rows with a finite value."""
    if not isinstance(runs, pd.DataFrame):
        raise TypeError(f"runs must be a pandas DataFrame, got {type(runs).__name__}")
    gains = list(gains)
    if not gains:
        raise ValueError("gains must name at least one column of runs")
    missing = [c for c in [*gains, column] if c not in runs.columns]
    if missing:
        raise ValueError(f"runs has no column {', '.join(map(repr, missing))}; it has "
                         f"{', '.join(map(str, runs.columns))}")
    if len(set(gains)) != len(gains):
        raise ValueError(f"gains must not repeat a name, got {gains}")
    if column in gains:
        raise ValueError(f"column {column!r} is one of the gains")
    value = pd.to_numeric(runs[column], errors="coerce").to_numpy(dtype=float)
    X = runs[gains].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    ok = np.isfinite(value) & np.isfinite(X).all(axis=1)
    if log:
        ok &= value > 0
    z = np.log10(value[ok]) if log else value[ok]
    return X[ok], z


def _bin_index(x: np.ndarray, bins: int) -> np.ndarray:
    """Equal-count bins of ``x`` by rank (ties stay in one bin): bin number per row."""
    order = np.argsort(x, kind="stable")
    pos = np.empty(len(x), dtype=float)
    pos[order] = np.arange(len(x))
    # ties get the mean position of their group, so equal gains share a bin
    _, inv = np.unique(x, return_inverse=True)
    mean_pos = np.bincount(inv, weights=pos) / np.bincount(inv)
    return np.minimum((mean_pos[inv] * bins / len(x)).astype(int), bins - 1)


def _bins(x: np.ndarray, z: np.ndarray, bins: int) -> tuple[np.ndarray, ...]:
    """Per non-empty equal-count bin of ``x``: its row count, mean ``x`` and mean ``z``."""
    b = _bin_index(x, bins)
    count = np.bincount(b, minlength=bins)
    used = count > 0
    n = count[used]
    return (n, np.bincount(b, weights=x, minlength=bins)[used] / n,
            np.bincount(b, weights=z, minlength=bins)[used] / n)


def _default_bins(m: int) -> int:
    return int(min(10, max(2, round(np.sqrt(m)))))


def _check_bins(bins: int | None, m: int) -> int:
    if bins is None:
        return _default_bins(m)
    bins = check_int("bins", bins)
    if bins < 2:
        raise ValueError(f"bins must be at least 2 (or None: round(sqrt(runs)) in [2, 10]), "
                         f"got {bins}")
    return bins


def influence(runs: pd.DataFrame, gains: Sequence[str], *, column: str = "cost",
              method: str = "main_effect", log: bool = True,
              bins: int | None = None) -> pd.DataFrame:
    """Rank the gains by their influence on a metric, from the runs of a search.

    Parameters
    ----------
    runs : pandas.DataFrame
        One row per run, with the gains and ``column`` as columns.
    gains : sequence of str
        The gain columns.
    column : str
        The metric; default the cost.
    method : {"main_effect", "src"}
        ``"main_effect"``: for each gain, the rows are split into ``bins`` equal-count bins
        of that gain, and the influence is the share of the variance of ``z`` (log10 of the
        metric) that the bins' means explain, corrected for the noise of those means
        (epsilon squared, ``(SS_between - (k - 1) MS_within) / SS_total``, which is about 0
        for a gain without effect and may then be slightly negative). ``"src"``: the
        standardised regression coefficients ``beta_j std(x_j) / std(z)`` of the least
        squares fit of ``z`` on all gains; the fit's R^2 is in ``attrs["r2"]``.
    log : bool
        Whether ``z`` is log10 of the metric (costs span decades); then rows with a value
        <= 0 are left out, as are diverged rows (non-finite values) either way.
    bins : int or None
        Bins of the main effect; default ``round(sqrt(runs used))`` within [2, 10].

    Returns
    -------
    pandas.DataFrame
        One row per gain, most influential first: ``gain``, ``influence`` (the measure),
        ``direction`` (+1 if the metric rises with the gain in a linear fit of that gain
        alone, -1 if it falls, 0 for no variation) and ``rank`` (1 = most influential).
        ``attrs`` holds ``method``, ``column``, ``log``, ``runs_used``, ``bins`` (main
        effect) or ``r2`` (src), and ``what``: the sentence of :data:`INFLUENCE_METHODS`.

    Raises
    ------
    ValueError
        For an unknown method or column, too few usable rows (fewer than 3, or for
        ``"src"`` fewer than the gains plus 2), or bins < 2.

    References
    ----------
    .. [1] A. Saltelli et al., *Global Sensitivity Analysis: The Primer*, Wiley, 2008.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from udviz.search.analysis import influence
    >>> rng = np.random.default_rng(0)
    >>> runs = pd.DataFrame({"kp": rng.uniform(0, 1, 200), "kd": rng.uniform(0, 1, 200)})
    >>> runs["cost"] = 10 ** (3 * (runs.kp - 0.5) ** 2 + 0.1 * runs.kd)
    >>> influence(runs, ["kp", "kd"])["gain"].tolist()
    ['kp', 'kd']
    """
    if method not in INFLUENCE_METHODS:
        raise ValueError(f"method must be one of {', '.join(map(repr, INFLUENCE_METHODS))}, "
                         f"got {method!r}")
    log = check_bool("log", log)
    gains = list(gains)
    X, z = _usable(runs, gains, column, log)
    m, s = X.shape
    need = 3 if method == "main_effect" else s + 2
    if m < need:
        raise ValueError(f"influence by {method} needs at least {need} runs with a finite"
                         f"{' positive' if log else ''} {column}, got {m}")
    Xc = X - X.mean(axis=0)
    zc = z - z.mean()
    sx = np.sqrt((Xc ** 2).sum(axis=0))
    sz = np.sqrt((zc ** 2).sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = np.sign(np.where(sx > 0, Xc.T @ zc, 0.0))
    attrs = {"method": method, "column": column, "log": log, "runs_used": m,
             "what": INFLUENCE_METHODS[method]}
    if method == "src":
        cols = sx > 0
        beta = np.zeros(s)
        if sz > 0 and cols.any():
            A = Xc[:, cols] / sx[cols]
            coef, *_ = np.linalg.lstsq(A, zc / sz, rcond=None)
            beta[cols] = coef
            resid = zc / sz - A @ coef
            attrs["r2"] = float(1 - (resid ** 2).sum())
        else:
            attrs["r2"] = float("nan")
        value = beta
        key = np.abs(beta)
    else:
        k = _check_bins(bins, m)
        attrs["bins"] = k
        value = np.zeros(s)
        total = float((zc ** 2).sum())
        for j in range(s):
            if sx[j] == 0 or total == 0:
                continue
            count, _, means = _bins(X[:, j], z, k)
            between = float((count * (means - z.mean()) ** 2).sum())
            groups = len(count)
            within = (total - between) / max(m - groups, 1)
            value[j] = (between - (groups - 1) * within) / total
        key = value
    order = np.argsort(-key, kind="stable")
    out = pd.DataFrame({"gain": [gains[j] for j in order], "influence": value[order],
                        "direction": direction[order].astype(int),
                        "rank": np.arange(1, s + 1)})
    out.attrs.update(attrs)
    return out


def main_effects(runs: pd.DataFrame, gains: Sequence[str], *, column: str = "cost",
                 log: bool = True, bins: int | None = None) -> dict[str, pd.DataFrame]:
    """Mean (log) metric over equal-count bins of each gain: the trend of a main effect.

    Parameters
    ----------
    runs, gains, column, log, bins
        As for :func:`influence`.

    Returns
    -------
    dict gain -> pandas.DataFrame
        Per gain, one row per bin in gain order: ``x`` (the mean gain in the bin),
        ``mean`` (the mean of log10 of the metric, or of the metric with ``log=False``)
        and ``count``. Empty frames when no row is usable.
    """
    log = check_bool("log", log)
    gains = list(gains)
    X, z = _usable(runs, gains, column, log)
    m = len(z)
    k = _check_bins(bins, max(m, 1))
    out = {}
    for j, g in enumerate(gains):
        if m == 0:
            out[g] = pd.DataFrame({"x": [], "mean": [], "count": []})
            continue
        count, x, mean = _bins(X[:, j], z, k)
        out[g] = pd.DataFrame({"x": x, "mean": mean, "count": count})
    return out


def pareto_front(x: object, y: object) -> np.ndarray:
    """Which points no other point beats on both ``x`` and ``y`` (both minimised).

    A point is dominated when another is no worse in both and better in one. Points with
    a non-finite coordinate are never on the front; equal points are both on it.

    Parameters
    ----------
    x, y : array_like, shape (m,)
        The two metrics of each point (real numbers; NaN and inf allowed).

    Returns
    -------
    numpy.ndarray of bool, shape (m,)
        True for the points on the front.

    Raises
    ------
    ValueError
        If ``x`` and ``y`` are not 1-D arrays of real numbers of one length.

    Examples
    --------
    >>> pareto_front([1, 2, 3, 2], [3, 1, 0, 2]).tolist()
    [True, True, True, False]
    """
    arrays = []
    for name, a in (("x", x), ("y", y)):
        a = np.asarray(a)
        if a.ndim != 1 or not (np.issubdtype(a.dtype, np.integer)
                               or np.issubdtype(a.dtype, np.floating)):
            raise ValueError(f"{name} must be a 1-D array of real numbers, got shape "
                             f"{a.shape} and dtype {a.dtype}")
        # integers stay integers: beyond 2**53 floats would make unequal ones equal
        arrays.append(a if np.issubdtype(a.dtype, np.integer) else a.astype(float))
    x, y = arrays
    if len(x) != len(y):
        raise ValueError(f"x and y must have one length, got {len(x)} and {len(y)}")
    front = np.zeros(len(x), dtype=bool)
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    # by x, then y: a point is on the front when its y is below every y before it, or
    # equal to the last front point's (an equal point)
    order = ok[np.lexsort((y[ok], x[ok]))]
    best_y = np.inf
    last = None
    for i in order:
        if y[i] < best_y:
            front[i], best_y, last = True, y[i], i
        elif last is not None and x[i] == x[last] and y[i] == y[last]:
            front[i] = True
    return front
