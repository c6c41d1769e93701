"""Bad input to spaces, problems and the numpy integrator: exact messages, right results."""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from udviz._validation import MAX_STEPS, check_steps
from udviz.control import backstepping_settings, pid_settings
from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.problems import (
    ROBUST_COLUMNS,
    Problem,
    helicopter_pid,
    quadrotor_backstepping,
)
from udviz.space import MAX_LEVELS, RESERVED_NAMES, Factor, ParameterSpace

RESERVED = (f"clashes with udviz's own column names; reserved are {list(RESERVED_NAMES)} "
            "and any name starting with 'level_'")
ALLOWED = ("func must return a cost (a real number, or with vectorized=True an array of "
           "one per run) or a mapping of such with a 'cost' entry")


def raises(message: str):
    return pytest.raises(ValueError, match=re.escape(message))


@pytest.fixture(scope="module")
def h() -> Problem:
    return helicopter_pid()


def two_state_space() -> ParameterSpace:
    return ParameterSpace([Factor("k", 0.0, 5.0), Factor("c", 0.0, 1.0)])


def rhs_problem(rhs, *, outputs=None, references=None, inputs=None, space=None) -> Problem:
    return Problem.from_rhs(rhs, [1.0, 0.5], space or two_state_space(),
                            outputs=outputs or {"y": lambda t, X: X[:, 0]},
                            references=references or {"y": 0.0}, inputs=inputs,
                            horizon=1.0, dt=0.1)


# ---------------------------------------------------------------- B, C: names


def test_reserved_list_covers_the_robust_columns():
    assert set(ROBUST_COLUMNS) <= set(RESERVED_NAMES)
    assert {"stage", "run", "rank", "feasible", "cost", "diverged"} <= set(RESERVED_NAMES)


@pytest.mark.parametrize("name", ["a,b", "a\nb", "a\rb"])
def test_gain_name_with_comma_or_line_break_is_refused(name):
    with raises(f"factor name {name!r} must not contain a comma or a line break "
                "(reports join names with ',')"):
        ParameterSpace([Factor(name, 0, 1), Factor("c", 0, 1)])


@pytest.mark.parametrize("name", [*RESERVED_NAMES, "level_b", "level_"])
def test_gain_named_like_a_result_column_is_refused(name):
    with raises(f"factor name {name!r} {RESERVED}"):
        Factor(name, 0, 1)
    with raises(f"factor name {name!r} {RESERVED}"):
        ParameterSpace.from_ranges({name: (0, 1)})


@pytest.mark.parametrize("name", ["", "  ", None, 3])
def test_gain_name_must_be_a_non_empty_string(name):
    with raises(f"factor name must be a non-empty string, got {name!r}"):
        Factor(name, 0, 1)


def test_duplicate_gain_names_are_refused():
    with raises("factor names must be distinct, duplicated: ['a']"):
        ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1), Factor("a", 0, 2)])


@pytest.mark.parametrize("metric", ["rank", "level_x", "cost_worst", "stage", "diverged"])
def test_function_metric_named_like_a_result_column_is_refused(metric):
    p = Problem.from_function(lambda k: {"cost": 1.0, metric: 2.0}, two_state_space())
    with raises(f"metric name of func {metric!r} {RESERVED}"):
        p.evaluate([[1.0, 0.5]])


def test_function_metric_named_like_a_gain_is_refused():
    p = Problem.from_function(lambda K: {"cost": K[:, 0], "c": K[:, 1]}, two_state_space(),
                              vectorized=True)
    with raises("metric names of func ['c'] are gain names ['k', 'c']; rename the metrics"):
        p.evaluate([[1.0, 0.5]])


@pytest.mark.parametrize(("metric", "message"), [
    ("a,b", "metric name of func 'a,b' must not contain a comma or a line break"),
    (3, "metric name of func must be a non-empty string, got 3"),
])
def test_function_metric_names_follow_the_name_rule(metric, message):
    p = Problem.from_function(lambda k: {"cost": 1.0, metric: 2.0}, two_state_space())
    with raises(message):
        p.evaluate([[1.0, 0.5]])


def test_rhs_output_and_input_names_follow_the_name_rule():
    rhs = lambda t, X, K: -X  # noqa: E731
    with raises(f"output name 'cost' {RESERVED}"):
        rhs_problem(rhs, outputs={"cost": lambda t, X: X[:, 0]}, references={"cost": 0.0})
    with raises("output name 'y,z' must not contain a comma or a line break"):
        rhs_problem(rhs, outputs={"y,z": lambda t, X: X[:, 0]}, references={"y,z": 0.0})
    with raises(f"input name 'run' {RESERVED}"):
        rhs_problem(rhs, inputs={"run": lambda t, X, K: X[:, 0]})
    with raises("input names ['y'] clash with the output names ['y']"):
        rhs_problem(rhs, inputs={"y": lambda t, X, K: X[:, 0]})


def test_rhs_metric_with_a_gain_name_is_refused():
    space = ParameterSpace([Factor("itae_y", 0, 1)])
    with raises("metrics ['itae_y'] of problem 'user' have the names of its gains "
                "['itae_y']; rename the gains or the outputs"):
        rhs_problem(lambda t, X, K: -X, space=space)


