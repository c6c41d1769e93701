"""HoloViews figures of a search: design scatter, cost and overshoot bars, responses.

Functions of data only (DataFrames, trajectories); the dashboard places them.
"""

from __future__ import annotations

from itertools import combinations

import holoviews as hv
import numpy as np
import pandas as pd

__all__ = ["best_so_far", "cost_bars", "design_matrix", "overshoot_bars", "responses"]

_BEST = "#d62728"
_RUN = "#1f77b4"


def design_matrix(runs: pd.DataFrame | None, gains: list[str], *, pair: tuple[str, str]
                  | None = None, cd2: float | None = None, max_pairs: int = 15) -> hv.Layout:
    """The design's gains as a scatter matrix (pairs of gains), titled with its CD2."""
    title = "Design" + (f": CD2 = {cd2:.4g}" if cd2 is not None else "")
    if runs is None or runs.empty:
        return hv.Layout([hv.Points([], kdims=list(gains[:2])).opts(title=title)])
    pairs = [pair] if pair else list(combinations(gains, 2))[:max_pairs]
    size = 420 if pair else 170
    plots = [hv.Points(runs, kdims=list(p)).opts(size=3, width=size, height=size,
                                                 color=_RUN, alpha=0.6, tools=["hover"])
             for p in pairs]
    return hv.Layout(plots).opts(title=title).cols(5)


def cost_bars(runs: pd.DataFrame | None, *, column: str = "cost",
              title: str = "Cost per run", logy: bool = True) -> hv.Overlay:
    """Cost of every run as bars, the best one marked; diverged runs are left out."""
    if runs is None or runs.empty or column not in runs:
        return hv.Overlay([hv.Bars([], "run", column).opts(title=title)])
    data = runs[["run", column]].replace([np.inf, -np.inf], np.nan).dropna()
    if logy:
        data = data[data[column] > 0]
    ylim = (float(data[column].min()) / 2, None) if logy and len(data) else (None, None)
    bars = hv.Bars(data, "run", column).opts(color=_RUN, line_alpha=0, width=760, height=260,
                                             xaxis=None, tools=["hover"], title=title,
                                             logy=logy, ylim=ylim)
    if data.empty:
        return hv.Overlay([bars])
    best = data.loc[[data[column].idxmin()]]
    mark = hv.Bars(best, "run", column).opts(color=_BEST, line_alpha=0)
    return (bars * mark).opts(title=f"{title} (best: run {int(best['run'].iloc[0])}, "
                                    f"{best[column].iloc[0]:.4g})")


def overshoot_bars(runs: pd.DataFrame | None, outputs: list[str]) -> list[hv.Overlay]:
    """Overshoot (%) per run, one figure for each output that has one."""
    cols = [f"overshoot_{o}" for o in outputs if runs is not None and f"overshoot_{o}" in runs]
    if not cols:
        return [hv.Overlay([hv.Bars([], "run", "overshoot").opts(
            title="Overshoot: defined for step responses only", height=120)])]
    return [cost_bars(runs, column=c, title=f"Overshoot {c[10:]} (%)", logy=False)
            for c in cols]


def responses(traj, runs: list[int]) -> hv.Layout:
    """Outputs against references over time, and the plant inputs, for a few runs."""
    if traj is None:
        return hv.Layout([hv.Curve([], "t", "output").opts(title="Responses: no run yet")])
    plots = []
    for j, name in enumerate(traj.output_names):
        curves = [hv.Curve((traj.t, traj.references[0, :, j]), "t", name,
                           label="reference").opts(color="black", line_dash="dashed")]
        for k, run in enumerate(runs):
            curves.append(hv.Curve((traj.t, traj.outputs[k, :, j]), "t", name,
                                   label=f"run {run}"))
        plots.append(hv.Overlay(curves).opts(title=name, width=460, height=220,
                                             legend_position="right"))
    for j, name in enumerate(traj.input_names):
        curves = [hv.Curve((traj.t, traj.inputs[k, :, j]), "t", name, label=f"run {run}")
                  for k, run in enumerate(runs)]
        plots.append(hv.Overlay(curves).opts(title=f"input {name}", width=460, height=200))
    return hv.Layout(plots).cols(2)


def best_so_far(results: dict) -> hv.Overlay:
    """Best cost after each run, one curve per method (a log scale)."""
    curves = []
    for name, r in results.items():
        y = r.best_so_far()
        ok = np.isfinite(y) & (y > 0)
        x = np.arange(1, len(y) + 1)
        curves.append(hv.Curve((x[ok], y[ok]), "runs", "best cost", label=name))
    if not curves:
        curves = [hv.Curve([], "runs", "best cost")]
    return hv.Overlay(curves).opts(title="Best cost so far", logy=True, width=700, height=320,
                                   legend_position="top_right")
