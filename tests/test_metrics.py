import math
import re

import numpy as np
import pytest

from udviz import metrics


def first_order(tau, t):
    return 1.0 - np.exp(-t / tau)


def second_order(zeta, wn, t):
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    return 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + phi)


@pytest.mark.parametrize("tau", [0.3, 1.0, 2.5])
def test_first_order_integrals_closed_form(tau):
    t = np.linspace(0, 40 * tau, 200001)
    e = 1.0 - first_order(tau, t)
    assert metrics.itae(t, e) == pytest.approx(tau**2, rel=1e-6)
    assert metrics.iae(t, e) == pytest.approx(tau, rel=1e-6)
    assert metrics.ise(t, e) == pytest.approx(tau / 2, rel=1e-6)
    assert metrics.itse(t, e) == pytest.approx(tau**2 / 4, rel=1e-6)


def test_first_order_step_metrics():
    tau = 0.5
    t = np.linspace(0, 10, 100001)
    y = first_order(tau, t)
    assert metrics.overshoot(t, y, 1.0) == 0.0
    assert metrics.rise_time(t, y, 1.0) == pytest.approx(tau * math.log(9), rel=1e-5)
    assert metrics.settling_time(t, y, 1.0) == pytest.approx(tau * math.log(50), rel=1e-5)


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.6, 0.8])
def test_second_order_overshoot(zeta):
    t = np.linspace(0, 60, 600001)
    y = second_order(zeta, 2.0, t)
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert metrics.overshoot(t, y, 1.0) == pytest.approx(expected, abs=1e-4)
    assert metrics.peak(t, y, 1.0) == pytest.approx(1 + expected / 100, abs=1e-6)


def test_batches_scaling_and_negative_steps():
    t = np.linspace(0, 30, 30001)
    ys = np.vstack([second_order(0.3, 1.0, t), 0.4 * second_order(0.5, 1.0, t),
                    -2.0 * second_order(0.3, 1.0, t)])
    r = np.array([1.0, 0.4, -2.0])
    os_ = metrics.overshoot(t, ys, r)
    assert os_.shape == (3,)
    assert os_[0] == pytest.approx(os_[2], rel=1e-12)  # a negative step overshoots downwards
    assert os_[1] == pytest.approx(100 * math.exp(-math.pi * 0.5 / math.sqrt(0.75)), abs=1e-3)
    e = r[:, None] - ys
    itae = metrics.itae(t, e)
    assert itae[2] == pytest.approx(2 * itae[0], rel=1e-12)


def test_nan_rows_are_nan_without_warnings(recwarn):
    t = np.linspace(0, 1, 11)
    y = np.vstack([np.linspace(0, 1, 11), np.full(11, np.nan)])
    for name, value in metrics.step_info(t, y, 1.0).items():
        assert np.isnan(value[1]), name
        assert np.isfinite(value[0]), name
    assert np.isnan(metrics.itae(t, 1 - y)[1])
    assert len(recwarn) == 0


def test_never_settles_is_inf_and_never_rises_is_nan():
    t = np.linspace(0, 10, 101)
    y = 0.5 * np.ones_like(t)
    y[0] = 0
    assert metrics.settling_time(t, y, 1.0) == math.inf
    assert math.isnan(metrics.rise_time(t, y, 1.0))


def test_bad_shapes():
    with pytest.raises(ValueError, match=r"shape \(runs, 5\)"):
        metrics.itae(np.arange(5.0), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="strictly increasing"):
        metrics.itae(np.array([0.0, 1.0, 1.0]), np.zeros(3))


# ---------------------------------------------------------------- bad input

T = np.linspace(0.0, 1.0, 11)
REAL_E = "e must be an array of real numbers, got "
REAL_Y = "y must be an array of real numbers, got "
ERROR_FUNCS = [metrics.ise, metrics.iae, metrics.itae, metrics.itse]
STEP_FUNCS = [metrics.overshoot, metrics.rise_time, metrics.settling_time, metrics.peak,
              metrics.steady_state_error, metrics.step_info]


def raises(message):
    return pytest.raises(ValueError, match=re.escape(message))


