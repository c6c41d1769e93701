"""What the dashboard's figures draw, as data; and the comparison's figure.

Functions of data only (DataFrames, trajectories). The figures of the cockpit (design,
gains, results, trade-offs, responses) are Bokeh figures (:mod:`udviz.app.figures`) fed
by the DataFrames and the step marks made here; the comparison's best-so-far curves are
a HoloViews figure, made here whole. The dashboard places them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import holoviews as hv
import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from udviz.sim import Trajectories

__all__ = [
    "MARK_STYLE",
    "MAX_COMPACT_RUNS",
    "best_run",
    "best_so_far",
    "compact_runs",
    "design_matrix_marks",
    "gain_data",
    "influence_data",
    "left_out",
    "log_metric",
    "matrix_cells",
    "matrix_pairs",
    "matrix_points",
    "metric_bars",
    "metric_marks",
    "ordered",
    "pair_data",
    "pair_marks",
    "pareto_marks",
    "pareto_points",
    "point_marks",
    "step_marks",
    "trend_line",
]

_BEST = "#d62728"
_RUN = "#1f77b4"
#: Colours of the runs of a robust response view (a band and its nominal curve each).
_CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")


def best_so_far(results: dict) -> hv.Overlay:
    """Best cost after each run, one curve per method (a log scale)."""
    curves = []
    for name, r in results.items():
        if not len(r.runs):  # cancelled before its first run
            continue
        y = np.asarray(r.best_so_far(), dtype=float)
        ok = np.isfinite(y) & (y > 0)
        x = np.arange(1, len(y) + 1)
        curves.append(hv.Curve((x[ok], y[ok]), "runs", "best cost", label=name))
    if not curves:
        curves = [hv.Curve([], "runs", "best cost")]
    return hv.Overlay(curves).opts(title="Best cost so far", logy=True, width=700, height=320,
                                   legend_position="top_right")



# ---------------------------------------------------------------------- the cockpit data
#
# What each cockpit figure (:mod:`udviz.app.figures`) draws, as DataFrames: the runs a
# figure can select (its base, one row per run or per run and cell, with a ``run``
# column) and its marks drawn over them: the diverged runs, the runs ticked anywhere and
# the best run, each row styled by its own columns (one glyph to update, not one per
# kind), plus the few lines a view needs.

#: Colours of what the marks mean, the same in every view.
_PICKED = "#000000"
_DIVERGED = "#7f7f7f"
_INFEASIBLE = "#ff7f0e"
_BAND = "#2ca02c"
#: Margin of each cell of the design matrix, a fraction of the cell.
_PAD = 0.08
#: The style columns of a marks table.
MARK_STYLE = ["mark", "colour", "line", "marker", "size", "fill"]


def _empty(columns: list[str]) -> pd.DataFrame:
    return pd.DataFrame({c: np.empty(0) for c in columns})


def _finite(runs: pd.DataFrame, column: str) -> np.ndarray:
    return np.isfinite(pd.to_numeric(runs[column], errors="coerce").to_numpy(dtype=float))


def best_run(runs: pd.DataFrame | None) -> int | None:
    """Run number of the best run (rank 1, else the lowest finite cost); None if none."""
    if runs is None or runs.empty:
        return None
    if "rank" in runs and runs["rank"].notna().any():
        return int(runs.loc[runs["rank"].idxmin(), "run"])
    cost = runs["cost"].replace([np.inf, -np.inf], np.nan)
    return None if cost.isna().all() else int(runs.loc[cost.idxmin(), "run"])


def point_marks(frame: pd.DataFrame, cols: list[str], best: int | None,
                picked: list[int], *, big: int = 12) -> pd.DataFrame:
    """The marks of a scatter: the ticked runs (black rings), then the best run (red star).

    Parameters
    ----------
    frame : pandas.DataFrame
        The points the runs are drawn at: ``cols`` and ``run`` (a run may appear in
        several rows, one per cell of a matrix).
    cols : list of str
        The coordinate columns.
    best : int or None
        The best run's number (drawn last, on top).
    picked : list of int
        The ticked runs' numbers.
    big : int
        The star's size, pixels (rings three quarters of it).

    Returns
    -------
    pandas.DataFrame
        ``cols``, ``run`` and :data:`MARK_STYLE`: ``mark`` ("ticked" or "best"),
        ``colour`` (fill), ``line`` (outline), ``marker``, ``size`` and ``fill`` (alpha).
    """
    parts = []
    ticked = frame[frame["run"].isin(picked)]
    if len(ticked):
        parts.append(ticked[[*cols, "run"]].assign(
            mark="ticked", colour=_PICKED, line=_PICKED, marker="circle", size=big * 0.75,
            fill=0.0))
    top = frame[frame["run"] == best] if best is not None else frame.iloc[:0]
    if len(top):
        parts.append(top[[*cols, "run"]].assign(
            mark="best", colour=_BEST, line="white", marker="star", size=float(big),
            fill=1.0))
    return pd.concat(parts, ignore_index=True) if parts else _empty(
        [*cols, "run", *MARK_STYLE])


def matrix_cells(gains: list[str], ranges: dict) -> pd.DataFrame:
    """The cells of the design matrix: one per pair below the diagonal, one per gain on it.

    Cell ``(i, j)`` (row ``i``, column ``j``, ``i >= j``) spans ``[j, j + 1]`` in x and
    ``[s - 1 - i, s - i]`` in y; below the diagonal it plots gain ``j`` (x) against gain
    ``i`` (y), on the diagonal it names gain ``i`` (and its range, up to 6 gains).
    """
    s = len(gains)
    rows = []
    for i in range(s):
        for j in range(i + 1):
            lo, hi = ranges[gains[i]]
            rows.append({"i": i, "j": j, "x0": j, "y0": s - 1 - i, "x1": j + 1,
                         "y1": s - i, "diagonal": i == j, "gain": gains[i],
                         "label": (f"{gains[i]}\n{lo:g} to {hi:g}" if s <= 6 else gains[i])
                         if i == j else ""})
    return pd.DataFrame(rows)


_MATRIX_COLS = ["X", "Y", "run", "cost", "stage", "x", "y"]


#: Most runs the compact matrix of more than six gains draws (66 cells of 12 gains hold
#: every run each: 2,640 points, which the page draws anew on each update while a search
#: runs, in tasks under 50 ms; 60 runs took it about 0.1 s, 120 runs 0.15 s, an edit
#: meanwhile waiting for it).
MAX_COMPACT_RUNS = 40


def compact_runs(runs: pd.DataFrame | None, gains: list[str]) -> pd.DataFrame | None:
    """The runs the design matrix draws.

    All of them for up to six gains; else at most :data:`MAX_COMPACT_RUNS`: the best
    fifth of those by cost, then every k-th other run (the pair view above the compact
    matrix draws every run).
    """
    if runs is None or len(gains) <= 6 or len(runs) <= MAX_COMPACT_RUNS:
        return runs
    best = runs["cost"].to_numpy(dtype=float).argsort(kind="stable")[:MAX_COMPACT_RUNS // 5]
    rest = np.setdiff1d(np.arange(len(runs)), best)
    step = len(rest) / (MAX_COMPACT_RUNS - len(best))
    picked = rest[(np.arange(MAX_COMPACT_RUNS - len(best)) * step).astype(int)]
    return runs.iloc[np.sort(np.concatenate([best, picked]))]


def matrix_points(runs: pd.DataFrame | None, gains: list[str], ranges: dict, *,
                  diverged: bool = False) -> pd.DataFrame:
    """Every run in every cell below the diagonal of the design matrix.

    Each gain is scaled to its range, so cell ``(i, j)`` holds gain ``j`` against gain
    ``i`` within ``[j, j + 1] x [s - 1 - i, s - i]`` (less a margin). ``diverged``: the
    diverged runs (non-finite cost) instead of the others.

    Returns
    -------
    pandas.DataFrame
        ``X``, ``Y`` (matrix coordinates), ``run``, ``cost``, ``stage``, ``x`` and ``y``
        (the gains' values), cell by cell: row ``i``, then column ``j`` (see
        :func:`matrix_pairs` for the gains of each block of rows).
    """
    if runs is None or runs.empty:
        return _empty(_MATRIX_COLS)
    keep = ~_finite(runs, "cost") if diverged else _finite(runs, "cost")
    r = runs[keep]
    s = len(gains)
    if r.empty or s < 2:
        return _empty(_MATRIX_COLS)
    low = np.array([float(ranges[g][0]) for g in gains])
    high = np.array([float(ranges[g][1]) for g in gains])
    value = r[gains].to_numpy(dtype=float)  # runs x gains
    unit = (value - low) / np.where(high > low, high - low, 1.0)
    rows, cols = np.tril_indices(s, -1)  # the cells below the diagonal, row by row
    m = len(r)
    stage = r["stage"].to_numpy() if "stage" in r else np.zeros(m, dtype=int)
    return pd.DataFrame({
        "X": (cols[:, None] + _PAD + unit[:, cols].T * (1 - 2 * _PAD)).ravel(),
        "Y": ((s - 1 - rows)[:, None] + _PAD + unit[:, rows].T * (1 - 2 * _PAD)).ravel(),
        "run": np.tile(r["run"].to_numpy(), len(rows)),
        "cost": np.tile(r["cost"].to_numpy(dtype=float), len(rows)),
        "stage": np.tile(stage, len(rows)),
        "x": value[:, cols].T.ravel(), "y": value[:, rows].T.ravel()})


def matrix_pairs(gains: list[str]) -> list[tuple[str, str]]:
    """The (x gain, y gain) of each cell below the diagonal, in :func:`matrix_points` order."""
    return [(gains[j], gains[i]) for i in range(1, len(gains)) for j in range(i)]


def design_matrix_marks(runs: pd.DataFrame | None, gains: list[str], ranges: dict,
                        picked: list[int]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The marks of the design matrix: its diverged runs, and the ticked and best runs.

    Returns
    -------
    diverged : pandas.DataFrame
        ``X``, ``Y``, ``run`` and ``mark`` ("diverged") of the diverged runs the matrix
        draws (:func:`compact_runs`), in every cell.
    marks : pandas.DataFrame
        :func:`point_marks` of the ticked runs and the best run, in every cell.
    """
    shown = compact_runs(runs, gains)
    best = best_run(runs)
    marked = runs if runs is None else runs[runs["run"].isin([*picked, best])]
    points = matrix_points(marked, gains, ranges)  # drawn whether the matrix shows them
    gone = matrix_points(shown, gains, ranges, diverged=True)[["X", "Y", "run"]]
    return gone.assign(mark="diverged"), point_marks(
        points, ["X", "Y"], best, picked, big=12 if len(gains) <= 6 else 8)


