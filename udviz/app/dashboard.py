"""The tuning dashboard's layout: a Panel ``Viewer`` over a :class:`TuneState`."""

from __future__ import annotations

import html
import io
import math
import tempfile
import time
from pathlib import Path

import holoviews as hv
import numpy as np
import panel as pn
import param

from udviz.app import views
from udviz.app.state import TuneState, method_labels

__all__ = ["TuneApp"]

_POLL_MS = 300  # the status line and progress bar refresh this often while a search runs
_FIGURE_S = 1.0  # the figures and the table at most this often (seconds)
_TAB_NAMES = ("Design", "Results", "Responses", "Comparison", "3D", "Export")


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
        self._uncertainty_note = pn.pane.Markdown("", css_classes=["udviz-uncertainty-note"],
                                                  sizing_mode="stretch_width")
        self._run = pn.widgets.Button(label="Run", color="primary")
        self._cancel = pn.widgets.Button(label="Cancel", color="warning", disabled=True)
        self._run.on_click(lambda _: self.run())
        self._cancel.on_click(lambda _: self.state.cancel())
        self._bar = pn.indicators.Progress(value=0, max=1, sizing_mode="stretch_width")
        self._status = pn.pane.Markdown("", sizing_mode="stretch_width",
                                        css_classes=["udviz-status"])
        # Always in the layout (showing or hiding a pane re-lays the whole page out): the
        # form's errors are its HTML, empty when the form is fine.
        self._errors = pn.pane.HTML("", sizing_mode="stretch_width",
                                    css_classes=["udviz-errors"])
        # The figures are DynamicMaps fed by one Pipe: an update sends new data only, never
        # new plots, so it is cheap enough to do while the search runs.
        self._pipe = hv.streams.Pipe(data=None)
        self._design_title = pn.pane.Markdown("", css_classes=["udviz-design-title"])
        self._design = pn.pane.HoloViews(None, linked_axes=False)
        self._costs = pn.pane.HoloViews(None, linked_axes=False)
        self._design_streams: list[hv.streams.Selection1D] = []
        self._bar_streams: list[hv.streams.Selection1D] = []
        # The pair of gains the design view shows when there are too many for a matrix.
        self._setting_pair = False  # True while the problem's gains fill the pair selects
        self._pair = (pn.widgets.Select(label="x gain", width=140),
                      pn.widgets.Select(label="y gain", width=140))
        for w in self._pair:
            w.param.watch(self._build_design, "value")
        self._table = pn.widgets.Tabulator(None, pagination="remote", page_size=15,
                                           header_filters=True, selectable="checkbox",
                                           show_index=False, disabled=True,
                                           sizing_mode="stretch_width")
        self._table.param.watch(self._on_select, "selection")
        self._caption = pn.pane.Markdown("", css_classes=["udviz-table-caption"])
        self._responses = pn.pane.HoloViews(views.responses(None, []))
        self._download = pn.widgets.FileDownload(callback=self._report, filename="udviz.csv",
                                                 label="Download the CSV report",
                                                 disabled=True, color="success")
        self._viewer = pn.pane.HTML("", sizing_mode="stretch_width", min_height=40,
                                    css_classes=["udviz-viewer"])
        self._viewer_note = pn.pane.Markdown(
            "Run a search: this tab then replays its best run (and the runs ticked in the "
            "table) in 3D.", css_classes=["udviz-3d-note"], sizing_mode="stretch_width")
        self._show3d = pn.widgets.Button(label="Show the best and ticked runs in 3D",
                                         color="primary", disabled=True)
        self._show3d.on_click(lambda _: self.show_3d())
        self._ghost_worst = pn.widgets.Checkbox.from_param(
            s.param.ghost_worst, name="ghost: worst plant variant (robust searches)",
            css_classes=["udviz-ghost-worst"])
        s.param.watch(self._on_ghost_worst, "ghost_worst")
        self._export3d = pn.widgets.FileDownload(callback=self._export_3d,
                                                 filename="udviz-replay.html",
                                                 label="Export 3D (standalone HTML)",
                                                 disabled=True, color="success")
        self._replay = None
        self._replay_of = None  # the result the 3D view shows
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
        self._shown, self._shown_at = None, 0.0
        self._build_ranges()
        self._build_uncertainty()
        self._build_figures()
        s.param.watch(lambda e: (self._build_ranges(), self._build_figures()), "problem")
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

    @property
    def _streams(self) -> list[hv.streams.Selection1D]:
        """The selection streams of the figures: the design's, then the bars'."""
        return self._design_streams + self._bar_streams

    def _build_figures(self) -> None:
        """Design, cost and overshoot figures of the current problem, fed by the pipe."""
        gains = list(self.state.ranges)
        many = len(gains) > 6
        self._setting_pair = True  # one build below, not one per widget change
        for k, w in enumerate(self._pair):
            w.param.update(options=gains, value=gains[k], visible=many)
        self._setting_pair = False
        self._build_design()
        self._bar_streams = []
        bars = self._bar_streams
        cost = self._dynamic(lambda data: views.run_bars(
            data, title="Cost per run (best in red)"), bars) * hv.DynamicMap(
            lambda data: views.best_bar(data), streams=[self._pipe])
        overshoot = [self._dynamic(lambda data, c=f"overshoot_{o}": views.run_bars(
            data, column=c, title=f"Overshoot {c[10:]} (%)", logy=False), bars) * hv.DynamicMap(
            lambda data, c=f"overshoot_{o}": views.best_bar(data, column=c, logy=False),
            streams=[self._pipe]) for o in self.state.step_outputs()]
        # One pane and one layout for the bars: they share the run axis. (Two panes of
        # DynamicMaps on one pipe in a hidden tab kept the page from reporting itself loaded,
        # and shared_axes=False stops DynamicMap range updates in HoloViews 1.23.)
        self._costs.object = hv.Layout([cost, *overshoot]).cols(1)
        self._shown = None
        self._pipe.send(None)

    def _build_design(self, *_) -> None:
        """The design's scatter matrix: every pair up to 6 gains, else the chosen pair."""
        if self._setting_pair:
            return
        gains = list(self.state.ranges)
        if len(gains) <= 6:
            pairs = views.design_pairs(gains)
        else:
            x, y = (w.value for w in self._pair)
            if y == x:  # a gain against itself says nothing: take the next one
                y = gains[(gains.index(x) + 1) % len(gains)]
            pairs = [(x, y)]
        size = 170 if len(pairs) > 1 else 420
        self._design_streams = []
        self._design.object = hv.Layout([
            self._dynamic(lambda data, p=p: views.design_points(data, p, size=size),
                          self._design_streams) for p in pairs]).cols(5)

    def _dynamic(self, figure, streams: list) -> hv.DynamicMap:
        """A DynamicMap of ``figure(runs)`` whose tap / box selection ticks runs in the table.

        Its selection stream is appended to ``streams``.
        """
        dmap = hv.DynamicMap(figure, streams=[self._pipe])
        stream = hv.streams.Selection1D(source=dmap)
        stream.add_subscriber(lambda index, d=dmap: self.select_runs(
            d.last.dframe()["run"].iloc[list(index)].tolist() if d.last is not None else []))
        streams.append(stream)
        return dmap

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
        if not self.state.run():
            self._refresh()
            return
        self._run.disabled = True
        self._cancel.disabled = False
        self._download.disabled = True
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

    def _tick(self) -> None:
        self.state.poll()
        self.state.poll_comparison()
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
        if runs is None and self._shown is not None:  # a new search: clear the last one
            self._shown = None
            self._pipe.send(None)
            self._table.selection = []  # before the rows they point at go
            self._table.value = None
            self._replay = None
            self._export3d.disabled = True
        # Throttled: while running, the figures and table follow at most once a second.
        if runs is not None and runs is not self._shown and (
                not s.running or now - self._shown_at >= _FIGURE_S):
            self._shown, self._shown_at = runs, now
            self._pipe.send(runs)
            cd2 = s.result.cd2 if s.result is not None else None
            self._design_title.object = (f"**Design: {len(runs)} runs**" + (
                f", CD2 = {cd2:.4g}" if cd2 is not None else ""))
            self._table.value = runs[s.table_columns(runs)]
            self._caption.object = (f"**Every run: {len(runs)} runs.** Click a header to "
                                    "sort, type in the boxes to filter, tick rows (or tap "
                                    "or box-select bars and points) to see their responses. "
                                    "Design levels and every other metric are in the CSV "
                                    "report (Export).")
            if s.result is not None and len(runs):
                self._show_responses([int(s.result.runs["rank"].idxmin())])
                if self._tab == "3D":  # the 3D tab is open: replay the new best run now
                    self.show_3d()

    def select_runs(self, run_numbers: list[int]) -> None:
        """Select runs by number: they are ticked in the table and shown in the responses."""
        runs = self.state.runs
        if runs is None:
            return
        # An empty selection (a tap beside the points) clears the ticks.
        rows = np.flatnonzero(runs["run"].isin(run_numbers).to_numpy()).tolist()
        self._table.selection = rows

    def _on_select(self, event) -> None:
        rows = list(event.new)
        if rows:
            self._show_responses(rows[:6])

    def _show_responses(self, rows: list[int]) -> None:
        traj = self.state.simulate_runs(rows)
        labels = [int(self.state.runs.iloc[r]["run"]) for r in rows]
        self._responses.object = views.responses(traj, labels,
                                                 self.state.simulate_envelope(rows, traj))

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
        """Replay the best and the ticked runs in the 3D viewer; False (with a note) if not."""
        try:
            rows = self._replay_rows()
            if not rows:
                self._viewer_note.object = "Run a search first: there is no run to replay."
                return False
            replay = self.state.replay(rows)
            port = replay.show()
        except Exception as exc:  # shown on the page, never a traceback
            self._viewer_note.object = f"The 3D view failed: {type(exc).__name__}: {exc}"
            return False
        from udviz.viz import viewer_url

        if self._replay is not None and self._replay is not replay:
            self._replay.close()  # already off the server (show() replaced it); stop it
        self._replay, self._replay_of = replay, self.state.result
        url = viewer_url()
        self._viewer.object = (f'<iframe src="{url}" title="udviz 3D viewer" '
                               'style="width:100%;height:600px;border:0"></iframe>')
        self._viewer_note.object = (
            f"**3D viewer on port {port}** ([{url}]({url})): {', '.join(replay.labels)}. "
            "Play, scrub, set the speed, pick the run or ghost a second one in the viewer's "
            "panel. One viewer per server: it shows the last replay any session sent."
            + (f" Ghost: {replay.labels[replay.ghost]}." if replay.ghost is not None else "")
            + (" (The search was not robust: there is no plant variant to ghost.)"
               if self.state.ghost_worst and replay.ghost is None else ""))
        self._export3d.disabled = False
        return True

    def _on_ghost_worst(self, *_) -> None:
        # The toggle changes what a replay holds: a replay on show is made again.
        if self._replay is not None:
            self.show_3d()

    def _on_tab(self, event) -> None:
        self._tab = _TAB_NAMES[event.new]
        if self._tab == "3D" and self.state.result is not None and \
                self.state.result is not self._replay_of:
            self.show_3d()

    def _export_3d(self) -> io.BytesIO:
        """The standalone HTML replay of what the viewer shows (the first two runs)."""
        try:
            replay = self._replay if self._replay is not None else self.state.replay(
                self._replay_rows())
            return io.BytesIO(replay.to_html().encode("utf-8"))
        except Exception as exc:  # a note on the page, an empty download, no traceback
            self._viewer_note.object = f"Export 3D failed: {type(exc).__name__}: {exc}"
            return io.BytesIO(b"")

    def close(self) -> None:
        """The session ended: cancel its search and stop its replay."""
        self.state.cancel()
        if self._replay is not None:
            self._replay.close()

    def _report(self) -> io.BytesIO:
        """The exact file ``SearchResult.to_csv`` writes, for the download button."""
        with tempfile.TemporaryDirectory() as tmp:
            path = self.state.result.to_csv(Path(tmp) / "report.csv")
            return io.BytesIO(path.read_bytes())

    # ------------------------------------------------------------------ layout

    def __panel__(self) -> pn.viewable.Viewable:
        controls = pn.Column(
            "## udviz: tune",
            self._problem, self._method, self._n, self._budget, self._stage, self._index,
            self._horizon, self._constraints, "### Gain ranges", self._ranges,
            "### Uncertainty", self._uncertain, self._uncertain_ranges, self._samples,
            self._aggregate, self._uncertainty_note,
            pn.Row(self._run, self._cancel), self._bar, self._status, self._errors,
            width=300)
        results = pn.Column(self._costs, self._caption, self._table,
                            sizing_mode="stretch_width")
        views_ = [
            pn.Column(self._design_title, pn.Row(*self._pair), self._design),
            results,
            self._responses,
            pn.Column("Every method on the same problem and budget (UD with n = budget):",
                      self._compare_pick, self._compare, self._compare_table,
                      self._compare_plot),
            pn.Column(pn.Row(self._show3d, self._export3d), self._ghost_worst,
                      self._viewer_note, self._viewer,
                      sizing_mode="stretch_width"),
            pn.Column(self._download),
        ]
        tabs = pn.Tabs(*zip(_TAB_NAMES, views_, strict=True), dynamic=True)
        tabs.param.watch(self._on_tab, "active")
        return pn.Row(controls, tabs, sizing_mode="stretch_width")


hv.extension("bokeh", logo=False)
