"""HoloViews figures of a search: design scatter, cost and overshoot bars, responses.

Functions of data only (DataFrames, trajectories); the dashboard places them.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import holoviews as hv
import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from udviz.app.state import Envelope
    from udviz.sim import Trajectories

__all__ = [
    "best_so_far",
    "compact_runs",
    "design_matrix",
    "design_matrix_marks",
    "gain_marks",
    "gain_points",
    "influence_bars",
    "judged",
    "left_out",
    "log_metric",
    "matrix_cells",
    "matrix_frame",
    "matrix_points",
    "metric_bars",
    "metric_marks",
    "ordered",
    "pair_marks",
    "pair_points",
    "pareto_marks",
    "pareto_points",
    "responses",
    "robust_responses",
    "step_marks",
]

_BEST = "#d62728"
_RUN = "#1f77b4"
#: Colours of the runs of a robust response view (a band and its nominal curve each).
_CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")
#: Tools of the figures whose points or bars select runs (see :func:`selectable`).
_SELECT_TOOLS = ["hover", "tap", "box_select", "lasso_select"]


def responses(traj, runs: list[int], envelope: Envelope | None = None) -> hv.Layout:
    """Outputs against references over time, and the plant inputs, for a few runs.

    Drawn by the response object itself (:meth:`udviz.sim.Trajectories.plot`), labelled by
    run number; with the ``envelope`` of a robust search, by :func:`robust_responses`.
    """
    if traj is None:
        return hv.Layout([hv.Curve([], "t", "output").opts(title="Responses: no run yet")])
    if envelope is not None:
        return robust_responses(traj, runs, envelope)
    return traj.plot(labels=[f"run {run}" for run in runs])


def robust_responses(traj: Trajectories, runs: list[int], envelope: Envelope, *,
                     width: int = 460, height: int = 220, cols: int = 2) -> hv.Layout:
    """Nominal responses of a few runs of a robust search, each in its band over the plants.

    Parameters
    ----------
    traj : Trajectories
        The runs on the nominal plant.
    runs : list of int
        Their run numbers (the labels).
    envelope : Envelope
        Their lowest and highest values over the plant variants and the nominal plant
        (:func:`udviz.app.state.envelope`), drawn as filled bands (:class:`holoviews.Area`).
    width, height : int
        Size of each panel, pixels.
    cols : int
        Panels per row.

    Returns
    -------
    holoviews.Layout
        One panel per output (the reference dashed in black), one per input.
    """
    tdim = hv.Dimension("t", label="t", unit="s")
    div = [f"run {r}: {int(d)} diverged" for r, d in zip(runs, envelope.diverged_variants,
                                                         strict=True) if d]
    note = f"band over {envelope.samples} variants" + (f" ({', '.join(div)})" if div else "")

    def panel(name: str, unit: str, nominal: np.ndarray, low: np.ndarray, high: np.ndarray,
              ref: np.ndarray | None, title: str) -> hv.Overlay:
        ydim = hv.Dimension(name, label=f"{name} ({unit})" if unit else name)
        top = hv.Dimension(f"{name}_high", label=ydim.label)
        parts = [] if ref is None else [hv.Curve((envelope.t, ref), tdim, ydim,
                                                 label="reference").opts(
            color="black", line_dash="dashed")]
        for k, r in enumerate(runs):
            color = _CYCLE[k % len(_CYCLE)]
            parts.append(hv.Area((envelope.t, low[k], high[k]), tdim, [ydim, top],
                                 label=f"run {r} band").opts(
                color=color, fill_alpha=0.2, line_alpha=0))
            parts.append(hv.Curve((envelope.t, nominal[k]), tdim, ydim,
                                  label=f"run {r} nominal").opts(color=color))
        return hv.Overlay(parts).opts(title=title, width=width, height=height,
                                      legend_position="right")

    plots = [panel(name, unit, traj.outputs[:, :, j], envelope.outputs_low[:, :, j],
                   envelope.outputs_high[:, :, j], traj.references[0, :, j],
                   f"{name}: nominal, {note}")
             for j, (name, unit) in enumerate(zip(traj.output_names, traj.output_units,
                                                  strict=True))]
    plots += [panel(name, unit, traj.inputs[:, :, j], envelope.inputs_low[:, :, j],
                    envelope.inputs_high[:, :, j], None, f"input {name}")
              for j, (name, unit) in enumerate(zip(traj.input_names, traj.input_units,
                                                   strict=True))]
    return hv.Layout(plots).cols(cols)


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



# ---------------------------------------------------------------------- the cockpit views
#
# Each view is a pair: a base element holding every run that can be selected (its
# Selection1D stream ticks runs, the row order being the element's data order, with a
# ``run`` column), and its marks drawn over it: one element whose rows are the diverged
# runs, the runs ticked anywhere and the best run, each styled by its own columns (one
# glyph to update, not one per kind), plus the few lines a view needs.

#: Colours of what the marks mean, the same in every view.
_PICKED = "#000000"
_DIVERGED = "#7f7f7f"
_INFEASIBLE = "#ff7f0e"
_BAND = "#2ca02c"
#: Margin of each cell of the design matrix, a fraction of the cell.
_PAD = 0.08


def _empty(columns: list[str]) -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series(dtype=float) for c in columns})


def _finite(runs: pd.DataFrame, column: str) -> np.ndarray:
    return np.isfinite(pd.to_numeric(runs[column], errors="coerce").to_numpy(dtype=float))


def _best_run(runs: pd.DataFrame | None) -> int | None:
    """Run number of the best run (rank 1, else the lowest finite cost); None if none."""
    if runs is None or runs.empty:
        return None
    if "rank" in runs and runs["rank"].notna().any():
        return int(runs.loc[runs["rank"].idxmin(), "run"])
    cost = runs["cost"].replace([np.inf, -np.inf], np.nan)
    return None if cost.isna().all() else int(runs.loc[cost.idxmin(), "run"])


def _point_marks(frame: pd.DataFrame, cols: list[str], best: int | None, picked: list[int],
                 *, diverged: pd.DataFrame | None = None,
                 big: int = 12) -> hv.Overlay | hv.Points:
    """The marks of a scatter: diverged runs, then the ticked runs and the best run.

    The diverged runs (grey x, one style for all: there can be thousands), then one
    element of the few ticked runs (black rings) and the best run (red star, drawn last,
    on top), each row styled by its own columns.
    """
    gone = diverged[[*cols, "run"]] if diverged is not None and len(diverged) else \
        _empty([*cols, "run"])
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
    data = pd.concat(parts, ignore_index=True) if parts else _empty(
        [*cols, "run", "mark", "colour", "line", "marker", "size", "fill"])
    few = hv.Points(data, kdims=cols, vdims=["run", "mark", "colour", "line", "marker",
                                             "size", "fill"]).opts(
        color=hv.dim("colour"), line_color=hv.dim("line"), marker=hv.dim("marker"),
        size=hv.dim("size"), fill_alpha=hv.dim("fill"), line_width=1.5,
        tools=["hover"], hover_tooltips=[("run", "@run"), ("", "@mark")])
    if diverged is None:  # a view without diverged runs: the few marks alone
        return few
    return hv.Points(gone, kdims=cols, vdims=["run"]).opts(
        color=_DIVERGED, marker="x", size=5) * few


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


_MATRIX_COLS = ["X", "Y", "run", "cost", "stage", "pair", "x", "y"]


#: Most runs the compact matrix of more than six gains draws (66 cells of 12 gains hold
#: every run each; beyond this its updates block the page for seconds).
MAX_COMPACT_RUNS = 500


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
        ``X``, ``Y`` (matrix coordinates), ``run``, ``cost``, ``stage``, ``pair``
        (``"x gain / y gain"``), ``x`` and ``y`` (the gains' values), cell by cell.
    """
    if runs is None or runs.empty:
        return _empty(_MATRIX_COLS)
    keep = ~_finite(runs, "cost") if diverged else _finite(runs, "cost")
    r = runs[keep]
    if r.empty:
        return _empty(_MATRIX_COLS)
    s = len(gains)
    unit = {}
    for g in gains:
        lo, hi = (float(v) for v in ranges[g])
        unit[g] = (r[g].to_numpy(dtype=float) - lo) / (hi - lo if hi > lo else 1.0)
    stage = r["stage"].to_numpy() if "stage" in r else np.zeros(len(r), dtype=int)
    parts = []
    for i in range(1, s):
        for j in range(i):
            parts.append(pd.DataFrame({
                "X": j + _PAD + unit[gains[j]] * (1 - 2 * _PAD),
                "Y": s - 1 - i + _PAD + unit[gains[i]] * (1 - 2 * _PAD),
                "run": r["run"].to_numpy(), "cost": r["cost"].to_numpy(dtype=float),
                "stage": stage, "pair": f"{gains[j]} / {gains[i]}",
                "x": r[gains[j]].to_numpy(dtype=float),
                "y": r[gains[i]].to_numpy(dtype=float)}))
    return pd.concat(parts, ignore_index=True) if parts else _empty(_MATRIX_COLS)


