import math

import numpy as np
import pandas as pd
import pytest
from scipy.stats import qmc

import udviz
from udviz.design import UniformDesign, max_factors, uniform_design
from udviz.design.optimize import optimize_table


def is_u_type(table):
    n = table.shape[0]
    return all(sorted(col) == list(range(1, n + 1)) for col in np.asarray(table).T)


def scipy_cd2sq(table):
    n = table.shape[0]
    return qmc.discrepancy((2 * np.asarray(table) - 1) / (2 * n), method="CD")


def test_reexported():
    assert udviz.uniform_design is uniform_design


@pytest.mark.parametrize("method", ["auto", "glp", "glp-loo", "optimized"])
def test_design_attributes(method):
    d = uniform_design(11, 3, method=method)
    assert isinstance(d, UniformDesign)
    assert d.table.shape == (11, 3) and d.table.dtype == np.int64
    assert is_u_type(d.table)
    np.testing.assert_allclose(d.points, (2 * d.table - 1) / 22)
    assert d.cd2_squared == pytest.approx(scipy_cd2sq(d.table), abs=1e-12)
    assert d.cd2 == pytest.approx(math.sqrt(d.cd2_squared))
    assert (d.generator is not None) == (method in ("glp", "glp-loo"))
    frame = d.to_frame()
    assert isinstance(frame, pd.DataFrame)
    assert list(frame.columns) == ["x1", "x2", "x3"] and frame.index[0] == 1
    np.testing.assert_array_equal(frame.to_numpy(), d.table)
    with pytest.raises(ValueError, match="read-only"):
        d.table[0, 0] = 5


def test_method_names_recorded():
    assert uniform_design(11, 3, method="glp").method == "glp"
    assert uniform_design(11, 3, method="glp-loo").method == "glp-loo"
    assert uniform_design(11, 3, method="optimized").method == "optimized"


@pytest.mark.parametrize(("n", "s"), [(13, 4), (40, 5), (120, 3)])
def test_optimized_never_worse_than_either_lattice(n, s):
    d = uniform_design(n, s, method="optimized")
    assert is_u_type(d.table)
    assert d.cd2_squared <= uniform_design(n, s, method="glp").cd2_squared
    assert d.cd2_squared <= uniform_design(n, s, method="glp-loo").cd2_squared
    assert d.cd2_squared == pytest.approx(scipy_cd2sq(d.table), rel=1e-10)


def test_optimized_is_deterministic_for_a_seed():
    a = uniform_design(37, 4, method="optimized", seed=3)
    b = uniform_design(37, 4, method="optimized", seed=3)
    c = uniform_design(37, 4, method="optimized", seed=4)
    np.testing.assert_array_equal(a.table, b.table)
    assert a.cd2_squared == b.cd2_squared
    assert not np.array_equal(a.table, c.table)


def test_optimizer_never_worse_than_a_poor_start():
    rng = np.random.default_rng(0)
    start = np.column_stack([rng.permutation(25) + 1 for _ in range(4)])
    res = optimize_table(start, iterations=2000, restarts=1, seed=1)
    assert res.start_cd2_squared == pytest.approx(scipy_cd2sq(start), rel=1e-12)
    assert res.cd2_squared < res.start_cd2_squared
    assert is_u_type(res.table)
    # A start that is already a local optimum for a pure descent stays as good.
    again = optimize_table(res.table, iterations=1, restarts=1, seed=2)
    assert again.cd2_squared <= res.cd2_squared + 1e-15


def test_time_budget_stops_the_schedule_early():
    full = uniform_design(400, 6, method="optimized")
    short = uniform_design(400, 6, method="optimized", time_budget=0.05)
    assert short.details["iterations"] < full.details["iterations"]
    assert is_u_type(short.table)
    assert short.cd2_squared <= short.details["start_cd2_squared"]


@pytest.mark.parametrize(("n", "s"), [(10, 3), (20, 4), (50, 5), (100, 6)])
def test_below_scipy_random_cd_latin_hypercube(n, s):
    ours = uniform_design(n, s, method="optimized").cd2_squared
    theirs = min(qmc.discrepancy(qmc.LatinHypercube(d=s, optimization="random-cd",
                                                    rng=seed).random(n), method="CD")
                 for seed in range(3))
    assert ours < theirs


