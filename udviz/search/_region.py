"""Sequential UD's per-stage arithmetic for one trust region, compiled.

A stage of sequential UD is a few runs per region, so on a fast plant the time between
simulations is what numpy's per-call cost adds up to over the few dozen small array
operations a region's proposal takes. These kernels do each step in one compiled call:
the metamodel's target (:func:`fit_target`), the runs' weights (:func:`weights`) and a
region's metamodel points (:func:`model_points`: the fit, the box's new shape, the
minimisers, the long step and the pattern move). Each computes what the numpy
expressions it replaced computed, in the same order of operations (sums as numpy adds
them, :func:`mean`), so that a search takes the same runs, to the last bit where numpy
and the C library round ``exp`` and ``log`` alike (tests/test_region_kernels.py holds
those expressions and compares them). Two exceptions, both under constraints: the
penalties of broken constraints are added in the constraints' order (the numpy code
followed a Python set's, which differs from it from nine constraints on), and a
constraint's linear test ``b + a.z`` is a compiled dot product, not numpy's.

Coordinates: ``u`` the gains scaled to the unit cube; ``z = (u - c) / r`` in a region
of centre ``c`` and half-widths ``r``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from udviz.search import _polish, _quadratic
from udviz.search._quadratic import ITERATIONS, TOL, _best_core, _minimize_box

__all__ = ["MARGIN", "PENALTY", "fit_target", "in_box", "mean", "minimize_within", "model_points",
           "reach", "shaped", "warm_up", "weights"]

#: The penalty weight on a broken linear limit, and the margin (in units of the
#: constraint's spread) the minimiser aims inside it (:func:`minimize_within`).
PENALTY = 1e6
MARGIN = 1e-4


@njit(cache=True, error_model="numpy")
def _block(a, lo, n):  # pragma: no cover - compiled
    """The sum numpy takes of ``a[lo:lo + n]``, ``n <= 128`` (eight accumulators from 8 on)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r = np.empty(8)
    for j in range(8):
        r[j] = a[lo + j]
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += a[lo + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True, error_model="numpy")
def mean(a):  # pragma: no cover - compiled
    """``np.mean(a)`` of a contiguous 1-D float array, to the last bit.

    As numpy sums (pairwise): blocks of at most 128 entries (:func:`_block`), longer runs
    split in two at a multiple of 8 below the middle and the halves' sums added. The
    splitting is done with a stack (a recursive kernel crashed when loaded from numba's
    cache); 64 entries hold the splits of any array up to about 1e11 entries. A mean of
    zero may differ from numpy's in its sign.
    """
    n = a.shape[0]
    if n == 0:
        return np.nan
    los = np.empty(64, dtype=np.int64)
    ns = np.empty(64, dtype=np.int64)
    done = np.empty(64, dtype=np.bool_)  # both halves summed: add them
    vals = np.empty(64)
    top, nv = 0, 0
    los[0], ns[0], done[0] = 0, n, False
    while top >= 0:
        lo, m, both = los[top], ns[top], done[top]
        top -= 1
        if m <= 128:
            vals[nv] = _block(a, lo, m)
            nv += 1
        elif both:
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
        else:
            half = m // 2
            half -= half % 8
            for item in ((lo, m, True), (lo + half, m - half, False), (lo, half, False)):
                top += 1
                los[top], ns[top], done[top] = item
    return vals[0] / n