# ---------------------------------------------------------------- D: rhs shapes


def test_rhs_returning_a_broadcastable_shape_is_refused():
    p = rhs_problem(lambda t, X, K: -K[:, 0] * X[:, 0])
    K = np.array([[1.0, 0.0], [2.0, 0.0]])
    msg = ("rhs(t, X, K) must return real numbers of shape (runs, states) = (2, 2), got "
           "shape (2,)")
    with raises(msg):
        p.evaluate(K)
    with raises(msg):
        p.simulate(K)


def test_rhs_complex_return_is_refused():
    p = rhs_problem(lambda t, X, K: -X + 0j)
    with raises("rhs(t, X, K) must return real numbers of shape (runs, states) = (1, 2), "
                "got complex values (dtype complex128) of shape (1, 2)"):
        p.evaluate([[1.0, 0.5]])


@pytest.mark.parametrize(("kw", "message"), [
    ({"outputs": {"y": lambda t, X: X[0, 0]}},
     "outputs['y'](t, X) must return real numbers of shape (runs,) = (2,), got shape ()"),
    ({"outputs": {"y": lambda t, X: X}},
     "outputs['y'](t, X) must return real numbers of shape (runs,) = (2,), got shape (2, 2)"),
    ({"references": {"y": lambda t: np.zeros(2)}},
     "references['y'](t) must return a real number (shape ()), got shape (2,)"),
    ({"references": {"y": lambda t: 1j}},
     "references['y'](t) must return a real number (shape ()), got complex values "
     "(dtype complex128) of shape ()"),
])
def test_output_and_reference_shapes_are_checked(kw, message):
    p = rhs_problem(lambda t, X, K: -X, **kw)
    with raises(message):
        p.evaluate([[1.0, 0.0], [2.0, 0.0]])


def test_input_shape_is_checked():
    p = rhs_problem(lambda t, X, K: -X, inputs={"u": lambda t, X, K: 1.0})
    with raises("inputs['u'](t, X, K) must return real numbers of shape (runs,) = (2,), "
                "got shape ()"):
        p.simulate([[1.0, 0.0], [2.0, 0.0]])


def test_rhs_runs_do_not_leak_into_each_other():
    """Each run's cost is the cost of that gain vector evaluated alone."""
    p = rhs_problem(lambda t, X, K: -K * X)
    K = np.array([[1.0, 0.2], [4.0, 0.9]])
    both = p.evaluate(K)["cost"].to_numpy()
    alone = [p.evaluate(K[i:i + 1])["cost"].iloc[0] for i in range(2)]
    np.testing.assert_allclose(both, alone, rtol=1e-12)
    assert both[0] != both[1]


# ---------------------------------------------------------------- E: K by name


def test_dataframe_gains_are_read_by_name(h):
    K = h.space.candidates(np.array([[1, 2, 3, 2, 1, 3], [3, 1, 2, 3, 2, 1],
                                     [2, 3, 1, 1, 3, 2]]))
    shuffled = K[["k_pit_i", "k_ele_d", "k_pit_p", "k_ele_p", "k_ele_i", "k_pit_d"]]
    want = h.evaluate(K.to_numpy())
    pd.testing.assert_frame_equal(h.evaluate(shuffled), want)
    mapping = {n: shuffled[n].to_numpy() for n in reversed(h.space.names)}
    pd.testing.assert_frame_equal(h.evaluate(mapping), want)
    row = shuffled.iloc[1]
    pd.testing.assert_frame_equal(h.evaluate(row), want.iloc[[1]].reset_index(drop=True))
    traj = h.simulate(shuffled.iloc[:1])
    np.testing.assert_array_equal(traj.outputs, h.simulate(K.to_numpy()[:1]).outputs)


def test_dataframe_with_missing_or_unknown_columns_is_refused(h):
    names = h.space.names
    frame = pd.DataFrame(np.ones((1, 6)), columns=[*names[:5], "k_x"])
    with raises(f"K's columns must be the gain names {names} (any order), got "
                f"{[*names[:5], 'k_x']}: missing ['k_pit_i'], unknown ['k_x']"):
        h.evaluate(frame)
    with raises(f"K's columns must be the gain names {names} (any order), got "
                f"{[0, 1, 2, 3, 4, 5]}: missing {names}, unknown [0, 1, 2, 3, 4, 5]"):
        h.evaluate(pd.DataFrame(np.ones((1, 6))))
    with raises(f"K's keys must be the gain names {names} (any order), got "
                f"{names[:5]}: missing ['k_pit_i'], unknown []"):
        h.evaluate({n: 1.0 for n in names[:5]})


def test_the_search_reads_named_gains_too(h):
    from udviz.search.evaluation import Evaluator

    K = pd.DataFrame([[1.0, 2, 3, 4, 5, 1], [7.0, 6, 5, 4, 3, 2]], columns=h.space.names)
    got = Evaluator(h, 2)(K[h.space.names[::-1]])
    pd.testing.assert_frame_equal(got, h.evaluate(K.to_numpy()))