def test_more_columns_than_a_lattice_gives():
    # phi(9) = 6, phi(10) = 4: seven columns need the optimiser.
    assert max_factors(9, "glp") == 6 and max_factors(9, "glp-loo") == 4
    d = uniform_design(9, 7, method="optimized")
    assert is_u_type(d.table) and d.details["start"] == "glp+random"
    assert len({tuple(c) for c in d.table.T}) == 7


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"n": 1, "s": 2}, r"n must be >= 2, got 1"),
    ({"n": 5.0, "s": 2}, r"n must be an integer, got 5.0"),
    ({"n": True, "s": 2}, r"n must be an integer"),
    ({"n": float("nan"), "s": 2}, r"n must be an integer"),
    ({"n": 10, "s": 0}, r"s must be >= 1, got 0"),
    ({"n": 10, "s": 2.5}, r"s must be an integer"),
    ({"n": 12, "s": 5, "method": "glp"}, r"s must be <= 4 for n = 12 with method='glp'"),
    ({"n": 12, "s": 13, "method": "glp-loo"}, r"s must be <= 12 for n = 12"),
    ({"n": 2, "s": 3}, r"s must be <= 2 for n = 2 with method='auto'"),
    ({"n": 10, "s": 2, "method": "lhs"}, r"method must be one of 'auto', 'glp'"),
    ({"n": 10, "s": 2, "seed": -1}, r"seed must be >= 0"),
    ({"n": 10, "s": 2, "time_budget": 0}, r"time_budget must be > 0"),
    ({"n": 10, "s": 2, "time_budget": float("inf")}, r"time_budget must be finite"),
    ({"n": 10**6, "s": 2}, r"n must be <= 5000"),
])
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        uniform_design(**kwargs)


def test_optimize_refuses_non_u_type():
    with pytest.raises(ValueError, match="U-type"):
        optimize_table(np.array([[1, 1], [1, 2], [3, 3]]))


def test_incremental_swap_updates_are_exact():
    # Drive the compiled threshold-accepting loop, then recompute from scratch with scipy:
    # the value it tracked through thousands of O(n) updates must agree.
    from udviz.design._kernels import level_kernels, ta_init, ta_run

    rng = np.random.default_rng(7)
    for n, s in [(9, 2), (31, 4), (150, 6)]:
        T = np.column_stack([rng.permutation(n) for _ in range(s)]).astype(np.int64)
        f, C = level_kernels(n)
        Tt = np.ascontiguousarray(T.T)
        P, Q = ta_init(Tt, f, C)
        start = scipy_cd2sq(T + 1)
        values = np.array([start, start])
        best = Tt.copy()
        thresholds = np.full(5, 1e9)  # accept every move
        ta_run(Tt, P, Q, C, 1.0 / C, f, thresholds, np.full(5, 4000), np.array([3], np.uint64),
               best, values)
        assert not np.array_equal(Tt, T.T)
        assert values[0] == pytest.approx(scipy_cd2sq(Tt.T + 1), abs=1e-12)
        assert values[1] == pytest.approx(scipy_cd2sq(best.T + 1), abs=1e-12)
        assert values[1] <= min(values[0], start) + 1e-15


def test_exact_iteration_count_and_schedule_stop():
    start = uniform_design(60, 3, method="glp").table
    assert optimize_table(start, iterations=150, restarts=2).iterations == 300
    assert optimize_table(start, iterations=7, restarts=1).iterations == 7
    # An enormous request stopped by the budget inside the schedule, not before it.
    res = optimize_table(start, iterations=10**9, restarts=1, time_budget=0.3)
    assert 0 < res.iterations < 10**9
    assert res.cd2_squared < res.start_cd2_squared


def test_uniform_design_validates_its_table():
    arr = np.array([[1, 2], [2, 1], [3, 3]])
    d = UniformDesign(arr, "custom")
    assert arr.flags.writeable  # the caller's array is not frozen
    assert d == UniformDesign(arr.copy(), "custom")
    assert hash(d) == hash(UniformDesign(arr, "custom"))
    assert d != UniformDesign(arr[:, ::-1].copy(), "custom")
    for bad, match in [(np.ones((3, 2), int), "U-type"), ([[0], [1]], "U-type"),
                       ([[1], [900]], "U-type"), ([[1.0], [2.0]], "integer levels"),
                       (np.ones((1, 2), int), "n >= 2 rows")]:
        with pytest.raises(ValueError, match=match):
            UniformDesign(bad, "custom")


def test_optimize_refuses_empty_table():
    with pytest.raises(ValueError, match=r"s \(columns of table\) must be >= 1"):
        optimize_table(np.empty((5, 0), np.int64))


def test_glp_without_power_generator_samples_subsets():
    # No unit mod 120 has 9 distinct powers (the exponent of (Z/120)* is 4).
    d = uniform_design(120, 9, method="glp")
    assert d.details["search"] == "sampled"
    assert is_u_type(d.table) and d.generator[0] == 1 and len(set(d.generator)) == 9


def test_huge_numbers_give_value_errors():
    with pytest.raises(ValueError, match="time_budget must be finite"):
        uniform_design(7, 2, time_budget=10**400)
