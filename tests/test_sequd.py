"""Sequential UD: its metamodel against closed forms and scipy, and what the search does."""

import subprocess
import sys
import threading

import numpy as np
import pytest
from scipy.optimize import minimize

from udviz import Factor, ParameterSpace, Problem
from udviz.design import UniformDesign, uniform_design
from udviz.search import SequentialUD, search
from udviz.search import _quadratic as quad
from udviz.search.ud import _Region


def rosenbrock(d: int = 4) -> Problem:
    """Rosenbrock on [-2, 2]^d: minimum 0 at (1, ..., 1), off the box's centre."""
    space = ParameterSpace([Factor(f"x{i}", -2.0, 2.0) for i in range(d)])

    def f(K):
        return (100 * (K[:, 1:] - K[:, :-1] ** 2) ** 2 + (1 - K[:, :-1]) ** 2).sum(axis=1)

    return Problem.from_function(f, space, name="rosenbrock", vectorized=True)


def bound_optimum() -> Problem:
    """A bowl whose minimum 0.25 lies on two bounds: (1, 0, 0.3) in [0, 1]^3."""
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1), Factor("c", 0, 1)])
    target = np.array([1.2, -0.3, 0.3])  # outside the box in a and b

    def f(K):
        return ((K - target) ** 2 * [2.0, 1.0, 3.0]).sum(axis=1) + 0.04

    return Problem.from_function(f, space, name="bound", vectorized=True)


def test_fit_recovers_a_quadratic_exactly():
    rng = np.random.default_rng(1)
    s = 4
    A = rng.normal(size=(s, s))
    H = A @ A.T - 2 * np.eye(s)  # indefinite
    g = rng.normal(size=s)
    Z = rng.uniform(-1, 1, size=(60, s))
    y = 3.0 + Z @ g + 0.5 * np.einsum("ni,ij,nj->n", Z, H, Z)
    g_fit, H_fit, r2, q2 = quad.fit(Z, y, np.ones(len(Z)), ridge=0.0)
    assert r2 == pytest.approx(1.0)
    assert q2 == pytest.approx(1.0)  # an exact model predicts every left-out point
    np.testing.assert_allclose(g_fit, g, atol=1e-8)
    np.testing.assert_allclose(H_fit, H, atol=1e-8)


def test_one_solve_for_several_targets_fits_each_as_lstsq_does():
    # the weighted, ridge-free fit is weighted least squares: numpy's lstsq on sqrt(w) rows
    rng = np.random.default_rng(4)
    Z = rng.uniform(-1, 1, size=(40, 3))
    Y = np.vstack([np.sin(Z).sum(axis=1), np.exp(Z[:, 0]) * Z[:, 2]])
    w = rng.uniform(0.2, 1.0, size=40)
    i, j = np.triu_indices(3)
    A = np.hstack([np.ones((40, 1)), Z, Z[:, i] * Z[:, j]])
    for (g, H, r2, _), y in zip(quad.fit_many(Z, Y, w, ridge=0.0), Y, strict=True):
        theta = np.linalg.lstsq(A * np.sqrt(w)[:, None], y * np.sqrt(w), rcond=None)[0]
        np.testing.assert_allclose(g, theta[1:4], atol=1e-7)
        np.testing.assert_allclose(np.diag(H), 2 * theta[4:][i == j], atol=1e-7)
        resid = y - A @ theta
        mean = w @ y / w.sum()
        assert r2 == pytest.approx(1 - w @ resid**2 / (w @ (y - mean) ** 2), abs=1e-9)
        assert quad.fit(Z, y, w, ridge=0.0)[2] == pytest.approx(r2, abs=1e-12)


@pytest.mark.parametrize("terms", ["full", "separable"])
def test_left_out_fit_is_the_refit_without_the_point(terms):
    # q2 from the leverages against refitting the weighted ridge quadratic without each run
    rng = np.random.default_rng(7)
    n, s, ridge = 30, 3, 1e-2
    Z = rng.uniform(-1, 1, size=(n, s))
    y = np.cos(Z).sum(axis=1) + Z[:, 0] * Z[:, 1] + 0.05 * rng.normal(size=n)
    w = rng.uniform(0.3, 1.0, size=n)
    i, j = np.triu_indices(s) if terms == "full" else (np.arange(s), np.arange(s))
    A = np.hstack([np.ones((n, 1)), Z, Z[:, i] * Z[:, j]])
    pen = np.r_[np.zeros(1 + s), np.full(len(i), ridge * w.sum())]
    left_out = np.empty(n)
    for k in range(n):
        keep = np.arange(n) != k
        Ak, wk = A[keep], w[keep]
        M = (Ak * wk[:, None]).T @ Ak + np.diag(pen)  # the full data's penalty, as documented
        theta = np.linalg.solve(M, (Ak * wk[:, None]).T @ y[keep])
        left_out[k] = y[k] - A[k] @ theta
    mean = w @ y / w.sum()
    expected = 1 - w @ left_out**2 / (w @ (y - mean) ** 2)
    got = quad.fit(Z, y, w, ridge=ridge, terms=terms)
    assert got.q2 == pytest.approx(expected, rel=1e-6)
    assert got.q2 < got.r2


def test_separable_fit_is_lstsq_on_the_squares_and_has_no_cross_terms():
    rng = np.random.default_rng(3)
    Z = rng.uniform(-1, 1, size=(25, 4))
    y = 2.0 + Z @ [1.0, -1.0, 0.5, 0.0] + (Z**2) @ [3.0, 1.0, 0.0, 2.0] + Z[:, 0] * Z[:, 3]
    g, H, r2, _ = quad.fit(Z, y, np.ones(25), ridge=0.0, terms="separable")
    theta = np.linalg.lstsq(np.hstack([np.ones((25, 1)), Z, Z**2]), y, rcond=None)[0]
    np.testing.assert_allclose(g, theta[1:5], atol=1e-8)
    np.testing.assert_allclose(H, np.diag(2 * theta[5:]), atol=1e-8)
    assert r2 < 1.0  # the cross term it cannot fit


