"""The dashboard's classes without a browser: parameters, validation, run, cancel."""

import math
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import panel as pn
import pytest

from udviz.app import figures
from udviz.app.dashboard import _TAB_NAMES as TAB_NAMES
from udviz.app.dashboard import TuneApp
from udviz.app.state import TuneState
from udviz.search import read_report, ud_search


def test_opens_on_the_helicopter_with_the_papers_ranges():
    s = TuneState()
    assert s.problem == "helicopter" and s.method == "sequd" and s.budget == 601
    assert s.ranges["k_ele_i"] == [0.0, 30.0] and s.ranges["k_pit_i"] == [0.0, 6.0]
    assert s.ranges["k_ele_p"] == [0.0, 60.0]
    assert s.errors == []
    s.problem = "quadrotor"
    assert list(s.ranges) == [f"k{i}" for i in range(1, 13)] and s.horizon == 50.0


@pytest.mark.parametrize(("change", "message"), [
    ({"method": "ud", "n": 5}, "n must be >= 7 (gains + 1) for 6 gains"),
    ({"ranges": "k_ele_p=10:5"}, "needs low < high, got low=10.0, high=5.0"),
    ({"ranges": "k_ele_p=none"}, "incomplete"),
    ({"constraints": "overshoot<5%"}, "constraint must look like"),
    ({"horizon": -1.0}, "horizon must be > 0"),
    ({"method": "sequd", "budget": 3}, "budget must be >= 7 (gains + 1)"),
])
def test_bad_form_input_blocks_the_run(change, message):
    s = TuneState()
    if "ranges" in change:
        name, _, spec = change["ranges"].partition("=")
        low, high = (None, None) if spec == "none" else map(float, spec.split(":"))
        s.ranges = {**s.ranges, name: [low, high]}
    else:
        s.param.update(**change)
    assert any(message in e for e in s.errors), s.errors
    assert s.run() is False
    assert s.status == "ready" and "fix the form first" in s.message
    assert s.result is None


def test_every_field_of_the_form_is_sent_to_the_session_at_once():
    import panel as pn

    app = TuneApp()
    form, _ = app._parts()

    def fields():
        return [w for w in form.select(pn.widgets.Widget)
                if not isinstance(w, (pn.widgets.Button, pn.indicators.Indicator))]

    assert len(fields()) >= 20  # the form's fields, the gain ranges' 12 among them
    assert all(w._debounce == 0 for w in fields()), [w.name for w in fields()
                                                      if w._debounce != 0]
    app.state.problem = "quadrotor"  # new range fields
    app.state.uncertain = ["m", "l"]  # and the uncertainty's
    floats = sum(isinstance(w, pn.widgets.FloatInput) for w in fields())
    assert floats == 1 + 2 * 12 + 2 * 2  # the horizon, the ranges, the factors
    assert all(w._debounce == 0 for w in fields())
    # Panel's own default, which the form does without (it waits for more changes)
    assert pn.widgets.FloatInput()._debounce == 50


def test_run_poll_and_result_match_the_library():
    s = TuneState(method="ud", n=101)
    assert s.run() is True and s.status == "running"
    s.wait(120)
    assert s.status == "done" and len(s.runs) == 101
    direct = ud_search(s.make_problem(), 101)
    pd.testing.assert_frame_equal(s.result.runs, direct.runs)
    assert s.progress[0] == 101 and s.progress[2] == pytest.approx(direct.best["cost"])


def test_new_run_is_refused_while_one_is_going_and_cancel_keeps_partial():
    s = TuneState(problem="quadrotor", method="ud", n=1001)
    assert s.run()
    assert s.run() is False and "already running" in s.message
    deadline = time.monotonic() + 120
    while s.progress[0] == 0 and time.monotonic() < deadline:  # let a chunk finish
        time.sleep(0.05)
        s.poll()
    s.cancel()
    s.wait(120)
    assert s.status == "cancelled"
    assert 0 < len(s.result.runs) < 1001


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread niceness: Linux")
def test_searches_run_below_the_servers_priority():
    import udviz.app.state as state_module

    s = TuneState(problem="quadrotor", method="sequd", budget=20000)
    before = {t.native_id for t in threading.enumerate()}
    assert s.run()
    try:
        new = [t for t in threading.enumerate()
               if t.name == "udviz-search" and t.native_id not in before]
        assert len(new) == 1
        deadline = time.monotonic() + 120
        while s.progress[0] == 0 and time.monotonic() < deadline:  # it has started
            time.sleep(0.05)
            s.poll()
        me = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
        assert os.getpriority(os.PRIO_PROCESS, new[0].native_id) == \
            min(me + state_module.SEARCH_NICE, 19)
        assert state_module.SEARCH_NICE > 0
    finally:
        s.cancel()
        s.wait(120)


def test_failed_search_is_a_message_not_a_crash(request):
    import udviz.app.state as state_module
    from udviz.search import UniformDesignSearch, register_method

    class Broken(UniformDesignSearch):
        def ask(self, history):
            raise RuntimeError("solver exploded")

    original = state_module.method_spec("ud").factory
    register_method(Broken, name="ud", replace=True)
    request.addfinalizer(lambda: register_method(original, name="ud", replace=True))
    s = TuneState(method="ud", n=31)
    assert s.run()
    s.wait(60)
    assert s.status == "failed" and "RuntimeError: solver exploded" in s.message
    s.n = 41  # the form still works afterwards
    assert s.errors == []


def test_dashboard_views_and_export_are_the_report():
    app = TuneApp(state=TuneState(method="ud", n=61))
    app.run()
    app.state.wait(120)
    app._refresh()
    assert len(app._table.value) == 61
    assert not app._download.disabled
    data = app._report().read()
    path = app.state.result.to_csv(Path(tempfile.mkdtemp()) / "r.csv")
    assert data == path.read_bytes()
    back = read_report(path)
    assert len(back.runs) == 61
    app._on_select(type("Event", (), {"new": [0, 3]})())
    _open(app, "Responses")
    figs = app._response_views.figures  # one per output and input
    assert len(figs) == 4 and len(app._responses.object.children) == 4
    assert app.__panel__() is not None


def _searched(**params):
    app = TuneApp(state=TuneState(**params))
    app.run()
    app.state.wait(120)
    app._refresh()
    return app


FIGURE_TABS = ("Design", "Gains", "Results", "Trade-offs")


def _open(app, tab):
    """Open ``tab`` as a click on its header does (its figures come up to date)."""
    app._on_tab(type("Event", (), {"new": TAB_NAMES.index(tab)})())


def _ticked(app, tab):
    """The runs each figure of runs on ``tab`` marks as ticked (its marks' rows)."""
    out = []
    for view in app._views[tab]:
        if isinstance(view, figures.RunFigure):
            marks = view.marked()
            out.append(sorted(set(marks.loc[marks["mark"] == "ticked", "run"].astype(int))))
    return out


def _legend(app):
    """The labels the response figures' legends show."""
    return {item.label.value for p in app._response_views._panels for item in p["items"]
            if item.visible}


def _run_figures(app, tab):
    return [v for v in app._views[tab] if isinstance(v, figures.RunFigure)]


