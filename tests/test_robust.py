"""Robust problems: gains scored on a uniform design of plant variants."""

import math
import multiprocessing
import pickle
import re
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd
import pytest

from udviz import read_report
from udviz.design import MAX_RUNS, uniform_design
from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.problems import (
    MAX_HOLDOUT_RUNS,
    ROBUST_COLUMNS,
    Problem,
    helicopter_pid,
    holdout,
    parse_aggregate,
    quadrotor_backstepping,
    robust,
)
from udviz.problems.robust import MAX_VARIANT_TRAJECTORIES, RobustEvaluator, _quantile
from udviz.problems.robust import parse_aggregate as parse_aggregate_here
from udviz.search import search
from udviz.space import Factor, ParameterSpace

UNCERTAIN = {"Je": (0.8, 1.2), "Kf": (0.85, 1.15), "m": (0.9, 1.1)}


def _gains(problem, n, seed=0):
    rng = np.random.default_rng(seed)
    return problem.space.lows + rng.random((n, problem.space.s)) * (
        problem.space.highs - problem.space.lows)


def _separate(uncertainty, K, **options):
    """Each variant as its own nominal helicopter problem: frames (variants, runs)."""
    frames = []
    for row in uncertainty.variants:
        params = HelicopterParams(**dict(zip(uncertainty.names, row, strict=True)))
        frames.append(helicopter_pid(params=params, **options).evaluate(K))
    return frames


def _linear_quantile(row, q):
    """The q-quantile of ``row`` by linear interpolation, infs counted as the largest.

    A settling time never reached is inf: the quantile is inf where the interpolation
    gives an inf any weight (np.quantile made it NaN, inf - inf), NaN where a NaN is.
    """
    xs = sorted(row)
    if any(math.isnan(x) for x in xs):
        return math.nan
    h = (len(xs) - 1) * q
    lo = math.floor(h)
    frac = h - lo
    if frac == 0:
        return xs[lo]
    a, b = xs[lo], xs[lo + 1]
    return math.inf if math.isinf(b) else a + frac * (b - a)


@pytest.mark.parametrize("aggregate", ["worst", "mean", 0.75])
def test_equals_separate_evaluations_of_each_variant(aggregate):
    problem = helicopter_pid()
    rp = problem.robust(UNCERTAIN, samples=7, aggregate=aggregate)
    K = _gains(problem, 100)
    ours = rp.evaluate(K)
    frames = _separate(rp.uncertainty, K)
    costs = np.stack([f["cost"].to_numpy() for f in frames], axis=1)
    div = np.stack([f["diverged"].to_numpy() for f in frames], axis=1)
    nominal = problem.evaluate(K)
    any_div = div.any(axis=1) | nominal["diverged"].to_numpy()
    assert 0 < any_div.sum() < len(K)  # some random PID gains diverge on some plants
    def reduce(X):
        with np.errstate(invalid="ignore"):  # rows with inf: not compared
            if aggregate in ("worst", "mean"):
                return X.max(axis=1) if aggregate == "worst" else X.mean(axis=1)
        return np.array([_linear_quantile(row, aggregate) for row in X])
    ok = ~any_div
    np.testing.assert_allclose(ours["cost"].to_numpy()[ok], reduce(costs)[ok], rtol=1e-12)
    assert np.isinf(ours["cost"].to_numpy()[any_div]).all()
    np.testing.assert_array_equal(ours["diverged"].to_numpy(), any_div)
    np.testing.assert_array_equal(ours["diverged_variants"].to_numpy(), div.sum(axis=1))
    np.testing.assert_allclose(ours["cost_nominal"], nominal["cost"], rtol=1e-12)
    np.testing.assert_allclose(ours["cost_worst"], costs.max(axis=1), rtol=1e-12)
    np.testing.assert_array_equal(ours["worst_variant"].to_numpy()[ok], costs.argmax(axis=1)[ok])
    for col in problem.metrics:
        X = np.stack([f[col].to_numpy() for f in frames], axis=1)
        np.testing.assert_allclose(ours[col].to_numpy()[ok], reduce(X)[ok], rtol=1e-12,
                                   err_msg=col)
        assert np.isnan(ours[col].to_numpy()[any_div]).all()
    assert list(ours.columns) == ["cost", "diverged", *rp.metrics]


