"""influence, main_effects and pareto_front against independent references (scipy, numpy,
brute force), and SearchResult.influence / .pareto / .metric_columns on real searches."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from udviz import Factor, ParameterSpace, Problem
from udviz.problems import problem_spec
from udviz.search import search
from udviz.search.analysis import influence, main_effects, pareto_front


def brute_front(x, y) -> np.ndarray:
    """O(n^2) reference: finite points that no other finite point dominates (minimising)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    out = np.zeros(len(x), dtype=bool)
    for i in np.flatnonzero(ok):
        dominated = False
        for j in np.flatnonzero(ok):
            if (x[j] <= x[i] and y[j] <= y[i]) and (x[j] < x[i] or y[j] < y[i]):
                dominated = True
                break
        out[i] = not dominated
    return out


def two_gain_runs(m: int, seed: int, z) -> pd.DataFrame:
    """``m`` runs of gains a, b uniform on [0, 1] with cost 10 ** z(a, b)."""
    rng = np.random.default_rng(seed)
    runs = pd.DataFrame({"a": rng.uniform(0, 1, m), "b": rng.uniform(0, 1, m)})
    runs["cost"] = 10.0 ** z(runs["a"].to_numpy(), runs["b"].to_numpy())
    return runs


def rank_bins(x: np.ndarray, k: int) -> np.ndarray:
    """Equal-count bins by rank for data without ties: floor(rank * k / N)."""
    assert len(np.unique(x)) == len(x)
    rank = stats.rankdata(x).astype(int) - 1  # 0 .. N-1
    return (rank * k) // len(x)


def epsilon_squared(z: np.ndarray, groups: np.ndarray) -> float:
    """Epsilon squared from scipy's one-way ANOVA F: (k-1)(F-1) / (F(k-1) + N - k)."""
    labels = np.unique(groups)
    f = stats.f_oneway(*[z[groups == g] for g in labels]).statistic
    k, n = len(labels), len(z)
    return (k - 1) * (f - 1) / (f * (k - 1) + n - k)


# -- pareto_front -------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_pareto_front_matches_brute_force_on_random_data_with_ties(seed):
    rng = np.random.default_rng(seed)
    if seed % 2:  # integers: many ties in x, in y and whole duplicate points
        x = rng.integers(0, 6, 60).astype(float)
        y = rng.integers(0, 6, 60).astype(float)
    else:
        x = rng.normal(size=60)
        y = rng.normal(size=60)
        x[10:15], y[10:15] = x[0], y[0]  # duplicates of one point
        x[20:23] = x[1]  # ties in x only
        y[30:33] = y[2]  # ties in y only
    front = pareto_front(x, y)
    assert front.dtype == bool and front.shape == (60,)
    np.testing.assert_array_equal(front, brute_front(x, y))
    assert front.any()


def test_pareto_front_keeps_every_copy_of_an_equal_front_point():
    x = [1.0, 1.0, 2.0, 0.5, 1.0]
    y = [1.0, 1.0, 0.5, 2.0, 1.5]
    np.testing.assert_array_equal(pareto_front(x, y), [True, True, True, True, False])


@pytest.mark.parametrize("seed", range(3))
def test_pareto_front_never_holds_a_non_finite_point(seed):
    rng = np.random.default_rng(100 + seed)
    x = rng.integers(0, 8, 50).astype(float)
    y = rng.integers(0, 8, 50).astype(float)
    bad = rng.choice(50, 12, replace=False)
    x[bad[:4]] = np.nan
    y[bad[4:8]] = np.inf
    x[bad[8:10]] = -np.inf  # would beat everything if it counted
    y[bad[10:]] = -np.inf
    front = pareto_front(x, y)
    assert not front[bad].any()
    np.testing.assert_array_equal(front, brute_front(x, y))
    assert front.any()


def test_pareto_front_of_all_non_finite_and_of_nothing():
    assert pareto_front([np.nan, np.inf], [1.0, 2.0]).tolist() == [False, False]
    empty = pareto_front([], [])
    assert empty.dtype == bool and empty.shape == (0,)


def test_pareto_front_docstring_example_and_integer_input():
    assert pareto_front([1, 2, 3, 2], [3, 1, 0, 2]).tolist() == [True, True, True, False]
    x = np.array([3, 1, 2], dtype=np.int32)
    y = np.array([1, 3, 2], dtype=np.int64)
    assert pareto_front(x, y).tolist() == [True, True, True]
    assert pareto_front(pd.Series([2.0, 1.0]), pd.Series([2.0, 1.0])).tolist() == [False, True]


