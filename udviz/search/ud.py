"""Uniform-design methods: the paper's one-shot UD search and sequential UD."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from udviz._validation import check_choice, check_int, check_real
from udviz.design import METHODS as DESIGN_METHODS
from udviz.design import UniformDesign, uniform_design
from udviz.search.evaluation import Constraint
from udviz.search.protocol import Batch, History, SearchMethod, check_size
from udviz.space import Factor, ParameterSpace

__all__ = ["SequentialUD", "UniformDesignSearch"]


class UniformDesignSearch(SearchMethod):
    """The paper's UD search: one U_n(n^s) table over the ranges, every row run.

    Parameters
    ----------
    design : {"auto", "glp", "glp-loo", "optimized"}
        How the table is made (:func:`udviz.uniform_design`); the seed of the search
        seeds its optimiser.
    """

    name = "ud"
    label = "UD (the paper)"
    size = "n"

    def __init__(self, *, design: str = "auto") -> None:
        self.design = check_choice("design", design, DESIGN_METHODS)
        self._table: UniformDesign | None = None

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Check ``n`` (at least 2 and gains + 1); see :meth:`SearchMethod.start`."""
        super().start(space, total, seed, constraints)
        check_int("n", total, minimum=2)  # a design has two levels at least
        check_size("n", total, space.s)
        self._table = None

    def ask(self, history: History) -> Batch | None:
        """The whole table as one batch, then None."""
        if self._table is not None:
            return None
        t0 = time.perf_counter()
        d = uniform_design(self.total, self.space.s, method=self.design, seed=self.seed)
        self.design_seconds += time.perf_counter() - t0
        self._table = d
        return Batch(self.space.candidates(d).to_numpy(), 1, d.table)

    def info(self) -> dict[str, Any]:
        """``design``, ``design_method`` and ``cd2_squared`` of the table."""
        d = self._table
        return {"design": self.design, "design_method": None if d is None else d.method,
                "cd2_squared": None if d is None else d.cd2_squared}


class SequentialUD(SearchMethod):
    """Sequential uniform design: after each UD, zoom in around the best run so far.

    Stage 1 is a UD of ``n_first`` runs over the full ranges. Each later stage lays a new
    UD of ``n_per_stage`` runs over a box centred on the best run so far (feasible runs
    first), each half-width ``shrink`` times the previous one, cut to the original ranges.
    Gain vectors already run are not run again. Stages continue until the budget is
    spent; a remainder smaller than gains + 1 joins the last stage. Stage ``k`` uses the
    seed ``seed + k - 1``.

    Parameters
    ----------
    n_per_stage : int, optional
        Runs per stage; default a quarter of the budget, at most 100 (and at least the
        number of gains + 1).
    n_first : int, optional
        Runs of the first stage; default ``n_per_stage``.
    shrink : float
        Box half-width factor per stage, in (0, 1).
    design : {"auto", "glp", "glp-loo", "optimized"}
        How each table is made (:func:`udviz.uniform_design`).
    """

    name = "sequd"
    label = "Sequential UD"
    size = "budget"

    def __init__(self, *, n_per_stage: int | None = None, n_first: int | None = None,
                 shrink: float = 0.6, design: str = "auto") -> None:
        # n_per_stage and n_first are checked against the gains and budget in start()
        self.n_per_stage = None if n_per_stage is None else check_int("n_per_stage",
                                                                       n_per_stage)
        self.n_first = None if n_first is None else check_int("n_first", n_first)
        self.shrink = check_real("shrink", shrink, positive=True)
        if self.shrink >= 1:
            raise ValueError(f"shrink must be in (0, 1), got {self.shrink}")
        self.design = check_choice("design", design, DESIGN_METHODS)
        self._stage = 0
        self._cd2_first: float | None = None
        self._per_stage = self.n_per_stage

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Check the budget and stage sizes; see :meth:`SearchMethod.start`."""
        super().start(space, total, seed, constraints)
        s = space.s
        budget = check_size("budget", total, s)
        per = self.n_per_stage
        if per is None:
            per = max(s + 1, min(100, budget // 4))
        self._per_stage = check_int("n_per_stage", per, minimum=s + 1, maximum=budget)
        self._first = (self._per_stage if self.n_first is None
                       else check_int("n_first", self.n_first, minimum=2, maximum=budget))
        self._lows, self._highs = space.lows, space.highs
        self._center = (self._lows + self._highs) / 2
        self._half = (self._highs - self._lows) / 2
        self._stage, self._cd2_first = 0, None
        self._seen: set[tuple[float, ...]] = set()

    def ask(self, history: History) -> Batch | None:
        """The next stage's UD over the shrunk box, or None when nothing new can be run."""
        lows, highs, s = self._lows, self._highs, self.space.s
        if len(history):  # the last stage has run: centre on the best so far, shrink
            self._center = history.K[history.best()]
            self._half = self._half * self.shrink
        while True:
            if np.all(self._half <= 1e-9 * (highs - lows)):
                return None  # the box has shrunk to a point: nothing new can be run
            self._stage += 1
            left = self.total - len(history)
            n = min(self._first if self._stage == 1 else self._per_stage, left)
            if left - n < max(2, s + 1):
                n = left  # a remainder too small for a stage of its own joins this one
            lo = np.maximum(lows, self._center - self._half)
            hi = np.minimum(highs, self._center + self._half)
            sub = ParameterSpace(Factor(f.name, a, b, f.unit)
                                 for f, a, b in zip(self.space.factors, lo, hi, strict=True))
            t0 = time.perf_counter()
            d = uniform_design(n, s, method=self.design, seed=(self.seed + self._stage - 1)
                               % 2**63)
            self.design_seconds += time.perf_counter() - t0
            if self._cd2_first is None:
                self._cd2_first = d.cd2_squared
            K = np.clip(sub.candidates(d).to_numpy(), lows, highs)
            keys = [tuple(np.round(k, 12)) for k in K]
            fresh = np.array([k not in self._seen for k in keys])
            self._seen.update(keys)
            if not fresh.any():
                self._half = self._half * self.shrink
                continue
            return Batch(K[fresh], self._stage, d.table[fresh])

    def info(self) -> dict[str, Any]:
        """``n_per_stage``, ``shrink``, ``stages``, ``design`` and the first ``cd2_squared``."""
        return {"n_per_stage": self._per_stage, "shrink": self.shrink, "stages": self._stage,
                "design": self.design, "cd2_squared": self._cd2_first}
