import re
import threading
import time

import numpy as np
import pandas as pd
import pytest

from udviz import Factor, ParameterSpace, Problem
from udviz.search import (
    METHODS,
    Batch,
    DifferentialEvolution,
    History,
    QuasiRandom,
    SearchMethod,
    SequentialUD,
    UniformDesignSearch,
    adaptive_ga,
    de_search,
    lhs_search,
    method_names,
    method_spec,
    random_search,
    register_method,
    search,
    sequential_ud,
    sobol_search,
    start,
    ud_search,
    unregister_method,
)

ROOTS = np.sqrt([2.0, 3.0, 5.0, 7.0])


def sweep_points(j: np.ndarray, s: int, seed: int) -> np.ndarray:
    """Points of the unit cube the toy method visits: frac((j + 1) sqrt(p) + seed / 10)."""
    return np.mod(np.outer(j + 1, ROOTS[:s]) + seed / 10, 1.0)


class Sweep(SearchMethod):
    """Toy method: a fixed low-discrepancy sweep, ``per_batch`` points per stage."""

    name = "sweep"
    label = "Toy sweep"
    size = "budget"

    def __init__(self, *, per_batch: int = 5, oversize: bool = False) -> None:
        if per_batch < 1:
            raise ValueError(f"per_batch must be >= 1, got {per_batch}")
        self.per_batch = per_batch
        self.oversize = oversize
        self.closed = 0
        self.told: list[pd.DataFrame] = []
        self.history_sizes: list[int] = []

    def start(self, space, total, seed, constraints=()):
        super().start(space, total, seed, constraints)
        self._next, self._stage = 0, 0
        self.told, self.history_sizes = [], []

    def ask(self, history):
        self.history_sizes.append(len(history))
        if self._next >= self.total:
            return None
        m = 1000 if self.oversize else min(self.per_batch, self.total - self._next)
        j = np.arange(self._next, self._next + m)
        self._next += m
        self._stage += 1
        return Batch(self.space.scale(sweep_points(j, self.space.s, self.seed)), self._stage)

    def tell(self, batch, rows):
        # one numpy array per column, each of the batch's length
        assert all(isinstance(v, np.ndarray) and len(v) == len(batch) for v in rows.values())
        self.told.append(pd.DataFrame(rows))

    def info(self):
        return {"batches": self._stage, "told": sum(len(r) for r in self.told)}

    def close(self):
        self.closed += 1


def quadratic(sleep: float = 0.0, fail_after: int | None = None) -> Problem:
    space = ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1), Factor("c", 0, 2)])
    target = np.array([0.3, -0.55, 1.7])
    calls = [0]

    def f(K):
        calls[0] += 1
        if fail_after is not None and calls[0] > fail_after:
            raise RuntimeError("model blew up")
        if sleep:
            time.sleep(sleep)
        cost = ((K - target) ** 2).sum(axis=1)
        cost = np.where(K[:, 1] > 0.9, np.inf, cost)  # a corner that diverges
        return {"cost": cost, "dist_a": np.abs(K[:, 0] - 0.3)}

    return Problem.from_function(f, space, vectorized=True, name="quadratic")


@pytest.fixture
def sweep():
    spec = register_method(Sweep)
    yield spec
    unregister_method("sweep")


def test_registry_names_labels_and_sizes():
    assert method_names() == ("ud", "sequd", "ga", "random", "lhs", "sobol", "de", "cmaes",
                              "nelder-mead", "tpe", "optuna-cmaes", "cobyqa")
    labels = {n: METHODS[n].label for n in method_names()}
    assert labels == {"ud": "UD (the paper)", "sequd": "Sequential UD", "ga": "Adaptive GA",
                      "de": "Differential evolution", "random": "Random",
                      "lhs": "Latin hypercube", "sobol": "Sobol", "cmaes": "CMA-ES (pycma)",
                      "nelder-mead": "Nelder-Mead (scipy)", "tpe": "Optuna TPE",
                      "optuna-cmaes": "Optuna CMA-ES", "cobyqa": "COBYQA (scipy)"}
    assert {n for n in method_names() if METHODS[n].size == "n"} == {"ud"}
    assert METHODS["sequd"].options == ("n_first", "n_per_stage", "radius", "shrink", "regions",
                                        "probe", "design", "polish")
    assert METHODS["lhs"].options == ()  # the engine is bound by the registration
    assert method_spec("sobol").create().engine == "sobol"


