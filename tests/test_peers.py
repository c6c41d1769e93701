"""The peer optimisers: CMA-ES (pycma), Nelder-Mead and COBYQA (scipy), TPE and CMA-ES (optuna)."""

import subprocess
import sys
import threading

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import minimize

from udviz import Factor, ParameterSpace, Problem
from udviz.cli import main
from udviz.search import (
    CMAES,
    COBYQA,
    METHODS,
    History,
    NelderMead,
    OptunaCmaEs,
    OptunaTPE,
    method_spec,
    search,
    start,
)
from udviz.search._penalty import BROKEN, DIVERGED, penalised, violations
from udviz.search.evaluation import parse_constraint

PEERS = ("cmaes", "nelder-mead", "tpe", "cobyqa", "optuna-cmaes")
SPACE = ParameterSpace([Factor("a", -2, 2), Factor("b", -2, 2), Factor("c", 0, 5),
                        Factor("d", -1, 3)])
TARGET = np.array([0.7, -1.1, 3.2, 0.4])
WEIGHTS = np.array([1.0, 4.0, 0.5, 2.0])


def ellipsoid_cost(K: np.ndarray) -> np.ndarray:
    """A shifted, axis-scaled quadratic: minimum 0 at TARGET."""
    return (WEIGHTS * (np.atleast_2d(K) - TARGET) ** 2).sum(axis=1)


def ellipsoid(diverge: bool = False) -> Problem:
    def f(K):
        cost = ellipsoid_cost(K)
        if diverge:  # a slab that diverges, near the optimum (b = -1.1)
            cost = np.where(K[:, 1] < -1.25, np.inf, cost)
        return {"cost": cost, "dist_a": np.abs(K[:, 0] - TARGET[0])}

    return Problem.from_function(f, SPACE, vectorized=True, name="ellipsoid")


def gains(r) -> np.ndarray:
    return r.runs[SPACE.names].to_numpy()


def _threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name in ("udviz-nelder-mead", "udviz-cobyqa")]


# (a) each gets close to the optimum of a smooth function, where random search does not


@pytest.mark.parametrize(("name", "tol"), [("cmaes", 1e-3), ("nelder-mead", 1e-9),
                                           ("tpe", 3e-2), ("cobyqa", 1e-12),
                                           ("optuna-cmaes", 1e-3)])
def test_peer_gets_close_to_the_optimum_where_random_search_does_not(name, tol):
    p = ellipsoid()
    for seed in (0, 1, 2):
        r = search(p, name, 300, seed=seed)
        rnd = search(p, "random", 300, seed=seed)
        assert r.best["cost"] < tol < rnd.best["cost"], (seed, r.best["cost"])
        best = np.array([r.best[g] for g in SPACE.names])
        assert np.abs(best - TARGET).max() <= np.sqrt(tol / WEIGHTS.min())


@pytest.mark.parametrize("name", PEERS)
def test_constrained_optimum_is_found_and_feasible_runs_rank_first(name):
    p = ellipsoid()
    optimum = WEIGHTS[0] * 0.5**2  # |a - 0.7| >= 0.5: a = 0.2 or 1.2, the rest at TARGET
    for seed in (0, 1, 2):
        r = search(p, name, 300, seed=seed, constraints=["dist_a>=0.5"])
        rnd = search(p, "random", 300, seed=seed, constraints=["dist_a>=0.5"])
        ok = r.runs["dist_a"] >= 0.5
        assert r.runs["feasible"].equals(ok) and 0 < ok.sum() < len(r.runs)
        assert r.runs.loc[ok, "rank"].max() < r.runs.loc[~ok, "rank"].min()
        assert r.best["feasible"] and r.best["dist_a"] >= 0.5
        assert optimum <= r.best["cost"] < optimum + 0.1 < rnd.best["cost"]


# (b) deterministic for a seed, different for another


