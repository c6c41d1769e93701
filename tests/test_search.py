import math
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd
import pytest

import udviz
from udviz import Factor, ParameterSpace, Problem, helicopter_pid, uniform_design
from udviz.search import (
    METHODS,
    parse_constraint,
    sequential_ud,
    ud_search,
)


def quadratic_problem():
    space = ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1), Factor("c", 0, 2)])
    target = np.array([0.3, -0.55, 1.7])

    def f(K):
        return {"cost": ((K - target) ** 2).sum(axis=1), "dist_a": np.abs(K[:, 0] - 0.3)}

    return Problem.from_function(f, space, vectorized=True, name="quadratic"), target


def test_ud_search_is_the_papers_steps():
    p = helicopter_pid()
    r = ud_search(p, 31)
    d = uniform_design(31, 6)
    K = p.space.candidates(d).to_numpy()
    np.testing.assert_allclose(r.runs[p.space.names].to_numpy(), K)
    np.testing.assert_array_equal(r.runs[[f"level_{g}" for g in p.space.names]].to_numpy(),
                                  d.table)
    direct = p.evaluate(K)
    np.testing.assert_allclose(r.runs["cost"], direct["cost"])
    assert r.best["cost"] == direct["cost"].min()
    assert r.info["cd2_squared"] == pytest.approx(d.cd2_squared)
    assert r.cd2 == pytest.approx(d.cd2)
    assert set(r.timings) == {"design", "evaluation", "total"}


def test_constraints_rank_breakers_last():
    p, _ = quadratic_problem()
    r = ud_search(p, 50, constraints=["dist_a>=0.5"])
    ok = r.runs["dist_a"] >= 0.5
    assert r.runs["feasible"].equals(ok)
    assert r.runs.loc[ok, "rank"].max() < r.runs.loc[~ok, "rank"].min()
    assert r.best["dist_a"] >= 0.5
    with pytest.raises(ValueError, match="not a column"):
        ud_search(p, 10, constraints=["nope<=1"])
    for bad in ("overshoot_pit=5", "<=5", "x<=abc", "x<=inf"):
        with pytest.raises(ValueError, match="constraint"):
            parse_constraint(bad)


def test_sequential_ud_zooms_in_and_never_reruns():
    p, target = quadratic_problem()
    r = sequential_ud(p, 120, n_per_stage=20)
    assert r.runs["stage"].max() >= 5
    gains = r.runs[p.space.names].to_numpy()
    assert len({tuple(np.round(g, 12)) for g in gains}) == len(gains)
    assert len(r.runs) <= 120
    one_shot = ud_search(p, 120)
    assert r.best["cost"] < one_shot.best["cost"]
    assert np.abs(np.array(list(r.best_gains.values())) - target).max() < 0.05
    lows, highs = p.space.lows, p.space.highs
    assert (gains >= lows - 1e-12).all() and (gains <= highs + 1e-12).all()


@pytest.mark.parametrize("method", sorted(set(METHODS) - {"ud"}))
def test_every_method_is_seeded_and_keeps_the_budget(method):
    p, _ = quadratic_problem()
    a = METHODS[method](p, 90, seed=3)
    b = METHODS[method](p, 90, seed=3)
    assert len(a.runs) <= 90
    pd.testing.assert_frame_equal(a.runs, b.runs)
    assert a.runs["rank"].min() == 1 and a.best["cost"] == a.runs["cost"].min()
    assert a.info["method"] == method and a.info["seed"] == 3


def test_ga_improves_on_its_first_generation():
    p, _ = quadratic_problem()
    r = METHODS["ga"](p, 500, seed=1, population=50)
    first = r.runs.loc[r.runs["stage"] == 1, "cost"].min()
    assert r.best["cost"] < first / 5
    curve = r.best_so_far()
    assert curve[-1] == r.best["cost"] and curve[49] == first


def test_report_round_trip_is_exact(tmp_path):
    r = sequential_ud(helicopter_pid(), 60, n_per_stage=20, constraints=["overshoot_pit<=5"])
    path = r.to_csv(tmp_path / "report.csv")
    text = path.read_text()
    assert text.startswith("# problem: \"helicopter\"")
    back = udviz.read_report(path)
    pd.testing.assert_frame_equal(back.runs, r.runs, check_exact=True)
    assert back.info == r.info and back.timings == r.timings and back.gains == r.gains


def test_report_write_is_atomic(tmp_path, monkeypatch):
    r = ud_search(helicopter_pid(), 11)
    target = tmp_path / "r.csv"

    def boom(*args, **kwargs):
        raise OSError("disk full")

    import udviz.search.result as result_module

    target.write_text("the previous report\n")
    monkeypatch.setattr(result_module.os, "replace", boom)  # fail after the data is written
    with pytest.raises(OSError, match="disk full"):
        r.to_csv(target)
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]  # no temporary file left
    assert target.read_text() == "the previous report\n"  # the old file is untouched


def test_progress_chunks_and_cancellation():
    p = helicopter_pid()
    seen, chunks = [], []
    r = ud_search(p, 101, chunk=25, on_progress=lambda d, t, b: seen.append((d, t, b)),
                  on_chunk=chunks.append)
    assert [s[0] for s in seen] == [25, 50, 75, 100, 101]
    assert all(s[1] == 101 for s in seen)
    assert seen[-1][2] == pytest.approx(r.best["cost"])
    assert sum(len(c) for c in chunks) == 101
    cancel = threading.Event()

    def stop_after_two(done, total, best):
        if done >= 50:
            cancel.set()

    part = ud_search(p, 101, chunk=25, on_progress=stop_after_two, cancel=cancel)
    assert part.info["cancelled"] and len(part.runs) == 50
    np.testing.assert_allclose(part.runs["cost"], r.runs["cost"][:50])


def test_executor_gives_the_same_results():
    p = helicopter_pid()
    local = sequential_ud(p, 80, n_per_stage=20)
    with ThreadPoolExecutor(2) as ex:
        remote = sequential_ud(p, 80, n_per_stage=20, executor=ex, chunk=7)
    pd.testing.assert_frame_equal(local.runs, remote.runs)


def test_bad_search_input():
    p = helicopter_pid()
    with pytest.raises(ValueError, match="n must be >= 2"):
        ud_search(p, 1)
    with pytest.raises(ValueError, match=r"n must be >= 7 \(gains \+ 1\) for 6 gains, got 5"):
        ud_search(p, 5)
    with pytest.raises(ValueError, match="shrink must be in"):
        sequential_ud(p, 50, shrink=1.5)
    with pytest.raises(ValueError, match="budget must be >= 7"):
        sequential_ud(p, 1)
    with pytest.raises(ValueError, match="problem must be a udviz Problem"):
        ud_search("helicopter", 10)
    assert math.isfinite(ud_search(p, 7).best["cost"])
