"""HoloViews figures of a search: design scatter, cost and overshoot bars, responses.

Functions of data only (DataFrames, trajectories); the dashboard places them.
"""

from __future__ import annotations

from itertools import combinations
from typing import TYPE_CHECKING

import holoviews as hv
import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from udviz.app.state import Envelope
    from udviz.sim import Trajectories

__all__ = ["best_bar", "best_so_far", "design_pairs", "design_points", "responses",
           "robust_responses", "run_bars"]

_BEST = "#d62728"
_RUN = "#1f77b4"
#: Colours of the runs of a robust response view (a band and its nominal curve each).
_CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")
#: Tools of the figures whose points or bars select runs (see :func:`selectable`).
_SELECT_TOOLS = ["hover", "tap", "box_select", "lasso_select"]


def design_points(runs: pd.DataFrame | None, pair: tuple[str, str], *,
                  size: int = 170) -> hv.Points:
    """One pair of gains of the design as a scatter (hover shows the run number)."""
    cols = [*pair, "run"]
    data = runs[cols] if runs is not None and not runs.empty else pd.DataFrame(
        {c: pd.Series(dtype=float) for c in cols})
    return hv.Points(data, kdims=list(pair), vdims=["run"]).opts(
        size=3, width=size, height=size, color=_RUN, alpha=0.6, tools=_SELECT_TOOLS,
        framewise=True)


def design_pairs(gains: list[str], *, max_pairs: int = 15) -> list[tuple[str, str]]:
    """The pairs of gains a scatter matrix shows: every pair, at most ``max_pairs``."""
    return list(combinations(gains, 2))[:max_pairs]


def _bar_data(runs: pd.DataFrame | None, column: str, logy: bool) -> pd.DataFrame:
    """Bars as rectangles on a numeric run axis (it stays numeric while data streams in)."""
    cols = [*_rect_dims(column), "run", column]
    if runs is None or runs.empty or column not in runs:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in cols})
    data = runs[["run", column]].replace([np.inf, -np.inf], np.nan).dropna()
    if logy:
        data = data[data[column] > 0]
    run = data["run"].to_numpy(dtype=float)
    value = data[column].to_numpy(dtype=float)
    # A log axis has no zero: the bars start at half the smallest value.
    base = (value.min() / 2 if len(value) else 1.0) if logy else 0.0
    x0, y0, x1, y1 = _rect_dims(column)
    return pd.DataFrame({x0: run - 0.4, y0: np.full_like(value, base), x1: run + 0.4,
                         y1: value, "run": data["run"].to_numpy(), column: value})


def _rect_dims(column: str) -> list[str]:
    # The y names differ per column, so figures of one layout share the run axis only.
    return ["run_from", f"{column}_from", "run_to", f"{column}_to"]


def run_bars(runs: pd.DataFrame | None, *, column: str = "cost", title: str = "Cost per run",
             logy: bool = True) -> hv.Rectangles:
    """One bar per run (diverged runs, and for a log scale non-positive values, left out)."""
    data = _bar_data(runs, column, logy)
    return hv.Rectangles(data, kdims=_rect_dims(column), vdims=["run", column]).opts(
        color=_RUN, line_alpha=0, width=760, height=260, tools=_SELECT_TOOLS[:3],
        title=title, logy=logy, framewise=True, xlabel="run", ylabel=column)


def best_bar(runs: pd.DataFrame | None, *, column: str = "cost",
             logy: bool = True) -> hv.Rectangles:
    """The best run's bar (lowest value), in red; empty when there is none."""
    data = _bar_data(runs, column, logy)
    best = data.loc[[data[column].idxmin()]] if len(data) else data
    return hv.Rectangles(best, kdims=_rect_dims(column), vdims=["run", column]).opts(
        color=_BEST, line_alpha=0)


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

