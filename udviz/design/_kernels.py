"""Compiled kernels on level tables (0-based levels, one row per run).

The centred L2 discrepancy of a U-type table depends on its levels only through

* ``f[u] = 1 + |z|/2 - z^2/2`` with ``z = x_u - 1/2`` and ``x_u = (2u + 1) / (2n)``,
* ``C[u, v] = 1 + |x_u - 1/2|/2 + |x_v - 1/2|/2 - |x_u - x_v|/2``,

so CD2^2 = (13/12)^s - (2/n) sum_i prod_k f[T_ik] + (1/n^2) sum_ij prod_k C[T_ik, T_jk].
Note C >= 1 everywhere (triangle inequality), so its reciprocal is always defined.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

_MASK64 = (1 << 64) - 1


def level_kernels(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(f, C)`` for ``n`` equally spaced levels (see the module docstring)."""
    x = (2.0 * np.arange(n) + 1.0) / (2.0 * n)
    z = np.abs(x - 0.5)
    f = 1.0 + 0.5 * z - 0.5 * z * z
    C = 1.0 + 0.5 * z[:, None] + 0.5 * z[None, :] - 0.5 * np.abs(x[:, None] - x[None, :])
    return f, np.ascontiguousarray(C)


@njit(cache=True, nogil=True)
def table_cd2_squared(T: np.ndarray, f: np.ndarray, C: np.ndarray) -> float:  # pragma: no cover
    """CD2^2 of a 0-based level table ``T`` (n, s)."""
    n, s = T.shape
    single = 0.0
    diag = 0.0
    pair = 0.0
    for i in range(n):
        p = 1.0
        d = 1.0
        for k in range(s):
            p *= f[T[i, k]]
            d *= C[T[i, k], T[i, k]]
        single += p
        diag += d
        for j in range(i + 1, n):
            q = 1.0
            for k in range(s):
                q *= C[T[i, k], T[j, k]]
            pair += q
    return (13.0 / 12.0) ** s - 2.0 / n * single + (2.0 * pair + diag) / (n * n)


@njit(cache=True, nogil=True)
def _glp_table(h: np.ndarray, modulus: int, n_rows: int) -> np.ndarray:  # pragma: no cover
    s = h.shape[0]
    T = np.empty((n_rows, s), dtype=np.int64)
    for i in range(n_rows):
        for k in range(s):
            u = ((i + 1) * h[k]) % modulus
            if u == 0:
                u = modulus
            T[i, k] = u - 1
    return T


@njit(cache=True, parallel=True, nogil=True)
def glp_cd2_squared_many(H: np.ndarray, modulus: int, n_rows: int, f: np.ndarray,
                         C: np.ndarray) -> np.ndarray:  # pragma: no cover
    """CD2^2 of the GLP table of every generator row of ``H`` (rows 1..n_rows)."""
    m = H.shape[0]
    out = np.empty(m)
    for c in prange(m):
        out[c] = table_cd2_squared(_glp_table(H[c], modulus, n_rows), f, C)
    return out


@njit(cache=True, nogil=True)
def _next(state: np.ndarray) -> np.uint64:  # pragma: no cover
    # splitmix64: small, fast and reproducible on every platform.
    state[0] += np.uint64(0x9E3779B97F4A7C15)
    z = state[0]
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, nogil=True)
def _randint(state: np.ndarray, m: int) -> int:  # pragma: no cover
    return int((_next(state) >> np.uint64(11)) * (1.0 / 9007199254740992.0) * m)


@njit(cache=True, nogil=True)
def ta_init(Tt: np.ndarray, f: np.ndarray, C: np.ndarray):  # pragma: no cover
    """Row products ``Q[i] = prod_k f`` and pair products ``P[i, j] = prod_k C``."""
    s, n = Tt.shape
    P = np.ones((n, n))
    Q = np.ones(n)
    for i in range(n):
        for k in range(s):
            Q[i] *= f[Tt[k, i]]
        for j in range(i, n):
            p = 1.0
            for k in range(s):
                p *= C[Tt[k, i], Tt[k, j]]
            P[i, j] = p
            P[j, i] = p
    return P, Q


