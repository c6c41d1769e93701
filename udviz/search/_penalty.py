"""Values for diverged and constraint-breaking runs, as the peer optimisers are told them.

CMA-ES, Nelder-Mead, TPE and optuna's CMA-ES (:mod:`udviz.search.cmaes`,
:mod:`udviz.search.neldermead`, :mod:`udviz.search.optuna_samplers`) use them; the report
always keeps the real costs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from udviz.search.evaluation import Constraint
from udviz.search.protocol import Rows

__all__ = ["BROKEN", "DIVERGED", "penalised", "violations"]

#: Value told for a diverged run (the optimisers need finite values; the report keeps inf).
DIVERGED = 1e30
#: Scale of the value told for a run breaking a constraint: ``BROKEN * (1 + violation)``.
BROKEN = 1e15
#: Largest violation counted (so that a broken run stays below ``DIVERGED``).
_MOST = 1e14


def violations(rows: Rows, constraints: Sequence[Constraint]) -> np.ndarray:
    """Constraint values, shape (runs, constraints): > 0 exactly where one does not hold.

    ``metric - bound`` for ``<=`` and ``<``, ``bound - metric`` for ``>=`` and ``>``
    (the amount a constraint is broken by, or minus its slack), clipped to ±1e30; a
    strict bound met with equality gives the smallest positive float and a NaN metric
    (a diverged run) ``1e30``. This is optuna's convention for ``Trial.set_constraint``.
    """
    out = np.zeros((len(rows["cost"]), len(constraints)))
    for j, c in enumerate(constraints):
        holds = c.holds(rows)  # raises, naming the metric, if the problem has no such column
        v = np.asarray(rows[c.metric], dtype=float)
        with np.errstate(invalid="ignore"):
            g = v - c.bound if c.op in ("<=", "<") else c.bound - v
        g = np.where(np.isnan(g), DIVERGED, np.clip(g, -DIVERGED, DIVERGED))
        out[:, j] = np.where(holds, np.minimum(g, 0.0), np.maximum(g, np.finfo(float).tiny))
    return out


def penalised(rows: Rows, constraints: Sequence[Constraint]) -> np.ndarray:
    """Finite values to minimise, in the order of the report's ranking.

    The cost for a run that keeps every constraint, ``BROKEN * (1 + v) + cost`` for one
    that breaks some (``v`` the total violation, at most ``1e14``), ``DIVERGED`` for a
    diverged run. Feasible runs (of costs below ``1e15``) come first; broken ones are
    ordered by how much they break the constraints, which leads a local method such as
    Nelder-Mead back into the feasible region (a flat penalty would leave it minimising
    the cost wherever it started).
    """
    cost = np.asarray(rows["cost"], dtype=float)
    broken = np.minimum(np.maximum(violations(rows, constraints), 0.0).sum(axis=1), _MOST)
    value = np.where(broken > 0, BROKEN * (1.0 + broken) + cost, cost)
    return np.where(np.isfinite(cost), value, DIVERGED)
