"""The benchmark suite's test functions: their stated minima and minimisers.

The benchmarks report each method's gap to these minima, so a wrong minimiser would make
every gap wrong. Checked against scipy's L-BFGS-B (an independent local optimiser) and,
where there is one, a closed form.
"""

import sys

import numpy as np
import pytest
from scipy.optimize import minimize

from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
import suite

FUNCTIONS = [n for n in suite.SUITE if suite.known_minimum(n) is not None]


def _box(p):
    return list(zip(p.space.lows, p.space.highs, strict=True))


def _objective(name):
    p = suite.make(name)

    def f(x):
        return float(p.evaluate(np.clip(x, p.space.lows, p.space.highs)[None])["cost"].iloc[0])

    return p, f


@pytest.mark.parametrize("name", FUNCTIONS)
def test_the_stated_minimiser_gives_the_stated_minimum_and_is_a_local_minimum(name):
    p, f = _objective(name)
    x = suite.argmin(name)
    fmin = suite.known_minimum(name)
    assert np.all((p.space.lows <= x) & (x <= p.space.highs))
    assert f(x) == pytest.approx(fmin, abs=1e-9 * max(1.0, abs(fmin)))
    # a local optimiser started a little off the minimiser finds nothing lower there
    rng = np.random.default_rng(1)
    span = p.space.highs - p.space.lows
    x0 = np.clip(x + 1e-3 * span * rng.uniform(-1, 1, len(x)), p.space.lows, p.space.highs)
    res = minimize(f, x0, method="L-BFGS-B", bounds=_box(p))
    assert res.fun >= fmin - 1e-7 * max(1.0, abs(fmin))
    assert f(x0) > fmin  # the start was off the minimum


def test_held_out_functions_are_in_the_suite_and_apart_from_the_tuned_set():
    assert set(suite.HELD_OUT) <= set(suite.SUITE)
    assert not set(suite.HELD_OUT) & set(suite.TUNED)
    assert set(suite.HELD_OUT) | set(suite.TUNED) == set(suite.SUITE)
    assert all(suite.SUITE[n][1].startswith("held out") for n in suite.HELD_OUT)


def test_trid_minimum_is_the_closed_form_and_found_from_anywhere():
    # Trid is convex: its minimum -d (d + 4)(d - 1) / 6 at x_i = i (d + 1 - i)
    d = 8
    p, f = _objective("trid8")
    assert suite.known_minimum("trid8") == -d * (d + 4) * (d - 1) / 6
    res = minimize(f, np.zeros(d), method="L-BFGS-B",
                   bounds=_box(p), options={"ftol": 1e-15})
    assert res.fun == pytest.approx(-112.0, abs=1e-6)
    np.testing.assert_allclose(res.x, suite.argmin("trid8"), atol=1e-3)


def test_schwefel_minimiser_is_the_stationary_point_of_x_sin_sqrt_x():
    x = suite.SCHWEFEL_ARGMIN
    assert x == pytest.approx(420.9687, abs=1e-4)  # the value tables give
    # d/dx (x sin sqrt x) = sin sqrt x + sqrt x cos sqrt x / 2 vanishes there
    t = np.sqrt(x)
    assert abs(np.sin(t) + 0.5 * t * np.cos(t)) < 1e-12
    # and it is the best of x sin sqrt|x| on [-500, 500] (a fine grid)
    grid = np.linspace(-500, 500, 2_000_001)
    assert abs(grid[np.argmax(grid * np.sin(np.sqrt(np.abs(grid))))] - x) < 1e-3
    # the constant is the peak, which tables round to 418.9829
    assert round(suite._SCHWEFEL_PEAK, 4) == 418.9829
    assert suite._SCHWEFEL_PEAK == pytest.approx(x * np.sin(np.sqrt(x)), rel=1e-15)