@njit(cache=True, error_model="numpy")
def fit_target(cost, feasible, s):  # pragma: no cover - compiled
    """What the metamodel may fit: the cost and a log of it, shape (2, runs); NaN: unused.

    Row 0 is ``(cost - best) / scale``, row 1 ``log1p((cost - best) / scale)``, with
    ``scale`` the larger of ``|best|`` and a tenth of the median cost's excess over the
    best: row 1 is the log of the cost ratio where costs span decades above a positive
    best (as ITAE costs do), close to row 0 near a best of 0, and defined for costs of any
    sign. Diverged runs are left out, and so are infeasible ones when more than
    ``s + 1`` runs are feasible.
    """
    n = cost.shape[0]
    use = np.isfinite(cost)
    both = 0
    for k in range(n):
        if use[k] and feasible[k]:
            both += 1
    if both > s + 1:
        for k in range(n):
            use[k] = use[k] and feasible[k]
    out = np.full((2, n), np.nan)
    m = use.sum()
    if m == 0:
        return out
    c = np.sort(cost[use])
    best = c[0]
    median = c[m // 2] if m % 2 else (c[m // 2 - 1] + c[m // 2]) / 2.0
    scale = max(abs(best), 0.1 * (median - best), 1e-300)
    for k in range(n):
        if use[k]:
            out[0, k] = (cost[k] - best) / scale
            out[1, k] = np.log1p(out[0, k])
    return out


@njit(cache=True, error_model="numpy")
def weights(U, target, c, r, falloff):  # pragma: no cover - compiled
    """Each run's weight in a region's fit and whether the fit may use it.

    ``d = max(|U - c| / r)`` per run (half-widths from the centre), ``w = exp(-falloff
    max(d - 1, 0)^2)``; a run is used where its target is finite and ``w > 1e-3``.
    """
    n, s = U.shape
    w = np.empty(n)
    use = np.empty(n, dtype=np.bool_)
    for k in range(n):
        d = 0.0
        for i in range(s):
            d = max(d, abs(U[k, i] - c[i]) / r[i])
        e = max(d - 1.0, 0.0)
        w[k] = np.exp(-falloff * (e * e))
        use[k] = np.isfinite(target[0, k]) and w[k] > 1e-3
    return w, use


@njit(cache=True, error_model="numpy")
def shaped(widths, curvature, most):  # pragma: no cover - compiled
    """Half-widths halfway (geometrically) to those that equalise the model's curvature.

    ``curvature``: the model's ``H_ii`` in region coordinates (``z_i = (u_i - c_i) /
    (radius * widths_i)``); along a gain where it is ``w^2 H_ii``, a width ``w / sqrt(
    H_ii)`` would make it 1. Gains of no positive curvature get the widest. Geometric
    mean 1, each within ``[1 / most, most]``.
    """
    s = widths.shape[0]
    widest = -np.inf
    target = np.empty(s)
    for i in range(s):
        if curvature[i] > 0:
            target[i] = widths[i] / np.sqrt(curvature[i])
            widest = max(widest, target[i])
    if widest == -np.inf:
        return widths.copy()
    new = np.empty(s)
    logs = np.empty(s)
    for i in range(s):
        new[i] = np.sqrt(widths[i] * (target[i] if curvature[i] > 0 else widest))
        logs[i] = np.log(new[i])
    g = np.exp(mean(logs))
    for i in range(s):
        new[i] = min(max(new[i] / g, 1.0 / most), most)
    return new


@njit(cache=True, error_model="numpy")
def reach(u, g, H, scale):  # pragma: no cover - compiled
    """``u`` with each gain the model descends along past ``scale`` half-widths on its bound.

    Along gain ``i`` alone the model is ``g_i z + H_ii z^2 / 2`` (region coordinates);
    where it has no minimum (``H_ii <= 0``) or one beyond ``scale`` (``|g_i / H_ii| >
    scale``), the gain goes to the bound of its range it descends to (``g_i < 0``: the
    upper). Optimal gains often sit on a bound a trust region would need many stages to
    reach; gains in a curved valley (large ``H_ii``) stay where ``u`` has them.
    """
    out = u.copy()
    for i in range(u.shape[0]):
        d = H[i, i]
        if g[i] != 0 and (d <= 0 or abs(g[i] / d) > scale):
            out[i] = 1.0 if g[i] < 0 else 0.0
    return out


@njit(cache=True, error_model="numpy")
def minimize_within(g, H, lo, hi, LB, LA, weight, margin):  # pragma: no cover - compiled
    """Box minimiser of the quadratic, with a quadratic penalty on broken linear limits.

    Limit ``j`` is ``LB[j] + LA[j].z <= 0``. Limits the point breaks are added to the
    penalty until none more is broken (at most five rounds): the penalty ``weight *
    (b + margin + a.z)^2`` of each is a quadratic, so every round is one box-constrained
    quadratic; the margin (in units of the constraint's spread) aims just inside, where
    an optimum on a constraint is met.
    """
    s = g.shape[0]
    z, _ = _minimize_box(g, H, lo, hi, ITERATIONS, TOL)
    active = np.zeros(LB.shape[0], dtype=np.bool_)
    for _ in range(5):
        more = False
        for j in range(LB.shape[0]):
            if LB[j] + margin + np.dot(LA[j], z) > 0 and not active[j]:
                active[j] = True
                more = True
        if not more:
            break
        gp, Hp = g.copy(), H.copy()
        for j in range(LB.shape[0]):
            if active[j]:
                coef = 2 * weight * (LB[j] + margin)
                for i in range(s):
                    gp[i] += coef * LA[j, i]
                    for k in range(s):
                        Hp[i, k] += 2 * weight * (LA[j, i] * LA[j, k])
        z, _ = _minimize_box(gp, Hp, lo, hi, ITERATIONS, TOL)
    return z


@njit(cache=True, error_model="numpy")
def _clip01(x):  # pragma: no cover - compiled
    out = x.copy()
    for i in range(x.shape[0]):
        out[i] = 0.0 if x[i] < 0.0 else (1.0 if x[i] > 1.0 else x[i])
    return out


@njit(cache=True, error_model="numpy")
def _is_new(u, P, k):  # pragma: no cover - compiled
    """``u`` differs by more than 1e-9 in some gain from each of ``P[:k]``."""
    for j in range(k):
        same = True
        for i in range(u.shape[0]):
            if not abs(u[i] - P[j, i]) <= 1e-9:
                same = False
                break
        if same:
            return False
    return True


@njit(cache=True, error_model="numpy")
def model_points(U, target, c, r, falloff, ridge, scales, move, LB, LA, shape, widths,
                 widest, shape_q2):  # pragma: no cover - compiled
    """A region's metamodel points, in the order sequential UD proposes them.

    The runs' :func:`weights`; with more than ``s + 1`` runs used, the best quadratic
    (:func:`udviz.search._quadratic.best_fit`) of ``target`` at ``(U - c) / r``, its
    :func:`minimize_within` over the box times each of ``scales``, and (without limits)
    the :func:`reach` of the last; then, if ``move`` is not empty, ``c + move``. Each is
    cut to the unit cube and kept if it differs by more than 1e-9 from those computed
    before it (the long step is computed after the minimisers). Returned in the order:
    the long step, the minimisers, the pattern move.

    Returns the points (k, s); which gains sit on a bound the model would take them
    beyond (``held``); and, where ``shape`` is set and the fit's left-out ``q2`` is at
    least ``shape_q2``, the :func:`shaped` widths and True (else ``widths`` and False).
    """
    n, s = U.shape
    w, use = weights(U, target, c, r, falloff)
    P = np.empty((len(scales) + 2, s))
    k = 0
    held = np.zeros(s, dtype=np.bool_)
    new_widths, did_shape = widths, False
    m = use.sum()
    if m > s + 1:
        Z = np.empty((m, s))
        Y = np.empty((target.shape[0], m))
        wu = np.empty(m)
        j = 0
        for row in range(n):
            if use[row]:
                for i in range(s):
                    Z[j, i] = (U[row, i] - c[i]) / r[i]
                for t in range(target.shape[0]):
                    Y[t, j] = target[t, row]
                wu[j] = w[row]
                j += 1
        g, H, q2 = _best_core(Z, Y, wu, ridge)
        if shape and q2 >= shape_q2:
            new_widths, did_shape = shaped(widths, np.diag(H).copy(), widest), True
        u = c.copy()
        for scale in scales:
            lo = np.empty(s)
            hi = np.empty(s)
            for i in range(s):
                lo[i] = (max(c[i] - scale * r[i], 0.0) - c[i]) / r[i]
                hi[i] = (min(c[i] + scale * r[i], 1.0) - c[i]) / r[i]
            z = minimize_within(g, H, lo, hi, LB, LA, PENALTY, MARGIN)
            u = _clip01(c + r * z)
            if _is_new(u, P, k):
                P[k] = u
                k += 1
        for i in range(s):
            held[i] = (c[i] >= 1.0 - 1e-12 and g[i] < 0) or (c[i] <= 1e-12 and g[i] > 0)
        if LB.shape[0] == 0:
            far = reach(u, g, H, scales[-1])
            if _is_new(far, P, k):
                for j in range(k, 0, -1):
                    P[j] = P[j - 1]
                P[0] = far
                k += 1
    if move.shape[0]:
        step = _clip01(c + move)
        if _is_new(step, P, k):
            P[k] = step
            k += 1
    return P[:k].copy(), held, new_widths, did_shape


@njit(cache=True, error_model="numpy")
def in_box(D, c, r, held):  # pragma: no cover - compiled
    """Points ``D`` of the unit cube laid over the box ``c +- r``, cut to the unit cube.

    ``clip(c + r (2 D - 1), 0, 1)`` row by row, with the gains marked ``held`` at ``c``.
    """
    out = np.empty(D.shape)
    for k in range(D.shape[0]):
        out[k] = _clip01(c + r * (2.0 * D[k] - 1.0))
        for i in range(D.shape[1]):
            if held[i]:
                out[k, i] = c[i]
    return out


def warm_up() -> None:
    """Compile sequential UD's kernels once, so that later processes load them from cache.

    These, the last phase's (:mod:`udviz.search._polish`) and the metamodel's
    (:func:`udviz.search._quadratic.warm_up`), for the argument types a search passes
    (its history's columns are read-only). ``make`` runs it after installing (with
    :func:`udviz.sim.warm_up`); without it a fresh install's first sequential UD
    compiles them (about half a minute).
    """
    _quadratic.warm_up()
    rng = np.random.default_rng(0)
    U = rng.random((12, 2))
    cost, feasible = U.sum(axis=1), np.ones(12, dtype=bool)
    cost.setflags(write=False)
    feasible.setflags(write=False)
    target = fit_target(cost, feasible, 2)
    c, r = U[0], np.full(2, 0.2)
    weights(U, target, c, r, 0.25)
    for limits in ((np.empty(0), np.empty((0, 2))), (np.zeros(1), np.ones((1, 2)))):
        model_points(U, target, c, r, 0.25, 1e-6, (1.0, 2.0), np.zeros(2), *limits, True,
                     np.ones(2), 20.0, 0.5)
    in_box(U[:4], c, r, np.zeros(2, dtype=bool))
    S = np.vstack([np.zeros(2), _polish.start_points(c, 0.02) - c])
    g, H, _ = _polish.least_change(S, (S**2).sum(axis=1), np.zeros((2, 2)))
    _polish._step(c, g, H, 0.02)
