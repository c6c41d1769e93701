import math
import warnings

import numpy as np
import pandas as pd
import pytest

from udviz import Factor, ParameterSpace
from udviz.problems import Problem, helicopter_pid, quadrotor_backstepping

CASE1 = [55.8, 37.8, 22.5, 38.8, 14.4, 0.0]
CASE2 = [58.1, 43.5, 18.35, 48.9, 15.3, 0.13]


def test_helicopter_space_and_columns():
    p = helicopter_pid()
    assert p.space.names == ["k_ele_p", "k_ele_d", "k_ele_i", "k_pit_p", "k_pit_d", "k_pit_i"]
    assert p.space["k_ele_i"].high == 30 and p.space["k_pit_i"].high == 6
    out = p.evaluate(np.array([CASE1, CASE2]))
    assert list(out.columns[:2]) == ["cost", "diverged"]
    for col in ("itae_ele", "overshoot_ele", "itae_pit", "overshoot_pit", "ise_ele", "iae_pit"):
        assert col in out
    cost = out["itae_ele"] / 0.4 + out["itae_pit"] / 0.02
    np.testing.assert_allclose(out["cost"], cost)


def test_pitch_loop_overshoot_is_the_second_order_closed_form():
    # With k_pit_i = 0 the pitch loop is b (kp e - kd dbeta) with b = Kf Lh / Jp: a
    # second-order system with zeta = b kd / (2 sqrt(b kp)), no zero.
    p = helicopter_pid()
    out = p.evaluate(np.array(CASE1))
    b = 0.1188 * 0.178 / 0.045
    wn = math.sqrt(b * 38.8)
    zeta = b * 14.4 / (2 * wn)
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert out.loc[0, "overshoot_pit"] == pytest.approx(expected, abs=0.01)


def test_divergence_is_flagged_without_warnings():
    p = helicopter_pid(strict=False)
    K = np.array([CASE1, [60, -40, 30, 40, 10, 0], CASE2, [-50, 0, 0, 40, 10, 0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = p.evaluate(K)
    assert out["diverged"].tolist() == [False, True, False, True]
    assert np.isfinite(out.loc[[0, 2], "cost"]).all()
    assert np.isinf(out.loc[[1, 3], "cost"]).all()
    assert out.loc[[1, 3], "itae_ele"].isna().all()
    # A stable run's result does not depend on its batch neighbours.
    alone = p.evaluate(np.array([CASE2]))
    assert alone.loc[0, "cost"] == out.loc[2, "cost"]


def test_quadrotor_mixed_batch():
    q = quadrotor_backstepping()
    good = [24, 12.8, 20.8, 17.6, 7, 24, 7, 7, 7, 7, 7, 7]
    bad = [7, 7, 7, 7, 7, 7, 7, 24, 20.8, 17.6, 24, 12.8]
    out = q.evaluate(np.array([good, bad]))
    assert out["diverged"].tolist() == [False, True]
    assert math.isfinite(out.loc[0, "cost"]) and out.loc[1, "cost"] == math.inf
    six = ["itae_phi", "itae_theta", "itae_psi", "itae_x", "itae_y", "itae_z"]
    assert out.loc[0, "cost"] == pytest.approx(out.loc[0, six].sum())


def test_simulate_returns_trajectories():
    p = helicopter_pid()
    tr = p.simulate(np.array([CASE1, CASE2]))
    assert tr.outputs.shape == (2, 2001, 2) and tr.inputs.shape == (2, 2001, 2)
    assert tr.t[-1] == pytest.approx(20.0)
    assert tr.output_names == ("ele", "pit") and tr.input_names == ("u1", "u2")
    frame = tr.frame(1)
    assert isinstance(frame, pd.DataFrame) and frame["ele_ref"].iloc[0] == 0.4
    # The held elevation needs u1 = m g cos(0.4) / Kf.
    assert frame["u1"].iloc[-1] == pytest.approx(0.094 * 9.8 * math.cos(0.4) / 0.1188, rel=1e-3)


@pytest.mark.parametrize(("K", "match"), [
    (np.zeros((3, 5)), r"shape \(runs, 6\)"),
    ([[np.nan] * 6], "must be finite"),
    ([[70, 0, 0, 0, 0, 0]], r"k_ele_p = 70 in row 0 is outside its range \[0, 60\]"),
    ("abc", "numeric array"),
])
def test_bad_gains(K, match):
    with pytest.raises(ValueError, match=match):
        helicopter_pid().evaluate(K)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"horizon": 0}, "horizon must be > 0"),
    ({"horizon": -1}, "horizon must be > 0"),
    ({"dt": 0}, "dt must be > 0"),
    ({"dt": float("nan")}, "dt must be finite"),
    ({"horizon": 1.0, "dt": 0.3}, "whole number of time steps"),
    ({"index": "rms"}, "index must be one of"),
    ({"weights": {"yaw": 1}}, "unknown outputs"),
    ({"ranges": {"k_x": (0, 1)}}, "unknown gains"),
    ({"ranges": {"k_ele_p": (5, 1)}}, "low < high"),
])
def test_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        helicopter_pid(**kwargs)
    if "ranges" not in kwargs and "weights" not in kwargs:
        with pytest.raises(ValueError, match=match):
            quadrotor_backstepping(**kwargs)