# ---------------------------------------------------------------- H: silent coercions


@pytest.mark.parametrize(("func", "vectorized", "message"), [
    (lambda k: None, False, f"{ALLOWED}; got non-numeric cost None (NoneType) for row 0 of K"),
    (lambda k: 1 + 2j, False, f"{ALLOWED}; got complex cost (1+2j) (complex) for row 0 of K"),
    (lambda k: True, False, f"{ALLOWED}; got boolean cost True (bool) for row 0 of K"),
    (lambda k: {"cost": 1.0, "e": None}, False,
     f"{ALLOWED}; got non-numeric metric 'e' None (NoneType) for row 0 of K"),
    (lambda K: None, True, f"{ALLOWED}; got non-numeric cost None"),
    (lambda K: K[:, 0] + 1j, True, f"{ALLOWED}; got complex cost array([1.+1.j, 0.+1.j])"),
    (lambda K: 1.0, True,
     f"{ALLOWED}; the cost must have shape (2,), one per gain vector, got shape ()"),
    (lambda K: {"cost": K[:, 0], "e": 1.0}, True,
     f"{ALLOWED}; the metric 'e' must have shape (2,), one per gain vector, got shape ()"),
    (lambda K: {"e": K[:, 0]}, True, f"{ALLOWED}; got entries ['e'] with no 'cost'"),
])
def test_function_returns_that_would_be_coerced_are_refused(func, vectorized, message):
    p = Problem.from_function(func, two_state_space(), vectorized=vectorized)
    with raises(message):
        p.evaluate([[1.0, 0.5], [0.0, 0.0]])


def test_function_non_finite_cost_still_marks_divergence():
    p = Problem.from_function(lambda k: math.nan if k[0] > 0 else 2, two_state_space())
    out = p.evaluate([[1.0, 0.5], [0.0, 0.0]])
    assert out["diverged"].tolist() == [True, False]
    assert out["cost"].tolist() == [math.inf, 2.0]


@pytest.mark.parametrize("K", [np.zeros((1, 6)) + 0j, np.zeros((1, 6), dtype=bool)])
def test_complex_or_boolean_gains_are_refused(h, K):
    kind = "complex" if K.dtype.kind == "c" else "boolean"
    with raises(f"K must be a numeric array of shape (runs, 6) holding real numbers, got "
                f"{kind} entries (dtype {K.dtype})"):
        h.evaluate(K)


@pytest.mark.parametrize("option", ["anti_windup", "strict"])
def test_bool_options_of_the_helicopter_are_checked(option):
    with raises(f"{option} must be True or False, got 'no'"):
        helicopter_pid(**{option: "no"})


@pytest.mark.parametrize(("build", "message"), [
    (lambda: quadrotor_backstepping(strict=1), "strict must be True or False, got 1"),
    (lambda: pid_settings(anti_windup=0), "anti_windup must be True or False, got 0"),
    (lambda: Problem.from_function(lambda k: 0.0, two_state_space(), vectorized="yes"),
     "vectorized must be True or False, got 'yes'"),
    (lambda: Problem.from_function(lambda k: 0.0, two_state_space(), strict=None),
     "strict must be True or False, got None"),
    (lambda: rhs_problem(lambda t, X, K: -X).__class__.from_rhs(
        lambda t, X, K: -X, [1.0], two_state_space(), outputs={"y": lambda t, X: X[:, 0]},
        references={"y": 0.0}, strict="no"), "strict must be True or False, got 'no'"),
])
def test_other_bool_options_are_checked(build, message):
    with raises(message):
        build()


# ---------------------------------------------------------------- J: time steps


def test_too_many_steps_are_refused():
    with raises(f"horizon / dt = 20 / 1e-08 = 2e+09 time steps per run; at most {MAX_STEPS} "
                "(udviz._validation.MAX_STEPS) are allowed: shorten the horizon or "
                "lengthen dt"):
        helicopter_pid(dt=1e-8)
    with raises("horizon / dt = 1e+300 / 0.01 = 1e+302 time steps per run"):
        helicopter_pid(horizon=1e300)
    with raises("horizon / dt = 1e+06 / 0.01 = 1e+08 time steps per run"):
        quadrotor_backstepping(horizon=1e6, dt=0.01)


def test_overflowing_step_count_gives_the_same_error():
    with raises("horizon / dt = 1e+300 / 1e-300 = inf time steps per run; at most "):
        check_steps(1e300, 1e-300)
    with raises("horizon / dt = 1e+300 / 1e-10 = inf time steps per run; at most "):
        Problem.from_rhs(lambda t, X, K: -X, [1.0], two_state_space(),
                         outputs={"y": lambda t, X: X[:, 0]}, references={"y": 0.0},
                         horizon=1e300, dt=1e-10)


def test_the_step_limit_itself_is_allowed():
    assert check_steps(MAX_STEPS * 0.01, 0.01)[2] == MAX_STEPS
    with raises(f"= {MAX_STEPS + 1:g} time steps per run"):
        check_steps((MAX_STEPS + 1) * 0.01, 0.01)