def test_selecting_runs_in_any_figure_ticks_them_in_every_view():
    app = _searched(method="ud", n=31)
    runs = app.state.runs
    # One figure of runs per view: the matrix, the cost against each gain (beside the
    # ranking), one bar figure per metric view (cost, ITAE and overshoot of each output),
    # the trade-off.
    assert list(app._views) == ["Design"]  # the open tab's figures; the others when opened
    for tab in FIGURE_TABS:
        _open(app, tab)
    assert [len(_run_figures(app, t)) for t in FIGURE_TABS] == [1, 6, 5, 1]
    assert isinstance(app._views["Gains"][0], figures.InfluenceFigure)
    finite = int((~runs["diverged"]).sum())
    for tab in FIGURE_TABS:
        _open(app, tab)
        for view in _run_figures(app, tab):
            shown = view.shown()
            assert len(shown) >= 1
            pick = [0, 3]  # positions in that figure's own data, as a box selection gives
            view.select(pick)
            wanted = sorted(shown["run"].iloc[pick].astype(int).tolist())
            assert sorted(app.state.picked) == wanted
            # the table ticks the rows of those runs, every figure marks them (the open
            # tab's at once, the others' when opened)
            assert sorted(runs.iloc[app._table.selection]["run"]) == wanted
            assert all(m == wanted for m in _ticked(app, tab)), tab
            for other in FIGURE_TABS:
                _open(app, other)
                assert all(m == wanted for m in _ticked(app, other)), (tab, other)
            _open(app, tab)
    # the bars hold every run that did not diverge, sorted by value (lowest first)
    _open(app, "Results")
    bars = app._views["Results"][0].shown()
    assert len(bars) == finite
    assert np.all(np.diff(bars["top"].to_numpy()) >= 0)
    # the responses: the best run first (judged), then the ticked ones
    _open(app, "Responses")
    labels = _legend(app)
    best = int(app.state.result.best["run"])
    assert {f"run {r}" for r in [best, *app.state.picked]} <= labels
    # a tap beside every point clears the ticks everywhere
    _open(app, "Design")
    app._views["Design"][0].select([])
    assert app.state.picked == [] and app._table.selection == []
    _open(app, "Results")
    assert all(m == [] for m in _ticked(app, "Results"))
    # ticking rows in the table marks them in the figures
    app._table.selection = [1, 4]
    wanted = sorted(runs["run"].iloc[[1, 4]].tolist())
    assert sorted(app.state.picked) == wanted
    assert all(m == wanted for m in _ticked(app, "Results"))


def test_new_runs_replace_a_figures_data_without_a_stale_selection():
    app = _searched(method="ud", n=31)
    _open(app, "Results")
    view = app._views["Results"][0]
    view.select([0, 1])
    assert len(app.state.picked) == 2
    app.state.n = 41
    app.run()
    app.state.wait(120)
    app._refresh()
    # the new runs are drawn, the old selection is gone with them (no event ticks runs)
    assert len(view.shown()) == int((~app.state.runs["diverged"]).sum())
    assert view.base.selected.indices == [] and app.state.picked == []


def test_the_design_matrix_places_every_run_in_every_cell_by_its_gains():
    from udviz.app import views

    app = _searched(method="ud", n=31)
    runs, gains = app.state.runs, list(app.state.ranges)
    ranges = {g: tuple(v) for g, v in app.state.ranges.items()}
    pts = views.matrix_points(runs, gains, ranges)
    finite = runs[np.isfinite(runs["cost"])]
    s = len(gains)
    assert len(pts) == len(finite) * s * (s - 1) // 2
    pairs = views.matrix_pairs(gains)
    cell_of = np.repeat(np.arange(len(pairs)), len(finite))
    for i in range(1, s):
        for j in range(i):
            cell = pts[cell_of == pairs.index((gains[j], gains[i]))]
            assert len(cell) == len(finite)
            np.testing.assert_array_equal(cell["x"], finite[gains[j]])
            np.testing.assert_array_equal(cell["y"], finite[gains[i]])
            # inside the cell, and back to the gains by the cell's own affine map
            assert cell["X"].between(j, j + 1).all() and cell["Y"].between(s - 1 - i, s - i).all()
            for axis, g, origin in (("X", gains[j], j), ("Y", gains[i], s - 1 - i)):
                lo, hi = ranges[g]
                back = lo + (cell[axis] - origin - 0.08) / 0.84 * (hi - lo)
                np.testing.assert_allclose(back, finite[g].to_numpy(), atol=1e-9 * hi)
    diverged = views.matrix_points(runs, gains, ranges, diverged=True)
    assert set(diverged["run"]) == set(runs.loc[~np.isfinite(runs["cost"]), "run"])
    # the best run is starred in every cell
    gone, few = views.design_matrix_marks(runs, gains, ranges, [])
    star = few[few["mark"] == "best"]
    assert len(star) == s * (s - 1) // 2 and set(star["marker"]) == {"star"}
    assert set(pts.loc[pts["run"] == int(app.state.result.best["run"]), "X"]) == \
        set(star["X"])
    # the diverged runs are marked apart, in every cell, and drawn as grey crosses
    assert set(gone["run"]) == set(diverged["run"]) and len(gone) == len(diverged)
    assert len(gone)
    _open(app, "Design")
    matrix = app._views["Design"][0]
    crosses = [r for r in matrix.figure.renderers if r.data_source is matrix.diverged]
    assert len(crosses) == 1 and crosses[0].glyph.marker == "x"  # (squares when compact)
    assert len(matrix.diverged.data["run"]) == len(diverged)
    # the figure draws every run with a positive cost in every cell, coloured by its cost
    # on a log scale, the colour bar spanning the costs out to quarter decades
    drawn = matrix.shown()
    assert len(drawn) == int((finite["cost"] > 0).sum()) * s * (s - 1) // 2
    assert matrix._glyph.fill_color.field == "cost"
    mapper = matrix._glyph.fill_color.transform
    assert type(mapper).__name__ == "LogColorMapper"
    lo, hi = float(drawn["cost"].min()), float(drawn["cost"].max())
    np.testing.assert_allclose([mapper.low, mapper.high],
                               [10 ** (np.floor(4 * np.log10(lo)) / 4),
                                10 ** (np.ceil(4 * np.log10(hi)) / 4)])
    assert mapper.low <= lo < mapper.low * 10 ** 0.25
    assert mapper.high / 10 ** 0.25 < hi <= mapper.high
    # or by stage, on request
    app.state.colour_by = "stage"
    assert matrix._glyph.fill_color.field == "stage"
    assert "colour: stage" in matrix.figure.title.text
    # the diagonal names each gain and its range
    cells = views.matrix_cells(gains, ranges)
    diag = cells[cells["diagonal"]]
    assert list(diag["gain"]) == gains
    assert diag["label"].iloc[0] == "k_ele_p\n0 to 60"
    assert list(matrix._names.data["label"]) == list(diag["label"])


