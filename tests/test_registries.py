"""A new problem and a new search method are each one registration: the CLI, the dashboard
state and the comparison offer them with no other edit."""

import re

import numpy as np
import pytest

from udviz import Factor, ParameterSpace, Problem
from udviz.app.state import TuneState, method_labels
from udviz.cli import main
from udviz.problems import register_problem, unregister_problem
from udviz.search import (
    Batch,
    SearchMethod,
    method_spec,
    register_method,
    search,
    start,
    unregister_method,
)

MOTOR = ParameterSpace([Factor("kp", 0.5, 20.0, "V s/rad"), Factor("ki", 0.0, 10.0, "V/rad")])


def motor(*, ranges=None, horizon=4.0, dt=0.01, index="itae", strict=True):
    """First-order plant dy/dt = -y + u with PI control, a step to 1."""
    def rhs(t, X, K):
        e = 1.0 - X[:, 0]
        return np.column_stack([-X[:, 0] + K[:, 0] * e + K[:, 1] * X[:, 1], e])

    return Problem.from_rhs(rhs, [0.0, 0.0], MOTOR.with_ranges(ranges),
                            outputs={"w": lambda t, X: X[:, 0]}, references={"w": 1.0},
                            units={"w": "rad/s"}, horizon=horizon, dt=dt, index=index,
                            strict=strict, name="motor")