@pytest.mark.parametrize("name", PEERS)
def test_peer_is_deterministic_for_a_seed(name):
    p = ellipsoid(diverge=True)
    # COBYQA's default radius starts every seed at the centre (see the test below)
    opts = {"radius": 0.2} if name == "cobyqa" else {}
    cons = ["dist_a>=0.5"]
    a = search(p, name, 120, seed=7, constraints=cons, **opts)
    b = METHODS[name](p, 120, seed=7, constraints=cons, **opts)
    c = start(p, name, 120, seed=7, constraints=cons, **opts).result(timeout=120)
    pd.testing.assert_frame_equal(a.runs, b.runs)
    pd.testing.assert_frame_equal(a.runs, c.runs)
    assert a.info == b.info == c.info
    other = search(p, name, 120, seed=8, constraints=cons, **opts)
    assert not np.array_equal(gains(other), gains(a))
    big = search(p, name, 30, seed=2**40)  # seeds beyond 32 bits work too
    pd.testing.assert_frame_equal(big.runs, search(p, name, 30, seed=2**40).runs)


def test_cmaes_ignores_numpys_global_generator():
    # pycma's default draws from (and its seed option reseeds) numpy's global generator
    p = ellipsoid()
    before = np.random.get_state()  # noqa: NPY002 (the global generator is the point)
    try:
        np.random.seed(1)  # noqa: NPY002
        a = search(p, "cmaes", 60, seed=3)
        np.random.seed(2)  # noqa: NPY002
        b = search(p, "cmaes", 60, seed=3)
        pd.testing.assert_frame_equal(a.runs, b.runs)
        np.random.seed(12345)  # noqa: NPY002
        state = np.random.get_state()[1].copy()  # noqa: NPY002
        search(p, "cmaes", 60, seed=3)
        np.testing.assert_array_equal(np.random.get_state()[1], state)  # noqa: NPY002
    finally:
        np.random.set_state(before)  # noqa: NPY002


def test_two_concurrent_searches_give_what_each_gives_alone():
    p = ellipsoid()
    alone = {name: search(p, name, 80, seed=4).runs for name in PEERS}
    runs = {name: [start(p, name, 80, seed=4, chunk=3) for _ in range(2)] for name in PEERS}
    for name, pair in runs.items():
        for run in pair:
            pd.testing.assert_frame_equal(run.result(timeout=120).runs, alone[name])


# (c) the budget: never exceeded, exactly spent unless the method ends early


@pytest.mark.parametrize("name", PEERS)
@pytest.mark.parametrize("budget", [5, 13, 97])
def test_budget_is_exactly_spent(name, budget):
    r = search(ellipsoid(diverge=True), name, budget, seed=1)
    assert len(r.runs) == budget and r.info["budget"] == budget
    assert r.runs["stage"].is_monotonic_increasing and r.runs["stage"].min() == 1


def test_stages_are_generations_rounds_and_restarts():
    p = ellipsoid()
    r = search(p, "cmaes", 97, seed=1)  # 4 + floor(3 ln 4) = 8 per generation, last cut
    assert r.info["popsize"] == 8 and r.info["restarts"] == 0
    assert r.runs.groupby("stage").size().tolist() == [8] * 12 + [1]
    r = search(p, "tpe", 97, seed=1, batch=10)
    assert r.runs.groupby("stage").size().tolist() == [10] * 9 + [7]  # the last asks 7
    assert r.info["batch"] == 10 and r.info["rounds"] == 10
    r = search(p, "optuna-cmaes", 97, seed=1)  # a round is a generation: 8 for 4 gains
    assert r.runs.groupby("stage").size().tolist() == [8] * 12 + [1]
    assert r.info["batch"] == 8 and r.info["rounds"] == 13
    r = search(p, "nelder-mead", 97, seed=1)
    assert (r.runs["stage"] == 1).all() and r.info["restarts"] == 0
    r = search(p, "cmaes", 7, seed=1, popsize=20)  # a first generation cut to the budget
    assert len(r.runs) == 7 and (r.runs["stage"] == 1).all()


def test_cmaes_restarts_with_twice_the_population_to_spend_the_budget():
    flat = Problem.from_function(lambda K: np.ones(len(K)), SPACE, vectorized=True)
    r = search(flat, "cmaes", 500, seed=1)  # pycma stops after one flat generation
    assert len(r.runs) == 500 and r.info["restarts"] == 5
    assert r.runs.groupby("stage").size().tolist() == [8, 16, 32, 64, 128, 252]
    r = search(ellipsoid(), "cmaes", 3000, seed=1)  # converges (tolfun), then restarts
    assert len(r.runs) == 3000 and r.info["restarts"] >= 1 and r.best["cost"] < 1e-12


