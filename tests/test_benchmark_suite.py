"""The benchmark suite's problems: the test functions' minima, the plants' models.

The benchmarks report each method's gap to these minima and best known costs, so a wrong
minimiser or model would make every gap wrong. Checked against scipy's L-BFGS-B (an
independent local optimiser), closed forms, scipy.signal and solve_ivp.
"""

import json
import sys

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
import suite

FUNCTIONS = [n for n in suite.SUITE if suite.known_minimum(n) is not None]
PLANTS = [n for n in suite.SUITE if suite.known_minimum(n) is None]
STORED = json.loads((ROOT / "benchmarks" / "best_known.json").read_text())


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


def _itae(t, y, r):
    return float(np.trapezoid(t * np.abs(r - y), t))


@pytest.mark.parametrize("gains", [(1.2, 0.4, 1.5), (3.5, 0.0, 0.0), (0.3, 0.05, 4.0)])
def test_lag4_is_the_closed_loop_of_one_over_s_plus_one_to_the_fourth(gains):
    kp, ki, kd = gains
    p = suite.make("lag4")
    cost = float(p.evaluate(np.array([gains]))["cost"].iloc[0])
    # u = kp e + ki/s e - kd s y with y = u / (s + 1)^4: Y/R = (kp s + ki) / (s (s + 1)^4
    # + kd s^2 + kp s + ki)
    den = np.polymul([1, 0], np.poly([-1.0] * 4))
    den = np.polyadd(den, [kd, kp, ki])
    t = np.linspace(0, 40, 400_001)
    _, y = signal.step(signal.lti([kp, ki], den), T=t)
    assert cost == pytest.approx(_itae(t, y, 1.0), rel=1e-3)


def test_ballbeam_is_the_ctms_model_with_a_saturated_servo():
    # CTMS: P(s) = -m g d / (L (J / R^2 + m)) / s^2 = 0.21 / s^2 (sign folded)
    m, R, d, L, J, g = 0.111, 0.015, 0.03, 1.0, 9.99e-6, 9.8
    gain = m * g * d / (L * (J / R**2 + m))
    assert gain == pytest.approx(0.21, rel=1e-12)
    kp, ki, kd = 8.0, 1.0, 12.0
    p = suite.make("ballbeam")
    cost = float(p.evaluate(np.array([[kp, ki, kd]]))["cost"].iloc[0])

    def rhs(t, x):
        u = kp * (0.25 - x[0]) + ki * x[2] - kd * x[1]
        return [x[1], gain * 0.5 * np.tanh(u / 0.5), 0.25 - x[0]]

    t = np.linspace(0, 10, 200_001)
    sol = solve_ivp(rhs, (0, 10), [0.0, 0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-13,
                    method="DOP853")
    assert cost == pytest.approx(_itae(t, sol.y[0], 0.25), rel=1e-3)


@pytest.mark.parametrize("name", PLANTS)
def test_each_plants_stored_best_known_gains_give_its_stored_cost(name):
    stored = STORED[name]
    p = suite.make(name)
    K = np.array([[stored["gains"][g] for g in p.space.names]])
    assert float(p.evaluate(K)["cost"].iloc[0]) == pytest.approx(stored["cost"], rel=1e-9)
    # and a spread of 64 random gain vectors does not beat it
    U = np.random.default_rng(0).random((64, p.space.s))
    assert p.evaluate(p.space.scale(U))["cost"].min() > stored["cost"]
