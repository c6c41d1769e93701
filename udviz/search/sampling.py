"""One-shot samples of the box: uniform random, Latin hypercube and scrambled Sobol."""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import ClassVar

import numpy as np
from scipy.stats import qmc

from udviz._validation import check_choice
from udviz.search.evaluation import Constraint
from udviz.search.protocol import Batch, History, SearchMethod
from udviz.space import ParameterSpace

__all__ = ["QuasiRandom"]


class QuasiRandom(SearchMethod):
    """The whole budget as one sample of the box, from a random or quasi-random engine.

    Parameters
    ----------
    engine : {"random", "lhs", "sobol"}
        ``"random"``: ``numpy.random.default_rng(seed).random``; ``"lhs"``:
        ``scipy.stats.qmc.LatinHypercube``; ``"sobol"``: a scrambled
        ``scipy.stats.qmc.Sobol`` sequence, first ``budget`` points. The engine is also
        the method's :attr:`name` in reports.
    """

    #: Engines and their labels.
    ENGINES: ClassVar[Mapping[str, str]] = MappingProxyType(
        {"random": "Random", "lhs": "Latin hypercube", "sobol": "Sobol"})

    name = "random"
    label = "Random"
    size = "budget"

    def __init__(self, *, engine: str = "random") -> None:
        self.engine = check_choice("engine", engine, tuple(self.ENGINES))
        self.name = self.engine
        self.label = self.ENGINES[self.engine]

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Check the budget; see :meth:`SearchMethod.start`."""
        super().start(space, total, seed, constraints)
        self._asked = False

    def ask(self, history: History) -> Batch | None:
        """All ``total`` points as one batch, then None."""
        if self._asked:
            return None
        self._asked = True
        t0 = time.perf_counter()
        rng, s, n = np.random.default_rng(self.seed), self.space.s, self.total
        if self.engine == "random":
            x = rng.random((n, s))
        elif self.engine == "lhs":
            x = qmc.LatinHypercube(d=s, rng=rng).random(n)
        else:
            with warnings.catch_warnings():  # balance warning for n not a power of 2
                warnings.simplefilter("ignore", UserWarning)
                x = qmc.Sobol(d=s, scramble=True, rng=rng).random(n)
        self.design_seconds += time.perf_counter() - t0
        return Batch(self.space.scale(x), 1)