def test_left_out_fit_prefers_the_separable_model_where_runs_are_few():
    # 12 gains, 40 runs of a separable bowl with noise: the 91-coefficient quadratic
    # interpolates (r2 near 1) but predicts left-out runs worse than the 25-coefficient one
    rng = np.random.default_rng(5)
    Z = rng.uniform(-1, 1, size=(40, 12))
    y = ((Z - 0.3) ** 2).sum(axis=1) + 0.05 * rng.normal(size=40)
    full = quad.fit(Z, y, np.ones(40), ridge=1e-6)
    separable = quad.fit(Z, y, np.ones(40), ridge=1e-6, terms="separable")
    assert full.r2 > separable.r2
    assert separable.q2 > full.q2
    np.testing.assert_allclose(np.diag(separable.H), 2.0, atol=0.3)


def test_best_fit_takes_the_kind_and_target_that_predict_left_out_runs_best():
    rng = np.random.default_rng(6)
    # a rotated bowl, exactly quadratic in row 1 and its exponential in row 0: the full
    # quadratic of row 1 predicts every left-out run (q2 = 1) and is taken, with its H
    A = rng.normal(size=(4, 4))
    H_true = A @ A.T + np.eye(4)
    Z = rng.uniform(-1, 1, size=(60, 4))
    q = Z @ [0.5, -1.0, 0.0, 2.0] + 0.5 * np.einsum("ni,ij,nj->n", Z, H_true, Z)
    g, H, q2 = quad.best_fit(Z, np.vstack([np.exp(q), q]), np.ones(60), ridge=0.0)
    assert q2 == pytest.approx(1.0)
    np.testing.assert_allclose(H, H_true, atol=1e-7)
    np.testing.assert_allclose(g, [0.5, -1.0, 0.0, 2.0], atol=1e-7)
    # few noisy runs of a separable bowl in 12 gains: the separable quadratic, whose q2
    # is the higher of the two (see the test above), with no cross terms
    Z = rng.uniform(-1, 1, size=(40, 12))
    y = ((Z - 0.3) ** 2).sum(axis=1) + 0.05 * rng.normal(size=40)
    g, H, q2 = quad.best_fit(Z, y[None], np.ones(40), ridge=1e-6)
    sep = quad.fit(Z, y, np.ones(40), ridge=1e-6, terms="separable")
    assert q2 == pytest.approx(sep.q2) and q2 > quad.fit(Z, y, np.ones(40), ridge=1e-6).q2
    np.testing.assert_allclose(H, np.diag(np.diag(H)))
    np.testing.assert_allclose(np.diag(H), 2.0, atol=0.3)
    # no finite fit (a target overflowing the algebra): a flat model and -inf
    g, H, q2 = quad.best_fit(Z, np.full((1, 40), 1e308) * rng.uniform(1, 1.5, 40),
                             np.ones(40), ridge=1e-6)
    assert q2 == -np.inf and not g.any() and not H.any()


def test_a_fit_whose_residuals_overflow_has_r2_and_q2_of_minus_infinity():
    # a residual of 1e157 squares to inf whatever its small weight: no fit to speak of
    Z, y, w = np.array([[-1.0], [1.0], [0.0]]), np.array([0.0, 0.0, 1e157]), np.array(
        [1e-10, 1e-10, 1.0])
    got = quad.fit(Z, y, w, ridge=1.0, terms="separable")
    assert got.r2 == -np.inf and got.q2 == -np.inf


def test_ridge_shrinks_only_the_curvature():
    rng = np.random.default_rng(2)
    Z = rng.uniform(-1, 1, size=(8, 3))  # fewer points than the 10 coefficients
    y = 1.0 + Z @ np.array([1.0, -2.0, 0.5])  # a plane
    g, H, *_ = quad.fit(Z, y, np.ones(8), ridge=1e-2)
    np.testing.assert_allclose(g, [1.0, -2.0, 0.5], atol=1e-6)
    assert np.abs(H).max() < 1e-6


@pytest.mark.parametrize("seed", range(5))
def test_box_minimum_matches_scipy_on_convex_models(seed):
    rng = np.random.default_rng(seed)
    s = 6
    A = rng.normal(size=(s, s))
    H = A @ A.T + 0.1 * np.eye(s)
    g = rng.normal(size=s) * 3
    lo, hi = -rng.uniform(0.2, 1, s), rng.uniform(0.2, 1, s)
    z, value = quad.minimize_box(g, H, lo, hi, iterations=20_000, tol=1e-13)
    ref = minimize(lambda x: g @ x + 0.5 * x @ H @ x, np.zeros(s), jac=lambda x: g + H @ x,
                   method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True)),
                   options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10_000})
    assert value == pytest.approx(ref.fun, rel=1e-6, abs=1e-9)
    np.testing.assert_allclose(z, ref.x, atol=1e-4)
    assert np.all(z >= lo) and np.all(z <= hi)


def test_box_minimum_of_a_concave_model_is_a_corner():
    g, H = np.array([0.1, -0.2]), -np.eye(2)
    z, value = quad.minimize_box(g, H, -np.ones(2), np.ones(2))
    corners = [np.array([a, b]) for a in (-1, 1) for b in (-1, 1)]
    best = min(corners, key=lambda c: g @ c + 0.5 * c @ H @ c)
    np.testing.assert_allclose(z, best)
    assert value == pytest.approx(g @ best + 0.5 * best @ H @ best)


def narrow_valley() -> Problem:
    """A valley 100 times narrower across ``a`` than along ``b``, curved: minimum 0."""
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1), Factor("c", 0, 1)])

    def f(K):
        return (1e4 * (K[:, 0] - 0.3 - 0.05 * np.sin(3 * K[:, 1])) ** 2
                + (K[:, 1] - 0.7) ** 2 + 0.1 * (K[:, 2] - 0.4) ** 4)

    return Problem.from_function(f, space, name="valley", vectorized=True)