def _coloured(data: pd.DataFrame, colour: str) -> tuple[pd.DataFrame, dict]:
    """The points to draw and their colour: by stage, or by cost on a log scale (> 0)."""
    if colour == "stage":
        return data.assign(stage=data["stage"].astype(str)), {"color": "stage",
                                                               "cmap": "Category10"}
    return data[data["cost"] > 0], {"color": "cost", "cmap": "viridis", "logz": True,
                                    "colorbar": True, "clabel": "cost (log scale)"}


def _cost_dim(data: pd.DataFrame) -> hv.Dimension:
    """The cost dimension with the data's range (a log colour bar needs one, runs or not)."""
    cost = data["cost"].to_numpy(dtype=float)
    rng = (float(cost.min()), float(cost.max())) if len(cost) else (1.0, 10.0)
    if rng[0] == rng[1]:
        rng = (rng[0] / 2, rng[0] * 2)
    return hv.Dimension("cost", range=rng)


def design_matrix(runs: pd.DataFrame | None, gains: list[str], ranges: dict, *,
                  colour: str = "cost", size: int = 600) -> hv.Points:
    """The design as a lower-triangle scatter matrix, one figure, coloured by cost or stage.

    Parameters
    ----------
    runs : pandas.DataFrame or None
        The runs so far.
    gains : list of str
        The gains, in the problem's order.
    ranges : dict
        gain -> (low, high): each cell spans its gains' ranges.
    colour : {"cost", "stage"}
        Colour by cost on a log scale (runs with a finite cost; diverged runs are marked
        by :func:`design_matrix_marks`), or by stage of a sequential search.
    size : int
        Width and height of the figure, pixels.
    """
    shown = compact_runs(runs, gains)
    data, style = _coloured(matrix_points(shown, gains, ranges), colour)
    s = len(gains)
    of = f", {len(shown)} of {len(runs)} runs" if shown is not runs else ""
    # numbers only go to the page: a string per point (the pair's names) made the
    # message of a 12-gain matrix of a thousand runs take seconds
    vdims = [_cost_dim(data) if c == "cost" else c for c in _MATRIX_COLS[2:] if c != "pair"]
    return hv.Points(data, kdims=["X", "Y"], vdims=vdims).opts(
        size=4 if s <= 6 else 2, alpha=0.85, tools=_SELECT_TOOLS, width=size + 110,
        height=size, xaxis=None, yaxis=None, xlim=(0, s), ylim=(0, s),
        show_grid=False, framewise=True,
        title="Design: each gain against each other gain (colour: "
              + ("stage" if colour == "stage" else "cost, log scale") + of + ")", **style)