def test_nelder_mead_restarts_on_smaller_simplices_then_ends():
    corner = Problem.from_function(lambda K: (K - SPACE.lows).sum(axis=1), SPACE,
                                   vectorized=True)
    r = search(corner, "nelder-mead", 20000, seed=1)  # clipped onto the corner: collapses
    assert r.info["restarts"] == 34 and r.runs["stage"].max() == 35
    assert len(r.runs) < 20000 and r.best["cost"] == 0  # ended with the budget not spent
    restart = r.runs[r.runs["stage"] == 2]
    first = restart[SPACE.names].to_numpy()[:5] - SPACE.lows  # the best point, then x + h e_i
    np.testing.assert_allclose(first, np.vstack([np.zeros(4), np.diag(0.0125 * SPACE.highs
                                                                       - 0.0125 * SPACE.lows)]),
                               atol=1e-15)
    r = search(corner, "nelder-mead", 300, seed=1)  # a budget spent before that
    assert len(r.runs) == 300 and r.info["restarts"] >= 1


# (d) by name, through the registry, on the command line


@pytest.mark.parametrize("name", PEERS)
def test_runs_by_name_through_the_registry_and_with_options(name):
    p = ellipsoid()
    a = search(p, name, 200, seed=1)
    spec = method_spec(name)
    pd.testing.assert_frame_equal(a.runs, spec(p, 200, seed=1).runs)
    pd.testing.assert_frame_equal(a.runs, search(p, spec.create(), 200, seed=1).runs)
    assert a.info["method"] == name and a.info["budget"] == 200 and a.info["seed"] == 1
    assert len(a.runs) == 200 and a.runs["rank"].min() == 1
    assert spec.size == "budget" and spec.check(SPACE, 5) == 5
    options = {"cmaes": ("sigma0", "popsize"), "nelder-mead": ("adaptive",),
               "tpe": ("batch",), "cobyqa": ("radius", "final_radius"),
               "optuna-cmaes": ("batch",)}[name]
    assert spec.options == options
    given = {"cmaes": {"sigma0": 0.2, "popsize": 6}, "nelder-mead": {"adaptive": True},
             "tpe": {"batch": 5}, "cobyqa": {"radius": 0.2, "final_radius": 1e-4},
             "optuna-cmaes": {"batch": 5}}[name]
    r = search(p, name, 60, seed=1, **given)
    assert {k: r.info[k] for k in given} == given
    assert not np.array_equal(gains(r), gains(a)[:60])


@pytest.mark.parametrize("name", PEERS)
def test_command_line(name, capsys):
    assert main(["search", "helicopter", "--method", name, "--budget", "61", "--quiet"]) == 0
    assert f"method {name}, 61 runs of 61" in capsys.readouterr().out


def test_nothing_is_printed_and_the_libraries_load_when_needed():
    code = (
        "import sys\n"
        "import numpy as np\n"
        "import udviz.search as s\n"
        "from udviz import Factor, ParameterSpace, Problem\n"
        "assert not {'cma', 'optuna', 'cmaes'} & set(sys.modules)\n"
        "space = ParameterSpace([Factor('a', 0, 1), Factor('b', 0, 1)])\n"
        "p = Problem.from_function(lambda K: K.sum(1), space, vectorized=True)\n"
        "for name in ('cmaes', 'nelder-mead', 'tpe', 'cobyqa', 'optuna-cmaes'):\n"
        "    s.search(p, name, 40, seed=1, constraints=['cost<=0.5'])\n")
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "" and out.stderr == ""


def _without(module, code):
    """Run ``code`` in a fresh interpreter where ``module`` cannot be imported."""
    return subprocess.run([sys.executable, "-c", f"import sys\nsys.modules[{module!r}] = None\n"
                           + code], capture_output=True, text=True, timeout=300)


