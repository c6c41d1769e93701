"""Bad input at the search's door, and what a search says when it ends early."""

import re
import threading

import numpy as np
import pytest

from udviz import Factor, ParameterSpace, Problem, helicopter_pid
from udviz.search import SearchMethod, parse_constraint, search
from udviz.search.protocol import Batch


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"executor": "foo"}, "executor must be a concurrent.futures executor or a "
                          "dask.distributed Client (something with submit()), got 'foo'"),
    ({"cancel": 5}, "cancel must be a threading.Event (or None), got 5"),
    ({"on_progress": 5}, "on_progress must be callable or None, got 5"),
    ({"on_chunk": "x"}, "on_chunk must be callable or None, got 'x'"),
    ({"constraints": "overshoot_pit<=5"},
     "constraints must be a list such as ['overshoot_pit<=5'], got the single str "
     "'overshoot_pit<=5'"),
    ({"constraints": 5}, "constraints must be a list of strings such as "
                         "['overshoot_pit<=5'], got 5"),
    ({"constraints": [5]}, "a constraint must be a string such as 'overshoot_pit<=5' or a "
                           "Constraint, got 5 (int)"),
    ({"constraints": ["overshoot_pit<=--5"]}, "constraint must look like 'overshoot_pit<=5' "
                                              "(metric, one of <= < >= >, a number), got "
                                              "'overshoot_pit<=--5'"),
    ({"constraints": ["overshoot_pit<=1e"]}, "got 'overshoot_pit<=1e'"),
    ({"constraints": ["overshoot_pit<=."]}, "got 'overshoot_pit<=.'"),
])
def test_search_arguments_are_checked_before_anything_runs(kwargs, message):
    calls = []
    p = Problem.from_function(lambda k: calls.append(1) or float(k @ k),
                              ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1)]))
    with pytest.raises(ValueError, match=re.escape(message)):
        search(p, "sequd", 20, **kwargs)
    assert calls == []  # refused at the door: nothing evaluated


def test_constraint_numbers_parse_as_numbers():
    assert parse_constraint("overshoot_pit<=-5").bound == -5.0
    assert parse_constraint("x>=.5").bound == 0.5
    assert parse_constraint("x<2.").bound == 2.0
    assert parse_constraint("x > +1.5e-3").bound == 1.5e-3


def test_ga_population_larger_than_the_budget_says_what_to_change():
    with pytest.raises(ValueError, match=re.escape(
            "the GA's population (50) must be <= its budget (30): give a budget of at least "
            "50, or a smaller population")):
        search(helicopter_pid(horizon=1.0), "ga", 30)


class _Short(SearchMethod):
    """Proposes 12 runs, then stops (a method that ends before its budget)."""

    name = "short"
    label = "Stops short"
    size = "budget"

    def ask(self, history):
        if len(history) >= 12:
            return None
        rng = np.random.default_rng(len(history))
        return Batch(self.space.lows + rng.random((4, self.space.s)), len(history) // 4 + 1)


def test_a_search_that_stops_short_says_why_and_after_how_many_runs():
    p = Problem.from_function(lambda k: float(k @ k),
                              ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1)]))
    r = search(p, _Short(), 40)
    assert len(r.runs) == 12 and not r.info["cancelled"]
    assert r.info["stopped"] == "short stopped after 12 of 40 runs: it proposed no more runs"
    full = search(p, "sequd", 40)
    assert len(full.runs) == 40 and full.info["stopped"] is None


def test_cancelled_search_reports_the_stages_it_evaluated():
    """Cancelled right after stage 2 (the probe): stage 3 was asked for, never evaluated."""
    cancel = threading.Event()

    def on_chunk(rows):
        if (rows["stage"] == 2).any():
            cancel.set()

    result = search(helicopter_pid(horizon=2.0), "sequd", 601, chunk=8, on_chunk=on_chunk,
                    cancel=cancel)
    assert result.info["cancelled"] and result.info["stopped"] is None
    assert sorted(result.runs["stage"].unique()) == [1, 2]
    assert result.info["stages"] == 2


def test_the_command_line_says_when_a_method_stopped_short(capsys):
    from udviz.cli import main
    from udviz.search import register_method, unregister_method

    register_method(_Short)
    try:
        assert main(["search", "helicopter", "--method", "short", "--budget", "40",
                     "--quiet"]) == 0
    finally:
        unregister_method("short")
    out = capsys.readouterr().out
    assert "helicopter, method short, 12 runs of 40" in out
    assert "note: short stopped after 12 of 40 runs: it proposed no more runs" in out


