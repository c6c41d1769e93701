"""The tuning dashboard's layout: a Panel ``Viewer`` over a :class:`TuneState`."""

from __future__ import annotations

import gc
import html
import io
import itertools
import math
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from pathlib import Path

import holoviews as hv
import numpy as np
import panel as pn
import param
from bokeh.layouts import gridplot
from bokeh.models.widgets.tables import NumberFormatter, ScientificFormatter

from udviz.app import figures, views
from udviz.app.state import WHOLE_COLUMNS, TuneState, method_labels
from udviz.problems import problem_spec

__all__ = ["TuneApp", "freeze_imports"]

#: The sessions' figure updates while their searches run share one time budget: the next
#: such update of any session waits until this time (monotonic seconds), set to four
#: times the last update's cost after it, so that together they take at most a fifth of
#: the server's event loop however many sessions run searches. A search's final results
#: are always shown at once.
_NEXT_INTERIM = [0.0]

_RECORDER: ThreadPoolExecutor | None = None
_RECORDER_LOCK = threading.Lock()


_FROZEN = threading.Event()


def freeze_imports() -> None:
    """Leave what the server has made so far out of the garbage collector's full passes.

    Called once per server process (later calls do nothing), before the first session's
    app is built. It first runs the default problem's compiled simulator once (numba's
    runtime, some 49,000 objects, loads with the first kernel). The imported modules,
    classes and functions (some 280,000 more for numpy, pandas, Bokeh, Panel and
    HoloViews) live as long as the server. A full pass of the collector walks every
    object it tracks, and took about 0.13 s for the imports alone: every session's page
    stalled that long, once in a while, its edits too. Frozen (:func:`gc.freeze`), they
    are no longer walked; the sessions' own objects still are, and a closed session's are
    still collected.
    """
    if _FROZEN.is_set():
        return
    _FROZEN.set()
    problem = problem_spec(TuneState.param.problem.default).make()
    problem.evaluate(problem.space.scale(np.full((1, problem.space.s), 0.5)))
    gc.collect()  # nothing unreachable is frozen
    gc.freeze()


def _recorder() -> ThreadPoolExecutor:
    """The process's one thread that records 3D replays, started on first use."""
    global _RECORDER
    with _RECORDER_LOCK:
        if _RECORDER is None:
            _RECORDER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="udviz-3d")
        return _RECORDER

_POLL_MS = 300  # the status line and progress bar refresh this often while a search runs
_FIGURE_S = 1.0  # the figures and the table at most this often (seconds)
_TAB_NAMES = ("Design", "Gains", "Results", "Trade-offs", "Responses", "Comparison", "3D",
              "Export")
#: The tabs whose figures follow the runs (:mod:`udviz.app.figures`).
_FIGURE_TABS = ("Design", "Gains", "Results", "Trade-offs")
_NO_GHOST = -1  # the ghost picker's "none"
#: Column titles wrap (at underscores too) instead of being cut when the columns are narrow.
_TABLE_CSS = """
.tabulator-col-title { white-space: normal !important; overflow-wrap: anywhere;
                       text-overflow: clip !important; }
"""
#: The columns of small integers narrow.
_NARROW = {"stage": 48, "run": 48, "rank": 52, "feasible": 64, "diverged_variants": 70}


def _machine_key(machine) -> str:
    """The key :data:`udviz.viz.MACHINES` names ``machine``'s class by (else its class)."""
    from udviz.viz import MACHINES

    return next((k for k, cls in MACHINES.items() if type(machine) is cls),
                type(machine).__name__)


def _at_once(*widgets: pn.widgets.Widget) -> None:
    """Send the ``widgets``' edits to the session at once.

    Panel waits 50 ms after a widget's change for more changes to send with it
    (``Syncable._debounce``); a form's field sends one value per edit, so the wait is
    50 ms of widget latency for nothing.
    """
    for w in widgets:
        w._debounce = 0


#: While a search runs, a tab's figures are drawn in at most this many parts.
_MAX_PARTS = 3


def _parts_of(views_: list) -> list[list]:
    """``views_`` in at most :data:`_MAX_PARTS` consecutive parts of near-equal count."""
    count = min(_MAX_PARTS, len(views_))
    if count <= 1:
        return [list(views_)]
    cuts = np.linspace(0, len(views_), count + 1).round().astype(int)
    return [list(views_[a:b]) for a, b in itertools.pairwise(cuts)]


class _TextOnly:
    """A text pane whose updates send its text alone.

    Panel's HTML and Markdown panes send every property on an update, their style
    sheets as new models among them; new models on a page make the server walk all the
    page's models (some 0.2 s for this page), so a status line updated a few times a
    second would cost the server most of its time. These send the text.
    """

    def _update(self, ref: str, model) -> None:
        model.update(text=self._get_properties(model.document)["text"])


class _Text(_TextOnly, pn.pane.Markdown):
    """A Markdown pane that sends its text alone on an update (see :class:`_TextOnly`)."""


class _Html(_TextOnly, pn.pane.HTML):
    """An HTML pane that sends its text alone on an update (see :class:`_TextOnly`)."""


