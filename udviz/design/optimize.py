"""Level-swap optimisation of U-type designs by threshold accepting.

A move swaps two levels within one column, so every column stays a permutation of
``1..n`` (the design stays U-type). The change in CD2 squared is computed in O(n) from the
cached row products (Fang, Ma and Winker 2002; Jin, Chen and Sudjianto 2005) instead of
the O(n^2 s) full evaluation, and the table is updated in O(n) when a move is accepted.

Schedule: 100 rounds (fewer if fewer moves are asked for) whose thresholds fall linearly
from the ``q``-quantile of the uphill deltas of random moves from the start down to 0 (the
last round is a pure descent); the moves are shared out evenly over the rounds; a
move is accepted when its delta is below the round's threshold. With ``restarts > 1`` the
schedule is run from the start design several times with independent random streams and
the best table is kept. The best table seen is returned, so the result is never worse than
the start. Random numbers come from a splitmix64 stream seeded by ``seed``: the result is
the same on every machine for the same ``seed`` and iteration count. A ``time_budget``
stops the schedule early; the result then depends on the machine's speed.

References
----------
.. [1] K.-T. Fang, C.-X. Ma, P. Winker, "Centered L2-discrepancy of random sampling and
   Latin hypercube design, and construction of uniform designs", Math. Comp. 71 (2002).
.. [2] R. Jin, W. Chen, A. Sudjianto, "An efficient algorithm for constructing optimal
   design of computer experiments", J. Stat. Plan. Inference 134 (2005), 268-287.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from udviz._validation import check_int, check_real
from udviz.design._kernels import level_kernels, swap_deltas, ta_init, ta_run, table_cd2_squared

__all__ = ["OptimizeResult", "default_iterations", "optimize_table"]

_ROUNDS = 100
_CHUNK = 10  # rounds per compiled call between time-budget checks


@dataclass(frozen=True)
class OptimizeResult:
    """Outcome of :func:`optimize_table`.

    Attributes
    ----------
    table : numpy.ndarray
        Best table found, integer (n, s), levels 1..n.
    cd2_squared : float
        Its CD2 squared, recomputed exactly from the table.
    start_cd2_squared : float
        CD2 squared of the start table.
    iterations : int
        Moves tried.
    seconds : float
        Wall time spent.
    """

    table: np.ndarray
    cd2_squared: float
    start_cd2_squared: float
    iterations: int
    seconds: float


def default_iterations(n: int, s: int) -> tuple[int, int]:
    """Default ``(iterations per restart, restarts)`` for an ``n`` x ``s`` design.

    Small designs have a rugged landscape and cheap moves, so they get several restarts;
    large ones one long run. About a second of compiled work on a current core.
    """
    if n <= 50:
        return 400_000, 4
    return max(400_000, min(2_000_000, int(4e8 / n))), 1


def optimize_table(table: np.ndarray, *, iterations: int | None = None,
                   restarts: int | None = None,
                   seed: int = 0, time_budget: float | None = None,
                   quantile: float | None = None) -> OptimizeResult:
    """Lower the CD2 of a U-type table by threshold-accepting level swaps.

    Parameters
    ----------
    table : array_like of int, shape (n, s)
        Start design; every column a permutation of ``1..n``.
    iterations : int, optional
        Moves tried per restart; default from :func:`default_iterations`.
    restarts : int, optional
        Independent runs from the start table; default from :func:`default_iterations`.
    seed : int, optional
        Seed of the move generator.
    time_budget : float, optional
        Wall-clock limit in seconds for the whole optimisation.
    quantile : float, optional
        Start threshold as a quantile of uphill deltas, in (0, 1]; default 0.05 for
        ``n <= 50``, else 0.01.

    Returns
    -------
    OptimizeResult
        The best table and its discrepancy.
    """
    T = np.asarray(table)
    if T.ndim != 2 or not np.issubdtype(T.dtype, np.integer):
        raise ValueError(f"table must be a 2-D integer array, got {T.dtype} shape {T.shape}")
    n, s = T.shape
    check_int("n (rows of table)", n, minimum=2)
    check_int("s (columns of table)", s, minimum=1)
    expected = np.arange(1, n + 1)
    if not all(np.array_equal(np.sort(T[:, k]), expected) for k in range(s)):
        raise ValueError("table must be U-type: every column a permutation of 1..n")
    d_iter, d_restarts = default_iterations(n, s)
    iterations = d_iter if iterations is None else check_int("iterations", iterations, minimum=1)
    restarts = d_restarts if restarts is None else check_int("restarts", restarts, minimum=1)
    seed = check_int("seed", seed, minimum=0, maximum=2**63 - 1)
    if time_budget is not None:
        time_budget = check_real("time_budget", time_budget, positive=True)
    if quantile is None:
        quantile = 0.05 if n <= 50 else 0.01
    quantile = check_real("quantile", quantile, positive=True)
    if quantile > 1:
        raise ValueError(f"quantile must be in (0, 1], got {quantile}")

    t0 = time.perf_counter()
    f, C = level_kernels(n)
    Ci = 1.0 / C
    start = np.ascontiguousarray((T - 1).T.astype(np.int64))
    start_value = float(table_cd2_squared(np.ascontiguousarray(start.T), f, C))
    best_table, best_value, tried = start.copy(), start_value, 0
    rounds = min(_ROUNDS, iterations)
    # Moves per round, summing to exactly ``iterations``.
    per_round = np.full(rounds, iterations // rounds, dtype=np.int64)
    per_round[: iterations % rounds] += 1
    for r in range(restarts):
        if time_budget is not None and time.perf_counter() - t0 > time_budget:
            break
        state = np.array([(seed * 1_000_003 + r) & (2**64 - 1)], dtype=np.uint64)
        Tt = start.copy()
        P, Q = ta_init(Tt, f, C)
        deltas = swap_deltas(Tt, P, Q, C, Ci, f, 2000, state)
        uphill = deltas[deltas > 0]
        th0 = float(np.quantile(uphill, quantile)) if uphill.size else 0.0
        thresholds = th0 * (1.0 - np.arange(rounds) / max(rounds - 1, 1))
        run_best = Tt.copy()
        values = np.array([start_value, start_value])
        for c in range(0, rounds, _CHUNK):
            if time_budget is not None and time.perf_counter() - t0 > time_budget:
                break
            ta_run(Tt, P, Q, C, Ci, f, thresholds[c:c + _CHUNK], per_round[c:c + _CHUNK],
                   state, run_best, values)
            tried += int(per_round[c:c + _CHUNK].sum())
        value = float(table_cd2_squared(np.ascontiguousarray(run_best.T), f, C))
        if value < best_value:
            best_table, best_value = run_best, value
    return OptimizeResult(table=(best_table.T + 1).astype(np.int64), cd2_squared=best_value,
                          start_cd2_squared=start_value, iterations=tried,
                          seconds=time.perf_counter() - t0)