def test_the_cli_refuses_a_huge_horizon_cleanly(capsys):
    from udviz.cli import main

    assert main(["search", "helicopter", "--n", "13", "--horizon", "1e300"]) == 2
    err = capsys.readouterr().err
    assert err == ("udviz: error: horizon / dt = 1e+300 / 0.01 = 1e+302 time steps per run; "
                   f"at most {MAX_STEPS} (udviz._validation.MAX_STEPS) are allowed: shorten "
                   "the horizon or lengthen dt\n")


# ---------------------------------------------------------------- K: raw Python errors


@pytest.mark.parametrize(("build", "message"), [
    (lambda: helicopter_pid(ranges={"k_ele_p": None}),
     "range of 'k_ele_p' must be a pair (low, high), got None"),
    (lambda: helicopter_pid(ranges={"k_ele_p": "ab"}),
     "range of 'k_ele_p' must be a pair (low, high), got 'ab'"),
    (lambda: helicopter_pid(ranges={"k_ele_p": (0, 1, 2)}),
     "range of 'k_ele_p' must be a pair (low, high), got (0, 1, 2)"),
    (lambda: helicopter_pid(ranges="x"),
     "ranges must be a mapping gain -> (low, high), got 'x' (str)"),
    (lambda: helicopter_pid(ranges=[("k_ele_p", (0, 1))]),
     "ranges must be a mapping gain -> (low, high), got [('k_ele_p', (0, 1))] (list)"),
    (lambda: helicopter_pid(derivative_filter="5"),
     "derivative_filter must be a real number, got '5' (str)"),
    (lambda: helicopter_pid(derivative_filter=-1.0),
     "derivative_filter must be >= 0 (0 for none), got -1.0"),
    (lambda: helicopter_pid(params="x"),
     "params must be HelicopterParams (or None for the defaults), got 'x' (str)"),
    (lambda: helicopter_pid(params=QuadrotorParams()),
     f"params must be HelicopterParams (or None for the defaults), got {QuadrotorParams()!r} "
     "(QuadrotorParams)"),
    (lambda: quadrotor_backstepping(params=HelicopterParams()),
     f"params must be QuadrotorParams (or None for the defaults), got {HelicopterParams()!r} "
     "(HelicopterParams)"),
    (lambda: helicopter_pid(weights=[1, 2]),
     "weights must be a mapping output -> float (outputs ['ele', 'pit']), got [1, 2] (list)"),
    (lambda: helicopter_pid(motor_limit="5"),
     "motor_limit must be a real number > 0 (inf for none), got '5' (str)"),
    (lambda: helicopter_pid(u1_limits=("1", "2")),
     "u1_limits must be a pair (low, high) of numbers, got ('1', '2')"),
    (lambda: helicopter_pid(u2_limits=(math.nan, 1)),
     "u2_limits must be a pair (low, high) of numbers, not NaN, got (nan, 1.0)"),
    (lambda: quadrotor_backstepping(thrust_limit="5"),
     "thrust_limit must be a real number > 0 (inf for none), got '5' (str)"),
    (lambda: backstepping_settings(torque_limit=math.nan),
     "torque_limit must be > 0 (inf for none), got nan"),
    (lambda: ParameterSpace(None),
     "factors must be an iterable of Factor objects, got None (NoneType)"),
    (lambda: ParameterSpace(Factor("a", 0, 1)),
     "factors must be an iterable of Factor objects, got Factor(name='a', low=0.0, "
     "high=1.0, unit='') (Factor)"),
    (lambda: ParameterSpace.from_ranges({"a": (0, 1)}, units=["V"]),
     "units must be a mapping name -> str, got list"),
    (lambda: two_state_space().with_range("nope", 0, 1),
     "name must be a gain of this space, got 'nope'; gains are ['k', 'c']"),
    (lambda: two_state_space().with_ranges("k"),
     "ranges must be a mapping gain -> (low, high), got 'k' (str)"),
    (lambda: two_state_space().levels(10**12),
     f"n must be <= {MAX_LEVELS} levels per gain (MAX_LEVELS), got 1000000000000"),
    (lambda: two_state_space().steps(10**12),
     f"n must be <= {MAX_LEVELS} levels per gain (MAX_LEVELS), got 1000000000000"),
    (lambda: two_state_space().n_from_steps([1e-9, 1e-9]),
     f"step 1e-09 of 'k' gives 5e+09 intervals on [0, 5]; at most {MAX_LEVELS - 1} "
     f"(MAX_LEVELS = {MAX_LEVELS} levels)"),
    (lambda: two_state_space().n_from_steps(0.5),
     "steps must be a sequence of numbers or a mapping name -> number, got 0.5"),
    (lambda: Problem.from_function(5, two_state_space()), "func must be callable, got 5 (int)"),
    (lambda: Problem.from_function(lambda k: 0.0, {"a": (0, 1)}),
     "space must be a ParameterSpace, got {'a': (0, 1)} (dict)"),
    (lambda: Problem.from_function(lambda k: 0.0, two_state_space(), name=""),
     "name must be a non-empty string, got ''"),
])
def test_raw_python_errors_become_value_errors(build, message):
    with raises(message):
        build()