def test_the_compact_matrix_draws_the_best_runs_and_an_even_sample_of_the_others():
    from udviz.app import views

    rng = np.random.default_rng(1)
    gains = [f"k{i}" for i in range(1, 13)]
    runs = pd.DataFrame(rng.uniform(0, 1, (2000, 12)), columns=gains)
    runs["cost"], runs["run"] = rng.lognormal(size=2000), np.arange(1, 2001)
    runs["stage"] = 1
    shown = views.compact_runs(runs, gains)
    assert len(shown) == views.MAX_COMPACT_RUNS
    best = runs.nsmallest(views.MAX_COMPACT_RUNS // 5, "cost")["run"]
    assert set(best) <= set(shown["run"])
    others = np.sort(np.setdiff1d(shown["run"], best))
    gaps = np.diff(others)  # the rest evenly over the others, in run order
    assert gaps.max() <= 2 * gaps.min() + 2  # from the first runs to the last
    assert others[0] <= 5 and others[-1] >= 2000 - 2 * gaps.max()
    assert views.compact_runs(runs, gains[:6]) is runs  # six gains: every run
    few = views.MAX_COMPACT_RUNS
    assert len(views.compact_runs(runs.iloc[:few], gains)) == few  # up to the most: all
    matrix = figures.DesignMatrix(gains)
    matrix.show(runs.iloc[:1500], ranges={g: (0, 1) for g in gains})
    title = matrix.figure.title.text
    assert f"at most {views.MAX_COMPACT_RUNS} runs: the best fifth" in title
    matrix.show(runs, ranges={g: (0, 1) for g in gains})
    assert matrix.figure.title.text == title  # the same words while runs come in
    assert len(matrix.shown()) == views.MAX_COMPACT_RUNS * 66
    assert set(matrix.shown()["run"]) == set(shown["run"])


def test_twelve_gains_show_the_chosen_pair_large_and_a_compact_matrix():
    app = TuneApp(state=TuneState(problem="quadrotor", method="ud", n=31))
    assert all(w.visible for w in app._pair)
    assert app._pair_view.object is not None and app._design.object is not None

    def shown():
        return app._views["Design"][0].pair  # the pair's figure (then the matrix)

    app._pair[0].value, app._pair[1].value = "k5", "k9"
    assert shown() == ("k5", "k9")
    assert app._pair_view.object.xaxis[0].axis_label.startswith("k5")
    app._pair[1].value = "k5"  # the same gain twice: the next one is paired with it
    assert shown() == ("k5", "k6")
    app.state.problem = "helicopter"  # six gains: the matrix alone, no pair widgets
    assert not any(w.visible for w in app._pair) and app._pair_view.object is None
    assert len(app._views["Design"]) == 1


def test_the_pair_views_axes_hold_every_run_the_diverged_ones_too():
    runs = pd.DataFrame({"k1": [1.0, 2.0, 9.0], "k2": [5.0, 6.0, -4.0],
                         "cost": [1.0, 2.0, np.inf], "run": [1, 2, 3], "stage": 1})
    pair = figures.PairFigure(("k1", "k2"))
    pair.show(runs)
    pair.mark(runs, [])
    assert list(pair.diverged.data["run"]) == [3]  # drawn as a cross
    np.testing.assert_allclose([pair.figure.x_range.start, pair.figure.x_range.end],
                               [1 - 0.4, 9 + 0.4])
    np.testing.assert_allclose([pair.figure.y_range.start, pair.figure.y_range.end],
                               [-4 - 0.5, 6 + 0.5])
    # with the search's ranges the frame holds them too: it stays put while runs come in
    ranges = {"k1": (0.0, 10.0), "k2": (-2.0, 8.0)}
    pair.show(runs, ranges=ranges)
    np.testing.assert_allclose([pair.figure.x_range.start, pair.figure.x_range.end],
                               [0 - 0.5, 10 + 0.5])
    np.testing.assert_allclose([pair.figure.y_range.start, pair.figure.y_range.end],
                               [-4 - 0.6, 8 + 0.6])  # the diverged run below the range
    pair.show(runs.iloc[:2], ranges=ranges)
    np.testing.assert_allclose([pair.figure.y_range.start, pair.figure.y_range.end],
                               [-2 - 0.5, 8 + 0.5])


def test_the_compact_matrix_draws_diverged_runs_as_grey_squares_of_its_own_size():
    from udviz.app import views

    gains = [f"k{i}" for i in range(1, 13)]
    runs = pd.DataFrame(np.linspace(0.1, 0.9, 36).reshape(3, 12), columns=gains)
    runs["cost"], runs["run"], runs["stage"] = [1.0, 2.0, np.inf], [1, 2, 3], 1
    matrix = figures.DesignMatrix(gains)
    matrix.show(runs, ranges={g: (0, 1) for g in gains})
    matrix.mark(runs, [], ranges={g: (0, 1) for g in gains})
    glyph = next(r.glyph for r in matrix.figure.renderers
                 if r.data_source is matrix.diverged)
    assert (glyph.marker, glyph.size, glyph.line_color) == ("square", 2, None)
    assert glyph.fill_color == views._DIVERGED
    assert list(matrix.diverged.data) == ["X", "Y", "run"]  # what the page needs, no more
    assert list(matrix.diverged.data["run"]) == [3] * 66


def _tick_without_new_runs(app):
    """A poll of the dashboard whose search brings no new runs (the runs here are
    another search's, given to the views directly)."""
    polled = app.state.poll
    app.state.poll = lambda: None
    try:
        app._tick()
    finally:
        app.state.poll = polled


def test_while_a_search_runs_a_tab_is_drawn_in_parts_one_a_poll():
    from udviz.app import views
    from udviz.problems import problem_spec

    runs = ud_search(problem_spec("quadrotor").make(), n=101, seed=0).runs
    gains = [f"k{i}" for i in range(1, 13)]
    compact = views.compact_runs(runs, gains)  # at most MAX_COMPACT_RUNS runs, 66 cells each
    assert len(compact) == views.MAX_COMPACT_RUNS == 40
    ticks = sorted(compact.loc[np.isfinite(compact["cost"]), "run"].astype(int))[:2]
    app = TuneApp(state=TuneState(problem="quadrotor", method="sequd", budget=20_000))
    try:
        app.run()
        assert app.state.running
        pair, matrix = app._views["Design"]
        app._send(runs)  # an update while the search runs: the pair view now
        assert len(pair.shown()) == int(np.isfinite(runs["cost"]).sum())
        assert matrix.shown().empty
        app.state.picked = ticks  # ticks meanwhile mark the parts drawn ...
        assert _ticked(app, "Design")[0] == ticks
        assert matrix.marked().empty  # ... and a queued part when it is drawn
        _tick_without_new_runs(app)  # the next poll draws the other part
        assert not app._queued
        assert len(matrix.shown()) == 66 * int(np.isfinite(compact["cost"]).sum())
        assert set(matrix.shown()["run"]) <= set(runs["run"])
        marks = matrix.marked()
        assert sorted(set(marks.loc[marks["mark"] == "ticked", "run"])) == ticks
        assert set(marks.loc[marks["mark"] == "best", "run"]) == {
            int(runs.loc[runs["rank"].idxmin(), "run"])}
        assert not app._draw_queued()  # nothing more to draw
        app._send(runs.iloc[:50].copy())
        app._send(runs)  # newer runs before the last part was drawn: it is dropped
        assert len(app._queued) == 1 and app._queued[0][1] is runs
        _open(app, "Trade-offs")  # another tab, drawn anew: the parts are dropped
        assert not app._queued and "Design" not in app._shown
        _open(app, "Design")  # drawn anew when opened again, in parts
        assert len(app._queued) == 1 and app._queued[0][4] == [matrix]
        _open(app, "Trade-offs")  # up to date: nothing drawn, the Design parts wait ...
        assert app._queued
        assert not app._draw_queued()  # ... and go at the next poll, Design redrawn later
        assert not app._queued and "Design" not in app._shown
        _open(app, "Results")  # seven bar views: three parts, two of them queued
        bars = app._views["Results"]
        drawn = [len(views.metric_bars(runs, v.column, logy=v.logy)) for v in bars]
        assert len(app._queued) == 2 and bars[-1].shown().empty and drawn[-1] > 0
        # a search that ends without new runs (as a failed one's) draws all that is queued
        app.state._run.cancel()  # the run itself: the state's message stays
        app.state._run.wait(60)
        _tick_without_new_runs(app)
        assert not app._queued
        assert [len(v.shown()) for v in bars] == drawn
    finally:
        app.state.cancel()
        app.state.wait(60)
    # the search's end: every figure of the open tab at once, its runs
    assert not app._queued
    final = app.state.runs
    assert [len(v.shown()) for v in bars] == [
        len(views.metric_bars(final, v.column, logy=v.logy)) for v in bars]
    assert set(bars[-1].shown()["run"]) <= set(final["run"])


def test_metric_views_sort_by_value_or_keep_run_order():
    from udviz.app import views

    app = _searched(method="ud", n=31)
    runs = app.state.runs
    assert [c for c, _, _ in app.state.metric_views()] == [
        "cost", "itae_ele", "itae_pit", "overshoot_ele", "overshoot_pit"]
    app.state.index = "ise"
    assert [c for c, _, _ in app.state.metric_views()][1:3] == ["ise_ele", "ise_pit"]
    app.state.index = "itae"
    finite = runs[np.isfinite(runs["overshoot_ele"])]
    by_value = views.ordered(runs, "overshoot_ele", order="value")
    np.testing.assert_array_equal(by_value["overshoot_ele"], np.sort(finite["overshoot_ele"]))
    np.testing.assert_array_equal(by_value["position"], np.arange(1, len(finite) + 1))
    by_run = views.ordered(runs, "overshoot_ele", order="run")
    np.testing.assert_array_equal(by_run["position"], finite["run"])
    # the view's order follows the state, and the best run's bar moves with it
    _open(app, "Results")
    cost = app._views["Results"][0]
    best = int(app.state.result.best["run"])
    assert cost.marked().set_index("mark").loc["best", "x0"] == pytest.approx(0.6)
    app.state.order_by = "run"
    bars = cost.shown()
    np.testing.assert_array_equal(bars["x0"] + 0.4, runs.loc[np.isfinite(runs["cost"]), "run"])
    np.testing.assert_array_equal(bars["top"], runs.loc[np.isfinite(runs["cost"]), "cost"])
    assert cost.marked().set_index("mark").loc["best", "x0"] == pytest.approx(best - 0.4)
    assert cost.figure.xaxis[0].axis_label == "run"
    # overshoot on a linear axis from 0, the cost on a log axis from half its lowest
    over = app._views["Results"][3]
    assert over.column == "overshoot_ele" and not over.logy
    assert type(over.figure.y_scale).__name__ == "LinearScale"
    assert (over.shown()["bottom"] == 0).all()
    assert type(cost.figure.y_scale).__name__ == "LogScale"
    assert (cost.shown()["bottom"] == bars["top"].min() / 2).all()


def _extent(values, log):
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v) & (v > 0)] if log else v[np.isfinite(v)]
    return v.min(), v.max()


