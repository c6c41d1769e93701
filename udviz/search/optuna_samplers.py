"""Optuna's samplers behind the ask/tell protocol: TPE and CMA-ES.

Optuna is an optional dependency (``pip install 'udviz[optuna]'``, which also installs
``cmaes``, the library optuna's CMA-ES sampler runs on): it is imported when a search
starts, so the methods are registered, listed and documented without it.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterator, Sequence
from types import ModuleType
from typing import Any

import numpy as np

from udviz._validation import check_int
from udviz.search._penalty import DIVERGED, penalised, violations
from udviz.search.evaluation import Constraint
from udviz.search.protocol import Batch, History, MissingDependencyError, Rows, SearchMethod
from udviz.space import ParameterSpace

__all__ = ["OptunaCmaEs", "OptunaTPE"]


def _optuna(method: str, *modules: str) -> ModuleType:
    """Import optuna (and ``modules`` it needs for ``method``), or say which extra to install."""
    try:
        import optuna

        for name in modules:
            __import__(name)
    except ImportError as exc:
        needs = " and ".join(("optuna", *modules))
        raise MissingDependencyError(
            f"method {method!r} needs {needs}: pip install 'udviz[optuna]'") from exc
    return optuna


@contextlib.contextmanager
def _quiet(optuna: ModuleType) -> Iterator[None]:
    """Optuna's logging at WARNING or less verbose while inside (it logs each study at INFO).

    Optuna's verbosity is global; it is restored on the way out.
    """
    before = optuna.logging.get_verbosity()
    if before < logging.WARNING:
        optuna.logging.set_verbosity(logging.WARNING)
    try:
        yield
    finally:
        if before < logging.WARNING:
            optuna.logging.set_verbosity(before)


def _seed32(seed: int) -> int:
    """``seed`` where it fits optuna's generators (numpy's RandomState: below 2**32)."""
    return seed if seed < 2**32 else int(np.random.SeedSequence(seed).generate_state(1)[0])


class _OptunaSearch(SearchMethod):
    """An optuna study driven by ask/tell in rounds of ``batch`` trials (one stage each).

    Subclasses give the sampler (:meth:`_sampler`) and what a trial is told (:meth:`_tell`).
    """

    size = "budget"
    _modules: tuple[str, ...] = ()

    def __init__(self, *, batch: int = 16) -> None:
        self.batch = check_int("batch", batch, minimum=1)

    def _sampler(self, optuna: ModuleType, seed: int) -> Any:
        raise NotImplementedError

    def _round_size(self, s: int) -> int:
        """Trials asked per round for ``s`` gains."""
        return self.batch

    def _tell(self, trials: list[Any], rows: Rows) -> None:
        raise NotImplementedError

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Import optuna and make the study; see :meth:`SearchMethod.start`.

        Raises
        ------
        MissingDependencyError
            If optuna (or a library its sampler needs) is not installed (an
            ``ImportError``).
        """
        super().start(space, total, seed, constraints)
        optuna = self._optuna = _optuna(self.name, *self._modules)
        with _quiet(optuna):
            self._study = optuna.create_study(direction="minimize",
                                              sampler=self._sampler(optuna, _seed32(seed)))
        self._distributions = {
            f.name: optuna.distributions.FloatDistribution(f.low, f.high)
            for f in space.factors}
        self._pending: list[Any] | None = None
        self._round = 0
        self._batch = self._round_size(space.s)

    def ask(self, history: History) -> Batch | None:
        """The next round of trials."""
        if self._pending is not None:
            raise RuntimeError("ask() called again before tell() of the previous batch")
        m = min(self._batch, self.total - len(history))
        if m < 1:
            return None
        names = self.space.names
        with _quiet(self._optuna):
            trials = [self._study.ask(self._distributions) for _ in range(m)]
        self._pending = trials
        self._round += 1
        return Batch(np.array([[t.params[g] for g in names] for t in trials]), self._round)

    def tell(self, batch: Batch, rows: Rows) -> None:
        """Tell optuna each trial's result (see the class)."""
        trials, self._pending = self._pending, None
        if trials is None:
            raise RuntimeError("tell() without a pending ask()")
        with _quiet(self._optuna):
            self._tell(trials[:len(rows["cost"])], rows)  # the rest were cut: left running

    def info(self) -> dict[str, Any]:
        """``batch`` (the trials of a round), ``rounds`` and ``optuna_version``."""
        return {"batch": self._batch, "rounds": self._round,
                "optuna_version": self._optuna.__version__}

    def close(self) -> None:
        """Drop the study."""
        self._study = None
        self._pending = None


