"""scipy's Nelder-Mead simplex method behind the ask/tell protocol.

``scipy.optimize.minimize(method="Nelder-Mead")`` drives its own loop and evaluates one
point at a time, so, as for differential evolution (:mod:`udviz.search.de`), it runs in a
helper thread (:class:`udviz.search._inverted.InvertedLoop`) whose objective hands each
point to :meth:`NelderMead.ask` and waits for :meth:`NelderMead.tell` to send its value
back; :meth:`NelderMead.close` ends scipy's loop and joins the thread.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.optimize import minimize

from udviz._validation import check_bool
from udviz.search._inverted import InvertedLoop
from udviz.search._penalty import penalised
from udviz.search.evaluation import Constraint
from udviz.search.protocol import Batch, History, Rows, SearchMethod
from udviz.space import ParameterSpace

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


class NelderMead(SearchMethod):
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

    def __init__(self, *, adaptive: bool = False) -> None:
        self.adaptive = check_bool("adaptive", adaptive)
        self._loop: InvertedLoop | None = None

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Pick the starting point; see :meth:`SearchMethod.start`."""
        self.close()
        super().start(space, total, seed, constraints)
        rng = np.random.default_rng(seed)
        self._x0 = 0.5 + 0.05 * (rng.random(space.s) - 0.5)
        self._loop = InvertedLoop(self._main, "udviz-nelder-mead")
        self._pending = False
        self._stage = 1  # last stage asked (read in this thread)
        self._thread_stage = 1  # stage of scipy's current simplex (written by the helper)
        self._evals = 0
        self._best: tuple[float, np.ndarray] = (np.inf, self._x0)

    def _main(self) -> None:
        s = self.space.s
        x0, simplex, restarts = self._x0, None, 0
        while True:
            minimize(self._objective, x0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * s,
                     options={"maxfev": self.total - self._evals, "adaptive": self.adaptive,
                              "xatol": 0.0, "fatol": 0.0, "initial_simplex": simplex})
            if self._evals >= self.total:
                break
            restarts += 1  # scipy stopped early: the simplex collapsed
            x0 = self._best[1]
            simplex = _simplex(x0, FIRST_STEP / 2**restarts)
            if simplex is None:
                break
            self._thread_stage = restarts + 1

    def _objective(self, x: np.ndarray) -> float:
        x = np.array(x, dtype=float)
        value = self._loop.request((x, self._thread_stage))
        self._evals += 1
        if value < self._best[0]:
            self._best = (value, x)
        return value

    def ask(self, history: History) -> Batch | None:
        """The point scipy wants evaluated next, or None once it has ended."""
        if self._pending:
            raise RuntimeError("ask() called again before tell() of the previous batch")
        request = self._loop.next()
        if request is None:
            return None
        x, self._stage = request
        self._pending = True
        return Batch(self.space.scale(np.clip(x, 0.0, 1.0)[None, :]), self._stage)

    def tell(self, batch: Batch, rows: Rows) -> None:
        """Send the run's value back to scipy."""
        if not self._pending:
            raise RuntimeError("tell() without a pending ask()")
        self._pending = False
        if len(rows["cost"]) < 1:  # cut to the budget (an empty batch is never evaluated)
            self._loop.finished = True
            return
        self._loop.reply(float(penalised(rows, self.constraints)[0]))

    def info(self) -> dict[str, Any]:
        """``adaptive`` and ``restarts`` (of the runs evaluated)."""
        return {"adaptive": self.adaptive, "restarts": self._stage - 1}

    def close(self) -> None:
        """Stop scipy's loop if it is waiting for a value, and join its thread."""
        if self._loop is not None:
            self._loop.close()
