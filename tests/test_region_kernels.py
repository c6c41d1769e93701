"""Sequential UD's compiled region kernels against the numpy expressions they replace.

The kernels call the C library's ``exp``, ``log`` and ``log1p``; numpy's own are
vectorised and, where the CPU has AVX-512, round some arguments differently in the last
bit. So the reference expressions below take these functions from the C library
(``math``), element by element, and the comparisons hold to the last bit on every CPU.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from udviz.search import _quadratic, _region

FALLOFF, RIDGE, SCALES, WIDEST, SHAPE_Q2 = 0.25, 1e-6, (1.0, 2.0), 20.0, 0.5

# exp, log and log1p of the C library, element by element (see the module docstring)
exp, log, log1p = (np.vectorize(f, otypes=[float]) for f in (math.exp, math.log, math.log1p))


def test_mean_is_numpys_to_the_last_bit():
    rng = np.random.default_rng(0)
    # below 8, up to a block of 128, and split once, twice and more (numpy's pairwise sum)
    for n in [*range(1, 140), 255, 256, 257, 300, 513, 1000, 4099]:
        for _ in range(3):
            a = rng.standard_normal(n) * 10.0 ** rng.uniform(-8, 8, n)
            assert _region.mean(a) == np.mean(a), n
    assert np.isnan(_region.mean(np.empty(0)))


def reference_target(cost, feasible, s):
    use = np.isfinite(cost)
    if (feasible & use).sum() > s + 1:
        use = use & feasible
    out = np.full((2, len(cost)), np.nan)
    if not use.any():
        return out
    best = cost[use].min()
    scale = max(abs(best), 0.1 * (np.median(cost[use]) - best), 1e-300)
    out[0, use] = (cost[use] - best) / scale
    out[1, use] = log1p(out[0, use])
    return out


@pytest.mark.parametrize("n", [1, 2, 7, 8, 30, 31])
def test_fit_target_is_the_scaled_cost_and_its_log(n):
    rng = np.random.default_rng(n)
    for shift in (0.0, -5.0, 1e6):
        cost = np.exp(rng.normal(0, 3, n)) + shift
        cost[rng.random(n) < 0.2] = np.inf  # diverged
        feasible = rng.random(n) < 0.7
        for s in (1, 3, 40):  # enough feasible runs, or too few to leave out the rest
            got = _region.fit_target(cost, feasible, s)
            np.testing.assert_array_equal(got, reference_target(cost, feasible, s))
    assert np.isnan(_region.fit_target(np.full(3, np.inf), np.ones(3, bool), 1)).all()
    # by hand: best 1, median 3 (feasible 1, 3, 9), scale max(1, 0.2)
    got = _region.fit_target(np.array([3.0, 1.0, 9.0, 0.5]),
                             np.array([True, True, True, False]), 1)
    np.testing.assert_allclose(got[0], [2.0, 0.0, 8.0, np.nan])
    np.testing.assert_allclose(got[1], np.log1p([2.0, 0.0, 8.0, np.nan]))


def reference_points(U, target, c, r, move, limits, shape, widths):
    """What sequential UD's proposal computed with numpy before its kernel: the points,
    held gains, the widths and whether they were shaped."""
    s = U.shape[1]
    d = np.max(np.abs(U - c) / r, axis=1)
    w = exp(-FALLOFF * np.maximum(d - 1.0, 0.0) ** 2)
    use = np.isfinite(target[0]) & (w > 1e-3)
    points: list[np.ndarray] = []

    def new(u):
        return not any(np.max(np.abs(u - q)) <= 1e-9 for q in points)

    held, out_widths, did = np.zeros(s, dtype=bool), widths, False
    if use.sum() > s + 1:
        g, H, q2 = _quadratic.best_fit((U[use] - c) / r, target[:, use], w[use], ridge=RIDGE)
        if shape and q2 >= SHAPE_Q2:
            out_widths, did = reference_shaped(widths, np.diag(H), WIDEST), True
        for scale in SCALES:
            lo = (np.maximum(c - scale * r, 0.0) - c) / r
            hi = (np.minimum(c + scale * r, 1.0) - c) / r
            z, _ = _quadratic.minimize_box(g, H, lo, hi)
            active: set[int] = set()
            for _ in range(5):
                broken = {j for j, (b, a) in enumerate(limits) if b + 1e-4 + a @ z > 0}
                if broken <= active:
                    break
                active |= broken
                gp, Hp = g.copy(), H.copy()
                for j in sorted(active):
                    b, a = limits[j]
                    gp += 2 * 1e6 * (b + 1e-4) * a
                    Hp += 2 * 1e6 * np.outer(a, a)
                z, _ = _quadratic.minimize_box(gp, Hp, lo, hi)
            u = np.clip(c + r * z, 0.0, 1.0)
            if new(u):
                points.append(u)
        held = ((c >= 1.0 - 1e-12) & (g < 0)) | ((c <= 1e-12) & (g > 0))
        if not limits:
            dH = np.diag(H)
            with np.errstate(divide="ignore", invalid="ignore"):
                far = (g != 0) & ((dH <= 0) | (np.abs(g / dH) > SCALES[-1]))
            long = u.copy()
            long[far] = np.where(g[far] < 0, 1.0, 0.0)
            if new(long):
                points.insert(0, long)
    if move is not None:
        step = np.clip(c + move, 0.0, 1.0)
        if new(step):
            points.append(step)
    return np.array(points).reshape(-1, s), held, out_widths, did


def reference_shaped(widths, curvature, most):
    pos = curvature > 0
    if not pos.any():
        return widths
    target = np.empty_like(widths)
    target[pos] = widths[pos] / np.sqrt(curvature[pos])
    target[~pos] = target[pos].max()
    new = np.sqrt(widths * target)
    new /= math.exp(np.mean(log(new)))
    return np.clip(new, 1.0 / most, most)


def cases():
    """Regions of quadratic, multimodal and bound-seeking costs, with and without a move."""
    rng = np.random.default_rng(1)
    for k in range(40):
        s = (2, 3, 6, 12)[k % 4]
        n = int(rng.integers(s + 1, 120))
        U = rng.random((n, s))
        x = rng.uniform(-0.3, 1.3, s)  # minima inside and beyond the ranges
        rot = np.linalg.qr(rng.standard_normal((s, s)))[0]
        cost = (((U - x) @ rot) ** 2 * np.logspace(0, k % 5, s)).sum(axis=1)
        if k % 3 == 0:
            cost += np.cos(20 * U).sum(axis=1)
        cost[rng.random(n) < 0.05] = np.inf
        best = int(np.argmin(cost))
        if k % 7 == 0:  # a best run on the bounds
            U[best, : s // 2] = np.where(x[: s // 2] > 0.5, 1.0, 0.0)
        target = _region.fit_target(cost, np.ones(n, bool), s)
        r = rng.uniform(0.01, 0.4) * (np.ones(s) if k % 2 else rng.uniform(0.3, 3, s))
        move = None if k % 4 == 1 else rng.normal(0, 0.05, s)
        yield U, target, U[best], r, move, bool(k % 5), rng.uniform(0.5, 2, s)


def test_model_points_match_the_numpy_proposal_in_number_order_and_value():
    shaped = seen = 0
    for U, target, c, r, move, shape, widths in cases():
        s = U.shape[1]
        want = reference_points(U, target, c, r, move, [], shape, widths)
        got = _region.model_points(U, target, c, r, FALLOFF, RIDGE, SCALES,
                                   np.empty(0) if move is None else move, np.empty(0),
                                   np.empty((0, s)), shape, widths, WIDEST, SHAPE_Q2)
        assert got[0].shape == want[0].shape
        np.testing.assert_allclose(got[0], want[0], rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(got[1], want[1])
        np.testing.assert_allclose(got[2], want[2], rtol=1e-12)
        assert got[3] == want[3]
        shaped += got[3]
        seen += len(got[0])
    assert shaped >= 15 and seen >= 80  # the cases reach the shaping and every kind of point


def test_model_points_keep_to_the_constraints_linear_limits_as_numpy_did():
    met = 0
    for U, target, c, r, move, shape, widths in cases():
        s = U.shape[1]
        rng = np.random.default_rng(s)
        limits = [(float(rng.normal(0, 0.5)), rng.standard_normal(s)) for _ in range(2)]
        want = reference_points(U, target, c, r, move, limits, shape, widths)
        LB = np.array([b for b, _ in limits])
        LA = np.array([a for _, a in limits])
        got = _region.model_points(U, target, c, r, FALLOFF, RIDGE, SCALES,
                                   np.empty(0) if move is None else move, LB, LA, shape,
                                   widths, WIDEST, SHAPE_Q2)
        assert got[0].shape == want[0].shape
        np.testing.assert_allclose(got[0], want[0], rtol=1e-9, atol=1e-12)
        # the minimisers keep (within the margin) to the side where every limit holds
        for u in got[0][: len(got[0]) - (move is not None)]:
            z = (u - c) / r
            met += all(b + a @ z <= 1e-3 for b, a in limits)
    assert met >= 40  # of 48 minimisers (two limits may not both hold in the box)


def test_weights_fall_off_outside_the_box():
    U = np.array([[0.5, 0.5], [0.6, 0.5], [0.7, 0.5], [0.5, 0.9], [0.0, 0.0]])
    target = np.array([[0.0, 1.0, 2.0, np.nan, 3.0]] * 2)
    w, use = _region.weights(U, target, U[0], np.array([0.1, 0.2]), FALLOFF)
    # 0, 1, 2, 2 and 5 half-widths out
    np.testing.assert_allclose(w, np.exp(-FALLOFF * np.array([0, 0, 1, 1, 16.0])))
    np.testing.assert_array_equal(use, [True, True, True, False, True])
    w, use = _region.weights(U, target, U[0], np.array([0.05, 0.05]), FALLOFF)
    assert not use[4] and w[4] < 1e-3  # 10 half-widths out: exp(-20.25)


def test_in_box_is_the_clipped_box_with_held_gains_at_the_centre():
    rng = np.random.default_rng(3)
    for s in (1, 2, 6, 12):
        D = rng.random((7, s))
        c = rng.random(s)
        c[0] = 1.0  # a centre on a bound: half its box lies outside the ranges
        r = rng.uniform(0.01, 0.8, s)
        held = rng.random(s) < 0.3
        P = np.clip(c + r * (2.0 * D - 1.0), 0.0, 1.0)
        P[:, held] = c[held]
        np.testing.assert_array_equal(_region.in_box(D, c, r, held), P)
        assert ((P >= 0) & (P <= 1)).all()
    # by hand: a half-width 0.5 box at 0.9 reaches 0.4 to 1.4, cut to 1
    np.testing.assert_array_equal(
        _region.in_box(np.array([[0.0, 1.0], [1.0, 0.5]]), np.array([0.9, 0.2]),
                       np.array([0.5, 0.1]), np.array([False, True])),
        [[0.4, 0.2], [1.0, 0.2]])