@pytest.mark.parametrize(("kw", "message"), [
    ({"rhs": 3}, "rhs must be callable, got 3 (int)"),
    ({"x0": None}, "x0 must be a non-empty 1-D sequence of finite real numbers, got None"),
    ({"x0": [1 + 1j, 0]}, "x0 must be a non-empty 1-D sequence of finite real numbers, got "
                          "[(1+1j), 0]"),
    ({"x0": ["1", "0"]}, "x0 must be a non-empty 1-D sequence of finite real numbers, got "
                         "['1', '0']"),
    ({"outputs": [("y", None)]}, "outputs must be a mapping name -> ..., got [('y', None)] "
                                 "(list)"),
    ({"outputs": {"y": 3}}, "outputs['y'] must be callable, got 3"),
    ({"references": None}, "references must be a mapping name -> ..., got None (NoneType)"),
    ({"references": {"z": 0.0}},
     "references must name the same outputs as outputs: ['y'], got ['z']"),
    ({"inputs": [1]}, "inputs must be a mapping name -> callable, got [1] (list)"),
    ({"inputs": {"u": 1.0}}, "inputs['u'] must be callable, got 1.0"),
    ({"units": "rad"}, "units must be a mapping name -> str, got 'rad' (str)"),
    ({"units": {"y": 1}}, "units['y'] must be a string, got 1"),
    ({"weights": 2.0}, "weights must be a mapping output -> float (outputs ['y']), got 2.0 "
                       "(float)"),
    ({"space": [Factor("k", 0, 1)]},
     "space must be a ParameterSpace, got [Factor(name='k', low=0.0, high=1.0, unit='')] "
     "(list)"),
])
def test_from_rhs_arguments_are_checked_at_creation(kw, message):
    args = {"rhs": lambda t, X, K: -X, "x0": [1.0, 0.0], "space": two_state_space(),
            "outputs": {"y": lambda t, X: X[:, 0]}, "references": {"y": 0.0}, **kw}
    rhs, x0, space = args.pop("rhs"), args.pop("x0"), args.pop("space")
    with raises(message):
        Problem.from_rhs(rhs, x0, space, **args)


# ---------------------------------------------------------------- properties


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(low=finite, high=finite)
def test_factor_needs_low_below_high(low, high):
    if low < high:
        f = Factor("a", low, high)
        assert (f.low, f.high) == (low, high)
    else:
        with raises(f"factor 'a' needs low < high, got low={float(low)}, high={float(high)}"):
            Factor("a", low, high)


@settings(max_examples=100, deadline=None)
@given(bad=st.sampled_from([math.nan, math.inf, -math.inf]), other=finite,
       which=st.sampled_from(["low", "high"]))
def test_non_finite_bounds_are_refused(bad, other, which):
    low, high = (bad, other) if which == "low" else (other, bad)
    with raises(f"{which} of factor 'a' must be finite, got {bad}"):
        Factor("a", low, high)


@settings(max_examples=200, deadline=None)
@given(name=st.text(min_size=0, max_size=8))
def test_any_name_is_either_accepted_or_refused_with_the_rule(name):
    bad = (not name.strip() or any(c in name for c in ",\n\r") or name in RESERVED_NAMES
           or name.startswith("level_"))
    if bad:
        with pytest.raises(ValueError, match="factor name"):
            Factor(name, 0, 1)
    else:
        assert ParameterSpace([Factor(name, 0, 1)]).names == [name]


@settings(max_examples=200, deadline=None)
@given(bounds=st.lists(st.tuples(finite, st.floats(min_value=1e-3, max_value=1e6)),
                       min_size=1, max_size=4),
       n=st.integers(min_value=2, max_value=50), data=st.data())
def test_valid_spaces_round_trip_through_levels_and_scale(bounds, n, data):
    space = ParameterSpace.from_ranges({f"g{i}": (lo, lo + w)
                                        for i, (lo, w) in enumerate(bounds)})
    for f, lv in zip(space.factors, space.levels(n), strict=True):
        assert lv[0] == f.low and lv[-1] == f.high and len(lv) == n
        assert np.all(np.diff(lv) > 0)
    np.testing.assert_array_equal(space.scale(np.zeros((1, space.s)))[0], space.lows)
    np.testing.assert_allclose(space.scale(np.ones((1, space.s)))[0], space.highs,
                               rtol=1e-12)
    x = np.array(data.draw(st.lists(st.floats(0, 1), min_size=space.s, max_size=space.s)))
    K = space.scale(x[None, :])
    assert space.contains(K).all()
    # named gains round-trip: a shuffled frame reads back to the same matrix
    frame = pd.DataFrame(K, columns=space.names)
    p = Problem.from_function(lambda k: 0.0, space)
    np.testing.assert_array_equal(p.check_gains(frame[space.names[::-1]]), K)


# ---------------------------------------------------------------- one checked conversion

REAL_POINTS = "points must be an array of real numbers, got "
MASKED = ("must be a plain array, got a numpy masked array (1 masked values); fill or drop "
          "the masked entries first (e.g. value.filled(...) or value.compressed())")