def test_every_figure_of_runs_frames_its_runs_on_axes_the_server_sets():
    """Fixed axes from the server, not fitted by the page: every run drawn (and each
    constraint line) lies inside them, 5 % of the width (in decades on a log axis) to
    spare on each side, and the reset tool goes back to them."""
    from bokeh.models import Range1d

    app = _searched(method="ud", n=61, constraints="overshoot_ele<=5")
    for tab in FIGURE_TABS:
        _open(app, tab)
    checked = 0
    for tab in ("Gains", "Results", "Trade-offs"):
        for view in _run_figures(app, tab):
            fig, data = view.figure, view.shown()
            for rng, scale, columns in (
                    (fig.x_range, fig.x_scale, ["x0", "x1"] if "x0" in data else
                     [getattr(view, "x", "x")]),
                    (fig.y_range, fig.y_scale, ["bottom", "top"] if "top" in data else
                     [getattr(view, "y", "cost")])):
                assert isinstance(rng, Range1d), (tab, type(rng))
                assert (rng.reset_start, rng.reset_end) == (rng.start, rng.end)
                log = type(scale).__name__ == "LogScale"
                values = data[columns].to_numpy()
                if isinstance(view, figures.ParetoFigure) and rng is fig.y_range:
                    values = np.append(values, 5.0)  # the constraint's line
                low, high = _extent(values, log)
                if "top" in data and rng is fig.y_range:  # bars stand on the axis
                    assert rng.start == (data["bottom"].min() if log else 0.0)
                    assert high < rng.end
                    continue
                if log:
                    spare = np.log10(high / low) * 0.05
                    np.testing.assert_allclose(np.log10([rng.start, rng.end]),
                                               [np.log10(low) - spare, np.log10(high) + spare])
                else:
                    spare = (high - low) * 0.05
                    np.testing.assert_allclose([rng.start, rng.end],
                                               [low - spare, high + spare])
                checked += 1
    assert checked == 6 * 2 + 5 + 2  # the gains' both axes, the bars' x, the trade-off's


def test_the_trade_off_view_draws_the_front_and_the_constraints():
    from udviz.app import views
    from udviz.search import parse_constraint

    s = TuneState(method="ud", n=61, constraints="overshoot_ele<=5")
    assert (s.pareto_x, s.pareto_y) == ("itae_ele", "overshoot_ele")
    s.run()
    s.wait(120)
    runs = s.runs
    front, marks, vlines, hlines = views.pareto_marks(
        runs, "itae_ele", "overshoot_ele", [],
        constraints=[parse_constraint("overshoot_ele<=5")])
    on_front = marks[marks["mark"] == "front"]
    # against a brute-force dominance check over the feasible runs
    ok = runs[runs["feasible"] & np.isfinite(runs["itae_ele"])
              & np.isfinite(runs["overshoot_ele"])]
    x, y = ok["itae_ele"].to_numpy(), ok["overshoot_ele"].to_numpy()
    keep = [not any((x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i])))
            for i in range(len(x))]
    want = sorted(map(tuple, np.column_stack([x, y])[keep]))
    assert sorted(map(tuple, on_front[["itae_ele", "overshoot_ele"]].to_numpy())) == want
    assert sorted(map(tuple, front.to_numpy())) == want
    assert (vlines, hlines) == ([], [5.0])
    base = views.pareto_points(runs, "itae_ele", "overshoot_ele")
    assert set(base["feasible"]) == {0.0, 1.0}
    np.testing.assert_array_equal(
        base["feasible"], runs.loc[np.isfinite(runs["itae_ele"])
                                   & np.isfinite(runs["overshoot_ele"]), "feasible"])
    # the figure: its front, its dashed bound, its axes (ITAE on a log axis)
    app = TuneApp(state=s)
    _open(app, "Trade-offs")
    fig = app._views["Trade-offs"][0]
    assert sorted(zip(fig.front.data["itae_ele"], fig.front.data["overshoot_ele"],
                      strict=True)) == want
    assert list(fig.hlines.data["y"]) == [5.0] and list(fig.vlines.data["x"]) == []
    assert type(fig.figure.x_scale).__name__ == "LogScale"
    assert type(fig.figure.y_scale).__name__ == "LinearScale"
    # picking other metrics makes the figure again, on their axes
    s.pareto_x = "cost"
    fig = app._views["Trade-offs"][0]
    assert (fig.x, fig.y) == ("cost", "overshoot_ele") and len(fig.shown()) > 0
    # the defaults follow the index and the problem
    s.index = "ise"
    assert s.pareto_x == "ise_ele"
    s.problem = "quadrotor"
    assert (s.pareto_x, s.pareto_y) == ("ise_phi", "max_error_phi")  # no step: its max error


