"""The cockpit's figures: Bokeh figures of the runs, built once and updated by data alone.

Each figure of runs is a :class:`RunFigure`: a Bokeh figure whose *base* data source
holds the runs it can select (a ``run`` column; a tap, box or lasso selection on it
calls ``on_select`` with those runs' numbers), and whose *marks* data source holds the
few marks drawn over them (the best run, the ticked runs, the diverged ones), each row
styled by its own columns. :meth:`RunFigure.show` gives the base new runs and
:meth:`RunFigure.mark` the marks new ticks, both by assigning new columns to their data
sources: an update makes no Bokeh model, so the page gets a patch of the new columns
alone, and the server's cost of an update grows with the runs, not with the page.
The axes of the figures of runs are fixed ranges the server sets from the data it sends
(:func:`_span`), not ranges the page fits: a fitted range is sent back by the page on
every update (a message per axis for the server to apply), and its fit makes the page lay
the figures out twice.

What each figure draws is computed by :mod:`udviz.app.views` (DataFrames); here it is
only placed. Every figure is a session's own: a Bokeh model belongs to one document.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
from bokeh.core.property.vectorization import value
from bokeh.layouts import gridplot
from bokeh.models import (
    BoxSelectTool,
    ColorBar,
    ColumnDataSource,
    FactorRange,
    HoverTool,
    LassoSelectTool,
    Legend,
    LegendItem,
    LinearColorMapper,
    LogColorMapper,
    Range1d,
    TapTool,
)
from bokeh.palettes import Category10_10, Viridis256
from bokeh.plotting import figure

from udviz.app import views

__all__ = ["DesignMatrix", "GainFigure", "InfluenceFigure", "MetricFigure",
           "PairFigure", "ParetoFigure", "ResponseFigures", "RunFigure"]

#: The tools of a figure of runs (the selecting ones act on its base glyph alone).
_TOOLS = "pan,wheel_zoom,box_zoom,reset,save"
_MARK_TIPS = [("run", "@run"), ("", "@mark")]


def _columns(frame: pd.DataFrame) -> dict[str, np.ndarray | list]:
    """A data source's columns from a DataFrame (numbers go to the page as binary).

    An empty frame's columns are empty lists: an empty array of floats is not a valid
    column of colours or markers for the page.
    """
    if not len(frame):
        return {c: [] for c in frame.columns}
    return {c: frame[c].to_numpy() for c in frame.columns}


#: Steps of the log colour scale, per decade.
COLOUR_STEPS = 4


def _cost_range(cost: np.ndarray) -> tuple[float, float]:
    """The colour range of positive costs (a log colour bar needs one, runs or not).

    From the lowest cost down to a step of the scale to the highest up to one, the steps
    :data:`COLOUR_STEPS` to a decade (``10 ** (k / 4)``). While a search runs its best
    cost falls a little at each update: on a scale that stays put until the costs pass a
    step the page redraws the points alone, where a new scale would recolour every
    point of every cell and lay the colour bar out again (several times the work).
    """
    cost = cost[np.isfinite(cost) & (cost > 0)]
    if not len(cost):
        return 1.0, 10.0
    k_low = math.floor(COLOUR_STEPS * math.log10(float(cost.min())))
    k_high = max(math.ceil(COLOUR_STEPS * math.log10(float(cost.max()))), k_low + 1)
    return 10.0 ** (k_low / COLOUR_STEPS), 10.0 ** (k_high / COLOUR_STEPS)


def _span(values: Any, *, log: bool = False, pad: float = 0.05) -> tuple[float, float]:
    """An axis' extent over ``values``, widened by ``pad`` of its width on each side.

    The finite values count (the positive ones on a log axis, where the width is in
    decades). Without such values, (0, 1) (or (1, 10) on a log axis); a single value gets +-1 (or a
    factor of 2) around it.
    """
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v) & (v > 0)] if log else v[np.isfinite(v)]
    if not len(v):
        return (1.0, 10.0) if log else (0.0, 1.0)
    low, high = float(v.min()), float(v.max())
    if log:
        if low == high:
            return low / 2, high * 2
        widen = (high / low) ** pad
        return low / widen, high * widen
    if low == high:
        return low - 1.0, high + 1.0
    return low - pad * (high - low), high + pad * (high - low)


def _single(values: Any) -> np.ndarray:
    """``values`` in single precision, as the largest data go to the page (half the bytes)."""
    return np.asarray(values, dtype=np.float32)


def _fix(rng: Range1d, extent: tuple[float, float]) -> None:
    """Set a fixed range to ``extent``, its reset (the reset tool) too."""
    start, end = extent
    rng.update(start=start, end=end, reset_start=start, reset_end=end)


class RunFigure:
    """A Bokeh figure of runs: a base glyph that selects runs, and marks drawn over it.

    Parameters
    ----------
    fig : bokeh.plotting.figure
        The figure.
    base : bokeh.models.ColumnDataSource
        The runs it can select, with a ``run`` column.
    renderer : bokeh.models.GlyphRenderer
        The base's glyph: the tap, box and lasso tools select its points (or bars)
        alone, and a selection does not restyle it (the marks show the ticked runs).
    on_select : callable or None
        Called with the run numbers of each selection made on the page (a tap beside
        every point: an empty list).
    tips : list of (str, str)
        The base glyph's hover tooltips.

    Attributes
    ----------
    figure : bokeh.plotting.figure
    base, marks : bokeh.models.ColumnDataSource
        The runs shown and their marks (see :mod:`udviz.app.views`).
    """

    def __init__(self, fig: Any, base: ColumnDataSource, renderer: Any,
                 on_select: Callable[[list[int]], None] | None,
                 tips: list[tuple[str, str]]) -> None:
        self.figure = fig
        self.base = base
        self.marks = ColumnDataSource()
        self._on_select = on_select
        self._quiet = False  # the base's data is being replaced: no selection event
        renderer.selection_glyph = None
        renderer.nonselection_glyph = None
        fig.add_tools(HoverTool(renderers=[renderer], tooltips=tips),
                      TapTool(renderers=[renderer]), BoxSelectTool(renderers=[renderer]),
                      LassoSelectTool(renderers=[renderer]))
        base.selected.on_change("indices", self._selected)

    def _selected(self, attr: str, old: list[int], new: list[int]) -> None:
        if self._quiet or self._on_select is None:
            return
        runs = np.asarray(self.base.data.get("run", []))
        self._on_select([int(r) for r in runs[np.asarray(new, dtype=int)]])

    def select(self, index: list[int]) -> None:
        """Select the base's rows ``index`` as a tap or box on the page does."""
        self.base.selected.indices = [int(i) for i in index]

    def shown(self) -> pd.DataFrame:
        """The base's data as a DataFrame (what the figure draws)."""
        return pd.DataFrame(dict(self.base.data))

    def marked(self) -> pd.DataFrame:
        """The marks' data as a DataFrame."""
        return pd.DataFrame(dict(self.marks.data))

    def _show_base(self, frame: pd.DataFrame) -> None:
        """New runs: the base's columns replaced, its old selection dropped quietly."""
        self._quiet = True
        try:
            if self.base.selected.indices:
                self.base.selected.indices = []
            self.base.data = _columns(frame)
        finally:
            self._quiet = False

    def _show_marks(self, frame: pd.DataFrame) -> None:
        self.marks.data = _columns(frame)

    def show(self, runs: pd.DataFrame | None, **options: Any) -> None:
        """Draw ``runs`` (the options are each figure's, see its class)."""
        raise NotImplementedError

    def mark(self, runs: pd.DataFrame | None, picked: list[int], **options: Any) -> None:
        """Mark the best run and the ``picked`` runs among ``runs``."""
        raise NotImplementedError


