"""scipy's local optimisers behind the ask/tell protocol: one run a batch, restarted.

``scipy.optimize.minimize`` drives its own loop and evaluates one point at a time, so, as
for differential evolution (:mod:`udviz.search.de`), it runs in a helper thread
(:class:`udviz.search._inverted.InvertedLoop`) whose objective hands each point to
:meth:`LocalScipy.ask` and waits for :meth:`LocalScipy.tell` to send its value back;
:meth:`LocalScipy.close` ends scipy's loop and joins the thread. Nelder-Mead
(:mod:`udviz.search.neldermead`) and COBYQA (:mod:`udviz.search.cobyqa`) differ only in
the call to ``minimize`` and in how they restart.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from typing import Any

import numpy as np

from udviz.search._inverted import InvertedLoop
from udviz.search._penalty import penalised
from udviz.search.evaluation import Constraint
from udviz.search.protocol import Batch, History, Rows, SearchMethod
from udviz.space import ParameterSpace

__all__ = ["LocalScipy"]


class LocalScipy(SearchMethod):
    """A scipy local optimiser in the unit cube, started near its centre, restarted.

    It starts at ``x0 = 0.5 + 0.05 (u - 0.5)`` with ``u`` uniform from
    ``numpy.random.default_rng(seed)`` (the seed's only use). If scipy stops before the
    budget is spent, :meth:`_minimize` is called again from the best point so far with
    the restart's number, until it declines (returns False) or the budget is spent. Each
    run is a batch of one; the stage is the restart (1 for the first call, ``k + 1``
    after ``k`` restarts).

    Diverged runs are told ``1e30`` and runs breaking a constraint
    ``1e15 (1 + violation) + cost`` (:func:`udviz.search._penalty.penalised`). The report
    keeps the real costs.
    """

    _thread_name = "udviz-local"

    def __init__(self) -> None:
        self._loop: InvertedLoop | None = None

    @abc.abstractmethod
    def _minimize(self, x0: np.ndarray, restart: int) -> bool:
        """Run scipy's loop from ``x0`` on :meth:`_objective` (in the helper thread).

        ``restart`` is 0 for the first call. Returns False, without evaluating anything,
        where no further restart is possible; True after scipy's loop ran.
        """

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Pick the starting point; see :meth:`SearchMethod.start`."""
        self.close()
        super().start(space, total, seed, constraints)
        rng = np.random.default_rng(seed)
        self._x0 = 0.5 + 0.05 * (rng.random(space.s) - 0.5)
        self._loop = InvertedLoop(self._main, self._thread_name)
        self._pending = False
        self._stage = 1  # last stage asked (read in this thread)
        self._thread_stage = 1  # stage of scipy's current loop (written by the helper)
        self._evals = 0
        self._best: tuple[float, np.ndarray] = (np.inf, self._x0)

    def _main(self) -> None:
        x0, restart = self._x0, 0
        while self._minimize(x0, restart) and self._evals < self.total:
            restart += 1  # scipy stopped before the budget was spent
            x0 = self._best[1]
            self._thread_stage = restart + 1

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
        """``restarts`` (of the runs evaluated)."""
        return {"restarts": self._stage - 1}

    def close(self) -> None:
        """Stop scipy's loop if it is waiting for a value, and join its thread."""
        if self._loop is not None:
            self._loop.close()