class Diagonal(SearchMethod):
    """A toy method: the diagonal of the box, in two batches."""

    name = "diagonal"
    label = "Diagonal sweep"
    size = "budget"

    def ask(self, history):
        done = len(history)
        if done >= self.total:
            return None
        m = min(self.total - done, -(-self.total // 2))
        u = (np.arange(done, done + m) + 0.5) / self.total
        K = self.space.lows + (self.space.highs - self.space.lows) * u[:, None]
        return Batch(K, stage=1 + done // m)


@pytest.fixture
def registered():
    register_problem("motor", motor, label="DC motor, PI")
    register_method(Diagonal)
    yield
    unregister_problem("motor")
    unregister_method("diagonal")


def test_the_cli_offers_a_registered_problem_and_method(registered, capsys, tmp_path):
    assert main(["search", "motor", "--n", "11", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "motor, method ud, 11 runs of 11" in out and "itae_w" in out
    assert "overshoot_w" in out  # a step reference: the motor has the step metrics too
    assert main(["search", "motor", "--method", "diagonal", "--budget", "9", "--quiet",
                 "--constraint", "overshoot_w<=5", "--csv", str(tmp_path / "r.csv")]) == 0
    assert "method diagonal, 9 runs of 9" in capsys.readouterr().out
    assert main(["search", "motor", "--method", "diagonal", "--n", "9"]) == 2
    assert "method diagonal takes --budget" in capsys.readouterr().err
    # No 3D model for it: the scene command says so and names those that have one.
    assert main(["scene", "motor", "--html", str(tmp_path / "m.html")]) == 2
    err = capsys.readouterr().err
    assert "problem 'motor' has no 3D model; those with one: helicopter, quadrotor" in err
    assert not (tmp_path / "m.html").exists()


def test_the_cli_refuses_what_is_not_registered(capsys):
    assert main(["search", "motor", "--n", "11"]) == 2
    assert "unknown problem 'motor'; choose one of helicopter, quadrotor" in \
        capsys.readouterr().err
    assert main(["search", "helicopter", "--method", "diagonal"]) == 2
    assert "invalid choice: 'diagonal'" in capsys.readouterr().err


def test_the_dashboard_state_offers_them(registered):
    s = TuneState()
    assert "motor" in s.param.problem.objects and "diagonal" in s.param.method.objects
    assert method_labels()["diagonal"] == "Diagonal sweep"
    s.problem = "motor"
    assert s.ranges == {"kp": [0.5, 20.0], "ki": [0.0, 10.0]} and s.horizon == 4.0
    assert s.units() == {"kp": "V s/rad", "ki": "V/rad"} and s.step_outputs() == ["w"]
    s.method, s.budget = "diagonal", 10
    assert s.errors == []
    assert s.run()
    s.wait(60)
    assert s.status == "done" and len(s.result.runs) == 10
    assert s.result.runs["stage"].tolist() == [1] * 5 + [2] * 5
    s.compare_methods = ["diagonal", "random"]
    s.budget = 12
    assert s.compare()
    assert s.wait_comparison(60)
    assert list(s.comparison) == ["diagonal", "random"]
    assert list(s.comparison_table()["method"]) == ["Diagonal sweep", "Random"]
    # Its size rule is the library's: fewer runs than gains + 1 is refused in the form.
    s.budget = 2
    assert "budget must be >= 3 (gains + 1) for 2 gains" in " ".join(s.errors)


def test_a_registered_method_runs_through_the_orchestrator(registered):
    p = motor()
    r = search(p, "diagonal", 8)
    K = r.runs[["kp", "ki"]].to_numpy()
    np.testing.assert_allclose(K[:, 0], 0.5 + 19.5 * (np.arange(8) + 0.5) / 8)
    assert r.info["method"] == "diagonal" and r.info["budget"] == 8
    assert r.best["rank"] == 1 and r.best["cost"] == r.runs["cost"].min()
    run = start(p, "diagonal", 8)
    assert run.result(60).runs[["kp", "ki"]].to_numpy().tolist() == K.tolist()
    assert method_spec("diagonal").label == "Diagonal sweep"


# ---------------------------------------------------------------- bad registrations


def raises(message):
    return pytest.raises(ValueError, match=re.escape(message))


def test_a_problem_factory_must_make_a_problem(request):
    spec = register_problem("xbad", lambda **kw: 5)
    request.addfinalizer(lambda: unregister_problem("xbad"))
    message = ("the factory 'test_a_problem_factory_must_make_a_problem.<locals>.<lambda>' "
               "of problem 'xbad' must return a udviz Problem, got 5 (int)")
    with raises(message):
        spec.make()
    with raises(message):
        spec.default  # noqa: B018 - the property builds it
    with raises(message):
        spec.space  # noqa: B018


def test_a_good_problem_factory_still_makes_its_problem(registered):
    from udviz.problems import problem_spec

    spec = problem_spec("motor")
    assert isinstance(spec.make(horizon=2.0), Problem) and spec.horizon == 4.0


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"label": 5}, "label must be a non-empty string (or None for the name), got 5"),
    ({"label": " "}, "label must be a non-empty string (or None for the name), got ' '"),
    ({"description": None}, "description must be a string, got None (NoneType)"),
    ({"description": 3}, "description must be a string, got 3 (int)"),
    ({"replace": "yes"}, "replace must be True or False, got 'yes'"),
    ({"replace": 1}, "replace must be True or False, got 1"),
])
def test_register_problem_checks_its_options(kwargs, message):
    with raises(message):
        register_problem("motor2", motor, **kwargs)
    from udviz.problems import problem_names

    assert "motor2" not in problem_names()


@pytest.mark.parametrize("factory", [dict, range, max])
def test_register_problem_with_no_readable_signature(factory):
    with raises(f"factory must be a function factory(**options) -> Problem whose signature "
                f"can be read, got {factory.__qualname__!r} (no signature found)"):
        register_problem("motor2", factory)


class NotAMethod:
    name, label, size = "notamethod", "Not a method", "n"


@pytest.mark.parametrize(("factory", "kwargs", "message"), [
    (Diagonal, {"name": "ud", "replace": 1}, "replace must be True or False, got 1"),
    (Diagonal, {"replace": "yes"}, "replace must be True or False, got 'yes'"),
    (NotAMethod, {}, "factory must be a SearchMethod subclass or a callable, got the class "
                     "'NotAMethod', which does not subclass SearchMethod"),
    (dict, {"name": "dd", "label": "D", "size": "n"},
     "factory must be a SearchMethod subclass or a callable, got the class 'dict', which "
     "does not subclass SearchMethod"),
    (max, {"name": "mm", "label": "M", "size": "n"},
     "factory must be a SearchMethod subclass or a callable factory(**options) -> "
     "SearchMethod whose signature can be read, got 'max' (no signature found)"),
    (5, {}, "factory must be a SearchMethod subclass or a callable, got int"),
])
def test_register_method_checks_what_it_can(factory, kwargs, message):
    from udviz.search import method_names

    before = method_names()
    with raises(message):
        register_method(factory, **kwargs)
    assert method_names() == before
    assert method_spec("ud").factory.__name__ == "UniformDesignSearch"


def test_a_method_factory_must_make_a_search_method(request):
    register_method(lambda: 5, name="five", label="Five", size="n")
    request.addfinalizer(lambda: unregister_method("five"))
    message = ("the factory 'test_a_method_factory_must_make_a_search_method.<locals>."
               "<lambda>' of method 'five' must make a SearchMethod, got 5 (int)")
    with raises(message):
        method_spec("five").create()
    with raises(message):
        search(motor(), "five", 11)
