import math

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