def test_step_marks_match_an_independent_reading_of_the_response():
    from udviz.app import views

    app = _searched(method="ud", n=31)
    row = app.state.best_row()
    traj = app.state.simulate_runs([row])
    marks = views.step_marks(traj)
    assert set(marks) == {"ele", "pit"}
    for j, name in enumerate(traj.output_names):
        t, y, r = traj.t, traj.outputs[0, :, j], traj.references[0, 0, j]
        step = r - y[0]
        m = marks[name]
        # overshoot: the largest excursion past r in the step's direction, % of the step
        over = max(0.0, np.max(np.sign(step) * (y - r))) / abs(step) * 100
        assert m["overshoot"] == pytest.approx(over, rel=1e-9, abs=1e-12)
        assert np.sign(step) * (m["y_peak"] - r) == pytest.approx(over / 100 * abs(step))
        # settling: after the last sample outside the 2 % band (interpolated in between)
        band = 0.02 * abs(step)
        assert m["band"] == pytest.approx((r - band, r + band))
        outside = np.flatnonzero(np.abs(y - r) > band)
        k = outside[-1]
        assert t[k] <= m["settling_time"] <= t[k + 1]
        # and the run's own metrics say the same
        runs = app.state.runs
        assert m["overshoot"] == pytest.approx(runs.iloc[row][f"overshoot_{name}"])
        assert m["settling_time"] == pytest.approx(runs.iloc[row][f"settling_time_{name}"])
    # the response figures mark the same: the band, the peak and the settling time
    responses = figures.ResponseFigures(list(zip(traj.output_names, traj.output_units,
                                                 strict=True)),
                                        list(zip(traj.input_names, traj.input_units,
                                                 strict=True)))
    responses.show(traj, [int(app.state.runs.iloc[row]["run"])])
    for j, name in enumerate(traj.output_names):
        panel = responses._panels[j]
        m = marks[name]
        assert list(panel["settle_band"].data["y0"]) == [m["band"][0]]
        assert list(panel["settle_band"].data["y1"]) == [m["band"][1]]
        assert list(panel["peak"].data["t"]) == [m["t_peak"]]
        assert list(panel["settle"].data["x"]) == [m["settling_time"]]
        # to the page in single precision, on axes that hold all of it
        line, ref = traj.outputs[0, :, j], traj.references[0, :, j]
        np.testing.assert_array_equal(panel["lines"][0].data["y"], line.astype(np.float32))
        np.testing.assert_array_equal(panel["reference"].data["y"], ref.astype(np.float32))
        fig = panel["figure"]
        assert (fig.x_range.start, fig.x_range.end) == (traj.t[0], traj.t[-1])
        low = min(line.min(), ref.min(), m["band"][0])
        high = max(line.max(), ref.max(), m["band"][1], m["y_peak"])
        np.testing.assert_allclose([fig.y_range.start, fig.y_range.end],
                                   [low - 0.05 * (high - low), high + 0.05 * (high - low)])
        assert f"{m['overshoot']:.1f} % over" in panel["figure"].title.text
    # an input has no step: no marks
    assert "peak" not in responses._panels[len(traj.output_names)]


def test_which_gains_matter_ranks_by_the_chosen_measure():
    from udviz.search import influence

    app = _searched(method="ud", n=61)
    table = app.state.influence_table()
    assert table.attrs["method"] == "main_effect" and len(table) == 6
    assert "Run a search" in app._influence_note.object  # ranked when its tab opens
    _open(app, "Gains")
    assert "main effect" in app._influence_note.object
    assert f"**{table['gain'].iloc[0]}**" in app._influence_note.object
    app.state.influence_method = "src"
    src = app.state.influence_table()
    assert src.attrs["method"] == "src" and "R^2" in app._influence_note.object
    pd.testing.assert_frame_equal(src, influence(app.state.runs, list(app.state.ranges),
                                                 method="src"))
    trends = app.state.trends()
    assert set(trends) == set(app.state.ranges)
    assert all(t["count"].sum() == int(np.isfinite(app.state.runs["cost"]).sum())
               for t in trends.values())


def test_the_best_run_and_its_bounds_are_said_beside_the_views():
    # a narrow range of k_ele_p: sequential UD's best sits on bounds
    s = TuneState(method="sequd", budget=101)
    s.ranges = {**s.ranges, "k_ele_p": [0.0, 2.0]}
    app = TuneApp(state=s)
    app.run()
    app.state.wait(120)
    app._refresh()
    r = app.state.result
    on = r.best_on_bounds()
    assert on  # this search does end on bounds (else the test says nothing)
    text = app._best_note.object
    assert text.startswith(f"**Best: run {int(r.best['run'])}**")
    for g, side in on.items():
        bound = r.info["ranges"][g][0 if side == "low" else 1]
        said = f"{g} = {bound:g} ({'lower' if side == 'low' else 'upper'} bound)"
        assert said in text and said in app.state.message  # the status says it too
    assert "outside the ranges" in text
    # every gain of the best run is given, to 4 digits
    for g, v in r.best_gains.items():
        assert f"{g} = {v:.4g}" in text


def test_the_page_is_a_template_with_the_form_in_the_sidebar():
    from udviz import __version__

    app = TuneApp()
    page = app.page()
    assert isinstance(page, pn.template.FastListTemplate)
    assert page.theme_toggle
    form, main = app._parts()
    assert form in page.sidebar.objects and main in page.main.objects
    assert any(__version__ in str(getattr(h, "object", "")) for h in page.header.objects)


def test_the_pages_bokeh_models_pass_bokehs_own_checks():
    # Bokeh validates every model it serves and logs what fails (W-1005: a fixed size
    # without a height); only an empty layout (a tab not drawn yet) is allowed, which
    # Panel silences itself
    from bokeh.core.validation import check_integrity
    from bokeh.document import Document

    doc = Document()
    doc.add_root(pn.panel(TuneApp()).get_root(doc))
    issues = check_integrity(doc.models)
    assert not issues.error
    assert {w.name for w in issues.warning} <= {"EMPTY_LAYOUT"}


def test_range_widgets_follow_the_problem():
    app = TuneApp()
    assert len(app._ranges.objects) == 6
    lo = app._ranges.objects[2][0]
    lo.value = 5.0
    assert app.state.ranges["k_ele_i"] == [5.0, 30.0]
    app.state.problem = "quadrotor"
    assert len(app._ranges.objects) == 12
    assert not math.isnan(app.state.horizon)