def test_pareto_front_compares_large_integers_exactly():
    x = np.array([2**53, 2**53 + 1], dtype=np.int64)
    y = np.array([1, 0], dtype=np.int64)
    # neither beats the other: the first has the smaller x, the second the smaller y
    assert pareto_front(x, y).tolist() == [True, True]


def test_pareto_front_refuses_bad_input_naming_x_or_y():
    with pytest.raises(ValueError, match=re.escape(
            "x must be a 1-D array of real numbers, got shape (2, 2) and dtype float64")):
        pareto_front(np.ones((2, 2)), np.ones(4))
    with pytest.raises(ValueError, match=re.escape(
            "y must be a 1-D array of real numbers, got shape (2,) and dtype <U1")):
        pareto_front([1.0, 2.0], ["a", "b"])
    with pytest.raises(ValueError, match=r"^x must be a 1-D array of real numbers, got "
                                         r"shape \(\) "):
        pareto_front(3.0, [3.0])
    with pytest.raises(ValueError, match=r"^y must be a 1-D array of real numbers"):
        pareto_front([1.0], [1 + 2j])
    with pytest.raises(ValueError, match=r"^x must be a 1-D array of real numbers"):
        pareto_front([True, False], [1.0, 2.0])
    with pytest.raises(ValueError, match=re.escape(
            "x and y must have one length, got 3 and 2")):
        pareto_front([1.0, 2.0, 3.0], [1.0, 2.0])


# -- influence, method="src" --------------------------------------------------------------


def test_src_of_one_gain_is_the_pearson_correlation_of_log_cost():
    rng = np.random.default_rng(1)
    kp = rng.uniform(1, 5, 80)
    cost = 10 ** (0.3 * kp + rng.normal(0, 0.4, 80))
    runs = pd.DataFrame({"kp": kp, "cost": cost})
    out = influence(runs, ["kp"], method="src")
    r = stats.pearsonr(kp, np.log10(cost)).statistic
    assert out["influence"].iloc[0] == pytest.approx(r, rel=1e-10)
    assert out.attrs["r2"] == pytest.approx(r**2, rel=1e-10)
    fit = stats.linregress(kp, np.log10(cost))
    assert out.attrs["r2"] == pytest.approx(fit.rvalue**2, rel=1e-10)
    assert out["direction"].iloc[0] == 1


def test_src_of_an_exactly_linear_log_cost():
    a1, a2, c = 2.0, -0.5, 0.7
    runs = two_gain_runs(50, 2, lambda a, b: a1 * a + a2 * b + c)
    z = a1 * runs["a"] + a2 * runs["b"] + c
    out = influence(runs, ["a", "b"], method="src").set_index("gain")
    expected = {"a": a1 * np.std(runs["a"]) / np.std(z), "b": a2 * np.std(runs["b"]) / np.std(z)}
    for g, v in expected.items():
        assert out.loc[g, "influence"] == pytest.approx(v, rel=1e-9)
    assert out.attrs["r2"] == pytest.approx(1.0, abs=1e-12)
    assert out.loc["a", "direction"] == 1 and out.loc["b", "direction"] == -1
    assert out.attrs["method"] == "src" and "bins" not in out.attrs


def test_src_of_noisy_data_matches_least_squares_with_an_intercept():
    rng = np.random.default_rng(3)
    m = 120
    X = np.column_stack([rng.uniform(0, 10, m), rng.uniform(-1, 1, m), rng.uniform(5, 6, m)])
    z = 0.1 * X[:, 0] - 0.8 * X[:, 1] + 1.5 * X[:, 2] + rng.normal(0, 0.5, m)
    runs = pd.DataFrame(X, columns=["p", "i", "d"]).assign(cost=10**z)
    design = np.column_stack([np.ones(m), X])
    coef, *_ = np.linalg.lstsq(design, z, rcond=None)
    src = coef[1:] * X.std(axis=0) / z.std()
    r2 = 1 - ((z - design @ coef) ** 2).sum() / ((z - z.mean()) ** 2).sum()
    out = influence(runs, ["p", "i", "d"], method="src")
    got = out.set_index("gain").loc[["p", "i", "d"], "influence"].to_numpy()
    np.testing.assert_allclose(got, src, rtol=1e-9)
    assert out.attrs["r2"] == pytest.approx(r2, rel=1e-9)
    # most influential first: by |SRC|
    assert out["gain"].tolist() == [["p", "i", "d"][j] for j in np.argsort(-np.abs(src))]
    assert out["rank"].tolist() == [1, 2, 3]