def _point_marks(fig: Any, x: str, y: str, source: ColumnDataSource) -> None:
    """The marks' glyph: each row its own marker, size, colours and fill alpha."""
    source.data = {c: [] for c in [x, y, "run", *views.MARK_STYLE]}
    r = fig.scatter(x, y, source=source, marker="marker", size="size", fill_color="colour",
                    line_color="line", fill_alpha="fill", line_width=1.5)
    fig.add_tools(HoverTool(renderers=[r], tooltips=_MARK_TIPS))


class _Coloured:
    """Points coloured by cost on a log scale (with a colour bar) or by stage."""

    def _mappers(self, *, outline: bool = True) -> dict:
        """The colour mappers; the glyph's colours, by cost at first.

        ``outline``: the points' outlines in their colour too (else fill alone: half the
        drawing, for the matrix's many small points).
        """
        self._by_cost = LogColorMapper(palette=Viridis256, low=1.0, high=10.0)
        self._by_stage = LinearColorMapper(palette=Category10_10, low=0.5, high=10.5)
        spec = {"field": "cost", "transform": self._by_cost}
        return {"fill_color": spec, "line_color": spec if outline else None}

    def _colour_glyph(self, fig: Any, renderer: Any) -> None:
        self._glyph = renderer.glyph
        self._bar = ColorBar(color_mapper=self._by_cost, title="cost (log scale)", width=12)
        fig.add_layout(self._bar, "right")
        self._colour = "cost"

    def _colour_by(self, colour: str, cost: np.ndarray) -> None:
        if colour not in ("cost", "stage"):
            raise ValueError(f"colour must be 'cost' or 'stage', not {colour!r}")
        if colour != self._colour:
            mapper = self._by_cost if colour == "cost" else self._by_stage
            spec = {"field": colour, "transform": mapper}
            self._glyph.fill_color = spec
            if self._glyph.line_color is not None:  # outlined: the outline follows
                self._glyph.line_color = spec
            self._bar.color_mapper = mapper
            self._bar.title = "cost (log scale)" if colour == "cost" else "stage"
            self._colour = colour
        if colour == "cost":
            self._by_cost.update(**dict(zip(("low", "high"), _cost_range(cost), strict=True)))