def test_an_impossible_constraint_on_the_overshoot_index_ranks_every_run_infeasible():
    """The constraint's value is the same everywhere (overshoot 0 against -1): no metamodel."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow on the way
        r = search(helicopter_pid(index="overshoot", horizon=5.0), "sequd", 120,
                   constraints=["overshoot_ele<=-1"])
    assert len(r.runs) == 120 and not r.runs["feasible"].any()
    assert r.best["cost"] == r.runs["cost"].min()


@pytest.mark.parametrize(("call", "message"), [
    (lambda: search(FUNC2, "sequd", 30, regions=10**9), "regions must be <= 100, got"),
    (lambda: search(FUNC2, "de", 30, popsize=10**9), "popsize must be <= 1000, got"),
    (lambda: search(FUNC2, "sequd", 10**24), "budget must be <= 1000000, got"),
    (lambda: search(FUNC2, "random", 2_000_000), "budget must be <= 1000000, got 2000000"),
    (lambda: parse_constraint("a<=5\n"), "constraint must look like"),
    (lambda: parse_constraint("a\n<=5"), "constraint must look like"),
])
def test_limits_and_exact_forms(call, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        call()


FUNC2 = Problem.from_function(lambda k: float(k @ k),
                              ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1)]))


def test_background_runs_check_their_arguments_at_once():
    from udviz.search import start

    with pytest.raises(ValueError, match=re.escape("on_progress must be callable or None, "
                                                   "got 5")):
        start(FUNC2, "ud", 11, on_progress=5)
    with pytest.raises(ValueError, match=re.escape("on_done must be callable or None, got 5")):
        start(FUNC2, "ud", 11, on_done=5)
    with pytest.raises(ValueError, match=re.escape("start(problem, method, size, ...) needs "
                                                   "a method and a size")):
        start(FUNC2)
    run = start(FUNC2, "ud", 11)
    for bad in ("x", -1, float("nan"), 1e300):
        with pytest.raises(ValueError, match="timeout must"):
            run.result(timeout=bad)
        with pytest.raises(ValueError, match="timeout must"):
            run.wait(bad)
    assert len(run.result(timeout=30).runs) == 11


def test_best_gains_on_a_bound_are_named():
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", -1, 1), Factor("c", 0, 2)])
    # minimum beyond a's upper bound and b's lower bound; c's is inside
    p = Problem.from_function(lambda k: (k[0] - 2) ** 2 + (k[1] + 3) ** 2 + (k[2] - 1) ** 2,
                              space)
    r = search(p, "sequd", 120, seed=0)
    assert r.best_on_bounds() == {"a": "high", "b": "low"}
    assert r.bounds_note() == ("the best gains sit on their range's bound: a = 1 (upper "
                               "bound), b = -1 (lower bound); the optimum may lie outside "
                               "the ranges searched")
    inside = search(Problem.from_function(lambda k: float((k - 0.3) @ (k - 0.3)), space),
                    "sequd", 120, seed=0)
    assert inside.best_on_bounds() == {} and inside.bounds_note() is None
    with pytest.raises(ValueError, match=re.escape("rtol must be in [0, 0.5), got 0.7")):
        r.best_on_bounds(rtol=0.7)


def test_the_command_line_says_when_the_best_gains_sit_on_a_bound(capsys):
    from udviz.cli import main

    # at 200 runs the search has found the three bounds the best known gains sit on
    assert main(["search", "helicopter", "--budget", "200", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert ("note: the best gains sit on their range's bound: k_ele_p = 60 (upper bound), "
            "k_pit_p = 60 (upper bound), k_pit_i = 0 (lower bound)") in out


def test_start_takes_the_method_and_size_as_keywords():
    from udviz.search import start

    run = start(FUNC2, method="ud", size=11)
    assert len(run.result(timeout=30).runs) == 11


def test_the_scene_command_checks_fps_before_simulating(capsys, monkeypatch, tmp_path):
    from udviz import cli
    from udviz.problems import Problem as P

    monkeypatch.chdir(tmp_path)
    calls = []
    monkeypatch.setattr(P, "simulate", lambda self, K: calls.append(K))
    assert cli.main(["scene", "helicopter", "--html", "x.html", "--fps", "0.01",
                     "--gains", "1,1,1,1,1,1"]) == 2
    err = capsys.readouterr().err
    assert "--fps must be in [1 / 20 s = 0.05, 120] for runs of 20 s" in err
    assert calls == [] and not (tmp_path / "x.html").exists()


def test_sessions_keep_their_own_plant_parameters():
    from udviz.app.state import TuneState

    heli = TuneState()
    quad = TuneState(problem="quadrotor", uncertain=["m"])
    assert quad.plant_parameters() == ["m", "l", "Ix", "Iy", "Iz", "g"]
    assert quad.uncertain == ["m"]
    assert heli.plant_parameters() == ["Kf", "La", "Je", "Jp", "g", "m", "Lh"]
    assert TuneState().plant_parameters() == ["Kf", "La", "Je", "Jp", "g", "m", "Lh"]
    assert TuneState.param.uncertain.objects != quad.plant_parameters()