@pytest.mark.parametrize("func", ERROR_FUNCS)
@pytest.mark.parametrize(("e", "message"), [
    (T * (1 + 1j), REAL_E + "complex entries (dtype complex128)"),
    (T > 0.5, REAL_E + "boolean entries (dtype bool)"),
    (["a"] * 11, REAL_E + "non-numeric entries (dtype <U1)"),
    ("abc", REAL_E + "a string 'abc'"),
    ([[1.0, 2.0], [1.0]], "e must be an array of real numbers of a regular shape (not ragged)"),
    (np.ma.masked_array(T, mask=T > 0.5),
     "e must be a plain array, got a numpy masked array (5 masked values)"),
    (np.zeros(10), "e must have shape (runs, 11) or (11,) to match t of shape (11,), got "
                   "shape (10,)"),
    (np.zeros((2, 3, 11)), "e must have shape (runs, 11) or (11,) to match t of shape "
                           "(11,), got shape (2, 3, 11)"),
])
def test_error_functions_refuse_what_they_would_coerce(func, e, message):
    with raises(message):
        func(T, e)


def test_itae_of_complex_error_is_refused_not_zero():
    # it used to drop the imaginary part: itae(t, 1j * t) was 0.0
    with raises(REAL_E + "complex entries"):
        metrics.itae(T, 1j * T)


@pytest.mark.parametrize("func", ERROR_FUNCS)
def test_bad_t(func):
    with raises("t must be an array of real numbers, got complex entries"):
        func(T + 0j, T)
    with raises("t must be an array of real numbers, got boolean entries"):
        func(T > 0, T)
    with raises("t must be a 1-D array of at least 2 samples, got shape (11, 1)"):
        func(T[:, None], T)


@pytest.mark.parametrize("func", STEP_FUNCS)
@pytest.mark.parametrize(("y", "r", "message"), [
    (T + 0.5j * T, 1.0, REAL_Y + "complex entries (dtype complex128)"),
    (T > 0.5, 1.0, REAL_Y + "boolean entries (dtype bool)"),
    ([str(x) for x in T], 1.0, REAL_Y + "non-numeric entries"),
    (np.zeros(10), 1.0, "y must have shape (runs, 11) or (11,) to match t of shape (11,), "
                        "got shape (10,)"),
    (T, None, "r must be a real number, got None (NoneType)"),
    (T, True, "r must be a real number, got True (bool)"),
    (T, "1", "r must be a real number, got '1' (str)"),
    (T, 1 + 0j, "r must be a real number, got (1+0j) (complex)"),
    (T, float("nan"), "r must be finite, got nan"),
    (T, np.array([True]), "r must be an array of real numbers, got boolean entries"),
    (T, np.array([1.0, 2.0]), "r must be a real number or an array of one per run (shape "
                              "(1,)), got shape (2,)"),
])
def test_step_functions_refuse_what_they_would_coerce(func, y, r, message):
    with raises(message):
        func(T, y, r)


def test_reference_as_numpy_scalar_or_per_run_array():
    assert metrics.overshoot(T, T, np.float64(1.0)) == 0.0
    assert metrics.overshoot(T, T, np.array(1.0)) == 0.0
    ys = np.vstack([T, 2 * T])
    assert metrics.steady_state_error(T, ys, [1.0, 3.0]).tolist() == [0.0, 1.0]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"low": "a"}, "low must be a real number, got 'a' (str)"),
    ({"low": None}, "low must be a real number, got None (NoneType)"),
    ({"high": [0.9]}, "high must be a real number, got [0.9] (list)"),
    ({"low": 0.9, "high": 0.1}, "low and high must satisfy 0 <= low < high <= 1 (fractions "
                                "of the step), got low=0.9, high=0.1"),
])
def test_rise_time_levels(kwargs, message):
    with raises(message):
        metrics.rise_time(T, T, 1.0, **kwargs)


@pytest.mark.parametrize(("band", "message"), [
    ("0.02", "band must be a real number, got '0.02' (str)"),
    (None, "band must be a real number, got None (NoneType)"),
    ([0.02], "band must be a real number, got [0.02] (list)"),
    (True, "band must be a real number, got True (bool)"),
    (1.5, "band must be in (0, 1) (a fraction of the step), got 1.5"),
])
def test_settling_band(band, message):
    with raises(message):
        metrics.settling_time(T, T, 1.0, band=band)


def test_metric_names_need_a_valid_output_name():
    assert metrics.metric_names("pit", step=False) == [
        "ise_pit", "iae_pit", "itae_pit", "itse_pit", "max_error_pit", "final_error_pit"]
    with raises("output must be a non-empty string, got None"):
        metrics.metric_names(None, step=True)
    with raises("output must be a non-empty string, got ''"):
        metrics.metric_names("", step=True)
    with raises("step must be True or False, got 1"):
        metrics.metric_names("y", step=1)