def matrix_frame(gains: list[str], ranges: dict) -> hv.Overlay:
    """The design matrix's cells and the gain names on its diagonal (they do not change)."""
    cells = matrix_cells(gains, ranges)
    grid = hv.Rectangles(cells[["x0", "y0", "x1", "y1"]].to_numpy(dtype=float),
                         kdims=["X", "Y", "X1", "Y1"]).opts(
        fill_alpha=0, line_color="#999999", line_width=0.5)
    diag = cells[cells["diagonal"]]
    names = hv.Labels((diag["x0"] + 0.5, diag["y0"] + 0.5, diag["label"]),
                      ["X", "Y"], "label").opts(text_font_size="8pt" if len(gains) > 6
                                                else "10pt", text_color="#777777")
    return grid * names


def design_matrix_marks(runs: pd.DataFrame | None, gains: list[str], ranges: dict,
                        picked: list[int]) -> hv.Overlay:
    """Diverged runs (grey x), ticked runs (rings) and the best run (star) in every cell."""
    shown = compact_runs(runs, gains)
    points = matrix_points(runs, gains, ranges)  # the best and ticked runs are always there
    return _point_marks(points, ["X", "Y"], _best_run(runs), picked,
                        diverged=matrix_points(shown, gains, ranges, diverged=True),
                        big=12 if len(gains) <= 6 else 8)


