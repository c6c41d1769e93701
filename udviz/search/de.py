"""scipy's differential evolution behind the ask/tell protocol.

``scipy.optimize.differential_evolution`` drives its own loop, so it runs in a helper
thread (:class:`udviz.search._inverted.InvertedLoop`) whose vectorised objective hands
each population to :meth:`DifferentialEvolution.ask` and waits for
:meth:`DifferentialEvolution.tell` to send the costs back; :meth:`close` ends scipy's
loop and joins the thread.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution

from udviz._validation import check_int
from udviz.search._inverted import InvertedLoop
from udviz.search.evaluation import Constraint, _holds
from udviz.search.protocol import Batch, History, Rows, SearchMethod
from udviz.space import ParameterSpace

__all__ = ["DifferentialEvolution"]


class DifferentialEvolution(SearchMethod):
    """Differential evolution (scipy's, ``vectorized=True``), stopped at the budget.

    Defaults as scipy recommends (``best1bin``, mutation (0.5, 1), recombination 0.7), no
    final polish (it would spend runs outside the budget), Latin hypercube
    initialisation. Each population is one batch (stage). Diverged runs get cost ``1e30``
    inside DE (it needs finite values) and constraint-breaking runs ``1e15`` more; the
    report keeps the real costs.

    Parameters
    ----------
    popsize : int
        scipy's population multiplier (``popsize * gains`` individuals), 1 to 1000.
    """

    name = "de"
    label = "Differential evolution"
    size = "budget"

    def __init__(self, *, popsize: int = 15) -> None:
        self.popsize = check_int("popsize", popsize, minimum=1, maximum=1000)
        self._loop: InvertedLoop | None = None

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Check the budget; see :meth:`SearchMethod.start`."""
        self.close()
        super().start(space, total, seed, constraints)
        self._loop = InvertedLoop(self._main, "udviz-de")
        self._pending: np.ndarray | None = None
        self._gen = 0

    def _main(self) -> None:
        space = self.space
        differential_evolution(
            self._objective, list(zip(space.lows, space.highs, strict=True)),
            popsize=self.popsize, maxiter=max(1, self.total // (self.popsize * space.s)) + 1,
            tol=0, atol=0, polish=False, vectorized=True, updating="deferred",
            rng=np.random.default_rng(self.seed), init="latinhypercube")

    def _objective(self, X: np.ndarray) -> np.ndarray:
        return self._loop.request(np.array(np.atleast_2d(X.T), dtype=float))

    def ask(self, history: History) -> Batch | None:
        """The population scipy wants evaluated next, or None once scipy has ended."""
        if self._pending is not None:
            raise RuntimeError("ask() called again before tell() of the previous batch")
        population = self._loop.next()
        if population is None:
            return None
        self._gen += 1
        self._pending = population
        return Batch(population, self._gen)

    def tell(self, batch: Batch, rows: Rows) -> None:
        """Send the population's costs back to scipy (not if the budget cut it short)."""
        asked, self._pending = self._pending, None
        if asked is None:
            raise RuntimeError("tell() without a pending ask()")
        if len(rows["cost"]) < len(asked):  # cut to the budget: scipy must not go on
            self._loop.finished = True
            return
        cost = np.asarray(rows["cost"], dtype=float)
        ok = _holds(rows, self.constraints)  # not rows["feasible"]: diverged runs get 1e30 only
        self._loop.reply(np.where(np.isfinite(cost), cost, 1e30) + np.where(ok, 0.0, 1e15))

    def info(self) -> dict[str, Any]:
        """``popsize``."""
        return {"popsize": self.popsize}

    def close(self) -> None:
        """Stop scipy's loop if it is waiting for costs, and join its thread."""
        if self._loop is not None:
            self._loop.close()