def test_region_widths_move_halfway_to_equal_curvature():
    from udviz.search._region import shaped as _shaped

    # curvatures 4, 1, 1/4 in the box's coordinates: widths 1/2, 1, 2 would equalise them
    np.testing.assert_allclose(_shaped(np.ones(3), np.array([4.0, 1.0, 0.25]), 20.0),
                               np.sqrt([0.5, 1.0, 2.0]))
    # no curvature along a gain: the widest there; geometric mean 1; within [1/most, most]
    w = _shaped(np.ones(3), np.array([4.0, -1.0, 1.0]), 20.0)
    np.testing.assert_allclose(w, np.sqrt([0.5, 1.0, 1.0]) / 0.5 ** (1 / 6))
    assert np.prod(w) == pytest.approx(1.0)
    np.testing.assert_allclose(_shaped(np.ones(2), np.array([1e6, 1e-6]), 2.0), [0.5, 2.0])
    # repeated on a fixed quadratic (curvature a_i along gain i), the widths go to
    # a_i^(-1/2), scaled to geometric mean 1: the model's curvature the same along each
    a, r = np.array([1e4, 1.0, 100.0]), 0.01
    w = np.ones(3)
    for _ in range(40):
        w = _shaped(w, a * (r * w) ** 2, 1e3)
    want = a ** -0.5 / np.exp(np.mean(np.log(a ** -0.5)))
    np.testing.assert_allclose(w, want, rtol=1e-9)


def test_a_narrow_valley_is_followed_by_a_region_longer_along_it():
    p = narrow_valley()
    for seed in range(3):  # the regions alone, without the last phase
        r = search(p, "sequd", 301, seed=seed, polish=0)
        assert r.best["cost"] < 1e-6  # square boxes (_widest = 0) end at 7e-6 to 1e-3
        a, b, c = r.best_gains.values()
        assert b == pytest.approx(0.7, abs=1e-3) and c == pytest.approx(0.4, abs=0.05)
        assert a == pytest.approx(0.3 + 0.05 * np.sin(3 * b), abs=1e-5)
    method = SequentialUD(polish=0)
    search(p, method, 301, seed=0)
    (region,) = method._regions
    # narrowest across the valley (a), longer along it (b), longest where the cost is
    # flattest (c: a quartic)
    assert region.widths[0] < region.widths[1] / 5 < region.widths[2] / 5


def test_a_region_is_shaped_once_a_stage_whatever_its_retries():
    from udviz.search._region import fit_target as _fit_target
    from udviz.search.evaluation import _order

    p = narrow_valley()
    method = SequentialUD(polish=0)  # the regions run to the end
    r = search(p, method, 60, seed=0)  # where its model predicts the runs left out
    U = method._to_unit(r.runs[p.space.names].to_numpy())
    target = _fit_target(r.runs["cost"].to_numpy(), r.runs["feasible"].to_numpy(), 3)
    (region,) = method._regions
    region.widths, region.shaped = None, -1
    method._propose(region, U, target, None, 4)
    once = region.widths.copy()
    assert not np.allclose(once, 1.0)  # the model shaped it
    method._propose(region, U, target, None, 4)  # a retry in the same stage
    np.testing.assert_array_equal(region.widths, once)
    method._stage += 1  # the next stage's model moves it on
    method._propose(region, U, target, None, 4)
    assert not np.allclose(region.widths, once)
    # a restart starts square and with no last step to repeat, and its first model in
    # this same stage shapes it again
    region.move = np.full(3, 0.01)
    method._restart(region, U, _order(r.runs["cost"].to_numpy(), r.runs["feasible"].to_numpy()))
    assert region.widths is None and region.shaped == -1 and region.move is None


def test_converges_on_rosenbrock_where_random_search_does_not():
    p = rosenbrock(4)
    costs = []
    for seed in range(3):  # each seed its own first design
        r = search(p, "sequd", 600, seed=seed)
        rand = search(p, "random", 600, seed=seed)
        assert rand.best["cost"] > 100 * r.best["cost"]
        np.testing.assert_allclose(np.array(list(r.best_gains.values())), np.ones(4),
                                   atol=0.1)
        costs.append(r.best["cost"])
    assert max(costs) < 5e-3 and np.median(costs) < 2e-3


def test_finds_an_optimum_on_the_bounds_exactly():
    r = search(bound_optimum(), "sequd", 200, seed=0)
    best = np.array(list(r.best_gains.values()))
    np.testing.assert_allclose(best, [1.0, 0.0, 0.3], atol=1e-6)
    # f(1, 0, 0.3) = 2 * 0.2^2 + 0.3^2 + 0.04
    assert r.best["cost"] == pytest.approx(2 * 0.04 + 0.09 + 0.04, abs=1e-9)


def test_stages_budget_and_no_repeats():
    p = rosenbrock(3)
    r = search(p, SequentialUD(n_first=20, n_per_stage=5), 157, seed=4)
    runs = r.runs
    assert len(runs) == 157 and not r.info["cancelled"] and r.info["ended"] is None
    gains = runs[p.space.names].to_numpy(dtype=float)
    assert len(np.unique(gains.round(12), axis=0)) == len(runs)  # no run repeated
    first = runs[runs.stage == 1]
    assert len(first) == 20
    # stage 1: the stored U_20(20^3) with its columns permuted and reflected by the seed
    levels = first[[f"level_{n}" for n in p.space.names]].to_numpy().astype(int)
    np.testing.assert_allclose(first[p.space.names].to_numpy(dtype=float),
                               p.space.candidates(levels).to_numpy())
    stored = uniform_design(20, 3).table
    matched = []
    for col in levels.T:
        hits = [j for j in range(3) if np.array_equal(col, stored[:, j])
                or np.array_equal(col, 21 - stored[:, j])]
        assert len(hits) == 1
        matched.append(hits[0])
    assert sorted(matched) == [0, 1, 2]
    # the same discrepancy as the stored table (computed afresh from the run's levels)
    assert UniformDesign(levels, "glp").cd2_squared == pytest.approx(
        uniform_design(20, 3).cd2_squared, rel=1e-12)
    # the later stages have no design levels: NaN there, the columns after run as in stage 1
    assert runs.loc[runs.stage > 1, [f"level_{n}" for n in p.space.names]].isna().all().all()
    assert list(runs.columns[:3]) == ["stage", "run", f"level_{p.space.names[0]}"]
    stages = runs["stage"].to_numpy()
    assert np.all(np.diff(stages) >= 0) and stages.max() == r.info["stages"]
    assert r.info["n_first"] == 20 and r.info["n_per_stage"] == 5
    # stage 2 is the probe (one run); later stages hold 5 runs per region at most
    assert (runs.stage == 2).sum() == 1
    assert runs.groupby("stage").size().iloc[2:].max() <= 5 * r.info["regions"]