def test_toy_method_through_the_orchestrator(sweep):
    p = quadratic()
    method = Sweep(per_batch=5)
    seen = []
    r = search(p, method, 23, seed=2, constraints=["dist_a>=0.5"], chunk=3,
               on_progress=lambda d, t, b: seen.append((d, t, b)))
    x = sweep_points(np.arange(23), 3, 2)
    np.testing.assert_allclose(r.runs[p.space.names].to_numpy(), p.space.scale(x))
    assert r.runs["stage"].tolist() == [1] * 5 + [2] * 5 + [3] * 5 + [4] * 5 + [5] * 3
    assert r.runs["run"].tolist() == list(range(1, 24))
    # ranks: feasible runs first, each group by cost
    feasible = (r.runs["dist_a"] >= 0.5) & ~r.runs["diverged"]
    assert r.runs["feasible"].equals(feasible)
    order = sorted(range(23), key=lambda i: (not feasible[i], r.runs["cost"][i], i))
    assert r.runs["rank"].to_numpy()[order].tolist() == list(range(1, 24))
    # the method saw the history grow and was told every row, with feasibility and run
    assert method.history_sizes == [0, 5, 10, 15, 20]
    assert [len(t) for t in method.told] == [5, 5, 5, 5, 3]
    assert method.told[1]["run"].tolist() == [6, 7, 8, 9, 10]
    assert method.told[2]["feasible"].tolist() == feasible[10:15].tolist()
    assert method.closed == 1
    assert [s[0] for s in seen] == [3, 5, 8, 10, 13, 15, 18, 20, 23]
    assert all(s[1] == 23 for s in seen)
    assert seen[-1][2] == pytest.approx(r.best["cost"])
    info = r.info
    assert {k: info[k] for k in ("method", "budget", "seed", "batches", "told", "cancelled",
                                 "runs", "problem", "constraints")} == {
        "method": "sweep", "budget": 23, "seed": 2, "batches": 5, "told": 23,
        "cancelled": False, "runs": 23, "problem": "quadratic",
        "constraints": ["dist_a>=0.5"]}
    assert set(r.timings) == {"design", "evaluation", "total"}
    # by name, through the spec, and every start() form: the same runs
    pd.testing.assert_frame_equal(search(p, "sweep", 23, seed=2, per_batch=5,
                                         constraints=["dist_a>=0.5"]).runs, r.runs)
    pd.testing.assert_frame_equal(
        METHODS["sweep"](p, 23, seed=2, constraints=["dist_a>=0.5"]).runs, r.runs)
    for run in (start(p, "sweep", 23, seed=2, constraints=["dist_a>=0.5"]),
                start(search, p, Sweep(), 23, seed=2, constraints=["dist_a>=0.5"]),
                start(METHODS["sweep"], p, 23, seed=2, constraints=["dist_a>=0.5"])):
        pd.testing.assert_frame_equal(run.result(timeout=60).runs, r.runs)
        assert run.status == "done"


def test_budget_is_never_exceeded(sweep):
    p = quadratic()
    greedy = Sweep(oversize=True)
    r = search(p, greedy, 17)
    assert len(r.runs) == 17 and r.info["budget"] == 17
    assert [len(t) for t in greedy.told] == [17]  # the 1000-run batch was cut, then no ask
    assert greedy.history_sizes == [0]
    for name in method_names():
        r = METHODS[name](p, 97, seed=1)
        assert len(r.runs) <= 97 and r.info[METHODS[name].size] == 97
        if name != "sequd":
            assert len(r.runs) == 97, name


def test_cancel_mid_run_returns_the_partial_result(sweep):
    p = quadratic()
    for stop_at, runs, told in ((10, 10, 2), (8, 8, 1)):
        cancel = threading.Event()
        method = Sweep(per_batch=5)

        def stop(done, total, best, stop_at=stop_at, cancel=cancel):
            if done >= stop_at:
                cancel.set()

        r = search(p, method, 40, chunk=3, on_progress=stop, cancel=cancel)
        assert r.info["cancelled"] is True and r.info["runs"] == len(r.runs) == runs
        assert len(method.told) == told and method.closed == 1
        full = search(p, "sweep", 40)
        pd.testing.assert_frame_equal(r.runs.drop(columns="rank"),
                                      full.runs.drop(columns="rank").iloc[:runs])
    started = threading.Event()
    run = start(quadratic(sleep=0.005), "sweep", 5000, chunk=5,
                on_progress=lambda *a: started.set())
    assert started.wait(60)
    run.cancel()
    result = run.result(timeout=60)
    assert run.status == "cancelled" and result.info["cancelled"] is True
    assert 5 <= len(result.runs) < 5000 and len(result.runs) % 5 == 0