class DesignMatrix(RunFigure, _Coloured):
    """The design as a lower-triangle scatter matrix in one figure.

    Cell ``(i, j)`` below the diagonal plots gain ``j`` against gain ``i``, each scaled to
    its range (:func:`udviz.app.views.matrix_points`); the diagonal names the gains. For
    more than six gains the matrix is compact (:func:`udviz.app.views.compact_runs`).

    Parameters
    ----------
    gains : list of str
        The problem's gains, in order.
    on_select : callable or None
        See :class:`RunFigure`.
    size : int
        Height of the figure, pixels (its width 110 more, for the colour bar).

    Notes
    -----
    :meth:`show` takes ``ranges`` (gain -> (low, high): the ranges of the search the runs
    come from) and ``colour`` ("cost" on a log scale, or "stage"); :meth:`mark` takes
    ``ranges``.
    """

    def __init__(self, gains: list[str], *, on_select: Callable | None = None,
                 size: int = 640) -> None:
        s = len(gains)
        self.gains = list(gains)
        fig = figure(width=size + 110, height=size, x_range=Range1d(0, s),
                     y_range=Range1d(0, s), tools=_TOOLS, toolbar_location="above")
        fig.axis.visible = False
        fig.grid.visible = False
        self._cells = ColumnDataSource(data={"x0": [], "x1": [], "y0": [], "y1": []})
        self._names = ColumnDataSource(data={"x": [], "y": [], "label": []})
        fig.quad(left="x0", right="x1", bottom="y0", top="y1", source=self._cells,
                 fill_alpha=0, line_color="#999999", line_width=0.5)
        fig.text("x", "y", text="label", source=self._names, text_align="center",
                 text_baseline="middle", text_color="#777777",
                 text_font_size="8pt" if s > 6 else "10pt")
        base = ColumnDataSource(data=_columns(views.matrix_points(None, gains, {})))
        # fill alone (no outline), and for the compact matrix's 2-pixel points squares:
        # each update draws every point of every cell
        r = fig.scatter("X", "Y", source=base, size=4 if s <= 6 else 2, fill_alpha=0.85,
                        marker="circle" if s <= 6 else "square",
                        **self._mappers(outline=False))
        self._colour_glyph(fig, r)
        super().__init__(fig, base, r, on_select,
                         [("run", "@run"), ("cost", "@cost"), ("stage", "@stage"),
                          ("gains (x, y)", "@x, @y")])
        self.diverged = ColumnDataSource(data={"X": [], "Y": [], "run": []})
        # grey crosses; in the compact matrix grey squares like its other points (a
        # cross is two strokes: the diverged runs of a first stage, in 66 cells, took
        # most of the page's drawing)
        fig.scatter("X", "Y", source=self.diverged, color=views._DIVERGED,
                    **({"marker": "x", "size": 5} if s <= 6 else
                       {"marker": "square", "size": 2, "line_color": None}))
        _point_marks(fig, "X", "Y", self.marks)
        self._ranges: dict | None = None

    def _frame(self, ranges: dict) -> None:
        if ranges == self._ranges:
            return
        cells = views.matrix_cells(self.gains, ranges)
        self._cells.data = _columns(cells[["x0", "x1", "y0", "y1"]].astype(float))
        diag = cells[cells["diagonal"]]
        self._names.data = {"x": diag["x0"].to_numpy(float) + 0.5,
                            "y": diag["y0"].to_numpy(float) + 0.5,
                            "label": diag["label"].tolist()}
        self._ranges = dict(ranges)

    def show(self, runs: pd.DataFrame | None, *, ranges: dict, colour: str = "cost",
             **_: Any) -> None:
        """Draw ``runs`` (the runs so far)."""
        self._frame(ranges)
        shown = views.compact_runs(runs, self.gains)
        data = views.matrix_points(shown, self.gains, ranges)
        if colour == "cost":
            data = data[data["cost"] > 0]
        self._colour_by(colour, data["cost"].to_numpy(dtype=float))
        # single precision to the page (a pixel is 1e-3 of a cell, the tooltips show 7
        # digits): half the bytes of the largest message a search sends
        self._show_base(data.astype(dict.fromkeys(["X", "Y", "cost", "x", "y"], np.float32)
                                    | dict.fromkeys(["run", "stage"], np.int32)))
        # the same words at every update (a new title lays the figure out again)
        of = (f"; at most {views.MAX_COMPACT_RUNS} runs: the best fifth, then an even "
              "sample of the others") if len(self.gains) > 6 else ""
        self.figure.title.text = ("Design: each gain against each other gain (colour: "
                                  + ("stage" if colour == "stage" else "cost, log scale")
                                  + of + ")")

    def mark(self, runs: pd.DataFrame | None, picked: list[int], *, ranges: dict,
             **_: Any) -> None:
        """Mark the best run and the ``picked`` runs among ``runs``."""
        gone, marks = views.design_matrix_marks(runs, self.gains, ranges, picked)
        self.diverged.data = _columns(gone[["X", "Y", "run"]].astype(
            {"X": np.float32, "Y": np.float32, "run": np.int32}))
        self._show_marks(marks)