def test_src_of_a_constant_gain_is_zero_with_no_direction():
    runs = two_gain_runs(30, 4, lambda a, b: a).assign(b=2.5)
    out = influence(runs, ["a", "b"], method="src").set_index("gain")
    assert out.loc["b", "influence"] == 0 and out.loc["b", "direction"] == 0
    assert out.loc["a", "influence"] == pytest.approx(1.0)


# -- influence, method="main_effect" -------------------------------------------------------


@pytest.mark.parametrize(("m", "k"), [(200, 7), (120, 10), (45, 2)])
def test_main_effect_is_epsilon_squared_of_scipy_anova_on_rank_bins(m, k):
    runs = two_gain_runs(m, m, lambda a, b: np.sin(3 * a) + 0.3 * b
                         + np.random.default_rng(m).normal(0, 0.3, len(a)))
    z = np.log10(runs["cost"].to_numpy())
    out = influence(runs, ["a", "b"], bins=k).set_index("gain")
    assert out.attrs["bins"] == k
    for g in ("a", "b"):
        x = runs[g].to_numpy()
        assert out.loc[g, "influence"] == pytest.approx(
            epsilon_squared(z, rank_bins(x, k)), rel=1e-9, abs=1e-12)


def test_main_effect_keeps_tied_gains_in_one_bin():
    rng = np.random.default_rng(5)
    a = np.repeat([0.0, 1.0, 2.0, 3.0], 25)
    z = 0.2 * (a - 1.4) ** 2 + rng.normal(0, 0.2, 100)
    runs = pd.DataFrame({"a": a, "cost": 10**z})
    out = influence(runs, ["a"], bins=10)
    # 4 tie groups, each one bin: the ANOVA over the gain's values
    assert out["influence"].iloc[0] == pytest.approx(epsilon_squared(z, a), rel=1e-9)
    counts = main_effects(runs, ["a"], bins=10)["a"]["count"].tolist()
    assert counts == [25, 25, 25, 25]


def test_a_bowl_has_a_large_main_effect_but_a_src_near_zero():
    # an optimum inside the range: what the main effect sees and a line misses
    runs = two_gain_runs(400, 6, lambda a, b: (a - 0.5) ** 2)
    me = influence(runs, ["a", "b"]).set_index("gain")
    src = influence(runs, ["a", "b"], method="src")
    assert me.loc["a", "influence"] > 0.9
    assert abs(me.loc["b", "influence"]) < 0.05
    assert abs(src.set_index("gain").loc["a", "influence"]) < 0.1
    assert src.attrs["r2"] < 0.05


def test_a_gain_without_effect_has_a_main_effect_near_zero():
    rng = np.random.default_rng(7)
    runs = two_gain_runs(400, 7, lambda a, b: 2 * a + rng.normal(0, 0.5, len(a)))
    out = influence(runs, ["a", "b"]).set_index("gain")
    assert abs(out.loc["b", "influence"]) < 0.05
    assert out.loc["a", "influence"] > 0.5
    assert out.attrs["bins"] == 10  # round(sqrt(400)) = 20, at most 10


def test_main_effect_ranking_rank_and_direction():
    rng = np.random.default_rng(8)
    m = 300
    X = rng.uniform(0, 1, (m, 4))
    z = -3 * X[:, 2] + 1.5 * X[:, 0] + 0.5 * (X[:, 3] - 0.3) ** 2 + rng.normal(0, 0.2, m)
    names = ["w", "x", "y", "v"]
    runs = pd.DataFrame(X, columns=names).assign(cost=10**z)
    out = influence(runs, names, bins=8)
    ref = {g: epsilon_squared(z, rank_bins(X[:, j], 8)) for j, g in enumerate(names)}
    assert out["gain"].tolist() == sorted(names, key=lambda g: -ref[g])
    assert out["gain"].iloc[0] == "y" and out["gain"].iloc[1] == "w"
    assert out["rank"].tolist() == [1, 2, 3, 4]
    assert list(out.columns) == ["gain", "influence", "direction", "rank"]
    assert out["influence"].is_monotonic_decreasing
    for _, row in out.iterrows():
        j = names.index(row["gain"])
        slope = stats.linregress(X[:, j], z).slope
        assert row["direction"] == np.sign(slope)
    assert out.set_index("gain").loc["y", "direction"] == -1
    assert out.set_index("gain").loc["w", "direction"] == 1