def test_close_is_called_on_errors_and_bad_batches_are_refused():
    class Bad(SearchMethod):
        name, label = "bad", "Bad"
        closed = 0

        def ask(self, history):
            return Batch(np.zeros((2, 5)))

        def close(self):
            Bad.closed += 1

    with pytest.raises(ValueError, match=r"shape \(2, 5\); it must be \(m, 3\)"):
        search(quadratic(), Bad(), 10)
    method = Sweep()
    with pytest.raises(RuntimeError, match="model blew up"):
        search(quadratic(fail_after=2), method, 30)
    assert Bad.closed == 1 and method.closed == 1 and len(method.told) == 2


@pytest.mark.parametrize("name", method_names())
def test_constraints_rank_feasible_runs_first(name):
    p = quadratic()
    r = search(p, name, 90, seed=4, constraints=["dist_a>=0.5"])
    ok = (r.runs["dist_a"] >= 0.5) & ~r.runs["diverged"]
    assert r.runs["feasible"].equals(ok)
    assert 0 < ok.sum() < len(r.runs)
    assert r.runs.loc[ok, "rank"].max() < r.runs.loc[~ok, "rank"].min()
    feasible = r.runs[ok].sort_values("rank")
    assert feasible["cost"].is_monotonic_increasing
    assert r.best["dist_a"] >= 0.5


WRAPPERS = {"ud": ud_search, "sequd": sequential_ud, "ga": adaptive_ga, "random": random_search,
            "lhs": lhs_search, "sobol": sobol_search, "de": de_search}


@pytest.mark.parametrize("name", method_names())
def test_every_method_is_deterministic_and_matches_its_function(name):
    p = quadratic()
    a = search(p, name, 70, seed=5)
    b = METHODS[name](p, 70, seed=5)
    c = WRAPPERS[name](p, 70, seed=5) if name in WRAPPERS else b  # the peers have none
    pd.testing.assert_frame_equal(a.runs, b.runs)
    pd.testing.assert_frame_equal(a.runs, c.runs)
    assert a.info == c.info and a.info["method"] == name and a.info["seed"] == 5
    # (COBYQA's default radius starts every seed at the centre: tests/test_peers.py)
    if name in ("ga", "random", "lhs", "sobol", "de", "cmaes", "nelder-mead", "tpe",
                "optuna-cmaes"):
        other = search(p, name, 70, seed=6)
        assert not np.array_equal(other.runs[p.space.names], a.runs[p.space.names])


def _de_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "udviz-de"]


def test_de_leaves_no_thread_behind():
    baseline = threading.active_count()
    p = quadratic()
    r = search(p, "de", 100, popsize=5)  # populations of 15: the last one is cut
    assert len(r.runs) == 100 and r.runs["stage"].max() == 7
    assert threading.active_count() <= baseline and not _de_threads()
    cancel = threading.Event()
    part = search(p, "de", 300, chunk=10, cancel=cancel,
                  on_progress=lambda d, t, b: cancel.set() if d >= 40 else None)
    assert part.info["cancelled"] and len(part.runs) == 40
    assert threading.active_count() <= baseline and not _de_threads()
    with pytest.raises(RuntimeError, match="model blew up"):
        search(quadratic(fail_after=3), "de", 300)
    assert threading.active_count() <= baseline and not _de_threads()
    method = DifferentialEvolution(popsize=2)  # driven by hand, closed mid-search
    method.start(p.space, 50, 0)
    batch = method.ask(History(3))
    assert batch.K.shape == (6, 3) and len(_de_threads()) == 1
    method.close()
    assert threading.active_count() <= baseline and not _de_threads()


def test_history_best_uses_the_ranking():
    h = History(2)
    with pytest.raises(ValueError, match="no runs"):
        h.best()
    h.add(np.zeros((2, 2)), [3.0, 1.0], [True, True], 1)
    h.add(np.ones((3, 2)), [1.0, 0.0, np.inf], [True, False, False], 2)
    assert len(h) == 5 and h.best() == 1  # feasible first, ties by run order
    assert h.stage.tolist() == [1, 1, 2, 2, 2] and h.K.shape == (5, 2)
    with pytest.raises(ValueError, match="read-only"):
        h.cost[0] = -1