def test_large_unstored_designs_are_refused_with_a_reason():
    s = TuneState(problem="quadrotor", method="ud", n=3001)
    assert any("no stored design for 12 gains" in e for e in s.errors)
    s.n = 1001  # stored
    assert s.errors == []


def test_comparison_runs_every_method_on_the_same_budget():
    app = TuneApp(state=TuneState(budget=90, compare_methods=["ud", "random", "ga"]))
    assert app.state.compare()
    assert app.state.compare() is False  # one at a time
    deadline = time.monotonic() + 120
    while app.state.comparing and time.monotonic() < deadline:
        time.sleep(0.05)
        app.state.poll_comparison()
    table = app.state.comparison_table()
    assert list(table["method"]) == ["UD (the paper)", "Random", "Adaptive GA"]
    assert (table["runs"] <= 90).all()
    direct = ud_search(app.state.make_problem(), 90)
    assert table.loc[0, "best cost"] == direct.best["cost"]
    assert len(app._compare_table.value) == 3


@pytest.mark.parametrize("params", [{"method": "ud", "n": 31},
                                    {"method": "sequd", "budget": 40},
                                    {"method": "ud", "n": 31, "uncertain": ["Kf"]}])
def test_the_run_tables_columns_stay_when_the_runs_arrive(params):
    """The page's table is made once per form: rows of other kinds than its empty
    columns' would change its configuration (each column's sorting) and make the page
    build the table anew."""
    from bokeh.document import Document

    app = TuneApp(state=TuneState(**params))
    model = app._table.get_root(Document())
    config, columns = dict(model.configuration), [c.id for c in model.columns]
    assert all(c.get("sorter") in {"number", "boolean"} for c in config["columns"][1:])
    app.run()
    app.state.wait(120)
    app._refresh()
    assert len(app._table.value) == len(app.state.runs) > 0
    assert dict(model.configuration) == config
    assert [c.id for c in model.columns] == columns
    kinds = app.state.table_frame().dtypes.map(lambda d: d.kind in "iuf" or d.kind)
    assert kinds.to_dict() == app.state.runs[list(kinds.index)].dtypes.map(
        lambda d: d.kind in "iuf" or d.kind).to_dict()


def test_the_run_table_shows_gains_and_key_metrics_and_the_report_keeps_all():
    s = TuneState(problem="quadrotor", method="ud", n=31)
    s.run()
    s.wait(120)
    cols = s.table_columns()
    assert cols[:4] == ["run", "rank", "cost", "feasible"]  # one stage: no stage column
    assert [f"k{i}" for i in range(1, 13)] == [c for c in cols if c.startswith("k")]
    # 16 columns at most: twelve gains leave no room for the outputs' metrics
    assert len(cols) == 16 and cols[-1] == "k12"
    assert not any(c.startswith(("level_", "ise_", "final_error_")) for c in cols)
    assert {"level_k1", "ise_x", "final_error_z"} <= set(s.result.runs.columns)
    # the helicopter's table: each output's index and overshoot; sequential UD's stages
    h = TuneState(method="sequd", budget=61)
    h.run()
    h.wait(120)
    assert h.table_columns() == [
        "stage", "run", "rank", "cost", "feasible", *h.ranges, "itae_ele", "itae_pit",
        "overshoot_ele", "overshoot_pit"]


def test_closing_the_session_stops_its_comparison_too():
    app = TuneApp(state=TuneState(problem="quadrotor", budget=3000,
                                  compare_methods=["sequd", "ga", "de"]))
    assert app.state.compare()
    time.sleep(0.5)
    app.close()  # what the server calls when the browser session ends
    assert app.state.wait_comparison(60)
    assert not app.state.comparing
    # Stopped early: at most the method in flight ran, and it kept fewer than its budget.
    done = app.state.comparison
    assert len(done) <= 1 and all(len(r.runs) < 3000 for r in done.values())


def _ran(app):
    app.run()
    app.state.wait(120)
    app._refresh()


def test_a_new_run_after_ticking_rows_starts_and_clears_the_ticks():
    app = TuneApp(state=TuneState(method="ud", n=31))
    _ran(app)
    app.select_runs([2, 3])
    assert len(app._table.selection) == 2
    app.run()
    assert app.state.status == "running"  # it started (it used to fail on the old ticks)
    app.state.wait(120)
    app._refresh()
    assert app.state.status == "done" and len(app._table.value) == 31
    assert app._table.selection == []
    app.select_runs([])  # a tap beside every point clears the ticks
    assert app._table.selection == []


def test_switching_problem_drops_the_old_search_and_the_page_keeps_working():
    app = TuneApp(state=TuneState(method="ud", n=31, budget=30, compare_methods=["random"]))
    _ran(app)
    app.state.problem = "quadrotor"
    assert app.state.result is None and app.state.runs is None
    assert app.state.status == "ready"
    app.state.budget = 60
    app.compare()  # was refused forever once a half-started comparison stuck
    assert app.state.comparing
    assert app.state.wait_comparison(60)
    assert not app.state.comparing and len(app.state.comparison["random"].runs) == 60


def test_switching_problem_mid_run_cancels_it_and_ignores_its_rows():
    s = TuneState(problem="quadrotor", method="sequd", budget=3000)
    assert s.run()
    time.sleep(0.3)
    old = s._run
    s.problem = "helicopter"
    old.wait(60)
    s.poll()
    assert old.status == "cancelled" and s.runs is None and s.status == "ready"


def test_a_new_search_retires_the_3d_replay_of_the_last_one(monkeypatch):
    app = TuneApp(state=TuneState(method="ud", n=31))
    _ran(app)
    shown = []
    monkeypatch.setattr(TuneApp, "show_3d", lambda self: shown.append(self.state.result))
    app._replay, app._export3d.disabled = object(), False  # as after a replay was shown
    app._tab = "3D"
    app.state.n = 41
    _ran(app)
    assert app._replay is None and app._export3d.disabled  # the old replay is gone
    assert shown and shown[-1] is app.state.result  # and the open 3D tab shows the new one


# ---------------------------------------------------------------------- robust searches

UNCERTAIN = {"Je": [0.8, 1.2], "Kf": [0.85, 1.15]}


def _robust_state(**kw):
    s = TuneState(method="ud", n=31, uncertain=list(UNCERTAIN), samples=8, aggregate="0.9",
                  **kw)
    s.uncertain_ranges = {**s.uncertain_ranges, **UNCERTAIN}
    return s


@pytest.fixture(scope="module")
def robust_run():
    s = _robust_state()
    assert s.errors == [] and s.run()
    s.wait(120)
    assert s.status == "done"
    return s


def _library_problem():
    from udviz.problems import problem_spec

    return problem_spec("helicopter").make().robust(
        {k: tuple(v) for k, v in UNCERTAIN.items()}, samples=8, aggregate=0.9)


def test_the_form_offers_the_problems_plant_parameters_none_ticked():
    s = TuneState()
    assert s.plant_parameters() == ["Kf", "La", "Je", "Jp", "g", "m", "Lh"]
    assert s.uncertain == [] and s.samples == 16 and s.aggregate == "worst"
    assert s.uncertain_ranges["Je"] == [0.8, 1.2]
    assert s.make_problem().uncertainty is None  # nothing ticked: the nominal problem
    s.uncertain = ["m"]
    s.problem = "quadrotor"  # another plant: its parameters, none ticked
    assert s.plant_parameters() == ["m", "l", "Ix", "Iy", "Iz", "g"] and s.uncertain == []
    assert list(s.uncertain_ranges) == ["m", "l", "Ix", "Iy", "Iz", "g"]