def test_default_stage_sizes_follow_the_gains():
    for s, first, per in ((3, 30, 4), (6, 60, 4), (12, 100, 4)):
        space = ParameterSpace([Factor(f"x{i}", 0, 1) for i in range(s)])
        m = SequentialUD()
        m.start(space, 601, 0)
        assert (m.info()["n_first"], m.info()["n_per_stage"]) == (first, per)
    m = SequentialUD()
    m.start(ParameterSpace([Factor(f"x{i}", 0, 1) for i in range(6)]), 101, 0)
    assert m.info()["n_first"] == 33  # a third of a small budget
    m.start(ParameterSpace([Factor(f"x{i}", 0, 1) for i in range(12)]), 301, 0)
    assert m.info()["n_first"] == 100


def test_deterministic_for_a_seed_and_seed_matters():
    p = rosenbrock(3)
    a = search(p, "sequd", 120, seed=3).runs
    b = search(p, "sequd", 120, seed=3).runs
    c = search(p, "sequd", 120, seed=4).runs
    assert a.equals(b)
    assert not a[p.space.names].equals(c[p.space.names])
    # the seed orients the first stage's table too: another seed, another first design
    first = [r.loc[r.stage == 1, p.space.names].to_numpy() for r in (a, c)]
    assert len(first[0]) == len(first[1]) and not np.allclose(first[0], first[1])


def test_diverged_runs_are_left_out_of_the_model():
    space = ParameterSpace([Factor("a", -1, 1), Factor("b", -1, 1)])

    def f(K):
        cost = ((K - [0.5, 0.5]) ** 2).sum(axis=1)
        return np.where(K[:, 0] + K[:, 1] > 1.2, np.inf, cost)  # diverges beyond a line

    r = search(Problem.from_function(f, space, vectorized=True), "sequd", 150, seed=0)
    assert r.best["cost"] < 1e-8
    assert r.runs["diverged"].any()


def test_constraints_steer_the_search_to_the_feasible_side():
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1)])

    def f(K):
        return {"cost": ((K - 0.5) ** 2).sum(axis=1), "g": K[:, 0]}

    p = Problem.from_function(f, space, vectorized=True)
    r = search(p, "sequd", 150, seed=0, constraints=["g<=0.3"])
    best = r.best
    assert best["feasible"] and best["g"] <= 0.3
    assert best["cost"] == pytest.approx(0.2 ** 2, abs=1e-4)  # at a = 0.3, b = 0.5


def test_cancel_keeps_what_ran_and_their_stages():
    p = rosenbrock(3)
    cancel = threading.Event()
    seen = []

    def progress(done, total, best):
        seen.append(done)
        if done >= 40:
            cancel.set()

    r = search(p, "sequd", 500, seed=0, cancel=cancel, on_progress=progress, chunk=4)
    assert r.info["cancelled"] and 40 <= len(r.runs) < 500
    assert r.info["stages"] >= r.runs["stage"].max()


@pytest.mark.parametrize(("options", "message"), [
    ({"radius": 0.0}, "radius must be > 0"),
    ({"radius": 0.7}, r"radius must be in \(0, 0.5\], got 0.7"),
    ({"shrink": 1.0}, r"shrink must be in \(0, 1\), got 1.0"),
    ({"regions": 0}, "regions must be >= 1"),
    ({"probe": "no"}, "probe must be True or False, got 'no'"),
    ({"design": "best"}, "design must be one of"),
])
def test_bad_options_name_the_argument(options, message):
    with pytest.raises(ValueError, match=message):
        SequentialUD(**options)


@pytest.mark.parametrize(("options", "message"), [
    ({"n_per_stage": 2}, "n_per_stage must be >= 3"),
    ({"n_first": 3}, r"n_first must be >= 4 \(gains \+ 1\) for 3 gains, got 3"),
    ({"n_first": 900}, "n_first must be <= 100"),
])
def test_stage_sizes_are_checked_against_the_budget(options, message):
    with pytest.raises(ValueError, match=message):
        search(rosenbrock(3), SequentialUD(**options), 100)


def test_the_last_region_starts_at_the_probe_however_its_cost_ranks():
    # Styblinski-Tang in 4 gains: the quadratic trend of stage 1 points to the best basin
    # along every gain (about -0.5 each), where the probe's own cost is mediocre
    space = ParameterSpace([Factor(f"x{i}", -5.0, 5.0) for i in range(4)])
    p = Problem.from_function(lambda K: 0.5 * (K**4 - 16 * K**2 + 5 * K).sum(1), space,
                              vectorized=True)
    r = search(p, "sequd", 101, seed=0)
    runs, names = r.runs, p.space.names
    probe = runs[runs.stage == 2]
    assert len(probe) == 1 and probe["rank"].iloc[0] > 10
    u_probe = (probe[names].to_numpy()[0] + 5.0) / 10.0
    assert np.all(u_probe < 0.5)  # the trend: the negative side of every gain
    U3 = (runs.loc[runs.stage == 3, names].to_numpy() + 5.0) / 10.0
    near = np.max(np.abs(U3 - u_probe), axis=1) <= r.info["radius"] + 1e-12
    best = (runs[runs.stage == 1].sort_values("cost")[names].to_numpy()[0] + 5.0) / 10.0
    assert np.max(np.abs(best - u_probe)) > 2 * r.info["radius"]
    assert near.sum() >= 1 and not near.all()  # one region each at the best run and the probe
    # without the probe, no stage-3 run is near that point
    r0 = search(p, "sequd", 101, seed=0, probe=False)
    U3 = (r0.runs.loc[r0.runs.stage == 2, names].to_numpy() + 5.0) / 10.0
    assert not (np.max(np.abs(U3 - u_probe), axis=1) <= r.info["radius"]).any()


