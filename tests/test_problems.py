import math
import warnings

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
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


def helicopter_as_user_rhs(params=None):
    """The helicopter with PID written by hand as a numpy right-hand side (no udviz code)."""
    from udviz.plants import HelicopterParams

    p = params or HelicopterParams()

    def rhs(t, X, K):
        ele, dele, pit, dpit, ie, ip = X.T
        u1 = K[:, 0] * (0.4 - ele) + K[:, 2] * ie - K[:, 1] * dele
        u2 = K[:, 3] * (0.02 - pit) + K[:, 5] * ip - K[:, 4] * dpit
        dd_ele = (p.Kf * p.La * np.cos(pit) * u1 - p.m * p.g * p.La * np.cos(ele)) / p.Je
        dd_pit = p.Kf * p.Lh * u2 / p.Jp
        return np.column_stack([dele, dd_ele, dpit, dd_pit, 0.4 - ele, 0.02 - pit])

    return rhs


def test_helicopter_as_a_user_rhs_gets_the_builtin_metrics():
    builtin = helicopter_pid()
    space = builtin.space
    user = Problem.from_rhs(
        helicopter_as_user_rhs(), np.zeros(6), space,
        outputs={"ele": lambda t, X: X[:, 0], "pit": lambda t, X: X[:, 2]},
        references={"ele": 0.4, "pit": 0.02}, horizon=20.0, dt=0.01,
        weights={"ele": 1 / 0.4, "pit": 1 / 0.02}, bound=1e4)
    K = np.array([CASE1, CASE2, *space.scale(np.random.default_rng(3).random((6, 6)))])
    a, b = builtin.evaluate(K), user.evaluate(K)
    assert list(a.columns) == list(b.columns)
    for col in ("overshoot_ele", "rise_time_pit", "settling_time_ele", "settling_time_pit"):
        assert col in b
    # The built-in bounds each state apart (10 rad on angles), the user rhs all by one
    # number: compare the runs that neither stopped.
    ok = ~(a["diverged"] | b["diverged"]).to_numpy()
    assert ok[:2].all() and ok.sum() >= 4
    finite = a[ok].select_dtypes("number")
    np.testing.assert_allclose(b[ok][finite.columns].to_numpy(), finite.to_numpy(),
                               rtol=1e-9, atol=1e-12)


def test_metric_columns_are_known_without_simulating():
    for p in (helicopter_pid(), quadrotor_backstepping(horizon=0.05)):
        out = p.evaluate((p.space.lows + p.space.highs) / 2)
        assert list(out.columns) == ["cost", "diverged", *p.metrics]
    h = helicopter_pid()
    assert h.step_outputs == ["ele", "pit"]
    assert [(o.name, o.unit) for o in h.outputs] == [("ele", "rad"), ("pit", "rad")]
    assert [i.name for i in h.inputs] == ["u1", "u2"]
    assert h.machine == "helicopter" and h.params.Jp == 0.045
    assert (h.horizon, h.dt) == (20.0, 0.01)
    q = quadrotor_backstepping()
    assert q.step_outputs == [] and "overshoot" not in q.indices
    assert "overshoot_x" not in q.metrics and "itae_z" in q.metrics
    assert Problem.from_function(lambda k: 0.0, h.space).metrics is None


def test_user_rhs_step_and_tracking_references():
    space = ParameterSpace([Factor("k", 0.5, 20)])
    common = {"outputs": {"y": lambda t, X: X[:, 0]}, "horizon": 5.0, "dt": 0.001}
    rhs = lambda t, X, K: -X + K[:, :1] * (1 - X)  # noqa: E731
    step = Problem.from_rhs(rhs, [0.0], space, references={"y": 1.0}, **common)
    out = step.evaluate([[4.0]])
    # First order, tau = 1/5, final value 0.8: 10-90 % of the final value is tau ln 9, and
    # measured against the step to r = 1 the output reaches 0.9 of the step never.
    assert math.isnan(out.loc[0, "rise_time_y"])
    assert out.loc[0, "overshoot_y"] == 0.0
    assert out.loc[0, "settling_time_y"] == math.inf  # 20 % off the reference at the end
    tracking = Problem.from_rhs(rhs, [0.0], space, references={"y": lambda t: 1.0}, **common)
    assert "overshoot_y" not in tracking.evaluate([[4.0]])
    with pytest.raises(ValueError, match="step references"):
        Problem.from_rhs(rhs, [0.0], space, references={"y": lambda t: 1.0},
                         index="overshoot", **common)
    with pytest.raises(ValueError, match=r"references\['y'\] must be a number"):
        Problem.from_rhs(rhs, [0.0], space, references={"y": "1"}, **common)


