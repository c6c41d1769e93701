"""scipy's differential evolution behind the ask/tell protocol.

``scipy.optimize.differential_evolution`` drives its own loop, so control is inverted:
scipy runs in a helper thread whose vectorised objective hands each population to
:meth:`DifferentialEvolution.ask` (through a queue) and waits for
:meth:`DifferentialEvolution.tell` to send the costs back. :meth:`close` (called by the
orchestrator on completion, budget, cancellation or error) makes the waiting objective
raise, which ends scipy, and joins the thread.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import differential_evolution

from udviz._validation import check_int
from udviz.search.evaluation import Constraint, _holds
from udviz.search.protocol import Batch, History, SearchMethod
from udviz.space import ParameterSpace

__all__ = ["DifferentialEvolution"]


class _Stop(Exception):
    """Raised in the helper thread's objective to end scipy's loop."""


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
        scipy's population multiplier (``popsize * gains`` individuals), >= 1.
    """

    name = "de"
    label = "Differential evolution"
    size = "budget"

    def __init__(self, *, popsize: int = 15) -> None:
        self.popsize = check_int("popsize", popsize, minimum=1)
        self._thread: threading.Thread | None = None

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Check the budget; see :meth:`SearchMethod.start`."""
        self.close()
        super().start(space, total, seed, constraints)
        self._requests: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._replies: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._pending: np.ndarray | None = None
        self._finished = False
        self._gen = 0

    def _main(self) -> None:
        space = self.space
        try:
            differential_evolution(
                self._objective, list(zip(space.lows, space.highs, strict=True)),
                popsize=self.popsize, maxiter=max(1, self.total // (self.popsize * space.s)) + 1,
                tol=0, atol=0, polish=False, vectorized=True, updating="deferred",
                rng=np.random.default_rng(self.seed), init="latinhypercube")
        except _Stop:
            pass
        except BaseException as exc:  # handed to ask(), in the search's thread
            self._requests.put(("error", exc))
            return
        self._requests.put(("done", None))

    def _objective(self, X: np.ndarray) -> np.ndarray:
        self._requests.put(("ask", np.array(np.atleast_2d(X.T), dtype=float)))
        kind, costs = self._replies.get()
        if kind == "stop":
            raise _Stop
        return costs

    def ask(self, history: History) -> Batch | None:
        """The population scipy wants evaluated next, or None once scipy has ended."""
        if self._finished:
            return None
        if self._pending is not None:
            raise RuntimeError("ask() called again before tell() of the previous batch")
        if self._thread is None:
            self._thread = threading.Thread(target=self._main, name="udviz-de", daemon=True)
            self._thread.start()
        kind, payload = self._requests.get()
        if kind == "ask":
            self._gen += 1
            self._pending = payload
            return Batch(payload, self._gen)
        self._finished = True
        self.close()
        if kind == "error":
            raise payload
        return None

    def tell(self, batch: Batch, rows: pd.DataFrame) -> None:
        """Send the population's costs back to scipy (not if the budget cut it short)."""
        asked, self._pending = self._pending, None
        if asked is None:
            raise RuntimeError("tell() without a pending ask()")
        if len(rows) < len(asked):  # cut to the budget: scipy must not go on
            self._finished = True
            return
        cost = rows["cost"].to_numpy(dtype=float)
        ok = _holds(rows, self.constraints)  # not rows["feasible"]: diverged runs get 1e30 only
        self._replies.put(("costs", np.where(np.isfinite(cost), cost, 1e30)
                           + np.where(ok, 0.0, 1e15)))

    def info(self) -> dict[str, Any]:
        """``popsize``."""
        return {"popsize": self.popsize}

    def close(self) -> None:
        """Stop scipy's loop if it is waiting for costs, and join its thread."""
        thread, self._thread = self._thread, None
        if thread is not None:
            self._replies.put(("stop", None))
            thread.join()