@pytest.mark.parametrize(("points", "message"), [
    ([[0.5 + 0.5j, 0.5]], REAL_POINTS + "complex entries (dtype complex128)"),
    ([[True, False]], REAL_POINTS + "boolean entries (dtype bool)"),
    ("ab", REAL_POINTS + "a string 'ab'"),
    ([[0.5, "x"]], REAL_POINTS + "non-numeric entries (dtype <U32)"),
    ([[0.5], [0.5, 0.5]], "points must be an array of real numbers of a regular shape (not "
                          "ragged), got [[0.5], [0.5, 0.5]]"),
    (np.ma.masked_array([[0.5, 0.5]], mask=[[True, False]]), "points " + MASKED),
    ([[0.5, np.nan]], "points must be finite (found NaN or inf)"),
    ([[0.5, 0.5, 0.5]], "points must have shape (m, 2), got (1, 3)"),
])
def test_scale_refuses_what_it_would_coerce(points, message):
    # 0.5+0.5j used to scale to [[0, 0]]-like garbage (imaginary part dropped)
    with raises(message):
        two_state_space().scale(points)


def test_scale_of_real_points_is_unchanged():
    assert two_state_space().scale([[0.5, 1], [0, 0.25]]).tolist() == [[2.5, 1.0],
                                                                        [0.0, 0.25]]


@pytest.mark.parametrize(("K", "message"), [
    ("x", "K must be an array of real numbers, got a string 'x'"),
    ([[1.0 + 1j, 0.5]], "K must be an array of real numbers, got complex entries "
                        "(dtype complex128)"),
    ([[True, False]], "K must be an array of real numbers, got boolean entries (dtype bool)"),
    ([[1.0], [1.0, 2.0]], "K must be an array of real numbers of a regular shape (not ragged)"),
    (np.ma.masked_array([[0.5, 0.5]], mask=[[True, False]]), "K " + MASKED),
    ([[1.0, 2.0, 3.0]], "K must have shape (m, 2), got (1, 3)"),
])
def test_contains_refuses_what_it_would_coerce(K, message):
    with raises(message):
        two_state_space().contains(K)


def test_contains_of_real_gains():
    space = ParameterSpace.from_ranges({"a": (0, 1), "b": (0, 2)})
    assert space.contains([[0.5, 1.5], [0.5, 2.5], [np.nan, 1.0]]).tolist() == [
        True, False, False]


@pytest.mark.parametrize("rng", [{0, 1}, frozenset({0, 1}), {0: 1, 1: 2}, "01", None, 5,
                                 np.array([[0, 1]])])
def test_a_range_must_be_an_ordered_pair(rng):
    space = ParameterSpace.from_ranges({"a": (0, 1), "b": (0, 2)})
    message = (f"range of 'a' must be a pair (low, high), got {rng!r} ({type(rng).__name__}); "
               "a tuple, list or 1-D array of two numbers is allowed")
    with raises(message):
        space.with_ranges({"a": rng})
    with raises(message):
        ParameterSpace.from_ranges({"a": rng})


@pytest.mark.parametrize("rng", [(0, 3), [0, 3], np.array([0.0, 3.0])])
def test_ordered_pairs_are_ranges(rng):
    space = ParameterSpace.from_ranges({"a": (0, 1), "b": (0, 2)}).with_ranges({"a": rng})
    assert (space["a"].low, space["a"].high) == (0.0, 3.0)


@pytest.mark.parametrize(("rtol", "message"), [
    ("x", "rtol must be a real number, got 'x' (str)"),
    (None, "rtol must be a real number, got None (NoneType)"),
    (-1, "rtol must be a real number with 0 <= rtol < 1, got -1.0"),
    (1, "rtol must be a real number with 0 <= rtol < 1, got 1.0"),
    (float("nan"), "rtol must be finite, got nan"),
])
def test_n_from_steps_rtol(rtol, message):
    space = ParameterSpace.from_ranges({"a": (0, 1), "b": (0, 2)})
    with raises(message):
        space.n_from_steps([0.5, 1.0], rtol=rtol)
    assert space.n_from_steps([0.5, 1.0], rtol=0) == 3


# ---------------------------------------------------------------- masked arrays


def test_masked_gains_are_refused(h):
    K = np.ma.masked_array(np.tile(h.space.lows, (1, 1)), mask=[[True] + [False] * 5])
    with raises("K " + MASKED):
        h.evaluate(K)
    f = Problem.from_function(lambda k: float(k.sum()), two_state_space())
    with raises("K " + MASKED):
        f.evaluate(np.ma.masked_array([[1.0, 1.0]], mask=[[False, True]]))
    with raises("K['k'] " + MASKED):
        f.evaluate({"k": np.ma.masked_array([1.0], mask=[True]), "c": [1.0]})


def test_masked_array_without_masked_values_is_refused_too(h):
    with raises("K must be a plain array, got a numpy masked array (0 masked values)"):
        h.evaluate(np.ma.masked_array([h.space.lows]))