def test_registry_offers_the_builtins_and_refuses_bad_entries():
    from udviz.problems import PROBLEMS, problem_spec, register_problem

    assert list(PROBLEMS)[:2] == ["helicopter", "quadrotor"]
    spec = problem_spec("quadrotor")
    assert spec.space.names == [f"k{i}" for i in range(1, 13)]
    assert (spec.horizon, spec.dt, spec.machine) == (50.0, 0.005, "quadrotor")
    assert [o.name for o in spec.outputs] == ["phi", "theta", "psi", "x", "y", "z"]
    with pytest.raises(ValueError, match="problem must be one of 'helicopter', 'quadrotor'"):
        problem_spec("plane")
    with pytest.raises(ValueError, match="registered already"):
        register_problem("helicopter", helicopter_pid)
    with pytest.raises(ValueError, match=r"missing \['ranges', 'horizon', 'index'"):
        register_problem("bad", lambda strict=True: None)
    with pytest.raises(TypeError):
        PROBLEMS["x"] = spec


def test_trajectories_are_a_response_object():
    import holoviews as hv

    p = helicopter_pid()
    tr = p.simulate(np.array([CASE1, CASE2]))
    df = tr.to_pandas()
    assert list(df.columns[:2]) == ["run", "t"] and len(df) == 2 * len(tr.t)
    np.testing.assert_array_equal(df.loc[df["run"] == 1, "pit"], tr.outputs[1, :, 1])
    one = tr.to_pandas(1)
    assert one.index.name == "t" and list(one.columns) == ["ele", "ele_ref", "pit",
                                                           "pit_ref", "u1", "u2"]
    assert tr.output_units == ("rad", "rad") and tr.input_units == ("V", "V")
    layout = tr.plot(labels=["case 1", "case 2"])
    assert isinstance(layout, hv.Layout) and len(layout) == 4  # 2 outputs, 2 inputs
    ele = layout[0]
    assert [c.label for c in ele] == ["reference", "case 1", "case 2"]
    assert ele.get(0).vdims[0].label == "ele (rad)"
    np.testing.assert_array_equal(ele.get(2).dimension_values(1), tr.outputs[1, :, 0])
    with pytest.raises(ValueError, match="run must be an integer in"):
        tr.to_pandas(2)
    with pytest.raises(ValueError, match="one label per run"):
        tr.plot([0], labels=["a", "b"])


@pytest.mark.parametrize("name", ["helicopter", "quadrotor"])
def test_best_known_gains_give_their_cost_and_match_the_benchmark(name):
    import json

    from udviz.problems import BEST_KNOWN, problem_spec

    cost, gains = BEST_KNOWN[name]
    p = problem_spec(name).make()
    K = np.array([[gains[g] for g in p.space.names]])
    assert p.evaluate(K)["cost"].iloc[0] == pytest.approx(cost, rel=1e-9)
    stored = json.loads((ROOT / "benchmarks" / "best_known.json").read_text())[name]
    assert stored["cost"] == pytest.approx(cost, rel=1e-9)
    # no run of any search may beat it by more than rounding: a random UD does not
    assert p.evaluate(p.space.scale(np.random.default_rng(0).random((200, p.space.s))))[
        "cost"].min() > cost


def test_the_direct_kernel_call_gives_what_numba_dispatch_gives(monkeypatch):
    import udviz.sim.compiled as compiled

    p = quadrotor_backstepping(horizon=5.0)
    K = p.space.scale(np.random.default_rng(3).random((7, p.space.s)))
    p.evaluate(K)  # compiles (or loads) the specialisation
    direct = p.evaluate(K)
    assert compiled._KERNELS  # the later calls skip numba's dispatcher
    monkeypatch.setattr(compiled, "_kernel", lambda kid, args: None)  # dispatch every call
    pd.testing.assert_frame_equal(direct, p.evaluate(K))


@pytest.mark.parametrize("make", [
    lambda: helicopter_pid(horizon=3.0),
    lambda: helicopter_pid(horizon=3.0).robust({"Je": (0.9, 1.1)}, samples=3),
    lambda: Problem.from_function(lambda k: {"cost": k.sum(), "e": k[0]},
                                  ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1)])),
])
def test_evaluate_columns_are_the_columns_of_evaluate(make):
    p = make()
    rng = np.random.default_rng(0)
    K = p.space.lows + rng.random((5, p.space.s)) * (p.space.highs - p.space.lows)
    cols = p.evaluate_columns(K)
    frame = p.evaluate(K)
    assert list(cols) == list(frame.columns)
    for name, col in cols.items():
        assert isinstance(col, np.ndarray) and col.shape == (5,)
        np.testing.assert_array_equal(col, frame[name].to_numpy())
    assert frame["diverged"].dtype == bool