def pair_data(runs: pd.DataFrame | None, pair: tuple[str, str]) -> pd.DataFrame:
    """One pair of gains at full size, every run with a finite cost.

    Columns ``x`` and ``y`` (the two gains), ``run``, ``cost`` and ``stage``.
    """
    cols = [*pair, "run", "cost", "stage"]
    if runs is None or runs.empty:
        data = _empty(cols)
    else:
        data = runs[_finite(runs, "cost")]
        data = data.assign(stage=data.get("stage", 0))[cols]
    return pd.DataFrame({"x": data[pair[0]].to_numpy(dtype=float),
                         "y": data[pair[1]].to_numpy(dtype=float),
                         "run": data["run"].to_numpy(), "cost": data["cost"].to_numpy(
                             dtype=float), "stage": data["stage"].to_numpy()})


def pair_marks(runs: pd.DataFrame | None, pair: tuple[str, str],
               picked: list[int]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Marks over :func:`pair_data`.

    The diverged runs (``x``, ``y``, ``run``, ``mark``), and the :func:`point_marks` of
    the ticked and best runs.
    """
    if runs is None or runs.empty:
        runs = _empty([*pair, "run", "cost"])
    frame = pd.DataFrame({"x": runs[pair[0]].to_numpy(dtype=float),
                          "y": runs[pair[1]].to_numpy(dtype=float),
                          "run": runs["run"].to_numpy()})
    finite = _finite(runs, "cost") if len(runs) else np.zeros(0, dtype=bool)
    return frame[~finite].assign(mark="diverged"), point_marks(
        frame, ["x", "y"], best_run(runs), picked, big=16)


def gain_data(runs: pd.DataFrame | None, gain: str) -> pd.DataFrame:
    """Cost against one gain, every run with a positive finite cost (a log cost axis).

    Columns ``x`` (the gain), ``cost`` and ``run``.
    """
    if runs is None or runs.empty:
        return _empty(["x", "cost", "run"])
    data = runs[_finite(runs, "cost") & (runs["cost"] > 0)]
    return pd.DataFrame({"x": data[gain].to_numpy(dtype=float),
                         "cost": data["cost"].to_numpy(dtype=float),
                         "run": data["run"].to_numpy()})


def trend_line(trend: pd.DataFrame | None) -> pd.DataFrame:
    """The main-effect trend drawn over :func:`gain_data`, as a cost.

    ``x`` and ``cost``: the mean log cost over bins of the gain (``trend`` from
    :func:`udviz.search.main_effects`), as ``10 ** mean``; empty without a trend.
    """
    if trend is None or not len(trend):
        return _empty(["x", "cost"])
    return pd.DataFrame({"x": trend["x"].to_numpy(dtype=float),
                         "cost": 10 ** trend["mean"].to_numpy(dtype=float)})


def influence_data(table: pd.DataFrame | None, *, gains: list[str] | None = None
                   ) -> tuple[pd.DataFrame, str]:
    """The gains ranked by influence (from :func:`udviz.search.influence`), most first.

    Returns
    -------
    data : pandas.DataFrame
        ``gain``, ``influence``, ``rises`` ("yes" where the cost rises with the gain, else
        "no") and ``colour`` (red where it rises, blue where it falls); without a table,
        the ``gains`` with no bar.
    title : str
        What the bars are.
    """
    if table is None or table.empty:
        names = list(gains or [])
        return pd.DataFrame({"gain": names, "influence": np.zeros(len(names)),
                             "rises": ["no"] * len(names), "colour": [_RUN] * len(names)}), \
            "Which gains matter: no runs yet"
    rises = table["direction"].to_numpy() > 0
    data = pd.DataFrame({"gain": table["gain"].to_numpy(),
                         "influence": table["influence"].to_numpy(dtype=float),
                         "rises": np.where(rises, "yes", "no"),
                         "colour": np.where(rises, _BEST, _RUN)})
    attrs = table.attrs
    extra = f", R^2 = {attrs['r2']:.2f}" if "r2" in attrs else ""
    method = "main effect" if attrs.get("method") == "main_effect" else "SRC"
    return data, f"{method} of log cost{extra}"


def _sorted_values(runs: pd.DataFrame, column: str, order: str
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, run numbers and values of the runs with a finite ``column``."""
    run = runs["run"].to_numpy()
    value = pd.to_numeric(runs[column], errors="coerce").to_numpy(dtype=float)
    keep = np.isfinite(value)
    run, value = run[keep], value[keep]
    if order == "value":  # the lowest value first, ties by run number
        by = np.lexsort((run, value))
        run, value = run[by], value[by]
        return np.arange(1, len(run) + 1), run, value
    return run, run, value


def ordered(runs: pd.DataFrame | None, column: str, *, order: str = "value") -> pd.DataFrame:
    """The runs with a finite ``column``, as a bar each: ``position``, ``run``, the value.

    ``order="value"``: position 1 is the lowest value (ties by run number); ``"run"``: the
    run number is the position.
    """
    if runs is None or runs.empty or column not in runs:
        return _empty(["position", "run", column])
    position, run, value = _sorted_values(runs, column, order)
    return pd.DataFrame({"position": position, "run": run, column: value})


def metric_bars(runs: pd.DataFrame | None, column: str, *, order: str = "value",
                logy: bool = True) -> pd.DataFrame:
    """One bar per run of one metric, sorted by value (default) or in run order.

    Runs with a non-finite value (diverged) are left out, and on a log axis runs with a
    value <= 0 (:func:`left_out` counts them).

    Returns
    -------
    pandas.DataFrame
        ``x0``, ``x1`` (the bar's sides: its position -+ 0.4), ``bottom`` (0, or on a log
        axis half the lowest value), ``top`` (the value) and ``run``.
    """
    if runs is None or runs.empty or column not in runs:
        return _empty(["x0", "x1", "bottom", "top", "run"])
    position, run, value = _sorted_values(runs, column, order)
    if logy:
        keep = value > 0
        position, run, value = position[keep], run[keep], value[keep]
    base = (value.min() / 2 if len(value) else 1.0) if logy else 0.0
    pos = position.astype(float)
    return pd.DataFrame({"x0": pos - 0.4, "x1": pos + 0.4, "bottom": np.full_like(value, base),
                         "top": value, "run": run})


def left_out(runs: pd.DataFrame | None, column: str, *, logy: bool = True) -> int:
    """How many runs :func:`metric_bars` leaves out (non-finite, or <= 0 on a log axis)."""
    if runs is None or runs.empty or column not in runs:
        return 0
    value = pd.to_numeric(runs[column], errors="coerce").to_numpy(dtype=float)
    keep = np.isfinite(value) & (value > 0) if logy else np.isfinite(value)
    return int((~keep).sum())


#: The marks' columns of a bar view, after the bars' own.
_BAR_MARKS = ["mark", "colour", "fill", "line", "width"]


def metric_marks(runs: pd.DataFrame | None, column: str, picked: list[int], *,
                 order: str = "value", logy: bool = True,
                 bars: pd.DataFrame | None = None) -> pd.DataFrame:
    """Over :func:`metric_bars`: the best run's bar in red, the ticked runs' outlined.

    ``bars``: :func:`metric_bars` of the same runs and options, when already made.

    Returns
    -------
    pandas.DataFrame
        The bars' columns, and ``mark`` ("best" or "ticked"), ``colour`` (fill),
        ``fill`` (fill alpha), ``line`` (outline colour) and ``width`` (outline width).
    """
    data = metric_bars(runs, column, order=order, logy=logy) if bars is None else bars
    best = best_run(runs)
    run = data["run"].to_numpy()
    top = np.flatnonzero(run == best) if best is not None else np.empty(0, dtype=int)
    ticked = np.flatnonzero(np.isin(run, np.asarray(picked, dtype=run.dtype)))
    rows = np.concatenate([top, ticked])
    if not len(rows):
        return _empty([*data.columns, *_BAR_MARKS])
    is_best = np.arange(len(rows)) < len(top)
    return pd.DataFrame({**{c: data[c].to_numpy()[rows] for c in data.columns},
                         "mark": np.where(is_best, "best", "ticked"),
                         "colour": np.where(is_best, _BEST, _PICKED),
                         "fill": np.where(is_best, 1.0, 0.0),
                         "line": np.where(is_best, _BEST, _PICKED),
                         "width": np.where(is_best, 0.0, 1.5)})


#: Metrics drawn on a log axis: the cost and the integral indices (they span decades and
#: are positive); the others (overshoot, times, errors) can be 0 or negative.
_LOG_PREFIXES = ("cost", "ise_", "iae_", "itae_", "itse_")


def log_metric(name: str) -> bool:
    """Whether a metric is drawn on a log axis (the cost and the integral indices)."""
    return name.startswith(_LOG_PREFIXES)


def _plottable(runs: pd.DataFrame | None, x: str, y: str) -> pd.DataFrame:
    """The runs a trade-off view draws: finite ``x`` and ``y``, and > 0 on a log axis."""
    if runs is None or runs.empty or x not in runs or y not in runs:
        return _empty([x, y, "run", "feasible"])
    keep = _finite(runs, x) & _finite(runs, y)
    for c in (x, y):
        if log_metric(c):
            keep &= runs[c].to_numpy(dtype=float) > 0
    return runs[keep]


def pareto_points(runs: pd.DataFrame | None, x: str, y: str) -> pd.DataFrame:
    """Every run with finite ``x`` and ``y``: ``x``, ``y``, ``run`` and ``feasible``.

    ``feasible`` is 1.0 for a run that meets the constraints, else 0.0 (the figure draws
    them blue and orange). The cost and the integral indices are drawn on log axes
    (:func:`log_metric`), where runs with a value <= 0 are left out.
    """
    data = _plottable(runs, x, y)
    return pd.DataFrame({x: data[x].to_numpy(dtype=float), y: data[y].to_numpy(dtype=float),
                         "run": data["run"].to_numpy(),
                         "feasible": data["feasible"].to_numpy(dtype=bool).astype(float)})


def pareto_marks(runs: pd.DataFrame | None, x: str, y: str, picked: list[int], *,
                 constraints: list | None = None
                 ) -> tuple[pd.DataFrame, pd.DataFrame, list[float], list[float]]:
    """Marks over :func:`pareto_points`.

    Returns
    -------
    front : pandas.DataFrame
        ``x`` and ``y`` of the Pareto front of the feasible runs, sorted by ``x``.
    marks : pandas.DataFrame
        The front's runs (red dots, ``mark`` "front"), then the ticked runs and the best
        run (:func:`point_marks`).
    vlines, hlines : list of float
        The bounds of the constraints on ``x`` and on ``y`` (drawn as dashed lines).
    """
    from udviz.search.analysis import pareto_front

    cols = [x, y]
    ok = _plottable(runs, x, y)
    feasible = ok[ok["feasible"].to_numpy(dtype=bool)] if len(ok) else ok
    front = feasible[pareto_front(feasible[x].to_numpy(dtype=float),
                                  feasible[y].to_numpy(dtype=float))] \
        if len(feasible) else feasible
    front = front.sort_values([x, y])
    on_front = front[[*cols, "run"]].assign(mark="front", colour=_BEST, line=_BEST,
                                            marker="circle", size=7.0, fill=1.0)
    few = point_marks(ok, cols, best_run(runs), picked, big=16)
    marks = pd.concat([on_front, few], ignore_index=True) if len(on_front) else few
    vlines = [float(c.bound) for c in constraints or [] if c.metric == x]
    hlines = [float(c.bound) for c in constraints or [] if c.metric == y]
    return front[cols].reset_index(drop=True), marks, vlines, hlines


def step_marks(traj: Trajectories, run: int = 0) -> dict[str, dict]:
    """What one run's step responses are judged by, per step output.

    For each output whose reference is a step (constant after ``t = 0`` and away from the
    initial output): the reference ``r``, the settling band ``r +- 2 % |S|``
    (:data:`udviz.metrics.SETTLING_BAND` of the step ``S = r - y0``), the peak (time and
    value), the overshoot and the settling time (:mod:`udviz.metrics`).

    Returns
    -------
    dict output -> dict
        ``r``, ``band`` (low, high), ``t_peak``, ``y_peak``, ``overshoot`` (percent) and
        ``settling_time`` (s; inf if not settled); outputs without a step are left out.
    """
    from udviz import metrics

    out = {}
    t = traj.t
    for j, name in enumerate(traj.output_names):
        y = traj.outputs[run, :, j]
        ref = traj.references[run, :, j]
        if not np.all(np.isfinite(y)) or np.ptp(ref) > 1e-12 * max(1.0, abs(ref[0])):
            continue
        r = float(ref[0])
        step = r - float(y[0])
        if abs(step) < 1e-12 * max(1.0, abs(r)):
            continue
        sign = np.sign(step)
        k = int(np.argmax(sign * (y - r)))
        half = metrics.SETTLING_BAND * abs(step)
        out[name] = {"r": r, "band": (r - half, r + half), "t_peak": float(t[k]),
                     "y_peak": float(y[k]),
                     "overshoot": float(metrics.overshoot(t, y, r)),
                     "settling_time": float(metrics.settling_time(t, y, r))}
    return out