class PairFigure(RunFigure, _Coloured):
    """One pair of gains at full size, on their own axes, coloured like the matrix.

    :meth:`show` takes ``colour`` ("cost" or "stage").
    """

    def __init__(self, pair: tuple[str, str], *, on_select: Callable | None = None,
                 size: int = 440, units: dict | None = None) -> None:
        self.pair = tuple(pair)
        units = units or {}
        fig = figure(width=size + 110, height=size, tools=_TOOLS, toolbar_location="above",
                     title=f"{pair[0]} against {pair[1]}",
                     x_range=Range1d(0, 1), y_range=Range1d(0, 1))
        for axis, g in ((fig.xaxis, pair[0]), (fig.yaxis, pair[1])):
            axis.axis_label = f"{g} ({units[g]})" if units.get(g) else g
        base = ColumnDataSource(data=_columns(views.pair_data(None, self.pair)))
        r = fig.scatter("x", "y", source=base, size=5, fill_alpha=0.85, line_alpha=0.85,
                        **self._mappers())
        self._colour_glyph(fig, r)
        super().__init__(fig, base, r, on_select,
                         [("run", "@run"), ("cost", "@cost"), ("stage", "@stage"),
                          (pair[0], "@x"), (pair[1], "@y")])
        self.diverged = ColumnDataSource(data={"x": [], "y": [], "run": [], "mark": []})
        fig.scatter("x", "y", source=self.diverged, marker="x", color=views._DIVERGED,
                    size=5)
        _point_marks(fig, "x", "y", self.marks)

    def show(self, runs: pd.DataFrame | None, *, colour: str = "cost",
             ranges: dict | None = None, **_: Any) -> None:
        """Draw ``runs`` (the runs so far).

        Each axis spans the gain's range in ``ranges`` (the search's: gain -> (low,
        high)) and every run's value of it, the diverged runs' too: the frame of a search
        then stays put while its runs come in (a new frame lays the figure out again).
        """
        data = views.pair_data(runs, self.pair)
        if colour == "cost":
            data = data[data["cost"] > 0]
        self._colour_by(colour, data["cost"].to_numpy(dtype=float))
        self._show_base(data)
        for rng, gain in zip((self.figure.x_range, self.figure.y_range), self.pair,
                             strict=True):
            values = [] if runs is None else runs[gain].to_numpy(dtype=float)
            _fix(rng, _span(np.append(values, (ranges or {}).get(gain, ()))))

    def mark(self, runs: pd.DataFrame | None, picked: list[int], **_: Any) -> None:
        """Mark the best run and the ``picked`` runs among ``runs``."""
        gone, marks = views.pair_marks(runs, self.pair, picked)
        self.diverged.data = _columns(gone)
        self._show_marks(marks)


