"""Property-based checks (hypothesis) of designs, search arguments and reports."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from udviz import Factor, ParameterSpace, Problem, uniform_design
from udviz.design import max_factors
from udviz.search import read_report, search

FAST = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@FAST
@given(n=st.integers(2, 60), s=st.integers(1, 6))
def test_a_design_is_a_table_of_permutations_or_refused(n, s):
    if s > max_factors(n, "glp"):
        with pytest.raises(ValueError, match=f"s must be <= {max_factors(n, 'glp')}"):
            uniform_design(n, s, method="glp")
        return
    d = uniform_design(n, s, method="glp")
    assert d.table.shape == (n, s)
    for col in d.table.T:  # every column is a permutation of the levels 1..n
        assert sorted(col) == list(range(1, n + 1))
    assert 0 < d.cd2_squared < 1
    assert np.all((d.points > 0) & (d.points < 1))


@FAST
@given(n=st.one_of(st.integers(max_value=1), st.floats(allow_nan=True),
                   st.text(max_size=3), st.none(), st.booleans()))
def test_a_bad_run_count_is_refused_with_its_name(n):
    if isinstance(n, float) and n.is_integer() and n >= 2:
        return  # a float that is a whole number >= 2 is not a bad count here
    with pytest.raises(ValueError, match=r"^n must"):
        uniform_design(n, 2)


FUNC = Problem.from_function(lambda k: float(k @ k),
                             ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1)]))


@FAST
@given(seed=st.one_of(st.integers(max_value=-1), st.integers(min_value=2**63),
                      st.floats(), st.text(max_size=2), st.none()))
def test_a_bad_seed_is_refused_before_any_run(seed):
    with pytest.raises(ValueError, match=r"^seed must"):
        search(FUNC, "sequd", 10, seed=seed)


@FAST
@given(size=st.integers(3, 40), seed=st.integers(0, 2**63 - 1))
def test_a_search_spends_its_budget_and_is_deterministic(size, seed):
    a = search(FUNC, "sequd", size, seed=seed)
    b = search(FUNC, "sequd", size, seed=seed)
    assert len(a.runs) == size and a.info["stopped"] is None
    pd.testing.assert_frame_equal(a.runs, b.runs)
    assert a.best["cost"] == a.runs["cost"].min()


names = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=6).filter(
    lambda t: t not in {"run", "rank", "cost", "stage", "diverged", "feasible"}
    and not t.startswith("level_") and not t.startswith("cost_"))


@FAST
@given(gains=st.lists(names, min_size=1, max_size=4, unique=True),
       lows=st.lists(st.floats(-1e6, 1e6), min_size=4, max_size=4),
       widths=st.lists(st.floats(1e-3, 1e6), min_size=4, max_size=4),
       n=st.integers(5, 15))
def test_a_report_reads_back_exactly(tmp_path_factory, gains, lows, widths, n):
    if any(g in {"worst_variant", "diverged_variants"} for g in gains):
        return
    space = ParameterSpace([Factor(g, lo, lo + w) for g, lo, w in zip(gains, lows, widths,
                                                                        strict=False)])
    p = Problem.from_function(lambda k: float(np.sum(np.sin(k))), space)
    n = max(n, space.s + 1)
    result = search(p, "ud", n)
    path = result.to_csv(tmp_path_factory.mktemp("r") / "r.csv")
    back = read_report(path)
    pd.testing.assert_frame_equal(back.runs, result.runs, check_exact=True)
    assert back.gains == result.gains
    assert math.isclose(back.best["cost"], result.best["cost"])


SHORT = None


def _short():
    global SHORT
    if SHORT is None:
        from udviz.problems import helicopter_pid

        SHORT = helicopter_pid(horizon=0.5)
    return SHORT


@FAST
@given(u=st.lists(st.floats(0, 1), min_size=6, max_size=6),
       col=st.integers(0, 5), excess=st.floats(1e-6, 1e6))
def test_a_problem_scores_gains_inside_its_ranges_and_names_one_outside(u, col, excess):
    p = _short()
    k = p.space.lows + np.array(u) * (p.space.highs - p.space.lows)
    out = p.evaluate(k[None])
    assert len(out) == 1 and list(out.columns[:2]) == ["cost", "diverged"]
    assert bool(out["diverged"][0]) == (not np.isfinite(out["cost"][0]))
    k[col] = p.space.highs[col] + excess * (p.space.highs[col] - p.space.lows[col])
    name = p.space.names[col]
    with pytest.raises(ValueError, match=f"gain {name} = .* is outside its range"):
        p.evaluate(k[None])
