"""CMA-ES (pycma) behind the ask/tell protocol, with IPOP restarts to spend the budget."""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np

from udviz._validation import check_int, check_real
from udviz.search._penalty import penalised
from udviz.search.evaluation import Constraint
from udviz.search.protocol import Batch, History, Rows, SearchMethod
from udviz.space import ParameterSpace

__all__ = ["CMAES"]


def _cma() -> ModuleType:
    """``import cma``, without the warning it gives when matplotlib is missing.

    Imported when a search starts, not with this module: it takes about a second.
    """
    if "cma" in sys.modules:
        return sys.modules["cma"]
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Could not import matplotlib",
                                category=UserWarning)
        import cma
    return cma


def _options(seed: int) -> dict[str, Any]:
    """The pycma options of a search with ``seed``: unit-cube bounds, silent, own generator.

    pycma draws its normal samples from the ``randn`` option; with its default
    (``np.random.randn``) its ``seed`` option reseeds numpy's global generator, which
    other code (and a second search in another thread) shares. A generator of its own,
    ``numpy.random.default_rng(seed)``, makes the search deterministic whatever else
    runs; ``seed`` is then ``nan`` ("leave numpy alone", pycma's convention).

    Returns
    -------
    dict
        For ``cma.CMAEvolutionStrategy(x0, sigma0, options)`` (``popsize`` added there).
    """
    rng = np.random.default_rng(seed)

    def randn(*shape: int) -> np.ndarray:
        return rng.standard_normal(shape)

    return {"bounds": [0, 1], "seed": np.nan, "randn": randn, "verbose": -9}


class CMAES(SearchMethod):
    """CMA-ES, pycma's ``CMAEvolutionStrategy``, in the unit cube of the gain ranges.

    The covariance matrix adaptation evolution strategy (Hansen 2016) at its authors'
    recommended settings: start at the centre of the box, step size ``sigma0 = 0.3`` of
    the unit cube (pycma advises a quarter to a third of the domain), pycma's default
    population ``4 + floor(3 ln s)`` and its bound handling (``bounds=[0, 1]``). Each
    generation is one batch; stages count generations over all restarts.

    When a pycma stopping rule fires before the budget is spent, the search restarts from
    the centre with twice the population (IPOP-CMA-ES, Auger and Hansen 2005, as
    ``cma.fmin``'s ``restarts`` do with ``incpopsize=2``); the random stream goes on, so
    restarts are new samples. A last generation cut to the budget is not told to CMA-ES
    (it needs a whole population) and ends the search.

    Diverged runs are told ``1e30`` (CMA-ES needs finite values) and runs breaking a
    constraint ``1e15 (1 + violation) + cost``, so that feasible runs rank first and
    broken ones by how much they break the constraints; the report keeps the real costs.

    pycma's normal samples come from ``numpy.random.default_rng(seed)`` (its ``randn``
    option), not from numpy's global generator (which pycma's ``seed`` option would
    reseed), so a seed gives the same search whatever else runs, in this thread or
    another.

    Parameters
    ----------
    sigma0 : float
        Initial step size in the unit cube, in (0, 1].
    popsize : int, optional
        Population of the first run, >= 2 (default pycma's ``4 + floor(3 ln s)``).

    References
    ----------
    N. Hansen, "The CMA Evolution Strategy: A Tutorial", arXiv:1604.00772, 2016.

    A. Auger and N. Hansen, "A restart CMA evolution strategy with increasing population
    size", IEEE Congress on Evolutionary Computation, 2005.
    """

    name = "cmaes"
    label = "CMA-ES (pycma)"
    size = "budget"

    def __init__(self, *, sigma0: float = 0.3, popsize: int | None = None) -> None:
        sigma0 = check_real("sigma0", sigma0, positive=True)
        if sigma0 > 1:
            raise ValueError(f"sigma0 must be in (0, 1] (a step in the unit cube), got "
                             f"{sigma0}")
        self.sigma0 = sigma0
        self.popsize = None if popsize is None else check_int("popsize", popsize, minimum=2)

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Make the first strategy; see :meth:`SearchMethod.start`."""
        super().start(space, total, seed, constraints)
        self._module = _cma()
        self._options = _options(seed)
        self._es = self._strategy(self.popsize)
        self._first_popsize = int(self._es.popsize)
        self._restarts = 0
        self._gen = 0
        self._pending: list[np.ndarray] | None = None
        self._finished = False

    def _strategy(self, popsize: int | None) -> Any:
        options = dict(self._options)
        if popsize is not None:
            options["popsize"] = popsize
        return self._module.CMAEvolutionStrategy(0.5 * np.ones(self.space.s), self.sigma0,
                                                 options)

    def ask(self, history: History) -> Batch | None:
        """The next generation (after a restart if pycma has stopped), or None."""
        if self._finished:
            return None
        if self._pending is not None:
            raise RuntimeError("ask() called again before tell() of the previous batch")
        if self._es.stop():
            self._es = self._strategy(2 * int(self._es.popsize))  # IPOP
            self._restarts += 1
        self._pending = self._es.ask()
        self._gen += 1
        x = np.clip(np.array(self._pending, dtype=float), 0.0, 1.0)
        return Batch(self.space.scale(x), self._gen)

    def tell(self, batch: Batch, rows: Rows) -> None:
        """Tell CMA-ES the generation's values (not if the budget cut it short)."""
        asked, self._pending = self._pending, None
        if asked is None:
            raise RuntimeError("tell() without a pending ask()")
        if len(rows["cost"]) < len(asked):  # cut to the budget: the last generation
            self._finished = True
            return
        self._es.tell(asked, penalised(rows, self.constraints).tolist())

    def info(self) -> dict[str, Any]:
        """``sigma0``, ``popsize`` (of the first run), ``restarts``, ``cma_version``."""
        return {"sigma0": self.sigma0, "popsize": self._first_popsize,
                "restarts": self._restarts, "cma_version": self._module.__version__}

    def close(self) -> None:
        """Drop the strategy."""
        self._es = None
        self._pending = None