class GainFigure(RunFigure):
    """Cost against one gain (a log cost axis), the main-effect trend over it.

    :meth:`show` takes ``trends`` (gain -> the trend from
    :func:`udviz.search.main_effects`).
    """

    def __init__(self, gain: str, *, unit: str = "", on_select: Callable | None = None,
                 width: int = 250, height: int = 200) -> None:
        self.gain = gain
        fig = figure(width=width, height=height, y_axis_type="log", tools=_TOOLS,
                     x_range=Range1d(0, 1), y_range=Range1d(1, 10),
                     toolbar_location="above", title=f"cost against {gain}",
                     x_axis_label=f"{gain} ({unit})" if unit else gain, y_axis_label="cost")
        base = ColumnDataSource(data=_columns(views.gain_data(None, gain)))
        r = fig.scatter("x", "cost", source=base, size=3, color=views._RUN, alpha=0.5)
        super().__init__(fig, base, r, on_select,
                         [("run", "@run"), (gain, "@x"), ("cost", "@cost")])
        self.trend = ColumnDataSource(data={"x": [], "cost": []})
        fig.line("x", "cost", source=self.trend, color="#444444", line_width=2)
        _point_marks(fig, "x", "cost", self.marks)

    def show(self, runs: pd.DataFrame | None, *, trends: dict | None = None,
             **_: Any) -> None:
        """Draw ``runs`` (the runs so far)."""
        data = views.gain_data(runs, self.gain)
        self._show_base(data)
        self.trend.data = _columns(views.trend_line((trends or {}).get(self.gain)))
        _fix(self.figure.x_range, _span(data["x"]))
        _fix(self.figure.y_range, _span(data["cost"], log=True))

    def mark(self, runs: pd.DataFrame | None, picked: list[int], **_: Any) -> None:
        """Mark the best run and the ``picked`` runs among ``runs``."""
        self._show_marks(views.point_marks(views.gain_data(runs, self.gain), ["x", "cost"],
                                           views.best_run(runs), picked))


class InfluenceFigure:
    """The gains ranked by influence, most first: red where the cost rises with the gain.

    Not a figure of runs: :meth:`show` takes the ``influence`` table
    (:func:`udviz.search.influence`, or None before there are enough runs).
    """

    def __init__(self, gains: list[str], *, width: int = 250, height: int = 200) -> None:
        self.gains = list(gains)
        self.figure = figure(width=width, height=height, x_range=FactorRange(*self.gains),
                             tools="save", toolbar_location="above",
                             title="Which gains matter: no runs yet")
        self.bars = ColumnDataSource(data=_columns(views.influence_data(
            None, gains=self.gains)[0]))
        r = self.figure.vbar(x="gain", top="influence", width=0.8, color="colour",
                             source=self.bars)
        self.figure.add_tools(HoverTool(renderers=[r], tooltips=[
            ("gain", "@gain"), ("influence", "@influence"), ("cost rises with it", "@rises")]))
        self.figure.xaxis.major_label_orientation = np.pi / 4
        self.figure.y_range.start = 0

    def show(self, runs: pd.DataFrame | None = None, *,
             influence: pd.DataFrame | None = None, **_: Any) -> None:
        """Rank the gains by the ``influence`` table (the runs are not needed)."""
        data, title = views.influence_data(influence, gains=self.gains)
        self.figure.x_range.factors = data["gain"].tolist()
        self.bars.data = _columns(data)
        self.figure.title.text = title

    def mark(self, *_: Any, **__: Any) -> None:
        """Nothing to mark: a ranking has no run."""