class OptunaTPE(_OptunaSearch):
    """Optuna's TPE sampler, ask/tell in batches, over the gains' real ranges.

    The tree-structured Parzen estimator (Bergstra et al. 2011; Watanabe 2023 for the
    algorithm components optuna implements) with optuna's default settings (those of the
    installed version; optuna 5: multivariate TPE, constant liar, 10 random start-up
    trials, 24 expected-improvement candidates), seeded with the search's seed. Each round
    asks ``batch`` trials (fewer for the last one, to fit the budget), each with a float
    distribution per gain over its range, named after the gain (``study.ask`` with
    fixed distributions: the same as ``suggest_float`` per gain), and is one batch
    (stage).

    Diverged runs are told ``1e30`` rather than failed: TPE ranks trials (it splits them
    into good and bad by quantile), so a large value only sends them to the bad group,
    whereas a failed trial would be dropped and teach TPE nothing about where runs
    diverge. Constraints go to optuna's constrained TPE through
    ``Trial.set_constraint`` (one per constraint: the amount it is broken by, > 0 exactly
    when it does not hold), which ranks feasible trials first and broken ones by their
    violation; the values told are the real costs.

    Optuna logs each study at INFO level; its (global) verbosity is held at WARNING while
    optuna runs here and restored afterwards.

    Parameters
    ----------
    batch : int
        Trials asked per round, >= 1. Optuna's constant liar keeps the trials of a round
        apart.

    References
    ----------
    J. Bergstra, R. Bardenet, Y. Bengio and B. Kégl, "Algorithms for hyper-parameter
    optimization", Advances in Neural Information Processing Systems 24, 2011.

    S. Watanabe, "Tree-structured Parzen estimator: understanding its algorithm
    components and their roles for better empirical performance", arXiv:2304.11127, 2023.

    T. Akiba, S. Sano, T. Yanase, T. Ohta and M. Koyama, "Optuna: a next-generation
    hyperparameter optimization framework", KDD 2019.
    """

    name = "tpe"
    label = "Optuna TPE"

    def _sampler(self, optuna: ModuleType, seed: int) -> Any:
        return optuna.samplers.TPESampler(seed=seed)

    def _tell(self, trials: list[Any], rows: Rows) -> None:
        """Each trial's value (``1e30`` if diverged) and its constraints' values."""
        cost = np.asarray(rows["cost"], dtype=float)
        values = np.where(np.isfinite(cost), cost, DIVERGED)
        g = violations(rows, self.constraints)
        for i, trial in enumerate(trials):
            for j, c in enumerate(self.constraints):
                trial.set_constraint(f"{j}:{c}", float(g[i, j]))
            self._study.tell(trial, float(values[i]))


class OptunaCmaEs(_OptunaSearch):
    """Optuna's CMA-ES sampler, ask/tell in batches, over the gains' real ranges.

    ``optuna.samplers.CmaEsSampler`` at its defaults (those of the installed version;
    optuna 5: every range scaled to [0, 1], the mean starting at the centre, ``sigma0``
    a sixth of each range, the population ``4 + floor(3 ln s)`` of the ``cmaes`` library,
    Nomura and Shibata 2024; one start-up trial, no restarts), seeded with the search's
    seed. Each round asks ``batch`` trials (fewer for the last one), each with a float
    distribution per gain over its range, and is one batch (stage). Optuna's sampler
    draws from its distribution as it stands when a trial is asked and updates it once
    a population of the current generation is told, so the first round (asked before any
    trial is complete) is uniform at random.

    CMA-ES ranks its trials, and optuna's sampler has no constraints: each trial is told
    :func:`udviz.search._penalty.penalised` (the cost where every constraint holds, a
    penalty ordered by the violation where one breaks, ``1e30`` where the run diverged),
    as pycma is in :class:`~udviz.search.CMAES`.

    Parameters
    ----------
    batch : int, optional
        Trials asked per round, >= 1. Default the population, so that each round is one
        generation and every trial is used, as told to pycma in :class:`CMAES` (optuna's
        sampler gives a round larger than the population more trials of the same
        generation, which its update leaves out: with 16 a round, as TPE's default, the
        4-gain ellipsoid of the tests spends half its trials so).

    References
    ----------
    N. Hansen, "The CMA evolution strategy: a tutorial", arXiv:1604.00772, 2016.

    M. Nomura and M. Shibata, "cmaes: a simple yet practical Python library for CMA-ES",
    arXiv:2402.01373, 2024.

    T. Akiba, S. Sano, T. Yanase, T. Ohta and M. Koyama, "Optuna: a next-generation
    hyperparameter optimization framework", KDD 2019.
    """

    name = "optuna-cmaes"
    label = "Optuna CMA-ES"
    _modules = ("cmaes",)

    def __init__(self, *, batch: int | None = None) -> None:
        self.batch = None if batch is None else check_int("batch", batch, minimum=1)

    def _round_size(self, s: int) -> int:
        """``batch``, or the ``cmaes`` library's population ``4 + floor(3 ln s)``."""
        return self.batch if self.batch is not None else 4 + math.floor(3 * math.log(s))

    def _sampler(self, optuna: ModuleType, seed: int) -> Any:
        return optuna.samplers.CmaEsSampler(seed=seed)

    def _tell(self, trials: list[Any], rows: Rows) -> None:
        """Each trial's penalised value (see the class)."""
        for trial, value in zip(trials, penalised(rows, self.constraints), strict=True):
            self._study.tell(trial, float(value))
