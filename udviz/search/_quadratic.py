"""Local quadratic metamodels for sequential UD: weighted ridge fit and box minimisation.

Coordinates are those of a trust region: ``z = (u - centre) / radius`` with ``u`` the
gains scaled to the unit cube, so a region is the box ``[-1, 1]^s`` cut to the ranges.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

__all__ = ["fit", "minimize_box"]


@functools.lru_cache(maxsize=32)
def _pairs(s: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(s)


def fit(Z: np.ndarray, y: np.ndarray, w: np.ndarray, *, ridge: float = 1e-2,
        ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least-squares quadratic ``y ~ c + g.z + z.H.z / 2``; returns ``(g, H)``.

    The ``(s + 1)(s + 2) / 2`` coefficients are fitted with weights ``w`` and a ridge
    penalty ``ridge * sum(w)`` on the second-order ones only, so that with fewer points
    than coefficients the fit is the smoothest quadratic through them (the constant and
    gradient are not shrunk).
    """
    n, s = Z.shape
    i, j = _pairs(s)
    A = np.empty((n, 1 + s + len(i)))
    A[:, 0] = 1.0
    A[:, 1:1 + s] = Z
    A[:, 1 + s:] = Z[:, i] * Z[:, j]
    Aw = A * w[:, None]
    M = Aw.T @ A
    penalty = np.zeros(A.shape[1])
    penalty[1 + s:] = ridge * w.sum()
    M[np.diag_indices_from(M)] += penalty + 1e-10 * (1.0 + np.abs(np.diag(M)))
    theta = np.linalg.solve(M, Aw.T @ y)
    H = np.zeros((s, s))
    H[i, j] = theta[1 + s:]
    return theta[1:1 + s], H + H.T  # a z_k^2 coefficient c is H_kk = 2c


def minimize_box(g: np.ndarray, H: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
                 iterations: int = 500, tol: float = 1e-10) -> tuple[np.ndarray, float]:
    """Minimise ``g.z + z.H.z / 2`` over the box ``lo <= z <= hi`` (``H`` may be indefinite).

    Projected gradient descent with step ``1 / ||H||_2`` (which never increases the
    model), from the centre, the corner the gradient points to and the box's middle,
    each until no coordinate moves by more than ``tol``; returns the best end point and
    its model value (at most 0, the value at ``z = 0``).
    """
    norm = float(np.abs(np.linalg.eigvalsh(H)).max())
    step = 1.0 / norm if norm > 1e-12 else 1e12
    g, H = np.ascontiguousarray(g, dtype=float), np.ascontiguousarray(H, dtype=float)
    lo, hi = np.ascontiguousarray(lo, dtype=float), np.ascontiguousarray(hi, dtype=float)
    z, value = _projected_gradient(g, H, lo, hi, step, iterations, tol)
    if value > 0:
        return np.zeros_like(g), 0.0
    return z, value


@njit(cache=True)
def _projected_gradient(g, H, lo, hi, step, iterations, tol):  # pragma: no cover - compiled
    s = g.shape[0]
    best = np.zeros(s)
    best_value = 0.0
    z = np.empty(s)
    new = np.empty(s)
    for start in range(3):
        for i in range(s):
            if start == 0:
                z[i] = 0.0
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