class MetricFigure(RunFigure):
    """One bar per run of one metric, sorted by value or in run order.

    :meth:`show` and :meth:`mark` take ``order`` ("value" or "run").
    """

    def __init__(self, column: str, *, title: str | None = None, logy: bool = True,
                 on_select: Callable | None = None, width: int = 420,
                 height: int = 220) -> None:
        self.column, self.logy = column, logy
        fig = figure(width=width, height=height, y_axis_type="log" if logy else "linear",
                     x_range=Range1d(0, 1), y_range=Range1d(1, 10) if logy else Range1d(0, 1),
                     tools=_TOOLS, toolbar_location="above", title=title or column,
                     x_axis_label=f"runs by {column}, lowest first", y_axis_label=column)
        base = ColumnDataSource(data=_columns(views.metric_bars(None, column, logy=logy)))
        r = fig.quad(left="x0", right="x1", bottom="bottom", top="top", source=base,
                     color=views._RUN, line_alpha=0)
        super().__init__(fig, base, r, on_select, [("run", "@run"), (column, "@top")])
        self.marks.data = _columns(views.metric_marks(None, column, [], logy=logy))
        self._bars: tuple = (None, None, None)  # the runs and order shown, their bars
        m = fig.quad(left="x0", right="x1", bottom="bottom", top="top", source=self.marks,
                     fill_color="colour", fill_alpha="fill", line_color="line",
                     line_width="width")
        fig.add_tools(HoverTool(renderers=[m], tooltips=_MARK_TIPS))

    def show(self, runs: pd.DataFrame | None, *, order: str = "value", **_: Any) -> None:
        """Draw ``runs`` (the runs so far)."""
        bars = views.metric_bars(runs, self.column, order=order, logy=self.logy)
        self._bars = (runs, order, bars)  # for the marks of the same runs
        self._show_base(bars)
        _fix(self.figure.x_range, _span(bars[["x0", "x1"]].to_numpy()))
        # the bars stand on their base: no room below it (a linear axis: below 0 if any is)
        low, high = _span(bars[["bottom", "top"]].to_numpy(), log=self.logy)
        if len(bars) and self.logy:
            low = float(bars["bottom"].min())
        elif len(bars) and bars["top"].min() >= 0:
            low = 0.0
        _fix(self.figure.y_range, (low, high))
        self.figure.xaxis.axis_label = (f"runs by {self.column}, lowest first"
                                        if order == "value" else "run")

    def mark(self, runs: pd.DataFrame | None, picked: list[int], *, order: str = "value",
             **_: Any) -> None:
        """Mark the best run and the ``picked`` runs among ``runs``."""
        shown, by, bars = self._bars
        self._show_marks(views.metric_marks(
            runs, self.column, picked, order=order, logy=self.logy,
            bars=bars if shown is runs and by == order else None))


class ParetoFigure(RunFigure):
    """A trade-off: ``y`` against ``x``, feasible runs blue and infeasible orange.

    The Pareto front of the feasible runs is drawn in red and the constraints on either
    metric dashed; the cost and the integral indices on log axes
    (:func:`udviz.app.views.log_metric`). :meth:`mark` takes ``constraints``.
    """

    def __init__(self, x: str, y: str, *, on_select: Callable | None = None,
                 width: int = 640, height: int = 420) -> None:
        self.x, self.y = x, y
        self._log = views.log_metric(x), views.log_metric(y)
        fig = figure(width=width, height=height, tools=_TOOLS, toolbar_location="above",
                     x_axis_type="log" if self._log[0] else "linear",
                     y_axis_type="log" if self._log[1] else "linear",
                     x_range=Range1d(*_span([], log=self._log[0])),
                     y_range=Range1d(*_span([], log=self._log[1])),
                     title=f"Trade-off: {y} against {x} (both lower is better)",
                     x_axis_label=x, y_axis_label=y)
        base = ColumnDataSource(data=_columns(views.pareto_points(None, x, y)))
        colours = LinearColorMapper(palette=[views._INFEASIBLE, views._RUN], low=0, high=1)
        r = fig.scatter(x, y, source=base, size=5, alpha=0.6,
                        color={"field": "feasible", "transform": colours})
        super().__init__(fig, base, r, on_select,
                         [("run", "@run"), (x, f"@{{{x}}}"), (y, f"@{{{y}}}"),
                          ("feasible", "@feasible")])
        self.front = ColumnDataSource(data={x: [], y: []})
        fig.step(x, y, source=self.front, mode="after", color=views._BEST, line_width=1.5)
        self.vlines = ColumnDataSource(data={"x": []})
        self.hlines = ColumnDataSource(data={"y": []})
        fig.vspan(x="x", source=self.vlines, line_color=views._INFEASIBLE,
                  line_dash="dashed", line_width=1.5)
        fig.hspan(y="y", source=self.hlines, line_color=views._INFEASIBLE,
                  line_dash="dashed", line_width=1.5)
        _point_marks(fig, x, y, self.marks)

    def show(self, runs: pd.DataFrame | None, **_: Any) -> None:
        """Draw ``runs`` (the runs so far)."""
        self._show_base(views.pareto_points(runs, self.x, self.y))

    def mark(self, runs: pd.DataFrame | None, picked: list[int], *,
             constraints: list | None = None, **_: Any) -> None:
        """Mark the best run and the ``picked`` runs among ``runs``."""
        front, marks, vlines, hlines = views.pareto_marks(runs, self.x, self.y, picked,
                                                          constraints=constraints)
        self.front.data = _columns(front)
        self._show_marks(marks)
        self.vlines.data = {"x": np.asarray(vlines, dtype=float)}
        self.hlines.data = {"y": np.asarray(hlines, dtype=float)}
        # the runs and the constraints' lines in view
        for rng, column, lines, log in ((self.figure.x_range, self.x, vlines, self._log[0]),
                                        (self.figure.y_range, self.y, hlines, self._log[1])):
            shown = np.asarray(self.base.data.get(column, []), dtype=float)
            _fix(rng, _span(np.concatenate([shown, np.asarray(lines, dtype=float)]), log=log))