def test_a_robust_search_records_the_uncertainty_and_has_the_robust_columns(robust_run):
    from udviz.problems import ROBUST_COLUMNS
    from udviz.search import ud_search

    s = robust_run
    assert "each on 8 plant variants (Je, Kf uncertain, cost: 0.9)" in s.message
    info = s.result.info
    assert info["uncertain"] == UNCERTAIN and info["samples"] == 8
    assert info["aggregate"] == 0.9 and info["relative"] is True
    assert set(ROBUST_COLUMNS) <= set(s.runs.columns)
    assert set(ROBUST_COLUMNS) <= set(s.table_columns())
    direct = ud_search(_library_problem(), 31)  # the library's robust search, the same rows
    pd.testing.assert_frame_equal(s.result.runs, direct.runs)
    ok = s.runs[~s.runs["diverged"]]
    assert len(ok) and (ok["cost"] <= ok["cost_worst"]).all()  # a 0.9-quantile <= the worst


@pytest.mark.parametrize(("change", "message"), [
    ({"uncertain_ranges": {"Je": [1.2, 0.8]}},
     "uncertain['Je'] must be (low, high) factors of the nominal value with 0 < low < high, "
     "got (1.2, 0.8)"),
    ({"uncertain_ranges": {"Je": [1.0, 1.0]}},
     "uncertain['Je'] must be (low, high) factors of the nominal value with 0 < low < high, "
     "got (1, 1)"),
    ({"uncertain_ranges": {"Kf": [None, 1.2]}},
     "uncertainty range of Kf is incomplete: give both low and high factors"),
    ({"samples": 1}, "samples must be >= 2, got 1"),
    ({"samples": 500}, "samples = 500 plant variants is more than the dashboard builds (100); "
                       "use the library for more"),
    ({"aggregate": "median"},
     "aggregate must be 'mean', 'worst' or a quantile in (0, 1), got 'median'"),
    ({"aggregate": "1.5"}, "aggregate must be 'mean', 'worst' or a quantile in (0, 1), got 1.5"),
])
def test_bad_uncertainty_input_gives_its_message_and_starts_nothing(change, message):
    s = _robust_state()
    assert s.errors == []
    if "uncertain_ranges" in change:
        s.uncertain_ranges = {**s.uncertain_ranges, **change["uncertain_ranges"]}
    else:
        s.param.update(**change)
    assert s.errors == [message]
    assert s.run() is False
    assert s.message == "fix the form first: " + message
    assert s.status == "ready" and s.result is None and s.runs is None and s._run is None
    s.uncertain = []  # a nominal search does not read the uncertainty: fine again
    assert s.errors == []


def test_the_envelope_bounds_the_nominal_response_at_every_sample(robust_run):
    s = robust_run
    rows = [int(r) for r in np.flatnonzero(~s.runs["diverged"].to_numpy())[:2]]
    env = s.simulate_envelope(rows)
    problem = _library_problem()
    K = s.runs.iloc[rows][list(problem.space.names)].to_numpy()
    nominal, variants = problem.simulate(K), problem.simulate_variants(K)
    v = problem.uncertainty.samples
    assert variants.runs == v * len(rows) and env.samples == v
    for i in range(len(rows)):
        for kind in ("outputs", "inputs"):
            nom = getattr(nominal, kind)[i]
            var = getattr(variants, kind)[i * v:(i + 1) * v]
            assert np.isfinite(var).all() and np.isfinite(nom).all()  # nothing diverged
            low = np.minimum(var.min(axis=0), nom)
            high = np.maximum(var.max(axis=0), nom)
            np.testing.assert_array_equal(getattr(env, f"{kind}_low")[i], low)
            np.testing.assert_array_equal(getattr(env, f"{kind}_high")[i], high)
            assert (low <= nom).all() and (nom <= high).all()
        # the variants do differ: a band, not a line
        assert (env.outputs_high[i] - env.outputs_low[i]).max() > 1e-3
    np.testing.assert_array_equal(env.diverged_variants, [0, 0])
    # the response view draws a band and a nominal curve per run, on every panel
    app = TuneApp(state=s)
    app._show_responses(rows)
    views_ = app._response_views
    panels = len(nominal.output_names) + len(nominal.input_names)
    assert len(views_.figures) == panels
    for p in views_._panels:
        kind = "outputs" if p["output"] else "inputs"
        j = p["j"]
        for k in range(len(rows)):  # each run: its band over the variants and its line
            np.testing.assert_array_equal(p["bands"][k].data["low"],
                                          getattr(env, f"{kind}_low")[k, :, j].astype("f4"))
            np.testing.assert_array_equal(p["bands"][k].data["high"],
                                          getattr(env, f"{kind}_high")[k, :, j].astype("f4"))
            np.testing.assert_array_equal(p["lines"][k].data["y"],
                                          getattr(nominal, kind)[k, :, j].astype("f4"))
            # the band in view
            assert p["figure"].y_range.start < getattr(env, f"{kind}_low")[k, :, j].min()
            assert p["figure"].y_range.end > getattr(env, f"{kind}_high")[k, :, j].max()
        assert all(len(b.data["t"]) == 0 for b in p["bands"][len(rows):])  # no other
    assert {f"run {int(s.runs.iloc[r]['run'])} (nominal, band)" for r in rows} <= \
        _legend(app)


def test_the_3d_ghost_is_each_runs_worst_plant_variant(robust_run, monkeypatch):
    from udviz.viz import Replay

    s = robust_run
    rows = [int(s.result.runs["rank"].idxmin()), 3]
    problem = _library_problem()
    K = s.runs.iloc[rows][list(problem.space.names)].to_numpy()
    traj, worst = s.worst_variants(rows)
    # the worst variant is the one whose cost is the run's cost_worst: each variant as its
    # own nominal problem
    from udviz.plants import HelicopterParams
    from udviz.problems import helicopter_pid

    u = problem.uncertainty
    costs = np.stack([helicopter_pid(params=HelicopterParams(
        **dict(zip(u.names, row, strict=True)))).evaluate(K)["cost"].to_numpy()
        for row in u.variants], axis=1)
    np.testing.assert_allclose(costs.max(axis=1), s.runs.iloc[rows]["cost_worst"])
    assert worst == costs.argmax(axis=1).tolist()
    variants = problem.simulate_variants(K)
    v = problem.uncertainty.samples
    np.testing.assert_array_equal(traj.outputs[:2], problem.simulate(K).outputs)
    np.testing.assert_array_equal(traj.outputs[2:], variants.outputs[[worst[0], v + worst[1]]])
    s.ghost_worst = False
    assert s.replay(rows).ghost is None
    s.ghost_worst = True
    replay = s.replay(rows)
    assert replay.ghost == 2 and len(replay.labels) == 4
    assert replay.labels[2].startswith(f"run {int(s.runs.iloc[rows[0]]['run'])}, worst plant "
                                       f"(variant {worst[0]}: Je = ")
    with pytest.raises(ValueError, match="ghost must be >= 1"):
        Replay(traj, ghost=0)
    # ticking the toggle while a replay is on shows it again
    app = TuneApp(state=s)
    shown = []
    monkeypatch.setattr(TuneApp, "show_3d", lambda self: shown.append(self.state.ghost_worst))
    app._replay = object()
    s.ghost_worst = False
    assert shown == [False]
    s.ghost_worst = True
    assert shown == [False, True]
    s.ghost_worst = False


