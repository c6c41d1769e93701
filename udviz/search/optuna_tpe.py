"""Optuna's tree-structured Parzen estimator (TPE) behind the ask/tell protocol.

Optuna is an optional dependency (``pip install 'udviz[optuna]'``): it is imported when a
search starts, so the method is registered, listed and documented without it.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator, Sequence
from types import ModuleType
from typing import Any

import numpy as np

from udviz._validation import check_int
from udviz.search._penalty import DIVERGED, violations
from udviz.search.evaluation import Constraint
from udviz.search.protocol import Batch, History, MissingDependencyError, Rows, SearchMethod
from udviz.space import ParameterSpace

__all__ = ["OptunaTPE"]


def _optuna() -> ModuleType:
    try:
        import optuna
    except ImportError as exc:
        raise MissingDependencyError(
            "method 'tpe' needs optuna: pip install 'udviz[optuna]'") from exc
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


class OptunaTPE(SearchMethod):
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
    size = "budget"

    def __init__(self, *, batch: int = 16) -> None:
        self.batch = check_int("batch", batch, minimum=1)

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Import optuna and make the study; see :meth:`SearchMethod.start`.

        Raises
        ------
        MissingDependencyError
            If optuna is not installed (an ``ImportError``).
        """
        super().start(space, total, seed, constraints)
        optuna = self._optuna = _optuna()
        # optuna's generator (numpy's RandomState) takes seeds below 2**32
        tpe_seed = (seed if seed < 2**32
                    else int(np.random.SeedSequence(seed).generate_state(1)[0]))
        with _quiet(optuna):
            self._study = optuna.create_study(
                direction="minimize", sampler=optuna.samplers.TPESampler(seed=tpe_seed))
        self._distributions = {
            f.name: optuna.distributions.FloatDistribution(f.low, f.high)
            for f in space.factors}
        self._pending: list[Any] | None = None
        self._round = 0

    def ask(self, history: History) -> Batch | None:
        """The next round of trials."""
        if self._pending is not None:
            raise RuntimeError("ask() called again before tell() of the previous batch")
        m = min(self.batch, self.total - len(history))
        if m < 1:
            return None
        names = self.space.names
        with _quiet(self._optuna):
            trials = [self._study.ask(self._distributions) for _ in range(m)]
        self._pending = trials
        self._round += 1
        return Batch(np.array([[t.params[g] for g in names] for t in trials]), self._round)

    def tell(self, batch: Batch, rows: Rows) -> None:
        """Tell optuna each trial's value (``1e30`` if diverged) and constraint values."""
        trials, self._pending = self._pending, None
        if trials is None:
            raise RuntimeError("tell() without a pending ask()")
        cost = np.asarray(rows["cost"], dtype=float)
        values = np.where(np.isfinite(cost), cost, DIVERGED)
        g = violations(rows, self.constraints)
        with _quiet(self._optuna):
            for i, trial in enumerate(trials[:len(cost)]):  # the rest were cut: left running
                for j, c in enumerate(self.constraints):
                    trial.set_constraint(f"{j}:{c}", float(g[i, j]))
                self._study.tell(trial, float(values[i]))

    def info(self) -> dict[str, Any]:
        """``batch``, ``rounds`` and ``optuna_version``."""
        return {"batch": self.batch, "rounds": self._round,
                "optuna_version": self._optuna.__version__}

    def close(self) -> None:
        """Drop the study."""
        self._study = None
        self._pending = None
