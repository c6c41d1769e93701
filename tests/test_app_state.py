"""The dashboard's classes without a browser: parameters, validation, run, cancel."""

import math
import tempfile
import time
from pathlib import Path

import holoviews as hv
import pandas as pd
import pytest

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
    assert len(app._responses.object) > 0
    assert app.__panel__() is not None


def test_selecting_runs_in_a_figure_ticks_them_in_the_table_and_plots_them():
    app = TuneApp(state=TuneState(method="ud", n=31))
    app.run()
    app.state.wait(120)
    app._refresh()
    runs = app.state.runs
    # One stream per selectable figure: the design pairs (15 for 6 gains), cost, overshoots.
    assert len(app._streams) == 15 + 1 + 2
    for stream in app._streams:  # render each figure once, as the page does
        stream.source[()]
    cost_stream = app._streams[15]
    bars = cost_stream.source.last.dframe()
    assert len(bars) == int((~runs["diverged"]).sum())  # the pipe delivered every run
    pick = [2, 5]  # positions in the bar data (diverged runs are not drawn)
    cost_stream.event(index=pick)
    wanted = bars["run"].iloc[pick].tolist()
    assert sorted(runs.iloc[app._table.selection]["run"]) == sorted(wanted)
    labels = {c.label for c in app._responses.object.traverse(lambda e: e, [hv.Curve])}
    assert {f"run {r}" for r in wanted} <= labels
    # A box over the design scatter: its positions are rows of the runs table.
    app._streams[0].event(index=[0, 1, 2])
    assert sorted(app._table.selection) == [0, 1, 2]


def test_twelve_gains_show_the_chosen_pair_of_the_design():
    app = TuneApp(state=TuneState(problem="quadrotor", method="ud", n=31))
    assert all(w.visible for w in app._pair) and len(app._design_streams) == 1
    def shown():
        (dmap,) = app._design.object.values()
        return [d.name for d in dmap[()].kdims]  # the element the view draws now

    app._pair[0].value, app._pair[1].value = "k5", "k9"
    assert shown() == ["k5", "k9"]
    app._pair[1].value = "k5"  # the same gain twice: the next one is paired with it
    assert shown() == ["k5", "k6"]
    app.state.problem = "helicopter"  # six gains: the whole matrix again, no pair widgets
    assert not any(w.visible for w in app._pair) and len(app._design_streams) == 15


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


def test_the_run_table_shows_gains_and_key_metrics_and_the_report_keeps_all():
    s = TuneState(problem="quadrotor", method="ud", n=31)
    s.run()
    s.wait(120)
    cols = s.table_columns(s.runs)
    assert cols[:4] == ["stage", "run", "rank", "cost"]
    assert [f"k{i}" for i in range(1, 13)] == [c for c in cols if c.startswith("k")]
    assert {"itae_x", "max_error_z"} <= set(cols)
    assert not any(c.startswith(("level_", "ise_", "final_error_")) for c in cols)
    assert {"level_k1", "ise_x", "final_error_z"} <= set(s.result.runs.columns)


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