def _decay_problem(rhs):
    return Problem.from_rhs(rhs, [1.0], two_state_space(), outputs={"y": lambda t, X: X[:, 0]},
                            references={"y": 0.0}, horizon=0.1, dt=0.01)


def test_masked_rhs_return_is_refused():
    def rhs(t, X, K):
        return np.ma.masked_array(-X, mask=X > 0.99)

    with raises("rhs(t, X, K) must return a plain array, got a numpy masked array (1 masked "
                "values) of shape (1, 1); fill the masked entries (or return NaN to mark a "
                "run diverged)"):
        _decay_problem(rhs).evaluate([[1.0, 1.0]])


def test_masked_output_return_is_refused():
    p = Problem.from_rhs(lambda t, X, K: -X, [1.0], two_state_space(),
                         outputs={"y": lambda t, X: np.ma.masked_array(X[:, 0])},
                         references={"y": 0.0}, horizon=0.1, dt=0.01)
    with raises("outputs['y'](t, X) must return a plain array, got a numpy masked array"):
        p.evaluate([[1.0, 1.0]])


def test_masked_vectorized_cost_is_refused():
    f = Problem.from_function(lambda K: np.ma.masked_array(K[:, 0], mask=[True]),
                              two_state_space(), vectorized=True)
    with raises(f"{ALLOWED}; got a numpy masked array as the cost (1 masked values): its "
                "mask would be ignored; return NaN for a failed run"):
        f.evaluate([[1.0, 1.0]])


# ---------------------------------------------------------------- from_function rows


def test_rows_must_return_the_same_metrics():
    def func(k):
        return {"cost": 1.0, "m": 2.0} if k[0] < 0.5 else {"cost": 1.0}

    f = Problem.from_function(func, two_state_space())
    with raises("func must return the same entries for every gain vector: row 1 of K gave "
                "['cost'], row 0 gave ['cost', 'm'] (missing ['m'], extra [])"):
        f.evaluate([[0.1, 0.1], [0.9, 0.1]])
    with raises("func must return the same entries for every gain vector: row 1 of K gave "
                "['cost', 'm'], row 0 gave ['cost'] (missing [], extra ['m'])"):
        f.evaluate([[0.9, 0.1], [0.1, 0.1]])


def test_rows_with_the_same_metrics_in_another_order():
    def func(k):
        return {"cost": 1.0, "m": k[0]} if k[0] < 0.5 else {"m": k[0], "cost": 2.0}

    out = Problem.from_function(func, two_state_space()).evaluate([[0.1, 0.1], [0.9, 0.1]])
    assert out["cost"].tolist() == [1.0, 2.0]
    assert out["m"].tolist() == [0.1, 0.9]


def test_an_int_too_large_for_a_float_is_refused():
    f = Problem.from_function(lambda k: 10**400 if k[0] > 0.5 else 1.0, two_state_space())
    with raises(f"{ALLOWED}; got cost 10000000000000000000...0000000000 (int) for row 1 of "
                "K, too large for a float (at most about 1.8e308)"):
        f.evaluate([[0.1, 0.1], [0.9, 0.1]])
    g = Problem.from_function(lambda k: {"cost": 1.0, "m": -(10**400)}, two_state_space())
    with raises(f"{ALLOWED}; got metric 'm' -1000000000000000000...0000000000 (int) for "
                "row 0 of K"):
        g.evaluate([[0.1, 0.1]])
    assert Problem.from_function(lambda k: 10**300, two_state_space()).evaluate(
        [[0.1, 0.1]])["cost"].tolist() == [1e300]


# ------------------------------------------------- a row of a mixed-type DataFrame as K


@pytest.fixture(scope="module")
def searched():
    from udviz.search import ud_search

    p = helicopter_pid(horizon=2.0)
    return p, ud_search(p, 31)


@pytest.mark.parametrize("form", ["series", "to_numpy", "np.array"])
def test_the_best_row_of_a_result_is_gains(searched, form):
    p, r = searched
    row = r.best[p.space.names]
    assert row.dtype == object  # the runs mix ints, floats and bools
    K = {"series": row, "to_numpy": row.to_numpy(), "np.array": np.array(row)}[form]
    expected = np.array([r.best_gains[g] for g in p.space.names])[None, :]
    assert p.evaluate(K)["cost"].tolist() == p.evaluate(expected)["cost"].tolist()
    assert p.evaluate(K)["cost"].iloc[0] == r.best["cost"]
    got, want = p.simulate(K), p.simulate(expected)
    np.testing.assert_array_equal(got.outputs, want.outputs)


@pytest.mark.parametrize(("entry", "what"), [
    ("1.0", "non-numeric"), (None, "non-numeric"), (True, "boolean"), (np.bool_(False),
                                                                      "boolean"),
    (1 + 0j, "complex"), ([1.0], "non-numeric"),
])
def test_an_object_row_with_an_entry_that_is_not_real_is_refused(h, entry, what):
    values = [1.0, 2, np.float32(3.0), np.int64(4), 0.5, entry]
    row = pd.Series(values, index=h.space.names, dtype=object)
    message = (f"K must be a numeric array of shape (runs, 6) holding real numbers, got {what} "
               "entries (dtype object)")
    for K in (row, row.to_numpy(), pd.DataFrame([row]).astype(object)):
        with raises(message):
            h.evaluate(K)
        with raises(message):
            h.simulate(K)