def pair_points(runs: pd.DataFrame | None, pair: tuple[str, str], *, colour: str = "cost",
                size: int = 420) -> hv.Points:
    """One pair of gains at full size, on their own axes, coloured like the matrix."""
    cols = [*pair, "run", "cost", "stage"]
    data = _empty(cols) if runs is None or runs.empty else runs[_finite(runs, "cost")][cols]
    data, style = _coloured(data, colour)
    return hv.Points(data, kdims=list(pair), vdims=["run", _cost_dim(data), "stage"]).opts(
        size=5, alpha=0.85, tools=_SELECT_TOOLS, width=size + 110, height=size,
        framewise=True, title=f"{pair[0]} against {pair[1]}", **style)


def pair_marks(runs: pd.DataFrame | None, pair: tuple[str, str],
               picked: list[int]) -> hv.Overlay:
    """The best run, the diverged runs and the ticked runs over :func:`pair_points`."""
    cols = list(pair)
    if runs is None or runs.empty:
        runs = _empty([*cols, "run", "cost"])
    finite = _finite(runs, "cost") if len(runs) else np.zeros(0, dtype=bool)
    return _point_marks(runs, cols, _best_run(runs), picked, diverged=runs[~finite],
                        big=16)


def gain_points(runs: pd.DataFrame | None, gain: str, *, unit: str = "",
                width: int = 280, height: int = 200) -> hv.Points:
    """Cost against one gain, every run with a positive finite cost (log cost axis)."""
    cols = [gain, "cost", "run"]
    if runs is None or runs.empty:
        data = _empty(cols)
    else:
        data = runs[_finite(runs, "cost") & (runs["cost"] > 0)][cols]
    # one dimension name per axis in the base and its marks, or their ranges part
    return hv.Points(data, kdims=[gain, _cost_dim(data)], vdims=["run"]).opts(
        size=3, color=_RUN, alpha=0.5, tools=_SELECT_TOOLS, logy=True, width=width,
        height=height, framewise=True, title=f"cost against {gain}",
        xlabel=f"{gain} ({unit})" if unit else gain)


def gain_marks(runs: pd.DataFrame | None, gain: str, picked: list[int], *,
               trend: pd.DataFrame | None = None) -> hv.Overlay:
    """Marks over :func:`gain_points`.

    The main-effect trend (the mean log cost over bins of the gain, ``trend`` from
    :func:`udviz.search.main_effects`), the ticked runs and the best run (red star).
    """
    cols = [gain, "cost"]
    if runs is None or runs.empty:
        runs = _empty([*cols, "run"])
    ok = runs[_finite(runs, "cost") & (runs["cost"] > 0)] if len(runs) else runs
    line = (trend["x"], 10 ** trend["mean"]) if trend is not None and len(trend) else ([], [])
    return hv.Curve(line, gain, "cost").opts(color="#444444", line_width=2) * \
        _point_marks(ok, cols, _best_run(runs), picked)


def influence_bars(table: pd.DataFrame | None, *, gains: list[str] | None = None,
                   width: int = 250) -> hv.Bars:
    """The gains ranked by influence (from :func:`udviz.search.influence`), most first.

    Bars are red where the cost rises with the gain and blue where it falls. Without a
    table, the ``gains`` are drawn with no bar (the axis stays categorical, as a
    DynamicMap that later gets a table needs).
    """
    if table is None or table.empty:
        names = list(gains or [])
        data = pd.DataFrame({"gain": names, "influence": np.zeros(len(names)),
                             "cost rises with it": ["no"] * len(names)})
        title = "Which gains matter: no runs yet"
    else:
        data = pd.DataFrame({"gain": table["gain"], "influence": table["influence"],
                             "cost rises with it": np.where(table["direction"] > 0, "yes",
                                                            "no")})
        attrs = table.attrs
        extra = f", R^2 = {attrs['r2']:.2f}" if "r2" in attrs else ""
        title = f"{'main effect' if attrs.get('method') == 'main_effect' else 'SRC'}" \
            f" of log cost{extra}"
    return hv.Bars(data, kdims=["gain"], vdims=["influence", "cost rises with it"]).opts(
        color="cost rises with it", cmap={"yes": _BEST, "no": _RUN}, width=width,
        height=200, title=title, tools=["hover"], xrotation=45,
        show_legend=False, framewise=True)