class ResponseFigures:
    """Outputs against their references, then the plant inputs, of up to six runs.

    One figure per output and per input, made for a problem's outputs and inputs; each
    holds a line (and, after a robust search, a band) per run slot, so that
    :meth:`show` gives them new data and labels, and makes no model.

    Parameters
    ----------
    outputs, inputs : list of (str, str)
        Name and unit of each output and each plant input.
    width, height : int
        Size of each figure, pixels (the inputs' 20 px lower).
    cols : int
        Figures per row.

    Attributes
    ----------
    layout : bokeh.models.GridPlot
        The figures, ``cols`` to a row.
    figures : list of bokeh.plotting.figure
        The outputs' figures, then the inputs'.
    """

    #: Most runs drawn at once (the best and five ticked ones).
    SLOTS = 6

    def __init__(self, outputs: list[tuple[str, str]], inputs: list[tuple[str, str]], *,
                 width: int = 460, height: int = 220, cols: int = 2) -> None:
        self.outputs, self.inputs = list(outputs), list(inputs)
        self._panels = [self._panel(name, unit, j, True, width, height)
                        for j, (name, unit) in enumerate(self.outputs)]
        self._panels += [self._panel(name, unit, j, False, width, height - 20)
                         for j, (name, unit) in enumerate(self.inputs)]
        self.figures = [p["figure"] for p in self._panels]
        self.layout = gridplot(self.figures, ncols=cols)

    @staticmethod
    def _panel(name: str, unit: str, j: int, output: bool, width: int,
               height: int) -> dict:
        fig = figure(width=width, height=height, title=name if output else f"input {name}",
                     x_range=Range1d(0, 1), y_range=Range1d(0, 1),
                     x_axis_label="t (s)", y_axis_label=f"{name} ({unit})" if unit else name,
                     tools="pan,wheel_zoom,box_zoom,reset,save", toolbar_location="above")
        panel: dict[str, Any] = {"figure": fig, "j": j, "output": output, "name": name,
                                 "lines": [], "bands": [], "items": []}
        items = []
        if output:
            band = ColumnDataSource(data={"y0": [], "y1": []})  # the settling band
            fig.hstrip(y0="y0", y1="y1", source=band, fill_color=views._BAND,
                       fill_alpha=0.2, line_alpha=0)
            panel["settle_band"] = band
            ref = ColumnDataSource(data={"t": [], "y": []})
            r = fig.line("t", "y", source=ref, color="black", line_dash="dashed")
            items.append(LegendItem(label="reference", renderers=[r]))
            panel["reference"] = ref
        for k in range(ResponseFigures.SLOTS):
            colour = views._CYCLE[k % len(views._CYCLE)]
            band = ColumnDataSource(data={"t": [], "low": [], "high": []})
            b = fig.varea("t", "low", "high", source=band, fill_color=colour, fill_alpha=0.2)
            line = ColumnDataSource(data={"t": [], "y": []})
            r = fig.line("t", "y", source=line, color=colour, line_width=1.5)
            items.append(LegendItem(label=f"run slot {k}", renderers=[r, b], visible=False))
            panel["lines"].append(line)
            panel["bands"].append(band)
        if output:
            peak = ColumnDataSource(data={"t": [], "y": []})
            fig.scatter("t", "y", source=peak, marker="triangle", size=9,
                        color=views._BEST)
            settle = ColumnDataSource(data={"x": []})
            fig.vspan(x="x", source=settle, line_color=views._BAND, line_dash="dashed",
                      line_width=1.5)
            panel["peak"], panel["settle"] = peak, settle
        panel["items"] = items
        fig.add_layout(Legend(items=items, location="top_right", background_fill_alpha=0.6,
                              label_text_font_size="8pt", spacing=0, padding=4))
        return panel

    def show(self, traj: Any, labels: list[int], *, envelope: Any = None,
             judged: str = "best") -> None:
        """Draw the runs of ``traj`` (run numbers ``labels``); judge the first one.

        Parameters
        ----------
        traj : Trajectories or None
            The runs, in order (None: draw nothing).
        labels : list of int
            Their run numbers.
        envelope : Envelope or None
            Their bands over the plant variants (:func:`udviz.app.state.envelope`), after
            a robust search.
        judged : str
            What the first run is called in the titles ("best", or "run 12").
        """
        if traj is not None and traj.runs > self.SLOTS:
            raise ValueError(f"traj must hold at most {self.SLOTS} runs, got {traj.runs}")
        marks = views.step_marks(traj, 0) if traj is not None else {}
        note = ""
        if envelope is not None:
            div = [f"run {r}: {int(d)} diverged" for r, d in zip(
                labels, envelope.diverged_variants, strict=True) if d]
            note = f"band over {envelope.samples} variants" + (
                f" ({', '.join(div)})" if div else "")
        empty_line = {"t": [], "y": []}
        empty_band = {"t": [], "low": [], "high": []}

        t = _single(traj.t) if traj is not None else None
        t_band = _single(envelope.t) if envelope is not None else None
        for p in self._panels:
            j, output = p["j"], p["output"]
            kind = "outputs" if output else "inputs"
            values = getattr(traj, kind) if traj is not None else None
            slot_items = p["items"][1:] if output else p["items"]
            drawn = []  # every value drawn: the axes are set to them
            for k in range(self.SLOTS):
                shown = traj is not None and k < len(labels)
                p["lines"][k].data = {"t": t, "y": _single(values[k, :, j])} if shown \
                    else empty_line
                if shown:
                    drawn.append(values[k, :, j])
                if shown and envelope is not None:
                    low = getattr(envelope, f"{kind}_low")[k, :, j]
                    high = getattr(envelope, f"{kind}_high")[k, :, j]
                    p["bands"][k].data = {"t": t_band, "low": _single(low),
                                          "high": _single(high)}
                    drawn += [low, high]
                else:
                    p["bands"][k].data = empty_band
                item = slot_items[k]
                item.visible = shown
                if shown:
                    item.label = value(f"run {labels[k]}" + (
                        " (nominal, band)" if envelope is not None else ""))
            title = p["name"] if output else f"input {p['name']}"
            if output:
                p["reference"].data = {"t": t, "y": _single(traj.references[0, :, j])} \
                    if traj is not None else empty_line
                if traj is not None:
                    drawn.append(traj.references[0, :, j])
                m = marks.get(p["name"])
                if m is not None:
                    ts = m["settling_time"]
                    settle = f"settled {ts:.2f} s" if math.isfinite(ts) else "not settled"
                    title = f"{p['name']}, {judged}: {m['overshoot']:.1f} % over, {settle}"
                p["settle_band"].data = {"y0": [m["band"][0]], "y1": [m["band"][1]]} \
                    if m is not None else {"y0": [], "y1": []}
                p["peak"].data = {"t": [m["t_peak"]], "y": [m["y_peak"]]} \
                    if m is not None else empty_line
                p["settle"].data = {"x": [m["settling_time"]]} \
                    if m is not None and math.isfinite(m["settling_time"]) else {"x": []}
                if m is not None:
                    drawn.append([*m["band"], m["y_peak"]])
            fig = p["figure"]
            if traj is not None:
                _fix(fig.x_range, (float(traj.t[0]), float(traj.t[-1])))
                _fix(fig.y_range, _span(np.concatenate([np.ravel(v) for v in drawn])))
            if note:
                title += f" ({note})"
            if traj is None and p is self._panels[0]:
                title = "Responses: no run yet"
            fig.title.text = title