def test_tpe_without_optuna_names_the_extra():
    code = (
        "import udviz.search as s\n"
        "from udviz import Factor, ParameterSpace, Problem\n"
        "assert 'tpe' in s.METHODS and s.METHODS['tpe'].label == 'Optuna TPE'\n"
        "space = ParameterSpace([Factor('a', 0, 1), Factor('b', 0, 1)])\n"
        "p = Problem.from_function(lambda K: K.sum(1), space, vectorized=True)\n"
        "try:\n"
        "    s.search(p, 'tpe', 20)\n"
        "except ImportError as exc:\n"
        "    print(exc)\n")
    out = _without("optuna", code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "method 'tpe' needs optuna: pip install 'udviz[optuna]'"


@pytest.mark.parametrize("missing", ["optuna", "cmaes"])
def test_optuna_cmaes_without_optuna_or_cmaes_names_the_extra(missing):
    code = (
        "import udviz.search as s\n"
        "from udviz import Factor, ParameterSpace, Problem\n"
        "assert s.METHODS['optuna-cmaes'].label == 'Optuna CMA-ES'\n"
        "space = ParameterSpace([Factor('a', 0, 1), Factor('b', 0, 1)])\n"
        "p = Problem.from_function(lambda K: K.sum(1), space, vectorized=True)\n"
        "try:\n"
        "    s.search(p, 'optuna-cmaes', 20)\n"
        "except ImportError as exc:\n"
        "    print(exc)\n")
    out = _without(missing, code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ("method 'optuna-cmaes' needs optuna and cmaes: "
                                  "pip install 'udviz[optuna]'")


def test_cli_without_optuna_says_so_in_one_line():
    out = _without("optuna", "from udviz.cli import main\n"
                             "sys.exit(main(['search', 'helicopter', '--method', 'tpe', "
                             "'--budget', '20', '--quiet']))\n")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "udviz: error: method 'tpe' needs optuna: pip install 'udviz[optuna]'"]


# (e) what the optimisers are told for diverged and constraint-breaking runs


def test_penalties_follow_the_ranking():
    rows = pd.DataFrame({"cost": [1.0, 2.0, 0.5, 0.1, np.inf, 3.0],
                         "x": [0.0, 1.0, 3.0, 2.0, np.nan, 1.0],
                         "y": [5.0, 5.0, 5.0, 1.0, np.nan, 2.0]})
    cons = [parse_constraint("x<=1"), parse_constraint("y>2")]
    g = violations(rows, cons)
    np.testing.assert_array_equal(g, [[-1, -3], [0, -3], [2, -3], [1, 1], [DIVERGED, DIVERGED],
                                      [0, np.finfo(float).tiny]])
    v = penalised(rows, cons)
    np.testing.assert_array_equal(v[:2], [1.0, 2.0])  # feasible: the cost
    assert v[2] == BROKEN * 3 + 0.5 and v[3] == BROKEN * 3 + 0.1 and v[4] == DIVERGED
    assert BROKEN < v[5] < v[3]  # y = 2 breaks y > 2, by nothing
    assert np.argsort(v, kind="stable").tolist() == [0, 1, 5, 3, 2, 4]
    np.testing.assert_array_equal(penalised(rows, []), [1, 2, 0.5, 0.1, DIVERGED, 3])


@pytest.mark.parametrize(("name", "tol"), [("cmaes", 1e-2), ("nelder-mead", 1e-6),
                                           ("tpe", 5e-2), ("cobyqa", 1e-6),
                                           ("optuna-cmaes", 1e-2)])
def test_diverged_runs_keep_their_real_cost_and_are_avoided(name, tol):
    p = ellipsoid(diverge=True)
    for seed in (0, 1, 2):
        r = search(p, name, 300, seed=seed)
        diverged = r.runs["diverged"]
        assert 0 < diverged.sum() < 100, seed
        assert (r.runs.loc[diverged, "cost"] == np.inf).all()
        assert (r.runs.loc[diverged, "rank"] > r.runs.loc[~diverged, "rank"].max()).all()
        assert not r.best["diverged"] and r.best["cost"] < tol, (seed, r.best["cost"])


# (f) the same as the libraries driven directly


def test_cmaes_is_a_plain_pycma_ask_tell_loop():
    import cma

    for seed, budget in ((0, 200), (5, 101)):
        r = search(ellipsoid(), "cmaes", budget, seed=seed)
        assert r.info["restarts"] == 0
        rng = np.random.default_rng(seed)
        es = cma.CMAEvolutionStrategy(0.5 * np.ones(4), 0.3, {
            "bounds": [0, 1], "seed": np.nan, "verbose": -9,
            "randn": lambda *shape, rng=rng: rng.standard_normal(shape)})
        K, f = [], []
        while len(f) < budget:
            X = es.ask()
            k = SPACE.lows + (SPACE.highs - SPACE.lows) * np.array(X[:budget - len(f)])
            K.append(k)
            f.extend(ellipsoid_cost(k))
            if len(X) == len(k):
                es.tell(X, f[-len(X):])
        np.testing.assert_allclose(gains(r), np.vstack(K), rtol=0, atol=1e-15)
        assert abs(r.best["cost"] - min(f)) <= 1e-12


NM_EXACT = {"xatol": 0, "fatol": 0}  # only the budget ends it
COBYQA_RUNS = ((0, 25), (9, 21))  # it solves this quadratic in 28 runs


@pytest.mark.parametrize(("name", "given", "scipy", "options", "budgets"), [
    ("nelder-mead", {"adaptive": False}, "Nelder-Mead", {"adaptive": False, **NM_EXACT},
     ((0, 150), (9, 301))),
    ("nelder-mead", {"adaptive": True}, "Nelder-Mead", {"adaptive": True, **NM_EXACT},
     ((0, 150), (9, 301))),
    ("cobyqa", {"radius": 1.0}, "COBYQA", {"initial_tr_radius": 1.0, "final_tr_radius": 1e-6},
     COBYQA_RUNS),
    ("cobyqa", {"radius": 0.2}, "COBYQA", {"initial_tr_radius": 0.2, "final_tr_radius": 1e-6},
     COBYQA_RUNS)])
def test_scipys_local_methods_are_scipys_minimize(name, given, scipy, options, budgets):
    for seed, budget in budgets:
        r = search(ellipsoid(), name, budget, seed=seed, **given)
        x0 = 0.5 + 0.05 * (np.random.default_rng(seed).random(4) - 0.5)
        K, f = [], []

        def objective(x, K=K, f=f):
            k = SPACE.lows + (SPACE.highs - SPACE.lows) * x
            K.append(k)
            f.append(float(ellipsoid_cost(k)[0]))
            return f[-1]

        res = minimize(objective, x0, method=scipy, bounds=[(0, 1)] * 4,
                       options={"maxfev": budget, **options})
        assert res.nfev == budget == len(f)  # no early stop: no restart to compare
        np.testing.assert_allclose(gains(r), np.array(K), rtol=0, atol=1e-15)
        assert r.best["cost"] == min(f) and abs(r.best["cost"] - res.fun) <= 1e-12
        assert (r.runs["stage"] == 1).all() and r.info["restarts"] == 0


def test_cobyqa_starts_at_the_centre_at_its_default_radius_and_restarts_narrower():
    # scipy keeps x0 +- radius inside the bounds: a radius of half the box or more is cut
    # to half and moves the start to the centre, so every seed takes the same path
    p = ellipsoid()
    a, b = search(p, "cobyqa", 50, seed=0), search(p, "cobyqa", 50, seed=1)
    pd.testing.assert_frame_equal(a.runs, b.runs)
    np.testing.assert_array_equal(gains(a)[0], (SPACE.lows + SPACE.highs) / 2)
    near = search(p, "cobyqa", 50, seed=1, radius=0.2)  # a narrower one keeps the seed's
    x0 = 0.5 + 0.05 * (np.random.default_rng(1).random(4) - 0.5)
    np.testing.assert_allclose(gains(near)[0], SPACE.lows + (SPACE.highs - SPACE.lows) * x0,
                               rtol=0, atol=1e-15)
    # converged (radius 1e-6): restarts from the best so far, radius 1/2, 1/4, ... until
    # it would fall below final_radius (2**-20 < 1e-6 after 19), with the budget unspent
    r = search(p, "cobyqa", 20000, seed=1)
    assert r.info["restarts"] == 19 and r.runs["stage"].max() == 20
    assert len(r.runs) < 20000 and r.best["cost"] < 1e-20
    assert "cobyqa stopped after" in r.info["stopped"]
    u = (gains(r) - SPACE.lows) / (SPACE.highs - SPACE.lows)
    stage = r.runs["stage"].to_numpy()
    for k in range(3, 21):  # radius 2**-(k-1), started at the best run before it
        first = np.flatnonzero(stage == k)
        before = np.flatnonzero(stage < k)
        best = u[before[np.argmin(r.runs["cost"].to_numpy()[before])]]
        radius = 2.0 ** -(k - 1)
        # scipy moves a start nearer a bound than the radius to a radius inside it
        np.testing.assert_allclose(u[first[0]], np.clip(best, radius, 1 - radius),
                                   rtol=0, atol=1e-12)
        step = np.abs(u[first[1]] - u[first[0]])
        assert step.max() == pytest.approx(radius, rel=1e-9) and np.sum(step > 0) == 1
    few = search(p, "cobyqa", 300, seed=1)  # a budget spent before the last restart
    assert len(few.runs) == 300 and few.info["restarts"] >= 1


def test_tpe_is_an_optuna_ask_tell_loop():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    budget, batch = 50, 16
    r = search(ellipsoid(), "tpe", budget, seed=2)
    study = optuna.create_study(direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=2))
    K = []
    while len(K) < budget:
        trials, k = [], []
        for _ in range(min(batch, budget - len(K))):  # a round: ask and suggest, then tell
            trials.append(study.ask())
            k.append([trials[-1].suggest_float(f.name, f.low, f.high) for f in SPACE.factors])
        k = np.array(k)
        for t, value in zip(trials, ellipsoid_cost(k), strict=True):
            study.tell(t, float(value))
        K.extend(k)
    np.testing.assert_array_equal(gains(r), np.array(K))
    assert r.best["cost"] == study.best_value


