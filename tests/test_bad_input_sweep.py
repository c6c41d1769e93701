"""A sweep of bad input across the API and the CLI: every case is refused cleanly.

API: each case must raise ValueError (OSError for a file that does not exist) whose
message names the argument; nothing else (no TypeError, KeyError, numba error, hang).
CLI: each case must exit with code 2 and print exactly one line on stderr, without a
traceback and without writing the report.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest

from udviz import Factor, ParameterSpace, Problem, uniform_design
from udviz.cli import main
from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.problems import helicopter_pid, holdout, quadrotor_backstepping
from udviz.search import parse_constraint, read_report, search

NAN, INF = math.nan, math.inf
HELI = helicopter_pid(horizon=1.0)
FUNC = Problem.from_function(lambda k: float(k @ k),
                             ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1)]))

API: list[tuple[str, object, str]] = []  # (id, thunk, text the message must contain)


def _bad(values):
    return list(values)


# -- uniform_design -------------------------------------------------------------------
for v in _bad([0, 1, -5, 2.5, "10", None, True, NAN, 10**9, [3]]):
    API.append((f"uniform_design n={v!r}", lambda v=v: uniform_design(v, 2), "n must"))
for v in _bad([0, -1, 1.5, "2", None, 10**6, False]):
    API.append((f"uniform_design s={v!r}", lambda v=v: uniform_design(13, v), "s must"))
for v in _bad(["x", None, 3, "GLP"]):
    API.append((f"uniform_design method={v!r}",
                lambda v=v: uniform_design(13, 2, method=v), "method must"))
for v in _bad([-1, 1.5, "1", 2**64, None]):
    API.append((f"uniform_design seed={v!r}",
                lambda v=v: uniform_design(13, 2, seed=v), "seed must"))
for v in _bad([0, -1, NAN, "1", INF]):
    API.append((f"uniform_design time_budget={v!r}",
                lambda v=v: uniform_design(13, 2, time_budget=v), "time_budget must"))

# -- Factor and ParameterSpace --------------------------------------------------------
for name in ["", "a,b", "run", "rank", "cost", "diverged", "feasible", "stage", "level_a",
             None, 5, "a\nb"]:
    API.append((f"Factor name={name!r}", lambda n=name: Factor(n, 0, 1), "name"))
for lo, hi in [(NAN, 1), (0, INF), ("0", 1), (None, 1), (1, 1), (2, 1), (0, NAN),
               (-INF, 0), (True, 2)]:
    API.append((f"Factor low={lo!r} high={hi!r}", lambda lo=lo, hi=hi: Factor("a", lo, hi),
                "factor 'a'"))
for f in [None, [], "ab", [1, 2], [Factor("a", 0, 1), Factor("a", 0, 2)], 5]:
    API.append((f"ParameterSpace({f!r})", lambda f=f: ParameterSpace(f), "factor"))
API.append(("with_range unknown", lambda: HELI.space.with_range("nope", 0, 1), "nope"))
API.append(("levels huge", lambda: HELI.space.levels(10**12), "n"))

# -- the built-in problems ------------------------------------------------------------
HELI_BAD = {
    "horizon": [0, -1, NAN, INF, "20", 1e300, None],
    "dt": [0, -1, 1e-12, "0.01", NAN],
    "index": ["rms", None, 3],
    "weights": [{"x": 1}, {"ele": -1}, "a", {"ele": "a"}, {"ele": NAN}],
    "r_ele": [NAN, "x", None],
    "params": ["x", QuadrotorParams(), 5],
    "derivative_filter": [-1, "5", 1e9, NAN],
    "motor_limit": [0, -1, "x", NAN],
    "u1_limits": [(1, 0), "ab", (NAN, 1), 5, (1, 2, 3)],
    "anti_windup": ["no", 1, None],
    "strict": ["no", 1, None],
    "ranges": [{"k_ele_p": None}, {"nope": (0, 1)}, {"k_ele_p": (5, 1)},
               {"k_ele_p": (0, NAN)}, "x", {"k_ele_p": "ab"}],
}
for arg, values in HELI_BAD.items():
    for v in values:
        API.append((f"helicopter_pid {arg}={v!r}", lambda a=arg, v=v: helicopter_pid(**{a: v}),
                    arg.split("_")[0] if arg != "ranges" else "k_ele_p" if "k_ele_p" in str(v)
                    else ""))
QUAD_BAD = {
    "horizon": [0, -5, "50", 1e300], "dt": [0, 1e-13], "index": ["overshoot", "x"],
    "params": [HelicopterParams(), "x"], "radius": [NAN, "x"], "period": [0, -1],
    "filter_bandwidth": [0, 1e6], "filter_damping": [0, -1], "thrust_limit": [0, -1],
    "torque_limit": [0, "x"], "strict": ["yes"],
}
for arg, values in QUAD_BAD.items():
    for v in values:
        API.append((f"quadrotor_backstepping {arg}={v!r}",
                    lambda a=arg, v=v: quadrotor_backstepping(**{a: v}), arg.split("_")[0]))

# -- evaluate ---------------------------------------------------------------------------
for label, K in [("None", None), ("str", "x"), ("wide", [[1.0, 2.0]]),
                 ("nan", [[NAN] * 6]), ("inf", [[INF] * 6]),
                 ("complex", np.ones((1, 6)) * (1 + 1j)), ("3-D", np.ones((1, 1, 6))),
                 ("empty rows", np.ones((0, 6))), ("outside", [[100.0] * 6]),
                 ("frame missing", pd.DataFrame({"k_ele_p": [1.0]})),
                 ("frame unknown", pd.DataFrame({n: [1.0] for n in [*HELI.space.names[:5],
                                                                     "zz"]}))]:
    API.append((f"evaluate K {label}", lambda K=K: HELI.evaluate(K), "K" if label not in (
        "outside", "frame missing", "frame unknown") else ""))

# -- search ---------------------------------------------------------------------------
SEARCH_BAD = {
    "seed": [-1, 2**64, "1", 1.5, None],
    "chunk": [0, -1, "4", 2.5],
    "constraints": ["overshoot_pit<=5", 5, [5], ["nope"], ["a<=b"], ["x<=--5"],
                    ["x<=nan"], ["x<=inf"]],
    "executor": ["foo", 5],
    "cancel": [5, "x"],
    "on_progress": [5, "x"],
    "on_chunk": [5],
}
for arg, values in SEARCH_BAD.items():
    for v in values:
        API.append((f"search {arg}={v!r}",
                    lambda a=arg, v=v: search(FUNC, "sequd", 20, **{a: v}),
                    "constraint" if arg == "constraints" else arg))
for v in [0, -1, 2.5, "10", None, 2]:
    API.append((f"search size={v!r}", lambda v=v: search(FUNC, "sequd", v), "budget"))
for v in ["nope", None, 5, "SEQUD"]:
    API.append((f"search method={v!r}", lambda v=v: search(FUNC, v, 20), "method"))
SEQUD_BAD = {"n_first": [2, "x", 0, 10**6], "n_per_stage": [0, 2, "x"],
             "radius": [0, 0.6, NAN, "x"], "shrink": [0, 1, 1.5, NAN],
             "regions": [0, "2", -1], "probe": ["yes", 1], "design": ["lhs", None],
             "polish": [0.9, -1, "x", NAN],
             "foo": [1]}
for arg, values in SEQUD_BAD.items():
    for v in values:
        API.append((f"sequd {arg}={v!r}",
                    lambda a=arg, v=v: search(FUNC, "sequd", 20, **{a: v}), arg))
for method, arg, v in [("ga", "population", 1), ("ga", "population", 500), ("ga", "bits", 0),
                       ("cmaes", "sigma0", 0), ("cmaes", "sigma0", -1),
                       ("nelder-mead", "adaptive", "x"), ("de", "popsize", 0),
                       ("cobyqa", "radius", 2), ("cobyqa", "final_radius", 0),
                       ("optuna-cmaes", "batch", 0), ("tpe", "batch", 1.5),
                       ("ud", "design", "x"), ("random", "foo", 1)]:
    API.append((f"{method} {arg}={v!r}",
                lambda m=method, a=arg, v=v: search(FUNC, m, 30, **{a: v}), arg))

# -- constraints, robust problems, holdout, reports -------------------------------------
for text in ["", "overshoot", "overshoot<5%", "<=5", "a<=", "a=<5", "a==5", "5<=a",
             "a<=5 b", "a<=1e", "a<=.", "a<=0x10", "a <= 5 5"]:
    API.append((f"parse_constraint {text!r}", lambda t=text: parse_constraint(t),
                "constraint"))
ROBUST_BAD = [({"Jx": (0.8, 1.2)}, {}, "Jx"), ({"Je": (1.2, 0.8)}, {}, "Je"),
              ({"Je": (1, 1)}, {}, "Je"), ({"Je": (0, 1)}, {}, "Je"), ({}, {}, "uncertain"),
              ({"Je": (0.8,)}, {}, "Je"), ({"Je": "ab"}, {}, "Je"),
              ({"Je": (0.8, 1.2)}, {"samples": 1}, "samples"),
              ({"Je": (0.8, 1.2)}, {"samples": "4"}, "samples"),
              ({"Je": (0.8, 1.2)}, {"aggregate": "median"}, "aggregate"),
              ({"Je": (0.8, 1.2)}, {"aggregate": 1.0}, "aggregate"),
              ({"Je": (0.8, 1.2)}, {"aggregate": None}, "aggregate"),
              ({"Je": (0.8, 1.2)}, {"relative": "yes"}, "relative")]
for unc, kw, text in ROBUST_BAD:
    API.append((f"robust {unc!r} {kw!r}", lambda u=unc, k=kw: HELI.robust(u, **k), text))
API.append(("robust of a function", lambda: FUNC.robust({"a": (0.9, 1.1)}), "plant"))
API.append(("holdout nominal", lambda: holdout(HELI, np.ones((1, 6))), "robust"))
ROBUST = HELI.robust({"Je": (0.8, 1.2)}, samples=3)
for kw, text in [({"plants": 0}, "plants"), ({"seed": -1}, "seed"),
                 ({"labels": ["a", "b"]}, "labels")]:
    API.append((f"holdout {kw!r}", lambda k=kw: holdout(ROBUST, np.ones((1, 6)), **k), text))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("reports")
    (d / "plain.csv").write_text("a,b\n1,2\n")
    (d / "empty.csv").write_text("")
    (d / "broken.csv").write_text("# gains: [\"a\"\n# runs: 1\nstage,run\n")
    good = search(FUNC, "ud", 11).to_csv(d / "good.csv")
    text = good.read_text()
    (d / "cut.csv").write_text(text[: len(text) - 40])
    (d / "ro.csv").write_text("x")
    (d / "ro.csv").chmod(0o444)
    return d


REPORT_BAD = ["plain.csv", "empty.csv", "broken.csv", "cut.csv", ".", "missing.csv"]


@pytest.mark.parametrize(("ident", "thunk", "text"), API, ids=[a[0] for a in API])
def test_api_refuses_cleanly(ident, thunk, text):
    with pytest.raises(ValueError) as err:  # noqa: PT011 (the message is checked below)
        thunk()
    message = str(err.value)
    assert message and "\n" not in message.strip()
    assert text in message, message


@pytest.mark.parametrize("name", REPORT_BAD)
def test_read_report_refuses_cleanly(files, name):
    with pytest.raises((ValueError, FileNotFoundError, IsADirectoryError)) as err:
        read_report(files / name)
    assert name.rstrip(".") in str(err.value) or str(files) in str(err.value)


@pytest.mark.parametrize("target", ["", ".", "ro.csv", "no/such/dir/r.csv"])
def test_to_csv_refuses_cleanly(files, target, monkeypatch):
    monkeypatch.chdir(files)
    result = search(FUNC, "ud", 11)
    with pytest.raises(ValueError) as err:  # noqa: PT011 (the message is checked below)
        result.to_csv(target)
    assert str(err.value)
    assert (files / "ro.csv").read_text() == "x"


CLI = [
    *[["search", "helicopter", "--n", v] for v in ["x", "0", "-3", "5", "2.5", ""]],
    *[["search", "helicopter", "--budget", v] for v in ["x", "-1", "3", "1e3"]],
    *[["search", "helicopter", "--seed", v] for v in ["-1", "x", "1.5"]],
    *[["search", "helicopter", "--range", v] for v in
      ["k_ele_i", "k_ele_i=0-30", "k_x=0:1", "k_ele_i=5:1", "k_ele_i=a:b", "=0:1",
       "k_ele_i=0:nan", "k_ele_i=:1"]],
    *[["search", "helicopter", "--index", v] for v in ["rms", "", "ITAE"]],
    *[["search", "helicopter", "--horizon", v] for v in ["-1", "0", "nan", "inf", "1e300",
                                                           "x", "20.005"]],
    *[["search", "helicopter", "--constraint", v] for v in
      ["overshoot<5%", "nope<=1", "overshoot_pit<=--5", "overshoot_pit<=nan", ""]],
    *[["search", "helicopter", "--method", v] for v in ["nope", "SEQUD", ""]],
    ["search", "helicopter", "--method", "ga", "--budget", "10"],
    ["search", "helicopter", "--method", "ud", "--budget", "100"],
    ["search", "helicopter", "--method", "sequd", "--n", "100"],
    *[["search", "helicopter", "--uncertain", v] for v in
      ["Jx=0.8:1.2", "Je=1.2:0.8", "Je=1:1", "Je", "Je=a:b", "Je=0:1"]],
    ["search", "helicopter", "--uncertain", "Je=0.8:1.2", "--samples", "1"],
    ["search", "helicopter", "--uncertain", "Je=0.8:1.2", "--samples", "x"],
    ["search", "helicopter", "--uncertain", "Je=0.8:1.2", "--aggregate", "median"],
    ["search", "helicopter", "--uncertain", "Je=0.8:1.2", "--aggregate", "1.5"],
    ["search", "helicopter", "--samples", "8"],
    ["search", "helicopter", "--aggregate", "worst"],
    ["search", "heli"],
    ["search"],
    ["nope"],
    [],
    *[["scene", "helicopter", "--html", "out.html", "--gains", v] for v in
      ["1,2", "a,b,c,d,e,f", "1,2,3,4,5,nan", "1,2,3,4,5,inf", ""]],
    *[["scene", "helicopter", "--html", "out.html", "--fps", v] for v in
      ["0", "-1", "1e9", "nan", "x"]],
    ["scene", "helicopter"],
    ["scene", "helicopter", "--html", ""],
    ["scene", "helicopter", "--html", "out.html", "--n", "3"],
    ["scene", "helicopter", "--html", "out.html", "--horizon", "-1"],
    ["scene", "nope", "--html", "out.html"],
    *[["design", *v] for v in [["1", "2"], ["12", "x"], ["13", "0"], ["13", "4", "--seed",
                                                                        "-1"],
                               ["13", "4", "--method", "lhs"], ["x", "2"], ["13"]]],
]


@pytest.mark.parametrize("argv", CLI, ids=[" ".join(a) or "(none)" for a in CLI])
def test_cli_refuses_cleanly(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    extra = ["--csv", "report.csv"] if argv[:1] == ["search"] and len(argv) > 1 else []
    code = main([*argv, *extra])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert not (tmp_path / "report.csv").exists() and not (tmp_path / "out.html").exists()


def test_the_sweep_is_broad():
    total = len(API) + len(REPORT_BAD) + 4 + len(CLI)
    assert total >= 300, total
    assert re.search("helicopter_pid", " ".join(a[0] for a in API))