def ordered(runs: pd.DataFrame | None, column: str, *, order: str = "value") -> pd.DataFrame:
    """The runs with a finite ``column``, as a bar each: ``position``, ``run``, the value.

    ``order="value"``: position 1 is the lowest value (ties by run number); ``"run"``: the
    run number is the position.
    """
    if runs is None or runs.empty or column not in runs:
        return _empty(["position", "run", column])
    data = runs[["run", column]][_finite(runs, column)]
    if order == "value":
        data = data.sort_values([column, "run"], kind="stable")
        position = np.arange(1, len(data) + 1)
    else:
        position = data["run"].to_numpy()
    return pd.DataFrame({"position": position, "run": data["run"].to_numpy(),
                         column: data[column].to_numpy(dtype=float)})


def _rects(data: pd.DataFrame, column: str, logy: bool) -> pd.DataFrame:
    if logy:
        data = data[data[column] > 0]
    value = data[column].to_numpy(dtype=float)
    base = (value.min() / 2 if len(value) else 1.0) if logy else 0.0
    pos = data["position"].to_numpy(dtype=float)
    # the y names differ per column, so the figures of one layout share the run axis only
    return pd.DataFrame({"x0": pos - 0.4, f"{column}_from": np.full_like(value, base),
                         "x1": pos + 0.4, column: value, "run": data["run"].to_numpy()})


def metric_bars(runs: pd.DataFrame | None, column: str, *, order: str = "value",
                logy: bool = True, title: str | None = None, width: int = 440,
                height: int = 220) -> hv.Rectangles:
    """One bar per run of one metric, sorted by value (default) or in run order.

    Runs with a non-finite value (diverged) are left out, and on a log axis runs with a
    value <= 0 (:func:`left_out` counts them). The title stays the same from one update
    to the next (a new title re-lays the figure out in the browser).
    """
    data = ordered(runs, column, order=order)
    bars = _rects(data, column, logy)
    xlabel = f"runs by {column}, lowest first" if order == "value" else "run"
    # An explicit range: a log axis first drawn without data keeps a broken one.
    value = bars[column].to_numpy(dtype=float)
    low = float(bars[f"{column}_from"].min()) if len(bars) else (0.1 if logy else 0.0)
    high = float(value.max()) if len(value) else 1.0
    ydim = hv.Dimension(column, range=(low, high if high > low else low + 1.0))
    return hv.Rectangles(bars, kdims=["x0", f"{column}_from", "x1", ydim],
                         vdims=["run"]).opts(
        color=_RUN, line_alpha=0, width=width, height=height, tools=_SELECT_TOOLS[:3],
        title=title or column,
        logy=logy, framewise=True, xlabel=xlabel, ylabel=column)


def left_out(runs: pd.DataFrame | None, column: str, *, logy: bool = True) -> int:
    """How many runs :func:`metric_bars` leaves out (non-finite, or <= 0 on a log axis)."""
    if runs is None or runs.empty or column not in runs:
        return 0
    value = pd.to_numeric(runs[column], errors="coerce").to_numpy(dtype=float)
    keep = np.isfinite(value) & (value > 0) if logy else np.isfinite(value)
    return int((~keep).sum())


def metric_marks(runs: pd.DataFrame | None, column: str, picked: list[int], *,
                 order: str = "value", logy: bool = True) -> hv.Rectangles:
    """Over :func:`metric_bars`: the best run's bar in red, the ticked runs' outlined."""
    data = _rects(ordered(runs, column, order=order), column, logy)
    best = _best_run(runs)
    ticked = data[data["run"].isin(picked)].assign(mark="ticked", fill=_PICKED, alpha=0.0,
                                                   line=_PICKED, width=1.5)
    top = data[data["run"] == best].assign(mark="best", fill=_BEST, alpha=1.0,
                                           line=_BEST, width=0.0)
    rows = pd.concat([top, ticked], ignore_index=True)
    kd = ["x0", f"{column}_from", "x1", column]
    return hv.Rectangles(rows, kdims=kd, vdims=["run", "mark", "fill", "alpha", "line",
                                                "width"]).opts(
        fill_color=hv.dim("fill"), fill_alpha=hv.dim("alpha"), line_color=hv.dim("line"),
        line_width=hv.dim("width"), tools=["hover"],
        hover_tooltips=[("run", "@run"), ("", "@mark")])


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