def test_history_keeps_every_stage_as_it_grows():
    rng = np.random.default_rng(0)
    h, parts = History(3), []
    for stage in range(1, 40):  # past several reallocations of its buffers
        K = rng.random((int(rng.integers(1, 30)), 3))
        cost = rng.random(len(K))
        feasible = cost > 0.3
        h.add(K, cost, feasible, stage)
        parts.append((K, cost, feasible, np.full(len(K), stage)))
        early = h.K  # a view taken before the next stage must keep its values
    K, cost, feasible, st = (np.concatenate(c) for c in zip(*parts, strict=True))
    np.testing.assert_array_equal(h.K, K)
    np.testing.assert_array_equal(h.cost, cost)
    np.testing.assert_array_equal(h.feasible, feasible)
    np.testing.assert_array_equal(h.stage, st)
    np.testing.assert_array_equal(early, K)
    assert h.best() == int(np.flatnonzero(feasible)[np.argmin(cost[feasible])])
    for a in (h.K, h.feasible, h.stage):
        assert not a.flags.writeable


def test_bad_methods_and_options_name_the_argument():
    p = quadratic()
    with pytest.raises(ValueError, match=r"method must be one of 'ud', 'sequd', 'ga', "
                                         r"'random', 'lhs', 'sobol', 'de', 'cmaes', "
                                         r"'nelder-mead', 'tpe', 'optuna-cmaes', 'cobyqa', "
                                         r"got 'nope'"):
        search(p, "nope", 10)
    with pytest.raises(ValueError, match=r"method 'sequd' has no option 'bogus'; its "
                                         r"options are: n_first, n_per_stage, radius, shrink"):
        search(p, "sequd", 50, bogus=1)
    with pytest.raises(ValueError, match="method 'random' has no option 'engine'"):
        search(p, "random", 50, engine="sobol")
    with pytest.raises(ValueError, match=r"engine must be one of 'random', 'lhs', 'sobol'"):
        QuasiRandom(engine="halton")
    with pytest.raises(ValueError, match=r"design must be one of 'auto', 'glp'"):
        search(p, "ud", 10, design="lhs")
    with pytest.raises(ValueError, match=r"shrink must be in \(0, 1\), got 1.5"):
        SequentialUD(shrink=1.5)
    with pytest.raises(ValueError, match=re.escape(
            "the GA's population (50) must be <= its budget (40): give a budget of at least 50")):
        search(p, "ga", 40)
    with pytest.raises(ValueError, match="popsize must be >= 1"):
        search(p, "de", 40, popsize=0)
    with pytest.raises(ValueError, match="pass them to the UniformDesignSearch constructor"):
        search(p, UniformDesignSearch(), 10, design="glp")
    with pytest.raises(ValueError, match="method must be a registered name"):
        search(p, 3, 10)
    with pytest.raises(ValueError, match="budget must be an integer"):
        search(p, "lhs", 10.0)
    with pytest.raises(ValueError, match="already registered"):
        register_method(QuasiRandom, name="ud")
    with pytest.raises(ValueError, match=r"size must be one of 'n', 'budget', got 'runs'"):
        register_method(Sweep, name="sweep2", size="runs")
    assert "sweep2" not in METHODS
    run = start(p, "nope", 10)
    with pytest.raises(ValueError, match="method must be one of"):
        run.result(timeout=60)
    assert run.status == "failed"
    with pytest.raises(ValueError, match="takes a Problem"):
        start("helicopter", "ud", 10)


def test_a_name_and_size_given_at_registration_reach_the_report():
    import functools

    from udviz.search import QuasiRandom, register_method, search, unregister_method

    register_method(functools.partial(QuasiRandom, engine="lhs"), name="lhs-alias",
                    label="LHS, counted as n", size="n")
    try:
        space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1)])
        p = Problem.from_function(lambda K: K.sum(1), space, vectorized=True)
        r = search(p, "lhs-alias", 20)
        assert r.info["method"] == "lhs-alias" and r.info["n"] == 20 and "budget" not in r.info
    finally:
        unregister_method("lhs-alias")