def test_influence_attrs_and_default_bins():
    runs = two_gain_runs(28, 9, lambda a, b: a + b)
    out = influence(runs, ["a", "b"])
    assert out.attrs["bins"] == 5  # round(sqrt(28))
    assert out.attrs["method"] == "main_effect"
    assert out.attrs["column"] == "cost" and out.attrs["log"] is True
    assert out.attrs["runs_used"] == 28
    assert "main effect" in out.attrs["what"]
    assert influence(runs.iloc[:3], ["a", "b"]).attrs["bins"] == 2


# -- which rows are used ------------------------------------------------------------------


def test_log_drops_non_positive_and_diverged_rows():
    runs = two_gain_runs(60, 10, lambda a, b: a - 2 * b)
    runs.loc[[0, 5], "cost"] = np.inf  # diverged
    runs.loc[7, "cost"] = np.nan
    runs.loc[[11, 12], "cost"] = 0.0
    runs.loc[20, "cost"] = -3.0
    runs.loc[30, "a"] = np.nan  # a gain that is not a number
    keep = np.ones(60, dtype=bool)
    keep[[0, 5, 7, 11, 12, 20, 30]] = False
    kept = runs[keep]
    z = np.log10(kept["cost"].to_numpy())
    for method in ("main_effect", "src"):
        out = influence(runs, ["a", "b"], method=method)
        assert out.attrs["runs_used"] == 53
    src = influence(runs, ["a", "b"], method="src").set_index("gain")
    std = {g: np.std(kept[g]) for g in "ab"}
    assert src.loc["a", "influence"] == pytest.approx(std["a"] / np.std(z), rel=1e-9)
    assert src.loc["b", "influence"] == pytest.approx(-2 * std["b"] / np.std(z), rel=1e-9)
    me = influence(runs, ["a", "b"], bins=5).set_index("gain")
    assert me.loc["b", "influence"] == pytest.approx(
        epsilon_squared(z, rank_bins(kept["b"].to_numpy(), 5)), rel=1e-9)


def test_log_false_uses_the_raw_values_negative_ones_included():
    rng = np.random.default_rng(11)
    a = rng.uniform(-1, 1, 40)
    runs = pd.DataFrame({"a": a, "b": rng.uniform(0, 1, 40), "margin": 3 * a - 1})
    runs.loc[3, "margin"] = -np.inf  # non-finite: still left out
    out = influence(runs, ["a", "b"], column="margin", method="src", log=False)
    assert out.attrs["runs_used"] == 39 and out.attrs["log"] is False
    assert out.attrs["column"] == "margin"
    assert out.set_index("gain").loc["a", "influence"] == pytest.approx(1.0)
    assert out.attrs["r2"] == pytest.approx(1.0)
    keep = np.arange(40) != 3
    me = influence(runs, ["a", "b"], column="margin", log=False, bins=3).set_index("gain")
    z = runs["margin"].to_numpy()[keep]
    assert me.loc["b", "influence"] == pytest.approx(
        epsilon_squared(z, rank_bins(runs["b"].to_numpy()[keep], 3)), rel=1e-9)
    positive = int((runs["margin"] > 0).sum())
    assert 4 <= positive < 39
    logged = influence(runs, ["a", "b"], column="margin", method="src")
    assert logged.attrs["runs_used"] == positive


# -- main_effects -------------------------------------------------------------------------


