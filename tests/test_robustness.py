"""Edge cases found in review: each used to crash, hang or pass silently."""

import os
import re
import stat
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd
import pytest

from helpers import first_order_rhs, output_y, reference_one
from udviz import Factor, ParameterSpace, Problem, helicopter_pid
from udviz.control import pid_settings
from udviz.plants import HelicopterParams
from udviz.search import adaptive_ga, sequential_ud, ud_search
from udviz.sim import simulate_metrics


def test_sequential_ud_stops_when_the_box_is_a_point():
    space = ParameterSpace([Factor(f"k{i}", 0, 60) for i in range(6)])
    p = Problem.from_function(lambda K: ((K - 17.3) ** 2).sum(1), space, vectorized=True)
    r = sequential_ud(p, 1500, n_per_stage=20)
    assert len(r.runs) <= 1500 and not r.info["cancelled"]
    assert r.best["cost"] < 0.01  # converged near (17.3, ...) instead of failing


def test_simulator_checks_its_array_sizes():
    p = HelicopterParams().as_array()
    with pytest.raises(ValueError, match=r"K must have shape \(runs, 6\)"):
        simulate_metrics("helicopter_pid", np.array([[55.8, 37.8]]), p, pid_settings(),
                         np.zeros(8), np.full(8, 1e9), dt=0.01, horizon=20.0)
    with pytest.raises(ValueError, match=re.escape(
            "params must have shape (7,) or (runs, 7) = (1, 7) for helicopter_pid, got (2,)")):
        simulate_metrics("helicopter_pid", np.ones((1, 6)), np.zeros(2), pid_settings(),
                         np.zeros(8), np.full(8, 1e9), dt=0.01, horizon=20.0)
    with pytest.raises(ValueError, match=re.escape(
            "params must have shape (7,) or (runs, 7) = (1, 7) for helicopter_pid, got (3, 7)")):
        simulate_metrics("helicopter_pid", np.ones((1, 6)), np.ones((3, 7)), pid_settings(),
                         np.zeros(8), np.full(8, 1e9), dt=0.01, horizon=20.0)
    with pytest.raises(ValueError, match=re.escape(
            "model (the controller's parameters) must be given when params differ")):
        simulate_metrics("helicopter_pid", np.ones((2, 6)), np.ones((2, 7)), pid_settings(),
                         np.zeros(8), np.full(8, 1e9), dt=0.01, horizon=20.0)
    with pytest.raises(ValueError, match=re.escape(
            "model must be 7 finite numbers for helicopter_pid, got shape (6,)")):
        simulate_metrics("helicopter_pid", np.ones((1, 6)), p, pid_settings(), np.zeros(8),
                         np.full(8, 1e9), dt=0.01, horizon=20.0, model=np.ones(6))
    with pytest.raises(ValueError, match=re.escape(
            "settings must have shape (9,) for helicopter_pid, got (3,)")):
        simulate_metrics("helicopter_pid", np.ones((1, 6)), p, pid_settings()[:3],
                         np.zeros(8), np.full(8, 1e9), dt=0.01, horizon=20.0)


def test_ga_handles_negative_costs():
    space = ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1)])
    p = Problem.from_function(lambda K: -1.5 + (K**2).sum(1), space, vectorized=True)
    r = adaptive_ga(p, 300, seed=0)
    assert r.best["cost"] < -1.49


def test_user_rhs_problem_validates_and_pickles():
    space = ParameterSpace([Factor("k", 0.5, 20)])
    kw = {"outputs": {"y": output_y}, "references": {"y": reference_one}}
    for bad, match in [({"bound": -1}, "bound must be > 0"), ({"bound": float("nan")},
                        "bound must be finite"), ({"horizon": 1.0, "dt": 0.3},
                                                  "whole number of time steps")]:
        with pytest.raises(ValueError, match=match):
            Problem.from_rhs(first_order_rhs, [0.0], space, **kw, **bad)
    with pytest.raises(ValueError, match="x0 must be"):
        Problem.from_rhs(first_order_rhs, [np.nan], space, **kw)
    p = Problem.from_rhs(first_order_rhs, [0.0], space, **kw, horizon=5.0)
    local = ud_search(p, 12)
    with ProcessPoolExecutor(2) as ex:
        remote = ud_search(p, 12, executor=ex, chunk=3)
    pd.testing.assert_frame_equal(local.runs, remote.runs)


def test_function_problem_contracts():
    space = ParameterSpace([Factor("a", 0, 1)])
    out = Problem.from_function(lambda k: {"err": 1.0, "cost": 2.0}, space).evaluate([[0.5]])
    assert list(out.columns) == ["cost", "diverged", "err"]
    for func, match in [(lambda k: {"diverged": 1, "cost": 1.0}, "udviz's own column"),
                        (lambda k: "bad", "non-numeric cost 'bad'"),
                        (lambda k: {"value": 1.0}, "with a 'cost' entry")]:
        with pytest.raises(ValueError, match=match):
            Problem.from_function(func, space).evaluate([[0.5]])


def test_bad_limits_and_zero_step_overshoot():
    with pytest.raises(ValueError, match=r"u1_limits must be a pair \(low, high\)"):
        pid_settings(u1_limits=(0, 1, 2))
    with pytest.raises(ValueError, match="needs non-zero steps"):
        helicopter_pid(index="overshoot", r_pit=0.0)


def test_report_has_ordinary_file_mode(tmp_path):
    umask = os.umask(0o022)
    try:
        path = ud_search(helicopter_pid(), 11).to_csv(tmp_path / "r.csv")
    finally:
        os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