def test_a_probe_that_was_asked_for_but_never_told_starts_no_region():
    # driving ask() by hand, the probe's batch dropped: the regions start at the best runs
    from udviz.search.protocol import History

    space = ParameterSpace([Factor(f"x{i}", -5.0, 5.0) for i in range(3)])
    m = SequentialUD(n_first=20)
    m.start(space, 100, 0)
    h = History(3)
    first = m.ask(h)
    h.add(first.K, (first.K ** 2).sum(1), np.ones(len(first), dtype=bool), first.stage)
    probe = m.ask(h)
    assert probe.stage == 2 and len(probe) == 1  # asked for, never added to the history
    batch = m.ask(h)
    assert batch.stage == 3 and len(m._regions) == 2
    assert all(g.best < len(h) for g in m._regions)


def test_a_region_that_improved_tries_its_last_step_once_more():
    # Hooke and Jeeves's pattern move: after a stage that moved the region's best run
    # from u0 to u1, the next stage holds u1 + (u1 - u0) (cut to the ranges); after a
    # stage that did not, no such run
    from udviz.search.protocol import History

    space = ParameterSpace([Factor(f"x{i}", 0.0, 1.0) for i in range(3)])
    x = np.array([0.9, 0.25, 0.6])
    m = SequentialUD(n_first=20, regions=1, probe=False)
    m.start(space, 140, 0)
    h = History(3)
    seen = {"moved": 0, "stayed": 0, "cut": 0}
    best = None
    while (batch := m.ask(h)) is not None:
        if m._regions:
            (region,) = m._regions
            u1 = h.K[region.best]
            if best is not None and region.best != best:
                np.testing.assert_array_equal(region.move, u1 - h.K[best])
                step = np.clip(u1 + region.move, 0.0, 1.0)
                assert np.abs(batch.K - step).max(axis=1).min() <= 1e-9  # or a model point
                seen["moved"] += 1
                seen["cut"] += bool(np.any(step != u1 + region.move))
            elif best is not None:
                assert region.move is None
                seen["stayed"] += 1
            best = region.best
        # a kinked cost: the metamodel's minimisers are not where the pattern goes
        h.add(batch.K, np.abs(batch.K - x).sum(1), np.ones(len(batch), dtype=bool),
              batch.stage)
    assert min(seen.values()) >= 1, seen
    assert m._regions[0].radius > m._converged_radius  # no restart moved the region


def test_a_converged_region_restarts_in_another_basin(monkeypatch):
    # The best stage-1 run lies in a basin whose floor is 0.02; the global minimum 0 is in
    # a steeper basin the first stage samples less well.
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1)])
    x1, x2 = np.array([0.25, 0.3]), np.array([0.8, 0.75])

    def f(K):
        return np.minimum(((K - x1) ** 2).sum(1) + 0.02, 6 * ((K - x2) ** 2).sum(1))

    p = Problem.from_function(f, space, vectorized=True)
    method = SequentialUD(regions=1, probe=False, n_first=20)
    r = search(p, method, 300, seed=0)
    first = r.runs[r.runs.stage == 1].sort_values("cost").iloc[0]
    assert first["a"] < 0.5  # stage 1's best is in the local basin
    assert r.best["cost"] < 1e-4
    np.testing.assert_allclose(list(r.best_gains.values()), x2, atol=0.01)
    monkeypatch.setattr(SequentialUD, "_converged_radius", 0.0)  # never restart
    stuck = search(p, SequentialUD(regions=1, probe=False, n_first=20), 300, seed=0)
    assert stuck.best["cost"] == pytest.approx(0.02, abs=1e-9)


def test_each_restart_looks_twice_as_far_from_where_regions_converged():
    # Runs on a line from the converged point u = 0: the first restart takes the best run
    # more than 0.1 away, the next (the region converged at 0 again) more than 0.2, then 0.4
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1)])
    method = SequentialUD(regions=1)
    method.start(space, 100, 0)
    U = np.column_stack([np.linspace(0.0, 1.0, 21), np.zeros(21)])  # steps of 0.05
    order = np.arange(21)  # the nearer, the better
    region = _Region(best=0, radius=1e-5)
    starts = []
    for _ in range(4):
        region.best = 0  # converged at u = 0 again
        method._restart(region, U, order)
        starts.append(U[region.best, 0])
        assert region.radius == method.radius
    np.testing.assert_allclose(starts, [0.15, 0.25, 0.45, 0.85])
    # with no run that far the gap halves until one is found
    method._converged = [np.zeros(2)] * 6  # a gap of 3.2, cut to the whole range, then 0.5
    region.best = 0
    method._restart(region, U, order)
    assert U[region.best, 0] == pytest.approx(0.55)


def test_a_flat_cost_still_spends_the_whole_budget():
    # The metamodel's minimisers are the centre itself on a flat cost: UD points fill in.
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1), Factor("c", 0, 1)])
    p = Problem.from_function(lambda K: np.zeros(len(K)), space, vectorized=True)
    r = search(p, SequentialUD(n_per_stage=3), 400, seed=0)
    assert len(r.runs) == 400 and r.info["ended"] is None
    gains = r.runs[p.space.names].to_numpy(dtype=float)
    assert len(np.unique(gains.round(12), axis=0)) == 400


def test_metrics_named_like_gains_are_refused():
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1)])
    p = Problem.from_function(lambda K: {"cost": K.sum(1), "a": K[:, 0] * 0 + 42.0}, space,
                              vectorized=True)
    with pytest.raises(ValueError, match=r"metric names of func \['a'\] are gain names"):
        search(p, "ud", 11)