def test_variants_are_a_uniform_design_over_the_box():
    rp = helicopter_pid().robust({"Je": (0.8, 1.2), "Kf": (0.9, 1.1)}, samples=12)
    nominal = HelicopterParams()
    u = rp.uncertainty
    d = uniform_design(12, 2)
    np.testing.assert_allclose(u.variants_frame()["Je"], nominal.Je * (0.8 + 0.4 * d.points[:, 0]))
    np.testing.assert_allclose(u.variants_frame()["Kf"], nominal.Kf * (0.9 + 0.2 * d.points[:, 1]))
    untouched = [n for n in u.names if n not in ("Je", "Kf")]
    for n in untouched:  # the others keep their nominal values
        assert (u.variants[:, u.names.index(n)] == getattr(nominal, n)).all()
    assert u.cd2_squared == pytest.approx(d.cd2_squared)
    assert u.absolute()["Je"] == pytest.approx((0.8 * nominal.Je, 1.2 * nominal.Je))
    absolute = helicopter_pid().robust({"Je": (0.9, 1.1)}, samples=5, relative=False)
    np.testing.assert_allclose(absolute.uncertainty.variants_frame()["Je"],
                               [0.92, 0.96, 1.0, 1.04, 1.08])


def test_quadrotor_controller_keeps_the_nominal_model():
    """Backstepping cancels its model: on a heavier plant it does not know the mass."""
    problem = quadrotor_backstepping(horizon=10.0)
    rp = problem.robust({"m": (1.2, 1.3)}, samples=2, aggregate="mean")
    K = np.full((1, 12), 10.0)
    heavier = [quadrotor_backstepping(horizon=10.0, params=QuadrotorParams(m=m))
               for m in rp.uncertainty.variants_frame()["m"]]
    knows_mass = np.mean([p.evaluate(K)["cost"][0] for p in heavier])
    ours = rp.evaluate(K)["cost"][0]
    assert ours > 1.5 * knows_mass  # z lags behind when the feed-forward m g is too small
    assert rp.evaluate(K)["cost_nominal"][0] == pytest.approx(problem.evaluate(K)["cost"][0],
                                                              rel=1e-12)


def test_trajectories_of_the_variants():
    problem = helicopter_pid(horizon=5.0)
    rp = problem.robust({"Jp": (0.5, 2.0)}, samples=3)
    K = _gains(problem, 2, seed=3)
    tr = rp.simulate_variants(K)
    assert tr.outputs.shape[0] == 2 * 3
    u = rp.uncertainty
    for i in range(2):
        for j in range(3):
            params = HelicopterParams(**dict(zip(u.names, u.variants[j], strict=True)))
            ref = helicopter_pid(horizon=5.0, params=params).simulate(K[i:i + 1])
            np.testing.assert_array_equal(tr.outputs[i * 3 + j], ref.outputs[0])
    np.testing.assert_array_equal(rp.simulate(K).outputs, problem.simulate(K).outputs)
    with pytest.raises(ValueError, match="has no plant variants; make one with"):
        problem.simulate_variants(K)


def test_search_constraints_and_report(tmp_path):
    rp = helicopter_pid(horizon=10.0).robust({"Je": (0.8, 1.2)}, samples=4)
    result = search(rp, "sequd", 40, seed=1, constraints=["overshoot_pit<=20"])
    assert len(result.runs) == 40
    for col in ROBUST_COLUMNS:
        assert col in result.runs
    feasible = result.runs[result.runs["feasible"]]
    assert (feasible["overshoot_pit"] <= 20).all()
    assert (result.runs["cost_worst"] >= result.runs["cost"] - 1e-12).all()
    path = result.to_csv(tmp_path / "robust.csv")
    back = read_report(path)
    assert back.info["uncertain"] == {"Je": [0.8, 1.2]}
    assert back.info["samples"] == 4
    assert back.info["aggregate"] == "worst"
    assert back.info["relative"] is True
    assert back.info["problem_options"]["uncertain"] == {"Je": [0.8, 1.2]}
    pd.testing.assert_frame_equal(back.runs, result.runs, check_dtype=False)


def test_robust_problem_runs_on_an_executor():
    rp = helicopter_pid(horizon=5.0).robust({"Kf": (0.9, 1.1)}, samples=3, aggregate=0.5)
    back = pickle.loads(pickle.dumps(rp._evaluate))
    K = _gains(rp, 6, seed=5)
    pd.testing.assert_frame_equal(back(K), rp.evaluate(K))
    spawn = multiprocessing.get_context("spawn")  # fork after numba's OpenMP is unsafe
    with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as pool:
        on_pool = search(rp, "ud", 13, executor=pool, chunk=5)
    here = search(rp, "ud", 13)
    pd.testing.assert_frame_equal(on_pool.runs, here.runs)


def test_deterministic():
    a = helicopter_pid().robust(UNCERTAIN, samples=9)
    b = helicopter_pid().robust(UNCERTAIN, samples=9)
    np.testing.assert_array_equal(a.uncertainty.variants, b.uncertainty.variants)