def test_a_float_gain_matrix_is_checked_and_copied():
    from udviz._validation import check_gain_matrix

    K = np.asfortranarray([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    got = check_gain_matrix(K, 2)
    assert got.flags.c_contiguous and got.flags.writeable and got.dtype == np.float64
    assert not np.shares_memory(got, K)  # a copy: the caller's array is never aliased
    np.testing.assert_array_equal(got, K)
    got[0, 0] = 9.0
    assert K[0, 0] == 1.0
    for bad in (np.nan, np.inf, -np.inf):
        K = np.ones((4, 2))
        K[2, 1] = bad
        with raises("K must be finite; rows [2] hold NaN or inf"):
            check_gain_matrix(K, 2)
    with raises("K must have shape (runs, 3), got shape (4, 2)"):
        check_gain_matrix(np.ones((4, 2)), 3)
    with raises("K must have shape (runs, 2), got shape (0, 2)"):
        check_gain_matrix(np.ones((0, 2)), 2)


def test_an_object_row_of_reals_is_read_as_floats():
    from udviz._validation import check_gain_matrix, check_real_array

    row = np.array([1, 2.5, np.float32(0.5), np.int8(3)], dtype=object)
    np.testing.assert_array_equal(check_gain_matrix(row, 4), [[1.0, 2.5, 0.5, 3.0]])
    got = check_real_array("x", row)
    assert got.dtype == np.float64 and got.tolist() == [1.0, 2.5, 0.5, 3.0]
    with raises("x holds a number too large for a float"):
        check_real_array("x", np.array([1, 10**400], dtype=object))
    with raises("x must be an array of real numbers, got boolean entries (dtype object)"):
        check_real_array("x", np.array([1.0, True], dtype=object))
    with raises("x must be an array of real numbers, got non-numeric entries (dtype object)"):
        check_real_array("x", np.array([1.0, "2"], dtype=object))


# ------------------------------------------------- points of the discrepancies


@pytest.mark.parametrize("func", ["cd2", "wd2", "md2"])
@pytest.mark.parametrize(("points", "message"), [
    ([[True, False], [False, True]], "points must be an array of real numbers, got boolean "
                                     "entries (dtype bool)"),
    ([[0.5 + 0j, 0.25]], "points must be an array of real numbers, got complex entries "
                         "(dtype complex128)"),
    ([[0.5, "0.25"]], "points must be an array of real numbers, got non-numeric entries "
                      "(dtype <U32)"),
    (np.ma.masked_array([[0.5, 0.5]], mask=[[True, False]]), "points " + MASKED),
    ([[0.5, np.nan]], "points must contain only finite values (found NaN or inf)"),
    ([0.5, 0.5], "points must be a 2-D array of shape (n, s) with n, s >= 1, got shape (2,)"),
    ([[0.5, 1.5]], "points must lie in the unit cube [0, 1]^s, got values in [0.5, 1.5]"),
])
def test_discrepancy_points_are_real_arrays(func, points, message):
    import udviz.design

    with raises(message):
        getattr(udviz.design, func)(points)


def test_discrepancy_of_an_object_array_of_reals():
    from udviz.design import cd2

    x = [[0.25, 0.75], [0.75, 0.25]]
    assert cd2(np.array(x, dtype=object)) == cd2(np.array(x))


# ------------------------------------------------- one rule for a pair (low, high)


@pytest.mark.parametrize("value", [{5, -5}, {-5: 5}, "ab", np.array([[-5.0, 5.0]]), 5,
                                   (-5, 0, 5)])
def test_input_limits_must_be_an_ordered_pair(value):
    with raises(f"u1_limits must be a pair (low, high) of numbers, got {value!r} "
                f"({type(value).__name__}); a tuple, list, 1-D array or pandas Series of "
                "two numbers is allowed"):
        helicopter_pid(u1_limits=value)


@pytest.mark.parametrize("value", [(-5, 5), [-5.0, 5.0], np.array([-5.0, 5.0]),
                                   pd.Series([-5.0, 5.0])])
def test_input_limits_of_any_ordered_pair_kind(value):
    from udviz._validation import check_interval

    assert check_interval("u1_limits", value) == (-5.0, 5.0)
    K = helicopter_pid().space.scale([[0.5] * 6])
    a = helicopter_pid(u1_limits=value, horizon=1.0).evaluate(K)
    b = helicopter_pid(u1_limits=(-5.0, 5.0), horizon=1.0).evaluate(K)
    pd.testing.assert_frame_equal(a, b)


def test_labels_may_be_a_series():
    from udviz._validation import check_labels

    assert check_labels(pd.Series(["a", "b"], index=[3, 1]), 2) == ["a", "b"]
    with raises("labels must be a sequence of 2 distinct strings, one per run, got [1, 2]: "
                "1 is a int"):
        check_labels(pd.Series([1, 2]), 2)