class TuneApp(pn.viewable.Viewer):
    """The dashboard: the form on the left, the views in tabs on the right.

    Tabs: design, results, responses, comparison, 3D and export (see the README's "The
    dashboard").
    """

    state = param.ClassSelector(class_=TuneState)

    def __init__(self, **params) -> None:
        params.setdefault("state", TuneState())
        super().__init__(**params)
        s = self.state
        self._problem = pn.widgets.Select.from_param(s.param.problem, label="Problem")
        self._method = pn.widgets.Select(label="Method", value=s.method,
                                         options={v: k for k, v in method_labels().items()})
        self._method.link(s, value="method")
        self._n = pn.widgets.IntInput.from_param(s.param.n, label="n (UD runs)")
        self._budget = pn.widgets.IntInput.from_param(s.param.budget, label="Budget (runs)")
        self._stage = pn.widgets.IntInput.from_param(s.param.n_per_stage,
                                                     label="Runs per stage (0: default)")
        self._index = pn.widgets.Select.from_param(s.param.index, label="Performance index")
        self._horizon = pn.widgets.FloatInput.from_param(s.param.horizon, label="Horizon (s)")
        self._constraints = pn.widgets.TextInput.from_param(
            s.param.constraints, label="Constraints", placeholder="overshoot_pit<=5")
        self._ranges = pn.Column(sizing_mode="stretch_width")
        # Uncertainty: ticked plant parameters make the search robust (problem.robust).
        self._uncertain = pn.widgets.CheckBoxGroup.from_param(
            s.param.uncertain, name="Uncertain plant parameters", inline=True)
        self._uncertain_ranges = pn.Column(sizing_mode="stretch_width")
        self._samples = pn.widgets.IntInput.from_param(s.param.samples,
                                                       label="Plant variants (samples)")
        self._aggregate = pn.widgets.TextInput.from_param(
            s.param.aggregate, label="Aggregate over the variants",
            placeholder="mean, worst or a quantile like 0.9")
        self._uncertainty_note = _Text("", css_classes=["udviz-uncertainty-note"],
                                                  sizing_mode="stretch_width")
        _at_once(self._problem, self._method, self._n, self._budget, self._stage,
                 self._index, self._horizon, self._constraints, self._uncertain,
                 self._samples, self._aggregate)
        self._run = pn.widgets.Button(label="Run", color="primary")
        self._cancel = pn.widgets.Button(label="Cancel", color="warning", disabled=True)
        self._run.on_click(lambda _: self.run())
        self._cancel.on_click(lambda _: self.state.cancel())
        self._bar = pn.indicators.Progress(value=0, max=1, sizing_mode="stretch_width")
        self._status = _Text("", sizing_mode="stretch_width",
                                        css_classes=["udviz-status"])
        # Always in the layout (showing or hiding a pane re-lays the whole page out): the
        # form's errors are its HTML, empty when the form is fine.
        self._errors = _Html("", sizing_mode="stretch_width",
                                    css_classes=["udviz-errors"])
        # The cockpit's figures are Bokeh figures made once per problem (and per pair or
        # trade-off picked): an update gives their data sources new columns, never new
        # models, and only on the tab on show (the others when opened).
        self._views: dict[str, list] = {}  # tab -> its figures
        self._views_of: tuple = ()  # the gains they are of
        self._shown: dict = {}  # tab -> (runs, options, picked) its figures show
        self._queued: list = []  # parts of a tab's figures to draw at the next polls
        self._latest = None  # the runs the figures should show
        # Text panes keep their height when their text changes: a pane that grows re-lays
        # out every figure below it in the browser.
        self._design_title = _Text("", css_classes=["udviz-design-title"],
                                              height=40)
        self._colour = pn.widgets.RadioButtonGroup.from_param(
            s.param.colour_by, options={"colour by cost": "cost", "by stage": "stage"},
            color="primary", variant="outline", name="", width=320)
        self._design = pn.pane.Bokeh(None, css_classes=["udviz-design"])
        self._pair_view = pn.pane.Bokeh(None, css_classes=["udviz-pair"])
        # The pair of gains shown large when there are too many gains for a readable matrix.
        self._setting_pair = False  # True while the problem's gains fill the pair selects
        self._pair = (pn.widgets.Select(label="x gain", width=140),
                      pn.widgets.Select(label="y gain", width=140))
        for w in self._pair:
            w.param.watch(self._build_design, "value")
        self._influence_pick = pn.widgets.RadioButtonGroup.from_param(
            s.param.influence_method, options={"main effect": "main_effect",
                                               "regression": "src"},
            color="primary", variant="outline", name="", width=320)
        self._influence_note = _Text("", css_classes=["udviz-influence-note"],
                                                height=100,
                                                sizing_mode="stretch_width")
        self._explain_influence()
        s.param.watch(self._explain_influence, "influence_method")
        s.param.watch(self._build_pareto, ["pareto_x", "pareto_y"])
        s.param.watch(lambda e: self._update(), ["colour_by", "order_by", "influence_method"])
        self._gains = pn.pane.Bokeh(None, css_classes=["udviz-gains"])
        self._order = pn.widgets.RadioButtonGroup.from_param(
            s.param.order_by, options={"sorted by value": "value", "in run order": "run"},
            color="primary", variant="outline", name="", width=320)
        self._costs = pn.pane.Bokeh(None, css_classes=["udviz-bars"])
        self._pareto_x = pn.widgets.Select.from_param(s.param.pareto_x, name="x metric",
                                                      width=180)
        self._pareto_y = pn.widgets.Select.from_param(s.param.pareto_y, name="y metric",
                                                      width=180)
        self._pareto = pn.pane.Bokeh(None, css_classes=["udviz-pareto"])
        self._best_note = _Text("", css_classes=["udviz-best"], height=64,
                                           sizing_mode="stretch_width")
        # fit_columns: the columns share the width (no sideways scrolling); numbers to
        # four significant digits (the CSV report has them whole)
        self._table = pn.widgets.Tabulator(None, pagination="remote", page_size=15,
                                           header_filters=True, selectable="checkbox",
                                           show_index=False, disabled=True,
                                           layout="fit_columns",
                                           sizing_mode="stretch_width", height=560,
                                           stylesheets=[_TABLE_CSS])
        self._table.param.watch(self._on_select, "selection")
        self._table_columns = None  # the columns the table was made with
        self._prepare_table()
        s.param.watch(self._prepare_table, ["problem", "method", "index", "uncertain"])
        s.param.watch(self._on_picked, "picked")
        self._caption = _Text("", css_classes=["udviz-table-caption"],
                                         sizing_mode="stretch_width", height=64)
        self._responses = pn.pane.Bokeh(None, css_classes=["udviz-responses"])
        self._response_views = None  # the response figures (made for the first runs shown)
        self._response_views_of = None  # the outputs and inputs they are of
        self._responses_of = None  # (result, rows) the response view shows
        self._download = pn.widgets.FileDownload(callback=self._report, filename="udviz.csv",
                                                 label="Download the CSV report",
                                                 disabled=True, color="success")
        self._viewer = _Html("", sizing_mode="stretch_width", min_height=40,
                                    css_classes=["udviz-viewer"])
        self._viewer_note = _Text(
            "Run a search: this tab then replays its best run (and the runs ticked in the "
            "table) in 3D.", css_classes=["udviz-3d-note"], sizing_mode="stretch_width")
        self._show3d = pn.widgets.Button(label="Show the best and ticked runs in 3D",
                                         color="primary", disabled=True)
        self._show3d.on_click(lambda _: self.show_3d())
        self._main3d = pn.widgets.Select(label="Run shown", options={}, disabled=True,
                                         css_classes=["udviz-3d-main"])
        self._ghost3d = pn.widgets.Select(label="Ghost (a second run, faint)",
                                          options={"none": _NO_GHOST}, disabled=True,
                                          css_classes=["udviz-3d-ghost"])
        for pick in (self._main3d, self._ghost3d):
            pick.param.watch(self._on_3d_pick, "value")
        self._ghost_worst = pn.widgets.Checkbox.from_param(
            s.param.ghost_worst, name="ghost: worst plant variant (robust searches)",
            css_classes=["udviz-ghost-worst"])
        s.param.watch(self._on_ghost_worst, "ghost_worst")
        self._export3d = pn.widgets.FileDownload(callback=self._export_3d,
                                                 filename="udviz-replay.html",
                                                 label="Export 3D (standalone HTML)",
                                                 disabled=True, color="success")
        self._replay = None  # the runs the 3D tab replays (a Replay), None before any
        self._replay_of = None  # the result they are of
        self._recording = None  # (main, ghost, html): the replay on show
        self._job = 0  # the latest recording asked for (older ones are dropped)
        self._dark = False  # the page's theme (the replay's too)
        self._picking = False  # the 3D pickers' options are being set (no recording)
        self._tab = _TAB_NAMES[0]  # the tab open in the browser
        self._compare_pick = pn.widgets.CheckBoxGroup.from_param(
            s.param.compare_methods, inline=True)
        self._compare = pn.widgets.Button(label="Compare at the budget", color="primary")
        self._compare.on_click(lambda _: self.compare())
        self._compare_table = pn.widgets.Tabulator(s.comparison_table(), disabled=True,
                                                   show_index=False, sizing_mode="stretch_width")
        self._compare_plot = pn.pane.HoloViews(views.best_so_far({}))
        s.param.watch(self._refresh_comparison, ["comparison", "comparing"])
        self._periodic = None
        self._built = None
        self._shown_at = 0.0
        self._cost = 0.0  # seconds the last update of the figures and table took
        self._updated = False  # whether this tick updated them
        self._part_drawn = False  # whether this tick drew a queued part of an update
        self._build_ranges()
        self._build_uncertainty()
        self._build_figures()
        s.param.watch(lambda e: (self._build_ranges(), self._build_figures()), "problem")
        s.param.watch(lambda e: self._build_figures(), "index")
        s.param.watch(self._build_uncertainty, ["uncertain", "problem"])
        s.param.watch(self._show_errors, "errors")
        s.param.watch(self._refresh, ["runs", "status", "progress", "message", "elapsed"])
        self._show_errors()
        self._refresh()
        if pn.state.curdoc is not None:
            pn.state.on_session_destroyed(lambda ctx: self.close())

    # ------------------------------------------------------------------ controls

    def _build_ranges(self) -> None:
        units = self.state.units()
        rows = []
        for name, (low, high) in self.state.ranges.items():
            lo = pn.widgets.FloatInput(label=f"{name} min", value=low, width=110)
            hi = pn.widgets.FloatInput(label=f"max {units.get(name, '')}".strip(), value=high,
                                       width=110)
            _at_once(lo, hi)
            for w in (lo, hi):
                w.param.watch(lambda e, n=name, a=lo, b=hi: self._set_range(n, a, b), "value")
            rows.append(pn.Row(lo, hi))
        self._ranges.objects = rows

    def _build_uncertainty(self, *_) -> None:
        """Low and high factors of each ticked plant parameter."""
        s = self.state
        rows = []
        for name in s.uncertain:
            low, high = s.uncertain_ranges.get(name, [None, None])
            lo = pn.widgets.FloatInput(label=f"{name} low", value=low, step=0.05, width=110)
            hi = pn.widgets.FloatInput(label=f"{name} high", value=high, step=0.05,
                                       width=110)
            _at_once(lo, hi)
            for w in (lo, hi):
                w.param.watch(lambda e, n=name, a=lo, b=hi: self._set_factors(n, a, b),
                              "value")
            rows.append(pn.Row(lo, hi))
        self._uncertain_ranges.objects = rows
        if not s.plant_parameters():
            note = "This problem has no plant parameters to make uncertain."
        elif s.uncertain:
            note = ("Robust search: each gain vector is scored on the plant variants "
                    "(factors of the nominal values).")
        else:
            note = "Tick plant parameters to score each gain vector on plant variants."
        self._uncertainty_note.object = note

    def _set_factors(self, name: str, lo, hi) -> None:
        ranges = dict(self.state.uncertain_ranges)
        ranges[name] = [lo.value, hi.value]
        self.state.uncertain_ranges = ranges

    def _ranges_of_runs(self) -> dict:
        """The ranges of the search the runs come from (the form's before the first run)."""
        problem = getattr(self.state, "_problem", None)
        if self.state.runs is not None and problem is not None:
            return {f.name: (f.low, f.high) for f in problem.space.factors}
        return {k: tuple(v) for k, v in self.state.ranges.items()}

    def _build_figures(self) -> None:
        """A new problem (or index): its figures are made anew, each tab's when opened.

        Bokeh figures cost the server some 10 ms each to make: a tab's are made the first
        time it is open (the open tab's now), so that a page opens with one tab's.
        """
        s = self.state
        gains = list(s.ranges)
        many = len(gains) > 6
        self._setting_pair = True  # one build below, not one per widget change
        for k, w in enumerate(self._pair):
            w.param.update(options=gains, value=gains[k], visible=many)
        self._setting_pair = False
        self._views, self._shown = {}, {}
        self._views_of = tuple(gains)  # the gains the figures are of
        self._response_views = self._response_views_of = None
        self._responses.object = None
        if self._tab == "Responses":
            self._build_responses()
        self._update()

    def _make(self, tab: str) -> None:
        """Make the figures of ``tab`` for the current problem."""
        s = self.state
        gains = list(s.ranges)
        if tab == "Design":
            self._make_design()
        elif tab == "Gains":
            # the ranking, and cost against each gain, three to a row (they fit the
            # page at 1280 px)
            units = s.units()
            ranked = [figures.InfluenceFigure(gains)] + [
                figures.GainFigure(g, unit=units.get(g, ""), on_select=self.select_runs)
                for g in gains]
            self._views["Gains"] = ranked
            self._gains.object = gridplot([v.figure for v in ranked], ncols=3)
        elif tab == "Results":  # per metric, bars sorted by value (or in run order)
            bars = [figures.MetricFigure(column, title=title, logy=logy,
                                         on_select=self.select_runs)
                    for column, title, logy in s.metric_views()]
            self._views["Results"] = bars
            self._costs.object = gridplot([v.figure for v in bars], ncols=2)
        elif tab == "Trade-offs":  # made again when the metrics change (log or linear)
            view = figures.ParetoFigure(s.pareto_x, s.pareto_y, on_select=self.select_runs)
            self._views["Trade-offs"] = [view]
            self._pareto.object = view.figure

    def _remake(self, tab: str) -> None:
        """Make ``tab``'s figures again (now if it is open, else when it is opened)."""
        self._views.pop(tab, None)
        self._shown.pop(tab, None)
        self._update()

    def _build_pareto(self, *_) -> None:
        """The trade-off of the two metrics picked, the front and the constraints."""
        self._remake("Trade-offs")

    def _build_design(self, *_) -> None:
        """The pair of gains shown large changed: the design's figures again."""
        if not self._setting_pair:
            self._remake("Design")

    def _constraints_of_runs(self) -> list:
        """The constraints of the search the runs come from (else the form's)."""
        from udviz.search import parse_constraint

        r = self.state.result
        if r is not None:
            return [parse_constraint(c) for c in r.info.get("constraints") or []]
        return self.state.constraint_objects()

    def _make_design(self) -> None:
        """The design as a scatter matrix; for more than 6 gains, the chosen pair large too."""
        gains = list(self.state.ranges)
        shown = []
        if len(gains) > 6:
            x, y = (w.value for w in self._pair)
            if y == x:  # a gain against itself says nothing: take the next one
                y = gains[(gains.index(x) + 1) % len(gains)]
            pair = figures.PairFigure((x, y), on_select=self.select_runs, size=440,
                                      units=self.state.units())
            shown.append(pair)
            self._pair_view.object = pair.figure
        else:
            self._pair_view.object = None
        matrix = figures.DesignMatrix(gains, on_select=self.select_runs,
                                      size=640 if len(gains) <= 6 else 560)
        shown.append(matrix)
        self._design.object = matrix.figure
        self._views["Design"] = shown

    def _options(self, tab: str) -> dict:
        """What the figures of ``tab`` are drawn with, beside the runs and the ticks."""
        s = self.state
        if tab == "Design":
            return {"ranges": self._ranges_of_runs(), "colour": s.colour_by}
        if tab == "Gains":
            return {"method": s.influence_method}
        if tab == "Results":
            return {"order": s.order_by}
        return {"constraints": self._constraints_of_runs()}

    def _update(self) -> None:
        """Bring the open tab's figures up to date with the runs, the options, the ticks.

        New runs or options redraw the figures and their marks; new ticks, the marks
        alone. The other tabs are brought up to date when opened. While a search runs,
        new runs reach a tab's figures in parts, one part a poll (:meth:`_tick`): the
        page draws each part as a task of its own, and an edit meanwhile waits for one
        part, not for the whole tab.
        """
        tab = self._tab
        if tab not in _FIGURE_TABS or self._views_of != tuple(self.state.ranges):
            return  # no figures of runs, or those of the last problem (the new ones to come)
        if tab not in self._views:
            self._make(tab)
        shown = self._views[tab]
        s, runs = self.state, self._latest
        options = self._options(tab)
        last = self._shown.get(tab)
        fresh = last is None or last[0] is not runs or last[1] != options
        picked = list(s.picked)
        if fresh:
            data = {"trends": s.trends(), "influence": s.influence_table()} \
                if tab == "Gains" and runs is not None else {}
            if tab == "Gains":  # its note too (the ranking is made for this tab alone)
                self._explain_influence()
            parts = _parts_of(shown) if s.running and runs is not None else [shown]
            self._drop_queued()
            self._queued = [(tab, runs, options, data, part) for part in parts[1:]]
            self._draw(runs, options, data, parts[0], picked)
        elif last[2] != picked:
            queued = {id(v) for *_, part in self._queued for v in part}
            for view in shown:  # those still queued are marked when they are drawn
                if id(view) not in queued:
                    view.mark(runs, picked, **options)
        self._shown[tab] = (runs, options, picked)

    def _draw(self, runs, options: dict, data: dict, views_: list, picked: list) -> None:
        for view in views_:
            view.show(runs, **options, **data)
        for view in views_:
            view.mark(runs, picked, **options)

    def _draw_queued(self) -> bool:
        """Draw the next queued part of the open tab's figures; False if there was none.

        A part of runs the tab no longer shows (newer runs, other options, another tab)
        is dropped.
        """
        if not self._queued:
            return False
        tab, runs, options, data, part = self._queued[0]
        last = self._shown.get(tab)
        if tab != self._tab or last is None or last[0] is not runs or last[1] != options:
            self._drop_queued()
            return False
        self._queued.pop(0)
        self._draw(runs, options, data, part, list(self.state.picked))
        return True

    def _drop_queued(self) -> None:
        """Forget the queued parts; a tab left with some undrawn is drawn anew when opened."""
        for tab in {entry[0] for entry in self._queued}:
            self._shown.pop(tab, None)
        self._queued = []

    def _send(self, runs) -> None:
        """Show ``runs`` in the open tab now; the other tabs get them when opened."""
        self._latest = runs
        self._update()

    def _set_range(self, name: str, lo, hi) -> None:
        ranges = dict(self.state.ranges)
        ranges[name] = [lo.value, hi.value]
        self.state.ranges = ranges

    def _show_errors(self, *_) -> None:
        errs = self.state.errors
        self._errors.object = (
            '<div class="alert alert-danger" role="alert" style="color:#842029;'
            'background:#f8d7da;border:1px solid #f5c2c7;border-radius:4px;padding:8px">'
            + "<br>".join(html.escape(e) for e in errs) + "</div>") if errs else ""
        self._run.disabled = bool(errs) or self.state.running

    # ------------------------------------------------------------------ running

    def run(self) -> None:
        """Start the search (the Run button)."""
        doc = pn.state.curdoc
        wake = None
        if doc is not None and doc.session_context is not None:
            # the search's thread asks the session's event loop to show the result now
            # (add_next_tick_callback is the one thread-safe Document method)
            def wake(_run) -> None:
                doc.add_next_tick_callback(partial(self._in_session, doc, self._tick))
        if not self.state.run(on_done=wake):
            self._refresh()
            return
        self._run.disabled = True
        self._cancel.disabled = False
        self._download.disabled = True
        # The first runs are drawn a second into the search, not as soon as they come: a
        # search shorter than that shows its results at once, without the page still
        # drawing an interim update when they arrive.
        self._shown_at = time.monotonic()
        if self._periodic is None and pn.state.curdoc is not None:
            self._periodic = pn.state.add_periodic_callback(self._tick, period=_POLL_MS)

    def compare(self) -> None:
        """Start the comparison (the Compare button)."""
        if self.state.compare():
            self._compare.disabled = True
            if self._periodic is None and pn.state.curdoc is not None:
                self._periodic = pn.state.add_periodic_callback(self._tick, period=_POLL_MS)

    def _refresh_comparison(self, *_) -> None:
        self._compare_table.value = self.state.comparison_table()
        names = method_labels()
        labels = {names[m]: r for m, r in self.state.comparison.items()}
        self._compare_plot.object = views.best_so_far(labels)
        self._compare.disabled = self.state.comparing

    @staticmethod
    def _in_session(doc, callback, *args) -> None:
        """Run ``callback(*args)`` as the session ``doc``'s own (handed over by a thread)."""
        from panel.io.state import set_curdoc

        with set_curdoc(doc):
            callback(*args)

    def _tick(self) -> None:
        # One message for every change of this update (figures, table, status): sent one
        # by one they cost more than the update itself.
        t0 = time.monotonic()
        self._updated = False
        with pn.io.hold():
            # the next part of the last update, if any (then no new update this tick)
            self._part_drawn = self._draw_queued()
            self.state.poll()
            self.state.poll_comparison()
            if not self.state.running:  # ended with parts undrawn (a failed search's
                while self._draw_queued():  # runs are the last update's): all of them now
                    pass
        if self._updated or self._part_drawn:  # what the figures' update took (all its
            # parts), its messages to the page included
            now = time.monotonic()
            self._cost = (0.0 if self._updated else self._cost) + now - t0
            _NEXT_INTERIM[0] = max(_NEXT_INTERIM[0], now + 4 * (now - t0))
        self._part_drawn = False
        # Stop only once poll() has seen the end (the run may end between the two lines).
        if self.state.status != "running" and not self.state.comparing and \
                self._periodic is not None:
            self._periodic.stop()
            self._periodic = None

    def _refresh(self, *_) -> None:
        s = self.state
        done, total, best = s.progress
        self._bar.max = max(total, 1)
        self._bar.value = min(done, max(total, 1))
        best_txt = f"{best:.6g}" if math.isfinite(best) else "-"
        self._status.object = (f"**{s.status}** - {done}/{total} runs, {s.elapsed:.1f} s, "
                               f"best cost {best_txt}<br>{s.message}")
        if not s.running:
            self._cancel.disabled = True
            self._run.disabled = bool(s.errors)
        self._download.disabled = s.result is None
        self._show3d.disabled = s.result is None
        runs = s.runs
        now = time.monotonic()
        if runs is None and self._latest is not None:  # a new search: clear the last one
            self._table.selection = []  # before the rows they point at go
            self._prepare_table(force=True)
            self._send(None)
            self._best_note.object = ""
            self._replay = self._recording = None
            self._export3d.disabled = True
        # Throttled: while running, the figures and table follow at most once a second,
        # and at most a fifth of the time, all sessions' such updates together
        # (_NEXT_INTERIM; a large design's update can take a second: every page must
        # stay responsive meanwhile).
        if runs is not None and runs is not self._latest and (
                not s.running or (now - self._shown_at >= max(_FIGURE_S, 4 * self._cost)
                                  and now >= _NEXT_INTERIM[0] and not self._part_drawn)):
            self._shown_at = now
            self._send(runs)
            cd2 = s.result.cd2 if s.result is not None else None
            self._design_title.object = (f"**Design: {len(runs)} runs**" + (
                f", CD2 = {cd2:.4g}" if cd2 is not None else ""))
            if self._table_columns is None:
                self._prepare_table(force=True)
            self._table.value = runs.reindex(columns=self._table_columns)
            out = [f"{title} {n}" for c, title, lg in s.metric_views()
                   if (n := views.left_out(runs, c, logy=lg))]
            self._caption.object = (
                (f"Left out of the bars (diverged, or <= 0 on a log axis): "
                 f"{', '.join(out)}.<br>" if out else "")
                + f"**Every run: {len(runs)} runs.** Click a header to "
                                    "sort, type in the boxes to filter, tick rows (or tap "
                                    "or box-select bars and points in any view) to mark "
                                    "them everywhere and see their responses. Design "
                                    "levels and every other metric are in the CSV report "
                                    "(Export).")
            self._updated = True  # _tick times it, its message to the page included
            if s.result is not None and len(runs):
                self._best_note.object = self._best_text()
                if self._tab == "Responses":
                    self._show_responses()
                if self._tab == "3D":  # the 3D tab is open: replay the new best run now
                    self.show_3d()

    def _prepare_table(self, *_, force: bool = False) -> None:
        """Make the run table's columns for the form's search, before its runs come.

        A new column is a new model on the page (and a walk of the whole page's models
        on the server): made here, when the form changes or a search starts, the columns
        stay while the runs come in, and each update sends the rows alone. Left to the
        next search (unless ``force``) while one runs or its runs are shown.
        """
        s = self.state
        if not force and (s.running or s.runs is not None):
            return
        empty = s.table_frame()
        columns = list(empty.columns)
        if columns == self._table_columns:
            self._table.value = empty
            return
        gains = set(s.ranges)
        # counts and run numbers whole (blank while missing), metrics to 3 decimals
        # (powers of ten below 1e-2 and from 1e4), gains to at most 3; new Bokeh models
        # each time, as a model belongs to one session's document (one shared by all
        # would keep every closed session's table alive through its change callbacks)
        formatters = {c: (NumberFormatter(format="0", nan_format="") if c in WHOLE_COLUMNS
                          else NumberFormatter(format="0.[000]") if c in gains else
                          ScientificFormatter(precision=3, power_limit_low=-2,
                                              power_limit_high=4))
                      for c in columns if c != "feasible"}
        self._table.param.update(formatters=formatters,
                                 widths={c: w for c, w in _NARROW.items() if c in columns},
                                 value=empty)
        self._table_columns = columns

    def _best_text(self) -> str:
        """The best run beside the views: its cost, gains, and bounds it sits on."""
        r = self.state.result
        best = r.best
        gains = ", ".join(f"{g} = {v:.4g}" for g, v in r.best_gains.items())
        note = r.bounds_note()
        return (f"**Best: run {int(best['run'])}**, cost {best['cost']:.6g} "
                f"({'feasible' if best['feasible'] else 'no run meets the constraints'}): "
                f"{gains}." + (f"<br>**Note:** {note}." if note else ""))

    def _explain_influence(self, *_) -> None:
        from udviz.search import INFLUENCE_METHODS

        table = self.state.influence_table()
        head = INFLUENCE_METHODS[self.state.influence_method]
        if table is None:
            self._influence_note.object = ("Run a search: the gains are then ranked by "
                                           + head)
            return
        top = table.iloc[0]
        self._influence_note.object = (
            f"Ranked by the {head} Over {table.attrs['runs_used']} runs with a finite cost"
            + (f"; the fit's R^2 is {table.attrs['r2']:.2f}" if "r2" in table.attrs else "")
            + f". Most influential: **{top['gain']}**. Below: cost against each gain, the "
            "line the mean log cost over bins of the gain (the main effect), the best run "
            "starred.")

    def select_runs(self, run_numbers: list[int]) -> None:
        """Tick runs by number in every view.

        They are ticked in the table, marked in each figure and drawn in the responses.
        """
        if self.state.runs is None:
            return
        # An empty selection (a tap beside the points) clears the ticks.
        known = set(self.state.runs["run"].tolist())
        self.state.picked = [int(r) for r in run_numbers if int(r) in known]

    def _on_picked(self, *_) -> None:
        rows = self.state.picked_rows()
        if sorted(self._table.selection) != rows:
            self._table.selection = rows
        self._update()
        if self._tab == "Responses":
            self._show_responses()

    def _on_select(self, event) -> None:
        runs = self.state.runs
        if runs is None:
            return
        picked = runs["run"].iloc[list(event.new)].astype(int).tolist()
        if sorted(picked) != sorted(self.state.picked):
            self.state.picked = picked

    def _response_rows(self) -> list[int]:
        """The best run first, then the ticked runs: six at most."""
        best = self.state.best_row()
        rows = [] if best is None else [best]
        rows += [r for r in self.state.picked_rows() if r not in rows]
        return rows[:6]

    def _show_responses(self, rows: list[int] | None = None) -> None:
        """Draw the responses of ``rows`` (default the best and the ticked runs).

        The first one is judged: its settling band, overshoot and settling time.
        """
        rows = self._response_rows() if rows is None else list(rows)
        key = (id(self.state.runs), tuple(rows))
        if key == self._responses_of:
            return
        self._responses_of = key
        if not rows:
            if self._response_views is not None:
                self._response_views.show(None, [])
            return
        traj = self.state.simulate_runs(rows)
        runs = self.state.runs
        labels = [int(runs.iloc[r]["run"]) for r in rows]
        self._make_responses(traj)
        best = self.state.best_row()
        self._response_views.show(traj, labels,
                                  envelope=self.state.simulate_envelope(rows, traj),
                                  judged="best" if rows[0] == best else f"run {labels[0]}")

    def _make_responses(self, traj) -> None:
        """The response figures for the outputs and inputs of ``traj`` (unless made)."""
        key = (tuple(zip(traj.output_names, traj.output_units, strict=True)),
               tuple(zip(traj.input_names, traj.input_units, strict=True)))
        if self._response_views is None or self._response_views_of != key:
            self._response_views = figures.ResponseFigures(list(key[0]), list(key[1]))
            self._response_views_of = key
            self._responses.object = self._response_views.layout
            self._responses_of = None

    def _build_responses(self) -> None:
        """The problem's response figures, empty, before its first run.

        Their outputs and inputs are read off one run at the middle of the ranges, so
        that the tab is drawn when opened and a search's end sends data alone.
        """
        from udviz.problems import problem_spec

        problem = problem_spec(self.state.problem).default
        middle = [(f.low + f.high) / 2 for f in problem.space.factors]
        self._make_responses(problem.simulate(np.array([middle])))
        self._response_views.show(None, [])

    # ------------------------------------------------------------------ 3D

    def _replay_rows(self) -> list[int]:
        """The best run first, then the runs ticked in the table (six at most)."""
        s = self.state
        rows = []
        if s.result is not None and len(s.result.runs):
            rows.append(int(np.flatnonzero(s.result.runs.index == s.result.runs["rank"]
                                           .idxmin())[0]))
        rows += [r for r in self._table.selection if r not in rows]
        return rows[:6]

    def show_3d(self) -> bool:
        """Replay the best and the ticked runs in the 3D tab; False (with a note) if not.

        The runs are simulated here and recorded (viser's standalone client with the
        recording inside, :meth:`udviz.viz.Replay.to_html`) in a worker thread; the page
        shows the recording in a frame of its own, so it plays in the browser with no
        server or port beyond the dashboard's, and each session sees only its own runs.
        """
        try:
            rows = self._replay_rows()
            if not rows:
                self._viewer_note.object = "Run a search first: there is no run to replay."
                return False
            replay = self.state.replay(rows)
        except Exception as exc:  # shown on the page, never a traceback
            self._viewer_note.object = f"The 3D view failed: {type(exc).__name__}: {exc}"
            return False
        self._replay, self._replay_of = replay, self.state.result
        ghost = _NO_GHOST if replay.ghost is None else replay.ghost
        self._picking = True  # the options change: no recording per change
        try:
            self._main3d.options = {label: k for k, label in enumerate(replay.labels)}
            self._main3d.value = 0
            self._ghost3d.options = {"none": _NO_GHOST, **self._main3d.options}
            self._ghost3d.value = ghost
        finally:
            self._picking = False
        self._main3d.disabled = self._ghost3d.disabled = False
        self._on_3d_pick()
        return True

    def _on_3d_pick(self, *_) -> None:
        if self._picking or self._replay is None:
            return
        main, ghost = self._main3d.value, self._ghost3d.value
        if main is None:
            return
        self._record(main, None if ghost in (_NO_GHOST, None, main) else ghost)

    def _record(self, main: int, ghost: int | None) -> None:
        """Record ``main`` (and ``ghost``) of the replay and show the recording.

        In a served session the recording (about a second) is made in the process's one
        recording thread, so that no session's events wait for it; the last one asked
        for is shown, an older one dropped.
        """
        self._job += 1
        job, replay = self._job, self._replay
        runs = [main] if ghost is None else [main, ghost]
        dark = self._dark

        def work() -> str:
            return replay.to_html(runs=runs, dark_mode=dark)

        self._viewer_note.object = f"Recording the replay of {replay.labels[main]}..."
        doc = pn.state.curdoc
        if doc is None or doc.session_context is None:  # no server: record here
            try:
                out: str | BaseException = work()
            except Exception as exc:
                out = exc
            self._recorded(job, main, ghost, out)
            return

        def done(future) -> None:  # in the recording thread: hand over to the session
            out = future.exception() or future.result()
            doc.add_next_tick_callback(partial(self._in_session, doc, self._recorded, job,
                                               main, ghost, out))

        _recorder().submit(work).add_done_callback(done)

    def _recorded(self, job: int, main: int, ghost: int | None,
                  out: str | BaseException) -> None:
        """Show a finished recording, unless a newer one was asked for since."""
        if job != self._job or self._replay is None:
            return
        if isinstance(out, BaseException):
            self._viewer_note.object = f"The 3D view failed: {type(out).__name__}: {out}"
            return
        replay = self._replay
        machine = _machine_key(replay.machine)
        self._recording = (main, ghost, out)
        self._viewer.object = (f'<iframe srcdoc="{html.escape(out, quote=True)}" '
                               f'title="udviz 3D viewer" data-machine="{machine}" '
                               'style="width:100%;height:600px;border:0"></iframe>')
        self._viewer_note.object = (
            f"**3D replay ({machine}): {replay.labels[main]}**"
            + (f", ghost: {replay.labels[ghost]}" if ghost is not None else "")
            + ". Play, pause, scrub and set the speed in the bar under the scene; pick the "
            "run and a ghost above. The replay is recorded into this page (viser's "
            "standalone client): it needs no other server or port, and no other session "
            "sees it."
            + (" (The search was not robust: there is no plant variant to ghost.)"
               if self.state.ghost_worst and replay.ghost is None else ""))
        self._export3d.disabled = False

    def _on_ghost_worst(self, *_) -> None:
        # The toggle changes what a replay holds: a replay on show is made again.
        if self._replay is not None:
            self.show_3d()

    def _on_tab(self, event) -> None:
        self._tab = _TAB_NAMES[event.new]
        if self._tab in _FIGURE_TABS:
            self._update()
        elif self._tab == "Responses":
            if self._response_views is None:
                self._build_responses()
            if self.state.runs is not None:
                self._show_responses()
        elif self._tab == "3D" and self.state.result is not None and \
                self.state.result is not self._replay_of:
            self.show_3d()

    def _export_3d(self) -> io.BytesIO:
        """The standalone HTML replay the 3D tab shows (recorded now if none is shown)."""
        try:
            if self._recording is not None:
                return io.BytesIO(self._recording[2].encode("utf-8"))
            replay = self.state.replay(self._replay_rows())
            return io.BytesIO(replay.to_html(dark_mode=self._dark).encode("utf-8"))
        except Exception as exc:  # a note on the page, an empty download, no traceback
            self._viewer_note.object = f"Export 3D failed: {type(exc).__name__}: {exc}"
            return io.BytesIO(b"")

    def close(self) -> None:
        """The session ended: cancel its search and drop its replay (and any recording)."""
        self.state.cancel()
        self._job += 1
        self._replay = self._recording = None

    def _report(self) -> io.BytesIO:
        """The exact file ``SearchResult.to_csv`` writes, for the download button."""
        with tempfile.TemporaryDirectory() as tmp:
            path = self.state.result.to_csv(Path(tmp) / "report.csv")
            return io.BytesIO(path.read_bytes())

    # ------------------------------------------------------------------ layout

    def _parts(self) -> tuple[pn.Column, pn.Column]:
        """The form (the sidebar) and the views (the main area), built once."""
        if self._built is not None:
            return self._built
        form = pn.Column(
            self._problem, self._method, self._n, self._budget, self._stage, self._index,
            self._horizon, self._constraints, "### Gain ranges", self._ranges,
            "### Uncertainty", self._uncertain, self._uncertain_ranges, self._samples,
            self._aggregate, self._uncertainty_note,
            pn.Row(self._run, self._cancel), self._bar, self._status, self._errors,
            sizing_mode="stretch_width")
        tabs_ = [
            pn.Column(self._design_title, self._colour, pn.Row(*self._pair),
                      self._pair_view, self._design),
            pn.Column(self._influence_pick, self._influence_note, self._gains,
                      sizing_mode="stretch_width"),
            pn.Column(self._order, self._costs, self._caption, self._table,
                      sizing_mode="stretch_width"),
            pn.Column(pn.Row(self._pareto_x, self._pareto_y),
                      "Runs no other feasible run beats on both metrics (the Pareto front) "
                      "in red; infeasible runs orange; the constraints on either metric "
                      "dashed.", self._pareto, sizing_mode="stretch_width"),
            pn.Column("The best run (then the ticked ones) against the reference; the best "
                      "run's 2 % settling band, peak and settling time are marked.",
                      self._responses, sizing_mode="stretch_width"),
            pn.Column("Every method on the same problem and budget (UD with n = budget):",
                      self._compare_pick, self._compare, self._compare_table,
                      self._compare_plot),
            pn.Column(pn.Row(self._show3d, self._export3d),
                      pn.Row(self._main3d, self._ghost3d), self._ghost_worst,
                      self._viewer_note, self._viewer,
                      sizing_mode="stretch_width"),
            pn.Column(self._download),
        ]
        tabs = pn.Tabs(*zip(_TAB_NAMES, tabs_, strict=True), dynamic=True,
                       sizing_mode="stretch_width")
        tabs.param.watch(self._on_tab, "active")
        main = pn.Column(self._best_note, tabs, sizing_mode="stretch_width")
        self._built = form, main
        return self._built

    def __panel__(self) -> pn.viewable.Viewable:
        form, main = self._parts()
        return pn.Row(pn.Column("## udviz: tune", form, width=300), main,
                      sizing_mode="stretch_width")

    def page(self) -> pn.template.FastListTemplate:
        """The dashboard as a page (what ``apps/tune.py`` serves).

        A header with the name and version, the form in the sidebar, the views in the
        main area, and a light / dark theme switch (``?theme=dark``).
        """
        from udviz import __version__

        form, main = self._parts()
        if pn.state.curdoc is not None:  # the toggle reloads the page with ?theme=dark
            self._dark = pn.state.session_args.get("theme", [b""])[0] == b"dark"
        return pn.template.FastListTemplate(
            title="udviz: tune controller gains by simulation",
            header=[pn.pane.HTML(f'<span class="udviz-version" style="color:white">udviz '
                                 f"{__version__}</span>", align="center")],
            sidebar=[form], main=[main], sidebar_width=320, theme_toggle=True,
            accent="#1f77b4", main_layout=None)


hv.extension("bokeh", logo=False)