@pytest.mark.parametrize(("uncertain", "kwargs", "message"), [
    ({"Jx": (0.8, 1.2)}, {}, "uncertain names an unknown plant parameter 'Jx'; the "
                              "parameters are Kf, La, Je, Jp, g, m, Lh"),
    ({"Je": (1.2, 0.8)}, {}, "uncertain['Je'] must be (low, high) factors of the nominal "
                             "value with 0 < low < high, got (1.2, 0.8)"),
    ({"Je": (1.0, 1.0)}, {}, "with 0 < low < high, got (1, 1)"),
    ({"Je": (0.0, 1.0)}, {}, "with 0 < low < high, got (0, 1)"),
    ({"Je": (-1.0, 1.0)}, {"relative": False}, "(low, high) values with 0 < low < high"),
    ({"Je": (0.8,)}, {}, "uncertain['Je'] must be a pair (low, high) of numbers, got (0.8,)"),
    ({"Je": "ab"}, {}, "uncertain['Je'] must be a pair (low, high) of numbers"),
    ({"Je": (0.8, float("nan"))}, {}, "must be a pair (low, high) of numbers"),
    ({}, {}, "uncertain must map one or more plant parameters"),
    ([("Je", (0.8, 1.2))], {}, "uncertain must map one or more plant parameters"),
    ({"Je": (0.8, 1.2)}, {"samples": 1}, "samples must be >= 2, got 1"),
    ({"Je": (0.8, 1.2)}, {"samples": 2.5}, "samples must be an integer"),
    ({"Je": (0.8, 1.2)}, {"aggregate": "median"},
     "aggregate must be 'mean', 'worst' or a quantile in (0, 1), got 'median'"),
    ({"Je": (0.8, 1.2)}, {"aggregate": 1.0}, "a quantile in (0, 1), got 1.0"),
    ({"Je": (0.8, 1.2)}, {"aggregate": 0}, "a quantile in (0, 1), got 0"),
    ({"Je": (0.8, 1.2)}, {"aggregate": True}, "a quantile in (0, 1), got True"),
    ({"Je": (0.8, 1.2)}, {"relative": "yes"}, "relative must be True or False"),
])
def test_bad_input(uncertain, kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        helicopter_pid().robust(uncertain, **kwargs)


def test_only_nominal_problems_on_the_compiled_simulator():
    rp = helicopter_pid().robust({"Je": (0.8, 1.2)})
    with pytest.raises(ValueError, match="is already robust; make a robust problem from"):
        rp.robust({"Kf": (0.9, 1.1)})
    f = Problem.from_function(lambda k: float(k @ k), ParameterSpace([Factor("a", -1, 1)]))
    with pytest.raises(ValueError, match="'function' has no plant parameters to vary"):
        f.robust({"a": (0.9, 1.1)})
    with pytest.raises(ValueError, match="problem must be a udviz Problem, got dict"):
        robust({}, {"Je": (0.8, 1.2)})


@pytest.mark.parametrize("method", ["ud", "sequd", "cmaes", "nelder-mead", "tpe", "cobyqa",
                                    "optuna-cmaes", "ga", "random", "lhs", "sobol", "de"])
def test_every_search_method_takes_a_robust_problem(method):
    from udviz.search import method_spec

    if method in ("tpe", "optuna-cmaes"):
        pytest.importorskip("optuna")
    rp = helicopter_pid(horizon=4.0).robust({"Je": (0.8, 1.2)}, samples=3)
    size = 31 if method_spec(method).size == "n" else 30
    options = {"population": 10} if method == "ga" else {}
    result = search(rp, method, size, seed=2, constraints=["overshoot_pit<=50"], **options)
    assert len(result.runs) == size
    best = result.best
    again = rp.evaluate(np.array([[best[g] for g in rp.space.names]]))
    assert again["cost"][0] == pytest.approx(best["cost"], rel=1e-12)
    assert result.info["uncertain"] == {"Je": [0.8, 1.2]}


# ---------------------------------------------------------------- limits and labels



def raises(message):
    return pytest.raises(ValueError, match=re.escape(message))


def test_samples_beyond_the_design_limit_name_samples():
    with raises(f"samples must be <= {MAX_RUNS} (udviz.design.MAX_RUNS, the largest uniform "
                "design of plant variants), got 1000000"):
        helicopter_pid().robust({"Je": (0.8, 1.2)}, samples=10**6)


@pytest.mark.parametrize("rng", [{0.8, 1.2}, {0.8: 1.2}, "ab", np.array([[0.8, 1.2]]),
                                 (0.8, 1.0, 1.2)])
def test_uncertain_range_must_be_an_ordered_pair(rng):
    with raises(f"uncertain['Je'] must be a pair (low, high) of numbers, got {rng!r} "
                f"({type(rng).__name__}); a tuple, list, 1-D array or pandas Series of two "
                "numbers is allowed"):
        helicopter_pid().robust({"Je": rng})


@pytest.mark.parametrize("rng", [(0.8, 1.2), [0.8, 1.2], np.array([0.8, 1.2]),
                                 pd.Series([0.8, 1.2], index=["low", "high"])])
def test_uncertain_range_of_any_ordered_pair_kind(rng):
    p = helicopter_pid(horizon=1.0).robust({"Je": rng}, samples=2)
    assert p.uncertainty.ranges == {"Je": (0.8, 1.2)}


@pytest.fixture(scope="module")
def small():
    rp = helicopter_pid(horizon=1.0).robust({"Je": (0.8, 1.2)}, samples=3)
    K = rp.space.scale([[0.5] * rp.space.s, [0.4] * rp.space.s])
    return rp, K


def test_holdout_caps_the_runs(small):
    rp, K = small
    with raises(f"plants must be <= {MAX_HOLDOUT_RUNS // 2 - 1} for 2 gain vectors: holdout "
                "simulates len(K) * (plants + 1) runs (the nominal plant too), at most "
                f"MAX_HOLDOUT_RUNS = {MAX_HOLDOUT_RUNS}; got plants=1000000000"):
        holdout(rp, K, plants=10**9)
    with raises("plants must be <= 499999 for 2 gain vectors"):
        holdout(rp, K, plants=500_000)


@pytest.mark.parametrize(("labels", "message"), [
    ("ab", "labels must be a sequence of 2 distinct strings, one per gain vector, got 'ab' "
           "(str)"),
    ({"a", "b"}, "labels must be a sequence of 2 distinct strings, one per gain vector"),
    (["x", "x"], "labels must be 2 distinct names, one per gain vector, got ['x', 'x']"),
    ([1, 2], "labels must be a sequence of 2 distinct strings, one per gain vector, got "
             "[1, 2]: 1 is a int"),
    (["a", None], "got ['a', None]: None is a NoneType"),
    (["a"], "labels must be 2 distinct names, one per gain vector, got ['a']"),
])
def test_holdout_labels(small, labels, message):
    rp, K = small
    with raises(message):
        holdout(rp, K, plants=2, labels=labels)


def test_holdout_with_good_labels(small):
    rp, K = small
    frame = holdout(rp, K, plants=2, labels=("best", "second"))
    assert frame.index.tolist() == ["best", "second"]
    assert holdout(rp, K, plants=2).index.tolist() == ["0", "1"]


# ------------------------------------------------- quantiles of rows holding inf (diverged)

INF = math.inf
NAN = math.nan


@pytest.mark.parametrize(("row", "q", "expected"), [
    ([1.0, 2.0, 3.0, INF, INF], 0.5, 3.0),   # 2 of 5 diverged: the median is a finite run
    ([1.0, 2.0, INF, INF, INF], 0.5, INF),   # 3 of 5: inf (np.quantile gave NaN)
    ([1.0, 3.0, 5.0, INF], 0.5, 4.0),
    ([1.0, 3.0, INF, INF], 0.5, INF),        # the midpoint of 3 and inf
    ([1.0, 2.0, 3.0, INF, INF], 0.25, 2.0),
    ([INF, INF, INF], 0.95, INF),
    ([1.0, NAN, INF], 0.5, NAN),             # NaN stays NaN
    ([4.0, 1.0, 3.0, 2.0, 5.0], 0.75, 4.0),
])
def test_quantile_of_rows_with_inf(row, q, expected):
    got = _quantile(np.array([row]), q)
    assert got.shape == (1,)
    if math.isnan(expected):
        assert math.isnan(got[0])
    else:
        assert got[0] == expected


def test_quantile_matches_numpy_on_finite_rows():
    X = np.random.default_rng(3).uniform(size=(7, 11))
    np.testing.assert_array_equal(_quantile(X, 0.9), np.quantile(X, 0.9, axis=1))


def test_quantile_aggregate_of_inf_columns_is_inf(small):
    # a settling time is inf on a variant that never settles; a quantile over them was NaN
    rp, _ = small
    ev = RobustEvaluator(rp._evaluate.base, rp._evaluate.variants, 0.9)
    got = ev._reduce(np.array([[1.0, INF, INF], [1.0, 2.0, 3.0], [1.0, 2.0, INF]]))
    assert got.tolist() == [INF, 2.8, INF]


def test_holdout_median_and_p95_are_inf_not_nan_when_plants_diverge():
    p = helicopter_pid(horizon=2.0, strict=False)
    rp = p.robust({"Je": (0.1, 3.0)}, samples=4)
    K = np.array([[199.9, 1098.6, 94.4, 908.6, 375.0, 43.3],   # diverges on 8 of 100
                  [827.6, 600.4, 46.3, 586.1, 255.4, 15.9],    # on 3 of 100
                  [47.5, 634.3, 275.6, 74.8, 769.6, 102.3]])   # on every plant
    h = holdout(rp, K, plants=100)
    assert h["diverged"].tolist() == [0.08, 0.03, 1.0]
    assert h["worst"].tolist() == [INF, INF, INF]
    # more than 5 % diverged: p95 is inf (np.quantile interpolated inf - inf into NaN)
    assert h["p95"].tolist()[0] == INF and h["p95"].tolist()[2] == INF
    assert math.isfinite(h["p95"].iloc[1])
    # more than half diverged: the median is inf; fewer: a finite cost
    assert h["median"].iloc[2] == INF
    assert math.isfinite(h["median"].iloc[0]) and math.isfinite(h["median"].iloc[1])
    assert not h.isna().any().any()


# ---------------------------------------------------------------------- parse_aggregate

@pytest.mark.parametrize("text", [" 0.9", "0.9 ", "0.9_9", "0_5", "\t0.5", "mean ",
                                  "Worst", ""])
def test_parse_aggregate_refuses_strings_reports_would_not_write(text):
    # float() accepted " 0.9" and "0.9_9"
    with raises(f"aggregate must be 'mean', 'worst' or a quantile in (0, 1), got {text!r}"):
        parse_aggregate(text)


@pytest.mark.parametrize(("text", "shown"), [("nan", "nan"), ("1", "1.0"), ("0", "0.0")])
def test_parse_aggregate_refuses_numbers_outside_the_interval(text, shown):
    with raises(f"aggregate must be 'mean', 'worst' or a quantile in (0, 1), got {shown}"):
        parse_aggregate(text)


@pytest.mark.parametrize(("value", "expected"), [
    ("0.9", 0.9), ("mean", "mean"), ("worst", "worst"), (0.25, 0.25), ("5e-1", 0.5),
    (np.float32(0.5), 0.5),
])
def test_parse_aggregate_reads(value, expected):
    got = parse_aggregate(value)
    assert got == expected and type(got) is type(expected)


@pytest.mark.parametrize("value", [True, 0.0, 1.0, math.nan, None, 2])
def test_parse_aggregate_refuses_values(value):
    with raises(f"aggregate must be 'mean', 'worst' or a quantile in (0, 1), got {value!r}"):
        parse_aggregate(value)


def test_parse_aggregate_and_holdout_limit_are_exported():
    import udviz.problems

    assert udviz.problems.parse_aggregate is parse_aggregate_here
    assert udviz.problems.MAX_HOLDOUT_RUNS == 1_000_000
    assert {"parse_aggregate", "MAX_HOLDOUT_RUNS"} <= set(udviz.problems.__all__)


# ---------------------------------------------------------------------- simulate_variants

def test_simulate_variants_beyond_the_trajectory_limit_names_samples():
    rp = helicopter_pid(horizon=1.0).robust({"Je": (0.8, 1.2)}, samples=400)
    K = rp.space.scale([[0.5] * rp.space.s] * 3)
    with raises(f"K has 3 gain vectors and the problem samples = 400 plant variants: "
                f"simulate_variants keeps len(K) * samples = 1200 trajectories, at most "
                f"{MAX_VARIANT_TRAJECTORIES}; pass at most 2 gain vectors at a time"):
        rp.simulate_variants(K)
    assert rp.simulate_variants(K[:2]).diverged.shape == (800,)


def test_simulate_variants_when_samples_alone_exceed_the_limit():
    rp = helicopter_pid(horizon=1.0).robust({"Je": (0.8, 1.2)}, samples=1001)
    K = rp.space.scale([[0.5] * rp.space.s])
    with raises("K has 1 gain vector and the problem samples = 1001 plant variants: "
                "simulate_variants keeps len(K) * samples = 1001 trajectories, at most "
                "1000; make the problem with fewer samples"):
        rp.simulate_variants(K)


def test_holdout_labels_from_a_series(small):
    rp, K = small
    frame = holdout(rp, K, plants=2, labels=pd.Series(["best", "second"]))
    assert frame.index.tolist() == ["best", "second"]