def test_optuna_cmaes_is_an_optuna_ask_tell_loop_a_generation_a_round():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    cons = [parse_constraint("dist_a>=0.5")]
    for seed, budget, constraints in ((2, 60, []), (5, 45, cons)):
        r = search(ellipsoid(), "optuna-cmaes", budget, seed=seed,
                   constraints=[str(c) for c in constraints])
        study = optuna.create_study(direction="minimize",
                                    sampler=optuna.samplers.CmaEsSampler(seed=seed))
        popsize = 4 + int(np.floor(3 * np.log(4)))
        K = []
        while len(K) < budget:
            trials, k = [], []
            for _ in range(min(popsize, budget - len(K))):  # a round: ask, then tell all
                trials.append(study.ask())
                k.append([trials[-1].suggest_float(f.name, f.low, f.high)
                          for f in SPACE.factors])
            k = np.array(k)
            cost = ellipsoid_cost(k)
            # the constraint by hand: |a - 0.7| >= 0.5, else 1e15 (1 + the shortfall) + cost
            short = np.maximum(0.5 - np.abs(k[:, 0] - TARGET[0]), 0.0) if constraints else 0
            told = np.where(short > 0, BROKEN * (1 + short) + cost, cost)
            for t, value in zip(trials, told, strict=True):
                study.tell(t, float(value))
            K.extend(k)
        np.testing.assert_array_equal(gains(r), np.array(K))
        assert r.runs.groupby("stage").size().tolist()[:3] == [popsize] * 3