def test_the_long_step_moves_exactly_the_gains_the_model_descends_along_past_its_box():
    from udviz.search._region import reach as _reach

    u = np.full(5, 0.5)
    g = np.array([-1.0, 1.0, -0.1, 0.5, 0.0])
    H = np.diag([0.0, -1.0, 0.01, 10.0, 3.0])
    H[3, 4] = H[4, 3] = 2.0  # off-diagonal terms do not enter the one-gain test
    # gain 0: no curvature, descends up; 1: concave, descends down; 2: minimum at
    # z = 10 > 2; 3: minimum at z = -0.05, inside; 4: flat (g = 0)
    np.testing.assert_array_equal(_reach(u, g, H, 2.0), [1.0, 0.0, 1.0, 0.5, 0.5])
    # the minimum of gain 2 lies at 10 half-widths: within a box of 20 it stays
    np.testing.assert_array_equal(_reach(u, g, H, 20.0), [1.0, 0.0, 0.5, 0.5, 0.5])
    # no slope: a gain stays, even where the model is flat or concave along it
    np.testing.assert_array_equal(_reach(np.full(2, 0.5), np.zeros(2), np.diag([0.0, -1.0]),
                                         2.0), [0.5, 0.5])


def test_a_point_is_run_once_to_12_decimals_whatever_the_sign_of_its_zeros():
    method = SequentialUD()
    method.start(ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1)]), 50, 0)
    np.testing.assert_array_equal(method._fresh(np.array([[0.0, 0.5], [0.3, 0.5]])),
                                  [True, True])
    again = np.array([[-1e-17, 0.5], [-0.0, 0.5], [0.3 + 1e-14, 0.5], [0.3 + 1e-11, 0.5],
                      [0.3 + 1e-11, 0.5]])
    # -1e-17 rounds to -0.0, the same point as 0.0; 1e-14 is below the rounding, 1e-11 not
    # (once: the batch's own repeat is not new either)
    np.testing.assert_array_equal(method._fresh(again), [False, False, False, True, False])


def test_the_constraints_linear_fits_are_weighted_least_squares():
    from udviz.search.ud import _linear_limits

    rng = np.random.default_rng(3)
    Z = rng.uniform(-3, 3, (60, 3))
    w = np.exp(-0.25 * np.maximum(np.abs(Z).max(axis=1) - 1, 0) ** 2)
    # two constraints, curved (so the weights matter) and broken in places; a third never
    # broken and a fourth constant: neither has a side to keep to
    V = np.column_stack([0.5 + Z[:, 0] - 0.3 * Z[:, 1] + 0.2 * Z[:, 0] ** 2,
                         -1.0 + 0.4 * Z[:, 2] + 0.1 * Z[:, 1] ** 3,
                         -10 - Z[:, 0] ** 2, np.full(60, 2.0)])
    B, A = _linear_limits(Z, V, w)
    assert B.shape == (2,) and A.shape == (2, 3)
    X = np.hstack([np.ones((60, 1)), Z])
    for j in range(2):
        v = V[:, j]
        theta = np.linalg.lstsq(X * np.sqrt(w)[:, None], v * np.sqrt(w), rcond=None)[0]
        spread = np.sqrt(w @ (v - v.mean()) ** 2 / w.sum())
        np.testing.assert_allclose(B[j], theta[0] / spread, rtol=1e-8)
        np.testing.assert_allclose(A[j], theta[1:] / spread, rtol=1e-8, atol=1e-10)
        unweighted = np.linalg.lstsq(X, v, rcond=None)[0]
        assert np.max(np.abs(unweighted - theta)) > 1e-2  # the weights changed the fit


def test_a_gain_on_its_bound_stays_there_in_the_regions_design():
    from udviz.search._region import fit_target as _fit_target
    from udviz.search.ud import _Region

    # cost |u - x|^2 on the unit cube: with x = (1.5, 0.4, 0.6), a wants to go past its
    # upper bound, where the best run already sits; b and c have their minimum inside
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 1), Factor("c", 0, 1)])
    method = SequentialUD(n_per_stage=8)
    method.start(space, 500, 0)
    ok = np.ones(41, dtype=bool)

    def propose(best, x):
        U = np.vstack([np.random.default_rng(0).random((40, 3)), [best]])
        target = _fit_target(((U - x) ** 2).sum(axis=1), ok, 3)
        return method._propose(_Region(best=40, radius=0.2), U, target, None, 8)

    P = propose([1.0, 0.45, 0.55], [1.5, 0.4, 0.6])
    assert P.shape == (8, 3)
    assert np.all(P[:, 0] == 1.0)  # the model's points and the UD points alike
    # b and c spread over the box of half-width 0.2 around the best run
    assert np.all(np.abs(P[:, 1:] - [0.45, 0.55]) <= 0.2 + 1e-12)
    assert len(np.unique(P[:, 1].round(12))) >= 6
    # with a's minimum inside the range (and the best run off the bound), a spreads too
    P = propose([0.85, 0.45, 0.55], [0.8, 0.4, 0.6])
    assert len(np.unique(P[:, 0].round(12))) >= 6


