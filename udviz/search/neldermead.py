"""scipy's Nelder-Mead simplex method behind the ask/tell protocol.

``scipy.optimize.minimize(method="Nelder-Mead")`` runs in a helper thread, one run a
batch (:class:`udviz.search._local.LocalScipy`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import minimize

from udviz._validation import check_bool
from udviz.search._local import LocalScipy

__all__ = ["NelderMead"]

#: Edge of scipy's first simplex in the unit cube: 5 % of x0's coordinates (about 0.5).
FIRST_STEP = 0.025
#: Smallest edge of a restart's simplex: below it (a 1e-12 part of a gain's range, the
#: tolerance of a strict problem's range check) the search ends.
LEAST_STEP = 1e-12


def _simplex(x: np.ndarray, step: float) -> np.ndarray | None:
    """``x`` and ``x ± step e_i`` (inward from a bound), or None if ``step`` is too small."""
    if step < LEAST_STEP:
        return None
    sim = np.tile(x, (len(x) + 1, 1))
    for i in range(len(x)):
        sim[i + 1, i] = x[i] + step if x[i] + step <= 1 else x[i] - step
    return sim


class NelderMead(LocalScipy):
    """The Nelder-Mead simplex method (scipy's), in the unit cube, stopped at the budget.

    scipy's ``minimize(method="Nelder-Mead")`` with ``bounds`` ``[0, 1]`` per gain (scipy
    clips trial points into them), ``maxfev`` the runs left, and ``xatol = fatol = 0`` so
    that only the budget or a collapsed simplex ends it. It starts near the centre of the
    box, ``x0 = 0.5 + 0.05 (u - 0.5)`` with ``u`` uniform from
    ``numpy.random.default_rng(seed)`` (the seed's only use), on scipy's default initial
    simplex (5 % of each coordinate of ``x0``).

    Nelder-Mead evaluates one point at a time, so each run is a batch of one. Its
    iterations are not observable from outside (one takes 1, 2 or ``s + 2`` runs), so
    the stage is the restart: 1 for the first simplex, ``k + 1`` after ``k`` restarts.
    If scipy stops before the budget is spent (the simplex collapsed to a point), it
    restarts from the best point so far on a smaller simplex: edges ``0.025 / 2**k`` along
    each axis (inward at a bound) at restart ``k``. Once that edge would be below
    ``1e-12`` (after 34 restarts), the search ends, with the budget not all spent.

    Diverged runs are told ``1e30`` and runs breaking a constraint
    ``1e15 (1 + violation) + cost``: unlike a flat penalty (differential evolution's),
    the violation leads the simplex back into the feasible region when it starts
    outside. The report keeps the real costs.

    Parameters
    ----------
    adaptive : bool
        Scipy's dimension-adapted coefficients (Gao and Han 2012) instead of the
        standard ones (reflection 1, expansion 2, contraction 1/2, shrink 1/2).

    References
    ----------
    J. A. Nelder and R. Mead, "A simplex method for function minimization", The Computer
    Journal 7(4), 308-313, 1965.

    F. Gao and L. Han, "Implementing the Nelder-Mead simplex algorithm with adaptive
    parameters", Computational Optimization and Applications 51(1), 259-277, 2012.
    """

    name = "nelder-mead"
    label = "Nelder-Mead (scipy)"
    size = "budget"

    _thread_name = "udviz-nelder-mead"

    def __init__(self, *, adaptive: bool = False) -> None:
        super().__init__()
        self.adaptive = check_bool("adaptive", adaptive)

    def _minimize(self, x0: np.ndarray, restart: int) -> bool:
        simplex = None if restart == 0 else _simplex(x0, FIRST_STEP / 2**restart)
        if restart and simplex is None:
            return False
        minimize(self._objective, x0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * self.space.s,
                 options={"maxfev": self.total - self._evals, "adaptive": self.adaptive,
                          "xatol": 0.0, "fatol": 0.0, "initial_simplex": simplex})
        return True

    def info(self) -> dict[str, Any]:
        """``adaptive`` and ``restarts`` (of the runs evaluated)."""
        return {"adaptive": self.adaptive, **super().info()}