# (g) no helper thread left behind


@pytest.mark.parametrize(("name", "cls"), [("nelder-mead", NelderMead), ("cobyqa", COBYQA)])
def test_scipys_local_methods_leave_no_thread_behind(name, cls):
    baseline = threading.active_count()
    p = ellipsoid()
    r = search(p, name, 60)
    assert len(r.runs) == 60
    assert threading.active_count() <= baseline and not _threads()
    cancel = threading.Event()
    part = search(p, name, 300, cancel=cancel,
                  on_progress=lambda d, t, b: cancel.set() if d >= 25 else None)
    assert part.info["cancelled"] and len(part.runs) == 25
    assert threading.active_count() <= baseline and not _threads()
    calls = [0]

    def fails(K):
        calls[0] += 1
        if calls[0] > 3:
            raise RuntimeError("model blew up")
        return ellipsoid_cost(K)

    with pytest.raises(RuntimeError, match="model blew up"):
        search(Problem.from_function(fails, SPACE, vectorized=True), name, 50)
    assert threading.active_count() <= baseline and not _threads()
    method = cls()  # driven by hand, closed mid-search
    method.start(SPACE, 50, 0)
    batch = method.ask(History(4))
    assert batch.K.shape == (1, 4) and len(_threads()) == 1
    with pytest.raises(RuntimeError, match="before tell"):
        method.ask(History(4))
    method.close()
    assert threading.active_count() <= baseline and not _threads()
    corner = Problem.from_function(lambda K: (K - SPACE.lows).sum(axis=1), SPACE,
                                   vectorized=True)
    search(corner, name, 20000)  # ended by the method itself
    assert threading.active_count() <= baseline and not _threads()