@pytest.mark.parametrize("k", [2, 5, 8, 10])
def test_main_effects_are_the_means_of_equal_count_chunks(k):
    runs = two_gain_runs(83, 12, lambda a, b: np.cos(4 * a) - b)
    runs.loc[[2, 40], "cost"] = np.inf
    runs.loc[9, "cost"] = 0.0
    kept = runs[np.isfinite(runs["cost"]) & (runs["cost"] > 0)]
    assert len(kept) == 80 and len(kept) % k == 0  # equal chunks
    out = main_effects(runs, ["a", "b"], bins=k)
    assert set(out) == {"a", "b"}
    for g in ("a", "b"):
        order = np.argsort(kept[g].to_numpy())
        xs = np.array_split(kept[g].to_numpy()[order], k)
        zs = np.array_split(np.log10(kept["cost"].to_numpy())[order], k)
        table = out[g]
        assert list(table.columns) == ["x", "mean", "count"]
        np.testing.assert_allclose(table["x"], [c.mean() for c in xs], rtol=1e-12)
        np.testing.assert_allclose(table["mean"], [c.mean() for c in zs], rtol=1e-12)
        assert table["count"].tolist() == [80 // k] * k
        assert table["count"].sum() == len(kept)


def test_main_effects_with_log_false_and_with_no_usable_row():
    runs = pd.DataFrame({"a": [1.0, 2.0, 3.0, 4.0], "cost": [-1.0, 5.0, -3.0, 7.0]})
    table = main_effects(runs, ["a"], log=False, bins=2)["a"]
    assert table["mean"].tolist() == [2.0, 2.0]
    assert table["x"].tolist() == [1.5, 3.5]
    runs["cost"] = [0.0, -1.0, np.inf, np.nan]
    empty = main_effects(runs, ["a"])["a"]
    assert len(empty) == 0 and list(empty.columns) == ["x", "mean", "count"]


def test_main_effects_bin_means_reproduce_the_main_effect():
    runs = two_gain_runs(90, 13, lambda a, b: (a - 0.3) ** 2 + 0.1 * b)
    z = np.log10(runs["cost"].to_numpy())
    table = main_effects(runs, ["a"], bins=9)["a"]
    between = (table["count"] * (table["mean"] - z.mean()) ** 2).sum()
    total = ((z - z.mean()) ** 2).sum()
    eps2 = (between - 8 * (total - between) / (90 - 9)) / total
    got = influence(runs, ["a", "b"], bins=9).set_index("gain").loc["a", "influence"]
    assert got == pytest.approx(eps2, rel=1e-9)


# -- errors -------------------------------------------------------------------------------


def test_influence_refuses_bad_arguments_by_name():
    runs = two_gain_runs(20, 14, lambda a, b: a)
    with pytest.raises(ValueError, match=re.escape(
            "method must be one of 'main_effect', 'src', got 'sobol'")):
        influence(runs, ["a", "b"], method="sobol")
    with pytest.raises(ValueError, match=re.escape(
            "runs has no column 'itae'; it has a, b, cost")):
        influence(runs, ["a", "b"], column="itae")
    with pytest.raises(ValueError, match=re.escape("runs has no column 'c'; it has a, b, cost")):
        main_effects(runs, ["a", "c"])
    with pytest.raises(ValueError, match=re.escape(
            "bins must be at least 2 (or None: round(sqrt(runs)) in [2, 10]), got 1")):
        influence(runs, ["a", "b"], bins=1)
    with pytest.raises(ValueError, match="bins must be at least 2"):
        main_effects(runs, ["a", "b"], bins=0)
    with pytest.raises(TypeError, match=r"^runs must be a pandas DataFrame, got dict$"):
        influence(runs.to_dict("list"), ["a", "b"])
    with pytest.raises(TypeError, match=r"^runs must be a pandas DataFrame, got ndarray$"):
        main_effects(runs.to_numpy(), ["a", "b"])
    with pytest.raises(ValueError, match=re.escape(
            "gains must not repeat a name, got ['a', 'b', 'a']")):
        influence(runs, ["a", "b", "a"])
    with pytest.raises(ValueError, match=re.escape("column 'a' is one of the gains")):
        influence(runs, ["a", "b"], column="a")
    with pytest.raises(ValueError, match="gains must name at least one column of runs"):
        influence(runs, [])
    with pytest.raises(ValueError, match="log must be True or False, got 1"):
        influence(runs, ["a", "b"], log=1)


def test_influence_needs_enough_usable_rows():
    runs = two_gain_runs(4, 15, lambda a, b: a)
    with pytest.raises(ValueError, match=re.escape(
            "influence by src needs at least 4 runs with a finite positive cost, got 3")):
        influence(runs.iloc[:3], ["a", "b"], method="src")
    assert influence(runs, ["a", "b"], method="src").attrs["runs_used"] == 4
    runs.loc[[0, 1], "cost"] = [np.inf, -1.0]
    with pytest.raises(ValueError, match=re.escape(
            "influence by main_effect needs at least 3 runs with a finite positive cost, "
            "got 2")):
        influence(runs, ["a", "b"])
    with pytest.raises(ValueError, match=re.escape(
            "influence by main_effect needs at least 3 runs with a finite cost, got 2")):
        influence(runs.assign(cost=[np.nan, np.inf, 1.0, 2.0]), ["a", "b"], log=False)


# -- SearchResult -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def heli():
    return search(problem_spec("helicopter").make(), "ud", 31, seed=0)


@pytest.fixture(scope="module")
def heli_constrained():
    return search(problem_spec("helicopter").make(), "ud", 31, seed=0,
                  constraints=["overshoot_ele<=5"])


def test_search_result_pareto_is_the_brute_force_front(heli):
    runs = heli.runs
    assert runs["diverged"].any()  # the case that matters: NaN metrics of diverged runs
    front = heli.pareto("itae_ele", "overshoot_ele")
    expected = runs.index[brute_front(runs["itae_ele"], runs["overshoot_ele"])]
    assert sorted(front.index) == sorted(expected)
    assert len(front) >= 2
    assert not front["diverged"].any()
    assert front["itae_ele"].is_monotonic_increasing
    assert list(front.columns) == list(runs.columns)
    pd.testing.assert_frame_equal(front, runs.loc[front.index])


def test_search_result_pareto_of_feasible_runs_only(heli_constrained):
    r = heli_constrained
    runs = r.runs
    assert 0 < runs["feasible"].sum() < len(runs)
    front = r.pareto("itae_ele", "overshoot_ele", feasible_only=True)
    ok = runs[runs["feasible"]]
    expected = ok.index[brute_front(ok["itae_ele"], ok["overshoot_ele"])]
    assert sorted(front.index) == sorted(expected)
    assert front["feasible"].all() and (front["overshoot_ele"] <= 5).all()
    assert front["itae_ele"].is_monotonic_increasing
    # the best infeasible itae_ele (overshoot above 5) is on the unconstrained front only
    everything = r.pareto("itae_ele", "overshoot_ele")
    assert not everything["feasible"].all()
    assert set(front.index) != set(everything.index)


def test_search_result_pareto_refuses_a_bad_column(heli):
    with pytest.raises(ValueError, match=r"^x must be a column of runs, got 'nope'; the "
                                         r"metrics are cost, ise_ele, "):
        heli.pareto("nope", "cost")
    with pytest.raises(ValueError, match=r"^y must be a column of runs, got 3;"):
        heli.pareto("cost", 3)
    with pytest.raises(ValueError, match="feasible_only must be True or False"):
        heli.pareto("cost", "itae_ele", feasible_only="yes")


def test_search_result_metric_columns(heli):
    cols = heli.metric_columns()
    assert "cost" in cols and "itae_ele" in cols and "overshoot_pit" in cols
    for c in [*heli.gains, "run", "rank", "stage", "diverged", "feasible"]:
        assert c not in cols
    assert not any(c.startswith("level_") for c in cols)
    assert any(c.startswith("level_") for c in heli.runs.columns)
    expected = [c for c in heli.runs.columns if c == "cost" or c.endswith(("_ele", "_pit"))]
    assert cols == expected


def test_search_result_influence_is_influence_of_its_runs(heli):
    for method in ("main_effect", "src"):
        got = heli.influence(method=method)
        pd.testing.assert_frame_equal(got, influence(heli.runs, heli.gains, method=method))
        assert sorted(got["gain"]) == sorted(heli.gains)
        assert got.attrs["runs_used"] == int((~heli.runs["diverged"]).sum())
    src = heli.influence(method="src").set_index("gain")
    ok = ~heli.runs["diverged"].to_numpy()
    z = np.log10(heli.runs["cost"].to_numpy()[ok])
    X = heli.runs[heli.gains].to_numpy()[ok]
    design = np.column_stack([np.ones(len(z)), X])
    coef, *_ = np.linalg.lstsq(design, z, rcond=None)
    np.testing.assert_allclose(src.loc[heli.gains, "influence"],
                               coef[1:] * X.std(axis=0) / z.std(), rtol=1e-8)
    me = heli.influence(column="itae_ele", bins=4).set_index("gain")
    zi = np.log10(heli.runs["itae_ele"].to_numpy()[ok])
    for j, g in enumerate(heli.gains):
        assert me.loc[g, "influence"] == pytest.approx(
            epsilon_squared(zi, rank_bins(X[:, j], 4)), rel=1e-9)


def test_search_result_pareto_never_holds_a_diverged_run():
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1)])

    def f(K):
        a = K[:, 0]
        return {"cost": np.where(a > 0.6, np.inf, a + K[:, 1]), "m1": a, "m2": 1 - a}

    p = Problem.from_function(f, space, vectorized=True, name="split")
    r = search(p, "ud", 20, seed=0)
    assert r.runs["diverged"].any()
    front = r.pareto("m1", "m2")
    assert len(front) > 0
    assert not front["diverged"].any()