def test_quadrotor_refuses_overshoot_index():
    with pytest.raises(ValueError, match="step references"):
        quadrotor_backstepping(index="overshoot")


def test_user_rhs_problem_matches_closed_form():
    # First-order plant dy/dt = -y + u with P control u = k (1 - y): a first-order step
    # response with tau = 1 / (1 + k) and final value k / (1 + k).
    space = ParameterSpace([Factor("k", 0.5, 20)])
    problem = Problem.from_rhs(
        lambda t, X, K: -X + K[:, :1] * (1 - X), [0.0], space,
        outputs={"y": lambda t, X: X[:, 0]}, references={"y": lambda t: 1.0},
        inputs={"u": lambda t, X, K: K[:, 0] * (1 - X[:, 0])}, horizon=30.0, dt=0.001)
    out = problem.evaluate(np.array([[1.0], [4.0]]))
    for k, err in zip((1.0, 4.0), out["final_error_y"], strict=True):
        assert err == pytest.approx(1 / (1 + k), rel=1e-6)
    tr = problem.simulate([[4.0]])
    assert tr.outputs[0, -1, 0] == pytest.approx(0.8, rel=1e-6)
    assert tr.inputs[0, 0, 0] == pytest.approx(4.0)


def test_user_function_problem():
    space = ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1)])
    problem = Problem.from_function(lambda k: (k[0] - 0.2) ** 2 + k[1] ** 2, space)
    out = problem.evaluate(np.array([[0.2, 0.0], [1.0, 1.0]]))
    assert out["cost"].tolist() == pytest.approx([0.0, 1.64])
    vec = Problem.from_function(lambda K: np.where(K[:, 0] > 0, np.nan, 1.0), space,
                                vectorized=True)
    out = vec.evaluate(np.array([[0.5, 0.0], [-0.5, 0.0]]))
    assert out["diverged"].tolist() == [True, False]
    assert out["cost"].tolist() == [math.inf, 1.0]
    with pytest.raises(ValueError, match="no trajectories"):
        problem.simulate([[0.0, 0.0]])


def test_pid_options_limits_and_filter():
    K = np.array([CASE2])
    plain = helicopter_pid().simulate(K)
    # A fast derivative filter behaves like the unfiltered derivative.
    fast = helicopter_pid(derivative_filter=200.0, dt=0.005).evaluate(K)
    base = helicopter_pid().evaluate(K)
    assert fast.loc[0, "itae_ele"] == pytest.approx(base.loc[0, "itae_ele"], rel=1e-2)
    with pytest.raises(ValueError, match="derivative_filter"):
        helicopter_pid(derivative_filter=1000.0)  # N dt = 10: RK4 would be unstable
    slow = helicopter_pid(derivative_filter=2.0).evaluate(K)
    assert slow.loc[0, "overshoot_pit"] > base.loc[0, "overshoot_pit"] + 1.0
    # Output limits hold, and conditional integration cuts the windup overshoot.
    lim = (-15.0, 15.0)
    tr = helicopter_pid(u1_limits=lim).simulate(K)
    assert tr.inputs[0, :, 0].max() <= 15.0 + 1e-12
    assert plain.inputs[0, :, 0].max() > 20.0
    with_aw = helicopter_pid(u1_limits=lim).evaluate(K)
    without = helicopter_pid(u1_limits=lim, anti_windup=False).evaluate(K)
    assert with_aw.loc[0, "overshoot_ele"] < without.loc[0, "overshoot_ele"]
    # Motor limits: |Vf|, |Vb| <= limit, with Vf = (u1 + u2) / 2 and Vb = (u1 - u2) / 2.
    mot = helicopter_pid(motor_limit=5.0).simulate(K)
    u1, u2 = mot.inputs[0, :, 0], mot.inputs[0, :, 1]
    assert np.abs(0.5 * (u1 + u2)).max() <= 5.0 + 1e-12
    assert np.abs(0.5 * (u1 - u2)).max() <= 5.0 + 1e-12


def test_on_the_fly_step_metrics_equal_metrics_on_the_samples():
    from udviz import metrics

    p = helicopter_pid()
    K = p.space.scale(np.random.default_rng(5).random((12, 6)))
    out = p.evaluate(K)
    tr = p.simulate(K)
    for j, (name, r) in enumerate((("ele", 0.4), ("pit", 0.02))):
        y = tr.outputs[:, :, j]
        ok = ~out["diverged"].to_numpy()
        np.testing.assert_allclose(out[f"rise_time_{name}"][ok],
                                   metrics.rise_time(tr.t, y, r)[ok], rtol=1e-9)
        np.testing.assert_allclose(out[f"settling_time_{name}"][ok],
                                   metrics.settling_time(tr.t, y, r)[ok], rtol=1e-9)
        np.testing.assert_allclose(out[f"overshoot_{name}"][ok],
                                   metrics.overshoot(tr.t, y, r)[ok], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(out[f"itae_{name}"][ok],
                                   metrics.itae(tr.t, r - y)[ok], rtol=1e-9)
