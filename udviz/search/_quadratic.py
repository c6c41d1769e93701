"""Local quadratic metamodels for sequential UD: weighted ridge fit and box minimisation.

Coordinates are those of a trust region: ``z = (u - centre) / radius`` with ``u`` the
gains scaled to the unit cube, so a region is the box ``[-1, 1]^s`` cut to the ranges.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["ITERATIONS", "TERMS", "TOL", "Fit", "best_fit", "fit", "fit_many", "minimize_box",
           "warm_up"]


#: The quadratics :func:`fit_many` can fit: every second-order term, or the squares only.
TERMS = ("full", "separable")
#: :func:`minimize_box`'s projected-gradient iterations per start, and its tolerance.
ITERATIONS = 500
TOL = 1e-10


class Fit(NamedTuple):
    """A fitted quadratic ``c + g.z + z.H.z / 2`` and how well it fits.

    ``r2`` is the weighted coefficient of determination; ``q2`` the same with each
    point's residual left out of its own fit (the PRESS statistic, Allen 1974): a
    quadratic with more coefficients than the points determine has ``r2`` near 1 and a
    low ``q2``. Either is ``-inf`` where the algebra overflowed.
    """

    g: np.ndarray
    H: np.ndarray
    r2: float
    q2: float


def fit(Z: np.ndarray, y: np.ndarray, w: np.ndarray, *, ridge: float = 1e-2,
        terms: str = "full") -> Fit:
    """Weighted least-squares quadratic ``y ~ c + g.z + z.H.z / 2`` (a :class:`Fit`).

    ``terms="full"`` fits all ``(s + 1)(s + 2) / 2`` coefficients, ``"separable"`` the
    ``2 s + 1`` of a quadratic without cross terms (``H`` diagonal). They are fitted with
    weights ``w`` and a ridge penalty ``ridge * sum(w)`` on the second-order ones only,
    so that with fewer points than coefficients the fit is the smoothest quadratic
    through them (the constant and gradient are not shrunk).

    References
    ----------
    .. [1] D. M. Allen, "The relationship between variable selection and data
       augmentation and a method for prediction", Technometrics 16(1), 1974.
    """
    return fit_many(Z, np.asarray(y, dtype=float)[None], w, ridge=ridge, terms=terms)[0]


def fit_many(Z: np.ndarray, Y: np.ndarray, w: np.ndarray, *, ridge: float = 1e-2,
             terms: str = "full") -> list[Fit]:
    """:func:`fit` of each row of ``Y`` (targets, n) at the same points: one solve for all.

    The left-out residuals are exact, not refits: ``e_i / (1 - h_i)`` with ``h_i = w_i
    a_i^T M^-1 a_i`` the leverage of point ``i`` under the penalised normal matrix
    ``M`` (Sherman-Morrison; the penalty stays in every left-out fit).
    """
    Z, Y, w = _arrays(Z, Y, w)
    s = Z.shape[1]
    full = terms == "full"
    theta, r2, q2 = _fit_core(Z, Y, w, float(ridge), full)
    return [Fit(theta[1:1 + s, t], _hessian(theta[:, t], s, full), float(r2[t]),
                float(q2[t])) for t in range(len(Y))]


def best_fit(Z: np.ndarray, Y: np.ndarray, w: np.ndarray, *,
             ridge: float = 1e-2) -> tuple[np.ndarray, np.ndarray, float]:
    """The quadratic of :data:`TERMS` and row of ``Y`` whose left-out ``q2`` is highest.

    The fits of :func:`fit_many` for both kinds of quadratic and every target (sequential
    UD's cost and log cost), in one compiled call, compared by their weighted ``q2``
    (``R^2`` with each run left out of its own fit, the PRESS statistic): a full
    quadratic is taken where the runs determine it and the separable one (``2 s + 1``
    coefficients against ``(s + 1)(s + 2) / 2``) where they are too few or too spread.
    Of the fits whose gradient, Hessian and ``q2`` are finite (costs so large the algebra
    overflowed are never taken), the first with the highest ``q2`` (full before
    separable, then by row). Returns its gradient, Hessian and ``q2``; with no finite
    fit, a flat model (zeros: its minimiser is the region's centre, already run, so the
    region's UD points take over) and ``-inf``.
    """
    Z, Y, w = _arrays(Z, Y, w)
    g, H, q2 = _best_core(Z, Y, w, float(ridge))
    return g, H, float(q2)


def _arrays(Z: np.ndarray, Y: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, ...]:
    return (np.ascontiguousarray(Z, dtype=float), np.ascontiguousarray(Y, dtype=float),
            np.ascontiguousarray(w, dtype=float))


@njit(cache=True, error_model="numpy")
def _fit_core(Z, Y, w, ridge, full):  # pragma: no cover - compiled
    """The fit's coefficients per target, with its ``r2`` and ``q2`` (-inf: not finite).

    Coefficients: the constant, the gradient, then the second-order terms in the order
    of ``np.triu_indices(s)`` (``full``) or the squares.
    """
    n, s = Z.shape
    p = 1 + s + (s * (s + 1) // 2 if full else s)
    A = np.empty((n, p))
    for r in range(n):
        A[r, 0] = 1.0
        k = 1 + s
        for a in range(s):
            A[r, 1 + a] = Z[r, a]
            for b in range(a, s if full else a + 1):
                A[r, k] = Z[r, a] * Z[r, b]
                k += 1
    AwT = np.empty((p, n))
    for r in range(n):
        for k in range(p):
            AwT[k, r] = A[r, k] * w[r]
    M = AwT @ A
    wsum = w.sum()
    for k in range(p):
        M[k, k] += (ridge * wsum if k > s else 0.0) + 1e-10 * (1.0 + abs(M[k, k]))
    t = Y.shape[0]
    theta = np.full((p, t), np.nan)
    r2 = np.full(t, -np.inf)
    q2 = np.full(t, -np.inf)
    if not np.all(np.isfinite(M)):  # the algebra overflowed: no fit
        return theta, r2, q2
    P = np.linalg.solve(M, AwT)  # M^-1 A^T W: (coefficients, points)
    YT = np.ascontiguousarray(Y.T)
    theta = P @ YT
    resid = YT - A @ theta
    keep = np.empty(n)  # 1 / (1 - leverage)
    for r in range(n):
        lev = 0.0
        for k in range(p):
            lev += A[r, k] * P[k, r]
        keep[r] = 1.0 / max(1.0 - lev, 1e-6)
    for c in range(t):
        mean = 0.0
        for r in range(n):
            mean += w[r] * YT[r, c]
        mean /= wsum
        total, rss, press = 0.0, 0.0, 0.0
        for r in range(n):
            e = resid[r, c]
            total += w[r] * (YT[r, c] - mean) ** 2
            rss += w[r] * (e * e)  # squared first, as w @ e**2: an overflow stays inf
            press += w[r] * (e * keep[r]) ** 2
        r2[c] = 1.0 - rss / total if total > 0 else 1.0
        q2[c] = 1.0 - press / total if total > 0 else 1.0
        if not np.isfinite(r2[c]):
            r2[c] = -np.inf
        if not np.isfinite(q2[c]):
            q2[c] = -np.inf
    return theta, r2, q2


@njit(cache=True, error_model="numpy")
def _hessian(theta, s, full):  # pragma: no cover - compiled
    """The symmetric ``H`` of one fit's coefficients (as :func:`_fit_core` orders them)."""
    H = np.zeros((s, s))
    k = 1 + s
    for a in range(s):
        for b in range(a, s if full else a + 1):
            H[a, b] += theta[k]
            H[b, a] += theta[k]  # a z_a^2 coefficient c is H_aa = 2c
            k += 1
    return H


@njit(cache=True, error_model="numpy")
def _best_core(Z, Y, w, ridge):  # pragma: no cover - compiled
    s = Z.shape[1]
    g_best, H_best, q2_best = np.zeros(s), np.zeros((s, s)), -np.inf
    for full in (True, False):
        theta, _, q2 = _fit_core(Z, Y, w, ridge, full)
        for c in range(Y.shape[0]):
            if not q2[c] > q2_best:  # -inf (not finite) or not better: keep the first
                continue
            H = _hessian(theta[:, c], s, full)
            g = theta[1:1 + s, c].copy()
            if np.all(np.isfinite(g)) and np.all(np.isfinite(H)):
                g_best, H_best, q2_best = g, H, q2[c]
    return g_best, H_best, q2_best


def minimize_box(g: np.ndarray, H: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
                 iterations: int = ITERATIONS, tol: float = TOL,
                 ) -> tuple[np.ndarray, float]:
    """Minimise ``g.z + z.H.z / 2`` over the box ``lo <= z <= hi`` (``lo <= 0 <= hi``).

    ``H`` may be indefinite. First the convex model with ``H + mu I`` (``mu`` lifts the
    smallest eigenvalue to ``1e-8`` of the largest; ``mu = 0`` for a convex model) is
    solved exactly by a primal active-set method (Nocedal and Wright 2006, section 16.5);
    then projected gradient descent with step ``1 / ||H||_2`` improves the true model from
    that point, from the corner the gradient points to and from the box's middle, each
    until no coordinate moves by more than ``tol``. Returns the best point and its model
    value (at most 0, the value at ``z = 0``).
    """
    g, H = np.ascontiguousarray(g, dtype=float), np.ascontiguousarray(H, dtype=float)
    lo, hi = np.ascontiguousarray(lo, dtype=float), np.ascontiguousarray(hi, dtype=float)
    z, value = _minimize_box(g, H, lo, hi, int(iterations), float(tol))
    return z, float(value)


@njit(cache=True, error_model="numpy")
def _minimize_box(g, H, lo, hi, iterations, tol):  # pragma: no cover - compiled
    s = g.shape[0]
    eig = np.linalg.eigvalsh(H)
    norm = np.abs(eig).max()
    if norm <= 1e-300:
        z = np.zeros(s)
        value = 0.0
        for i in range(s):
            z[i] = lo[i] if g[i] > 0 else (hi[i] if g[i] < 0 else 0.0)
            value += g[i] * z[i]
        return z, value
    mu = max(0.0, 1e-8 * norm - eig[0])
    z0 = _active_set(g, H + mu * np.eye(s), lo, hi)
    z, value = _projected_gradient(g, H, lo, hi, z0, 1.0 / (norm + mu), iterations, tol)
    if value > 0:
        return np.zeros(s), 0.0
    return z, value


@njit(cache=True, error_model="numpy")
def _active_set(g, H, lo, hi):  # pragma: no cover - compiled
    """Exact minimiser of a convex box QP from the feasible start 0 (primal active set)."""
    s = g.shape[0]
    z = np.zeros(s)
    state = np.zeros(s, dtype=np.int64)  # 0 free, -1 at lo, +1 at hi
    for _ in range(10 * s + 10):
        free = np.where(state == 0)[0]
        target = z.copy()
        if free.size:
            rhs = -g[free].copy()
            for a in range(free.size):
                for j in range(s):
                    if state[j] != 0:
                        rhs[a] -= H[free[a], j] * z[j]
            sub = np.empty((free.size, free.size))
            for a in range(free.size):
                for b in range(free.size):
                    sub[a, b] = H[free[a], free[b]]
            sol = np.linalg.solve(sub, rhs)
            for a in range(free.size):
                target[free[a]] = sol[a]
        # step from z towards target until a free coordinate meets its bound
        t, hit, side = 1.0, -1, 0
        for i in free:
            d = target[i] - z[i]
            if d < 0 and z[i] + d < lo[i]:
                ti, si = (lo[i] - z[i]) / d, -1
            elif d > 0 and z[i] + d > hi[i]:
                ti, si = (hi[i] - z[i]) / d, 1
            else:
                continue
            if ti < t:
                t, hit, side = ti, i, si
        for i in free:
            z[i] += t * (target[i] - z[i])
        if hit >= 0:
            state[hit] = side
            z[hit] = lo[hit] if side < 0 else hi[hit]
            continue
        # at the minimiser on this face: release the bound whose multiplier is wrongest
        worst, which = 0.0, -1
        for i in range(s):
            if state[i] == 0:
                continue
            grad = g[i]
            for j in range(s):
                grad += H[i, j] * z[j]
            wrong = -grad if state[i] == -1 else grad  # at lo the gradient must be >= 0
            if wrong > worst:
                worst, which = wrong, i
        if which < 0:
            break
        state[which] = 0
    return z


@njit(cache=True, error_model="numpy")
def _projected_gradient(g, H, lo, hi, z0, step, iterations, tol):  # pragma: no cover
    s = g.shape[0]
    best = np.zeros(s)
    best_value = 0.0
    z = np.empty(s)
    new = np.empty(s)
    for start in range(3):
        for i in range(s):
            if start == 0:
                z[i] = z0[i]
            elif start == 1:
                z[i] = lo[i] if g[i] > 0 else hi[i]
            else:
                z[i] = 0.5 * (lo[i] + hi[i])
            z[i] = min(max(z[i], lo[i]), hi[i])
        for _ in range(iterations):
            moved = 0.0
            for i in range(s):
                grad = g[i]
                for j in range(s):
                    grad += H[i, j] * z[j]
                new[i] = min(max(z[i] - step * grad, lo[i]), hi[i])
            for i in range(s):
                moved = max(moved, abs(new[i] - z[i]))
                z[i] = new[i]
            if moved <= tol:
                break
        value = 0.0
        for i in range(s):
            acc = g[i]
            for j in range(s):
                acc += 0.5 * H[i, j] * z[j]
            value += acc * z[i]
        if value < best_value:
            best_value = value
            best[:] = z
    return best, best_value


def warm_up() -> None:
    """Compile the metamodel's kernels once, so that later processes load them from cache.

    :func:`udviz.search.warm_up` calls it (with sequential UD's region kernels).
    """
    rng = np.random.default_rng(0)
    Z = rng.uniform(-1, 1, size=(12, 2))
    best_fit(Z, np.vstack([(Z**2).sum(axis=1), Z[:, 0]]), np.ones(12))
    fit_many(Z, (Z**2).sum(axis=1)[None], np.ones(12))
    minimize_box(np.ones(2), np.eye(2), -np.ones(2), np.ones(2))