def pareto_points(runs: pd.DataFrame | None, x: str, y: str, *, width: int = 640,
                  height: int = 420) -> hv.Points:
    """Every run with finite ``x`` and ``y``: feasible ones blue, infeasible orange.

    The cost and the integral indices are drawn on log axes (:func:`log_metric`), where
    runs with a value <= 0 are left out.
    """
    cols = [x, y, "run", "feasible"]
    data = _plottable(runs, x, y)[cols]
    ok = data["feasible"].to_numpy(dtype=bool)
    data = data.assign(feasible=np.where(ok, "yes", "no"),
                       colour=np.where(ok, _RUN, _INFEASIBLE))
    return hv.Points(data, kdims=[x, y], vdims=["run", "feasible", "colour"]).opts(
        color="colour", size=5, alpha=0.6,
        tools=_SELECT_TOOLS, width=width, height=height, framewise=True,
        logx=log_metric(x), logy=log_metric(y), show_legend=False,
        title=f"Trade-off: {y} against {x} (both lower is better)")


def pareto_marks(runs: pd.DataFrame | None, x: str, y: str, picked: list[int], *,
                 constraints: list | None = None) -> hv.Overlay:
    """Marks over :func:`pareto_points`.

    The Pareto front of the feasible runs (red), the constraints on ``x`` or ``y`` (dashed
    lines), the best run (star) and the ticked runs.
    """
    from udviz.search.analysis import pareto_front

    cols = [x, y]
    ok = _plottable(runs, x, y)
    feasible = ok[ok["feasible"].to_numpy(dtype=bool)] if len(ok) else ok
    front = feasible[pareto_front(feasible[x].to_numpy(dtype=float),
                                  feasible[y].to_numpy(dtype=float))] \
        if len(feasible) else feasible
    front = front.sort_values([x, y])
    best = _best_run(runs)
    on_front = front[[*cols, "run"]].assign(mark="front", colour=_BEST, line=_BEST,
                                            marker="circle", size=7.0, fill=1.0)
    few = _point_marks(ok, cols, best, picked, big=16)
    few = few.clone(pd.concat([on_front, few.dframe()], ignore_index=True))
    parts = [hv.Curve(front[cols], x, y, label="Pareto front").opts(
                 color=_BEST, interpolation="steps-post", line_width=1.5), few]
    for c in constraints or []:
        if c.metric == x:
            parts.append(hv.VLine(c.bound, label=str(c)).opts(
                color=_INFEASIBLE, line_dash="dashed"))
        elif c.metric == y:
            parts.append(hv.HLine(c.bound, label=str(c)).opts(
                color=_INFEASIBLE, line_dash="dashed"))
    return hv.Overlay(parts).opts(show_legend=False)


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


def judged(layout: hv.Layout, traj: Trajectories, *, run: int = 0,
           label: str = "best") -> hv.Layout:
    """The response layout with one run judged against what its steps are scored by.

    On each step output's panel: the settling band (green), the peak and overshoot (red
    marker), the settling time (dashed line), and both figures in the title.
    """
    marks = step_marks(traj, run)
    panels = list(layout)
    for j, name in enumerate(traj.output_names):
        if name not in marks or j >= len(panels):
            continue
        m = marks[name]
        ts = m["settling_time"]
        # the panel's own axes: marks on default x / y would link every panel's y range
        curve = next(iter(panels[j].traverse(lambda e: e, [hv.Curve])))
        dims = [curve.kdims[0], curve.vdims[0]]
        settle = f"settled {ts:.2f} s" if math.isfinite(ts) else "not settled"
        extra = hv.HSpan(*m["band"], kdims=dims).opts(color=_BAND, alpha=0.2) * hv.Points(
            [(m["t_peak"], m["y_peak"])], kdims=dims, label="peak").opts(
            color=_BEST, size=9, marker="triangle")
        if math.isfinite(ts):
            extra = extra * hv.VLine(ts, kdims=dims).opts(color=_BAND, line_dash="dashed")
        panels[j] = (panels[j] * extra).opts(
            title=f"{name}, {label}: {m['overshoot']:.1f} % over, {settle}")
    return hv.Layout(panels).cols(layout._max_cols)