def test_uncertainty_widgets_follow_the_ticks_and_the_problem():
    app = TuneApp()
    assert app._uncertain_ranges.objects == []
    app._uncertain.value = ["Je", "Kf"]
    assert app.state.uncertain == ["Je", "Kf"] and len(app._uncertain_ranges.objects) == 2
    lo, hi = app._uncertain_ranges.objects[0]
    assert (lo.name, hi.name, lo.value, hi.value) == ("Je low", "Je high", 0.8, 1.2)
    hi.value = 1.5
    assert app.state.uncertain_ranges["Je"] == [0.8, 1.5]
    lo.value = 1.6  # inverted: shown as the form's error, Run refused
    assert app._run.disabled and "0 &lt; low &lt; high" in app._errors.object
    app.state.problem = "quadrotor"
    assert list(app._uncertain.options) == ["m", "l", "Ix", "Iy", "Iz", "g"]
    assert app._uncertain_ranges.objects == [] and not app._run.disabled


# ---------------------------------------------------------------------- 3D, per session

HELICOPTER_NODES = {"/main/pivot/body/rotor_front", "/main/pivot/arm"}
QUADROTOR_NODES = {"/main/body/hub", "/main/body/rotor_1"}


def test_each_session_records_its_own_machine_and_starts_no_viewer_server():
    import udviz.viz.server as viewer
    from helpers import recorded_scene

    viewer.stop_server()
    heli = _searched(method="ud", n=31)
    quad = _searched(method="ud", n=31, problem="quadrotor")
    assert heli.show_3d() and quad.show_3d()
    (hn, h_span), (qn, q_span) = (recorded_scene(a._viewer.object) for a in (heli, quad))
    assert HELICOPTER_NODES <= set(hn) and not QUADROTOR_NODES & set(hn)
    assert QUADROTOR_NODES <= set(qn) and not HELICOPTER_NODES & set(qn)
    # the whole run is in the recording: its last frame at the horizon
    assert h_span == pytest.approx(heli.state.horizon, abs=0.1)
    assert q_span == pytest.approx(quad.state.horizon, abs=0.1)
    assert 'title="udviz 3D viewer"' in heli._viewer.object
    assert "3D replay (helicopter): run" in heli._viewer_note.object
    assert "3D replay (quadrotor): run" in quad._viewer_note.object
    assert viewer._server is None  # nothing was put on a viser server
    assert heli._main3d.options == {heli._replay.labels[0]: 0}


def test_the_3d_pickers_choose_the_run_and_the_ghost(tmp_path):
    from helpers import recorded_scene

    app = _searched(method="ud", n=31)
    app.select_runs([3, 7])
    assert app.show_3d()
    labels = app._replay.labels
    assert len(labels) == 3 and labels[0].endswith("(best)")
    assert app._ghost3d.value == -1 and "/ghost" not in recorded_scene(app._viewer.object)[0]
    app._ghost3d.value = 2
    nodes, _ = recorded_scene(app._viewer.object)
    assert "/ghost/pivot/arm" in nodes and app._recording[:2] == (0, 2)
    assert f"ghost: {labels[2]}" in app._viewer_note.object
    app._main3d.value = 1
    assert app._recording[:2] == (1, 2)
    assert f"**3D replay (helicopter): {labels[1]}**" in app._viewer_note.object
    app._ghost3d.value = 1  # the run itself: no ghost
    assert app._recording[:2] == (1, None)
    # Export 3D is the recording on show, byte for byte
    assert app._export_3d().getvalue().decode() == app._recording[2]


def test_a_failed_recording_is_a_note_and_a_stale_one_is_dropped(monkeypatch):
    from udviz.viz import Replay

    app = _searched(method="ud", n=31)
    assert app.show_3d()
    shown = app._viewer.object
    app._recorded(app._job - 1, 0, None, "<html>older</html>")  # asked for before the last
    assert app._viewer.object == shown

    def fail(self, *a, **k):
        raise OSError("no room")

    monkeypatch.setattr(Replay, "to_html", fail)
    app._ghost3d.value = 0
    assert app._viewer_note.object == "The 3D view failed: OSError: no room"
    assert app._viewer.object == shown  # the last good recording stays
    app.close()
    assert app._replay is None and app._recording is None


def test_a_dropped_session_is_freed_with_all_it_showed():
    # (a Bokeh model shared by the sessions, such as one table formatter for all, kept
    # every closed session alive through its change callbacks; a served session's
    # figures are cleaned up by Panel when it ends: the browser test closes 20)
    import gc
    import weakref

    def session():
        app = _searched(method="ud", n=31)
        app.select_runs([2])
        app.show_3d()
        app.page()
        app.close()
        return weakref.ref(app), weakref.ref(app.state)

    apps = [session() for _ in range(2)]
    gc.collect()
    assert [ref() for pair in apps for ref in pair] == [None] * 4


def test_the_first_runs_are_drawn_a_second_into_the_search(monkeypatch):
    from udviz.app import dashboard

    monkeypatch.setattr(dashboard, "_FIGURE_S", 3600.0)  # the second, made an hour
    app = TuneApp(state=TuneState(problem="quadrotor", method="sequd", budget=30_000))
    app.run()
    try:
        deadline = time.monotonic() + 60
        while not (app.state.poll() or app.state.runs is not None):
            assert time.monotonic() < deadline, "no runs came in"
            time.sleep(0.05)
        app._refresh()
        assert app.state.running and app._latest is None  # runs in, not yet drawn
        monkeypatch.setattr(dashboard, "_FIGURE_S", 0.0)  # the second has passed
        app._refresh()
        assert app._latest is app.state.runs
    finally:
        app.state.cancel()
        app.state.wait(60)


def test_interim_updates_of_all_sessions_share_one_budget():
    from udviz.app import dashboard

    app = TuneApp(state=TuneState(problem="quadrotor", method="sequd", budget=30_000))
    # another session's update has just taken the budget: this one's wait
    dashboard._NEXT_INTERIM[0] = time.monotonic() + 3600
    app.run()
    try:
        def some_runs():
            app.state.poll()
            return app.state.runs is not None and app.state.running

        deadline = time.monotonic() + 60
        while not some_runs():
            assert time.monotonic() < deadline, "no runs came in"
            time.sleep(0.05)
        app._refresh()
        assert app._latest is None  # runs in, none shown
        dashboard._NEXT_INTERIM[0] = 0.0  # the budget is free again: its next tick shows them
        while app._latest is None:
            assert time.monotonic() < deadline + 60, "the runs were never shown"
            app._tick()
        # and its own update now holds the others off for four times what it took
        assert app._cost > 0
        assert dashboard._NEXT_INTERIM[0] >= time.monotonic() + 3 * app._cost
    finally:
        dashboard._NEXT_INTERIM[0] = 0.0
        app.state.cancel()
        app.state.wait(60)