def test_warm_up_compiles_the_kernels_a_search_calls_in_a_new_process():
    # the kernels Python calls (the others are compiled into them, and a kernel loaded
    # from the cache leaves their dispatchers untouched), for the argument types a search
    # passes: after warm_up a search, constrained or not, compiles nothing more
    code = ("import numpy as np\n"
            "from udviz import Factor, ParameterSpace, Problem\n"
            "from udviz.search import _quadratic as q, _region as r, search, warm_up\n"
            "from udviz.search import _polish as pl\n"
            "kernels = (q._best_core, q._minimize_box, r.fit_target, r.weights,\n"
            "           r.model_points, pl.least_change, pl._step)\n"
            "assert not any(k.signatures for k in kernels)\n"
            "warm_up()\n"
            "compiled = [len(k.signatures) for k in kernels]\n"
            "space = ParameterSpace([Factor(n, 0, 1) for n in 'abc'])\n"
            "p = Problem.from_function(lambda K: ((K - 0.3) ** 2).sum(axis=1), space,\n"
            "                          name='bowl', vectorized=True)\n"
            "search(p, 'sequd', 80)\n"
            "search(p, 'sequd', 80, constraints=['cost<=0.2'])\n"
            "search(p, 'sequd', 80, polish=0.3)\n"
            "print(all(compiled), [len(k.signatures) for k in kernels] == compiled)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True)
    assert out.stdout.strip() == "True True"


def test_a_stage_lays_the_stored_table_permuted_and_reflected():
    from udviz import uniform_design
    from udviz.search.ud import _stage_design

    table = uniform_design(9, 3, method="auto", seed=0).points
    rng = np.random.default_rng(5)
    order, flip = rng.permutation(3), rng.random(3) < 0.5
    expect = table[:, order]
    expect[:, flip] = 1.0 - expect[:, flip]
    got = _stage_design(9, 3, np.random.default_rng(5))
    np.testing.assert_array_equal(got, expect)
    got[:] = -1.0  # a stage's points are its own: the stored table is not changed
    np.testing.assert_array_equal(_stage_design(9, 3, np.random.default_rng(5)), expect)


# -- the last phase (polish): a least-change quadratic trust region --------------------


def _least_change_by_coefficients(S, f, H0):
    """The same model found in coefficient space: min ||H - H0||_F subject to interpolation.

    Unknowns: the constant, the gradient and the upper triangle of ``D = H - H0``; the
    Frobenius norm counts an off-diagonal entry twice, so it is scaled by sqrt(2) and the
    minimum-norm solution of the interpolation conditions (constant and gradient free)
    is a weighted least-norm problem, solved here by its normal equations.
    """
    m, s = S.shape
    iu = np.triu_indices(s)
    scale = np.where(iu[0] == iu[1], 1.0, np.sqrt(2.0))
    pairs = zip(*iu, strict=True)
    quad = np.stack([0.5 * S[:, a] * S[:, b] * (1 if a == b else 2) for a, b in pairs],
                    axis=1) / scale  # columns for D's entries, scaled to unit norm weight
    free = np.hstack([np.ones((m, 1)), S])
    rhs = f - 0.5 * np.einsum("ij,jk,ik->i", S, H0, S)
    # min |d|^2 subject to free @ x + quad @ d = rhs: d = quad^T y, free^T y = 0
    n = free.shape[1]
    K = np.block([[quad @ quad.T, free], [free.T, np.zeros((n, n))]])
    y = np.linalg.solve(K, np.concatenate([rhs, np.zeros(n)]))
    d = quad.T @ y[:m] / scale
    D = np.zeros((s, s))
    D[iu] = d
    D = D + D.T - np.diag(np.diag(D))
    return y[m + 1:], H0 + D


def test_least_change_model_is_the_nearest_interpolating_quadratic():
    from udviz.search._polish import least_change

    rng = np.random.default_rng(3)
    s = 4
    A = rng.normal(size=(s, s))
    H_true = A @ A.T
    g_true = rng.normal(size=s)

    def q(S):
        return S @ g_true + 0.5 * np.einsum("ij,jk,ik->i", S, H_true, S)

    # the centre and +-r along each gain, from H0 = 0: gradient and diagonal exact, and no
    # cross term (nothing in these points asks for one)
    r = 0.1
    S = np.vstack([np.zeros(s)] + [sgn * r * np.eye(s)[i] for i in range(s) for sgn in (1, -1)])
    g, H, ok = least_change(S, q(S), np.zeros((s, s)))
    assert ok
    np.testing.assert_allclose(g, g_true, rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.diag(H), np.diag(H_true), rtol=0, atol=1e-8)
    np.testing.assert_allclose(H - np.diag(np.diag(H)), 0, atol=1e-8)
    # from the true Hessian nothing changes
    g, H, ok = least_change(S, q(S), H_true)
    np.testing.assert_allclose(H, H_true, rtol=0, atol=1e-9)
    np.testing.assert_allclose(g, g_true, rtol=0, atol=1e-10)
    # points in general position and a wrong H0: interpolates, and matches the primal
    # least-norm solution found in coefficient space
    S = np.vstack([np.zeros(s), rng.uniform(-0.2, 0.2, size=(2 * s, s))])
    H0 = np.eye(s)
    g, H, ok = least_change(S, q(S), H0)
    model = S @ g + 0.5 * np.einsum("ij,jk,ik->i", S, H, S)
    np.testing.assert_allclose(model, q(S), rtol=0, atol=1e-10)
    g_ref, H_ref = _least_change_by_coefficients(S, q(S), H0)
    np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(g, g_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-12)


def test_a_failed_step_with_a_far_run_in_the_set_repairs_the_set_first():
    from udviz.search._polish import REPAIR, Polish

    s, rng = 3, np.random.default_rng(8)
    best = np.full(s, 0.5)
    P = Polish(best, 0.0, 0.02)
    farthest = best + np.array([0.3, -0.2, 0.25])  # 15 radii away
    far = best + np.array([-0.1, 0.24, 0.05])  # 12
    near = best + rng.uniform(-0.02, 0.02, size=(2 * s - 2, s))
    for u in (farthest, far, *near):
        P.add(u, float(np.sum((u - best) ** 2)) + 1.0)
    x = P.propose()  # a trust-region step
    P.told(x, 5.0)  # much worse than predicted: failed; the farthest run leaves the set
    assert not any(np.array_equal(y, farthest) for y in P.Y)
    assert P.repair and P.radius == 0.02  # the set is mended, the radius kept
    S_before = np.array(P.Y) - P.best
    t = int(np.argmax(np.abs(S_before).max(axis=1)))
    np.testing.assert_array_equal(P.Y[t], far)
    x = P.propose()
    assert not any(np.array_equal(y, far) for y in P.Y)  # the far run left the set
    assert np.abs(x - P.best).max() <= P.radius + 1e-15
    # its Lagrange function (1 at the far run, 0 at the others, least change from 0), found
    # in coefficient space, is largest in magnitude at x among points of the box
    e = np.zeros(len(S_before))
    e[t] = 1.0
    g, H = _least_change_by_coefficients(S_before, e, np.zeros((s, s)))

    def lag(u):
        d = np.atleast_2d(u) - P.best
        return np.abs(d @ g + 0.5 * np.einsum("ij,jk,ik->i", d, H, d))

    box = P.best + P.radius * rng.uniform(-1, 1, size=(4000, s))
    corners = P.best + P.radius * np.array(np.meshgrid(*[[-1, 1]] * s)).reshape(s, -1).T
    assert lag(x)[0] >= max(lag(box).max(), lag(corners).max()) * (1 - 1e-9)
    P.told(x, 2.0)  # the repair's run joins the set; no radius change
    assert not P.repair and P.radius == 0.02 and len(P.Y) == 2 * s + 1
    # with the whole set within REPAIR radii, a failed step halves the radius
    P.Y = [P.best + (y - P.best) * min(1.0, 0.9 * REPAIR * P.radius
                                       / max(np.abs(y - P.best).max(), 1e-300)) for y in P.Y]
    x = P.propose()
    P.told(x, 50.0)
    assert not P.repair and P.radius == 0.01


def test_the_polish_converges_on_a_smooth_valley_from_far_away():
    from udviz.search._polish import Polish, start_points

    Q, _ = np.linalg.qr(np.random.default_rng(5).normal(size=(4, 4)))
    H = Q @ np.diag([1.0, 10.0, 100.0, 1000.0]) @ Q.T  # rotated, condition 1000
    x_star = np.array([0.37, 0.61, 0.45, 0.58])

    def f(u):
        d = u - x_star
        return 0.5 * d @ H @ d + 0.2 * np.sum(d**4)

    for u0 in (np.array([0.2, 0.8, 0.5, 0.5]), np.array([0.9, 0.1, 0.1, 0.9])):
        P, runs = Polish(u0, f(u0), 0.02), 0
        while runs < 150:
            if P.need:  # a start: 2 s points around the best, as one batch
                for u in start_points(P.best, P.radius):
                    P.add(u, f(u))
                    runs += 1
            else:
                x = P.propose()
                assert np.all((0 <= x) & (x <= 1))
                assert np.abs(x - P.best).max() <= P.radius + 1e-15  # in its box
                P.told(x, f(x))  # restarts by itself once converged
                runs += 1
        # from 0.33 and 0.53 of the ranges away to 1e-5 in 150 runs
        assert np.abs(P.best - x_star).max() < 1e-5 and P.value < 1e-9


def test_the_polish_starts_around_the_best_run_then_takes_one_run_a_stage():
    p = rosenbrock(3)
    r = search(p, "sequd", 157, seed=4, polish=0.25)  # the last round(39.25) = 39 runs
    runs = r.runs
    gains = runs[p.space.names].to_numpy(dtype=float)
    assert len(runs) == 157 and r.info["ended"] is None
    assert len(np.unique(gains.round(12), axis=0)) == len(runs)  # no run repeated
    sizes = runs.groupby("stage").size()
    first = int(np.flatnonzero(np.cumsum(sizes.to_numpy()) >= 157 - 39)[0]) + 1
    before = runs[runs.stage <= sizes.index[first - 1]]
    after = sizes.iloc[first:]
    assert len(before) >= 157 - 39
    assert after.iloc[0] == 6 and (after.iloc[1:] == 1).all()  # 2 s start points, then steps
    # the start points: the best run so far +- 0.02 of the ranges along each gain
    u = (gains - p.space.lows) / (p.space.highs - p.space.lows)
    order = np.lexsort((np.arange(len(before)), before["cost"].to_numpy()))
    best = u[order[0]]
    start = u[len(before):len(before) + 6]
    np.testing.assert_allclose(np.abs(start - best).max(axis=1), 0.02, rtol=1e-12)
    assert ((np.abs(start - best) > 1e-12).sum(axis=1) == 1).all()
    assert r.best["cost"] <= before["cost"].min()
    again = search(p, "sequd", 157, seed=4, polish=0.25)
    np.testing.assert_array_equal(again.runs[p.space.names].to_numpy(), gains)


def test_the_last_phase_is_on_by_default_for_three_tenths_of_the_budget():
    p = rosenbrock(3)
    r = search(p, "sequd", 200, seed=1)
    assert r.info["polish"] == 0.3
    sizes = r.runs.groupby("stage").size().to_numpy()
    ones = len(sizes) - np.flatnonzero(sizes != 1)[-1] - 1  # the one-run stages at the end
    assert sizes[-ones - 1] == 6  # the 2 s start points, after the regions' last stage
    # it starts with the first stage that finds at most round(0.3 * 200) = 60 runs left
    assert 60 - sizes[-ones - 2] < 6 + ones <= 60
    off = search(p, "sequd", 200, seed=1, polish=0)
    # the regions to the end: none of its stages after the probe's is a single run but the
    # last (cut to the budget)
    assert (off.runs.groupby("stage").size().to_numpy()[2:-1] > 1).all()


def test_the_polish_keeps_to_feasible_runs():
    p = bound_optimum()
    r = search(p, "sequd", 150, seed=1, polish=0.3, constraints=["cost>=0.3"])
    assert r.best["feasible"] and r.best["cost"] >= 0.3
    assert r.best["cost"] == pytest.approx(0.3, abs=1e-6)  # the constraint's edge


@pytest.mark.parametrize(("polish", "message"), [
    (0.6, r"polish must be in \[0, 0.5\], got 0.6"), (-0.1, r"polish must be in \[0, 0.5\]"),
    ("a", "polish must be a real number")])
def test_bad_polish_names_the_argument(polish, message):
    with pytest.raises(ValueError, match=message):
        SequentialUD(polish=polish)