# (h) bad options name the argument


def test_bad_options_name_the_argument():
    p = ellipsoid()
    with pytest.raises(ValueError, match="sigma0 must be > 0, got 0"):
        CMAES(sigma0=0)
    with pytest.raises(ValueError, match=r"sigma0 must be in \(0, 1\]"):
        CMAES(sigma0=1.5)
    with pytest.raises(ValueError, match="sigma0 must be a real number"):
        CMAES(sigma0="0.3")
    with pytest.raises(ValueError, match="popsize must be >= 2, got 1"):
        CMAES(popsize=1)
    with pytest.raises(ValueError, match="popsize must be an integer"):
        CMAES(popsize=8.0)
    with pytest.raises(ValueError, match="batch must be >= 1, got 0"):
        OptunaTPE(batch=0)
    with pytest.raises(ValueError, match="batch must be >= 1, got 0"):
        OptunaCmaEs(batch=0)
    with pytest.raises(ValueError, match="batch must be an integer"):
        search(p, "optuna-cmaes", 50, batch=2.5)
    with pytest.raises(ValueError, match="adaptive must be True or False, got 'yes'"):
        NelderMead(adaptive="yes")
    with pytest.raises(ValueError, match=r"radius must be in \(0, 1\], got 1.5"):
        COBYQA(radius=1.5)
    with pytest.raises(ValueError, match="radius must be > 0, got 0"):
        COBYQA(radius=0)
    with pytest.raises(ValueError, match=r"final_radius must be in \(0, radius\] = "
                                         r"\(0, 0.1\], got 0.5"):
        COBYQA(radius=0.1, final_radius=0.5)
    with pytest.raises(ValueError, match="final_radius must be a real number"):
        search(p, "cobyqa", 50, final_radius="small")
    with pytest.raises(ValueError, match="sigma0 must be > 0"):
        search(p, "cmaes", 50, sigma0=0)
    with pytest.raises(ValueError, match="popsize must be >= 2"):
        method_spec("cmaes").check(SPACE, 50, popsize=1)
    with pytest.raises(ValueError, match="batch must be >= 1"):
        search(p, "tpe", 50, batch=0)
    with pytest.raises(ValueError, match=r"method 'tpe' has no option 'popsize'; its "
                                         r"options are: batch"):
        search(p, "tpe", 50, popsize=3)
    with pytest.raises(ValueError, match="budget must be >= 5 \\(gains \\+ 1\\)"):
        method_spec("nelder-mead").check(SPACE, 4)


def test_the_inverted_loop_hands_over_values_errors_and_stops():
    from udviz.search._inverted import InvertedLoop

    got = []

    def main():
        got.append(loop.request("first"))
        raise RuntimeError("boom")

    loop = InvertedLoop(main, "udviz-test-loop")
    assert loop.next() == "first"
    loop.reply(42)
    with pytest.raises(RuntimeError, match="boom"):
        loop.next()
    assert got == [42] and loop.next() is None  # ended: no more requests

    endless = InvertedLoop(lambda: [endless.request(k) for k in range(10**9)], "udviz-test-2")
    assert endless.next() == 0
    endless.reply(None)
    assert endless.next() == 1
    endless.close()  # the waiting request raises inside the helper, which ends
    assert not [t for t in threading.enumerate() if t.name.startswith("udviz-test")]