@njit(cache=True, nogil=True)
def _delta(Tt, P, Q, C, Ci, f, i, j, k):  # pragma: no cover
    n = Tt.shape[1]
    vi = Tt[k, i]
    vj = Tt[k, j]
    dq = Q[i] * (f[vj] / f[vi] - 1.0) + Q[j] * (f[vi] / f[vj] - 1.0)
    ci_new = C[vj]
    ci_old = Ci[vi]
    cj_new = C[vi]
    cj_old = Ci[vj]
    dp = 0.0
    for t in range(n):
        a = Tt[k, t]
        dp += P[i, t] * (ci_new[a] * ci_old[a] - 1.0) + P[j, t] * (cj_new[a] * cj_old[a] - 1.0)
    # The loop also covered t = i and t = j; correct those four terms exactly.
    dp -= P[i, i] * (C[vj, vi] * Ci[vi, vi] - 1.0) + P[j, i] * (C[vi, vi] * Ci[vj, vi] - 1.0)
    dp -= P[i, j] * (C[vj, vj] * Ci[vi, vj] - 1.0) + P[j, j] * (C[vi, vj] * Ci[vj, vj] - 1.0)
    dp *= 2.0
    dp += P[i, i] * (C[vj, vj] * Ci[vi, vi] - 1.0) + P[j, j] * (C[vi, vi] * Ci[vj, vj] - 1.0)
    return -2.0 / n * dq + dp / (n * n)


@njit(cache=True, nogil=True)
def _apply(Tt, P, Q, C, Ci, f, i, j, k):  # pragma: no cover
    n = Tt.shape[1]
    vi = Tt[k, i]
    vj = Tt[k, j]
    for t in range(n):
        if t in (i, j):
            continue
        a = Tt[k, t]
        P[i, t] *= C[vj, a] * Ci[vi, a]
        P[t, i] = P[i, t]
        P[j, t] *= C[vi, a] * Ci[vj, a]
        P[t, j] = P[j, t]
    P[i, i] *= C[vj, vj] * Ci[vi, vi]
    P[j, j] *= C[vi, vi] * Ci[vj, vj]
    Q[i] *= f[vj] / f[vi]
    Q[j] *= f[vi] / f[vj]
    Tt[k, i] = vj
    Tt[k, j] = vi


@njit(cache=True, nogil=True)
def ta_run(Tt, P, Q, C, Ci, f, thresholds, n_inner, state, best_Tt, values):  # pragma: no cover
    """Threshold accepting over random level swaps within one column.

    Round ``r`` tries ``n_inner[r]`` moves and accepts those whose delta is below
    ``thresholds[r]``.
    ``values`` holds ``[current, best]`` and is updated in place, as are ``Tt``, ``P``, ``Q``,
    ``best_Tt`` and the generator ``state``, so a run can be continued by another call.
    """
    s, n = Tt.shape
    cur = values[0]
    best = values[1]
    unsaved = False
    for r in range(thresholds.shape[0]):
        th = thresholds[r]
        for _ in range(n_inner[r]):
            k = _randint(state, s)
            i = _randint(state, n)
            j = _randint(state, n - 1)
            if j >= i:
                j += 1
            if Tt[k, i] == Tt[k, j]:
                continue
            d = _delta(Tt, P, Q, C, Ci, f, i, j, k)
            if d < th:
                if d > 0.0 and unsaved:
                    best_Tt[:, :] = Tt
                    unsaved = False
                _apply(Tt, P, Q, C, Ci, f, i, j, k)
                cur += d
                if cur < best:
                    best = cur
                    unsaved = True
    if unsaved:
        best_Tt[:, :] = Tt
    values[0] = cur
    values[1] = best


@njit(cache=True, nogil=True)
def swap_deltas(Tt, P, Q, C, Ci, f, m, state):  # pragma: no cover
    """Deltas of ``m`` random swaps of the current table (nothing is applied)."""
    s, n = Tt.shape
    out = np.empty(m)
    for r in range(m):
        k = _randint(state, s)
        i = _randint(state, n)
        j = _randint(state, n - 1)
        if j >= i:
            j += 1
        out[r] = _delta(Tt, P, Q, C, Ci, f, i, j, k)
    return out
