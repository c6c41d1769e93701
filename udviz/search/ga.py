"""The adaptive genetic algorithm of Srinivas and Patnaik (1994) behind the ask/tell protocol."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from udviz._validation import check_int, check_real
from udviz.search.evaluation import Constraint
from udviz.search.protocol import Batch, History, Rows, SearchMethod
from udviz.space import ParameterSpace

__all__ = ["AdaptiveGA"]


class AdaptiveGA(SearchMethod):
    """The adaptive GA of Srinivas and Patnaik (IEEE Trans. SMC 24(4), 1994).

    Binary-coded: each gain is a ``bits``-bit integer mapped linearly onto its range.
    Fitness ``f = 1 / (1 + J)`` (0 for an infeasible run); roulette-wheel selection,
    single-point crossover and bit-flip mutation with the article's adaptive
    probabilities (at least ``floor``), and the best individual kept. Each generation is
    one batch (stage); generations go on until the budget is spent. The adaptive
    probabilities are spelled out in :func:`udviz.search.adaptive_ga`, its shorthand.

    Parameters
    ----------
    population : int
        Individuals per generation, >= 2 (and at most the budget).
    bits : int
        Bits per gain, in [2, 52].
    k1, k2, k3, k4 : float
        The article's constants, in [0, 1].
    floor : float
        Least mutation rate, in [0, 1].
    """

    name = "ga"
    label = "Adaptive GA"
    size = "budget"

    def __init__(self, *, population: int = 50, bits: int = 16, k1: float = 1.0,
                 k2: float = 0.5, k3: float = 1.0, k4: float = 0.5,
                 floor: float = 0.005) -> None:
        self.population = check_int("population", population, minimum=2)
        self.bits = check_int("bits", bits, minimum=2, maximum=52)
        for name, v in (("k1", k1), ("k2", k2), ("k3", k3), ("k4", k4), ("floor", floor)):
            check_real(name, v)
            if not 0 <= v <= 1:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        self.k = [k1, k2, k3, k4]
        self.floor = floor

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Check the budget against the population; see :meth:`SearchMethod.start`."""
        super().start(space, total, seed, constraints)
        budget = check_int("budget", total, minimum=2)
        if self.population > budget:
            raise ValueError(f"the GA's population ({self.population}) must be <= its budget "
                             f"({budget}): give a budget of at least {self.population}, or "
                             "a smaller population")
        self._rng = np.random.default_rng(seed)
        self._weights = 2.0 ** np.arange(self.bits - 1, -1, -1)
        self._shift = 0.0  # lowest cost seen, if negative: fitness needs J - shift >= 0
        self._gen = 0

    def _decode(self, B: np.ndarray) -> np.ndarray:
        lows, highs = self.space.lows, self.space.highs
        ints = B.reshape(len(B), self.space.s, self.bits) @ self._weights
        return lows + (highs - lows) * ints / (2.0**self.bits - 1)

    def _fitness(self, rows: Rows) -> np.ndarray:
        cost = np.asarray(rows["cost"], dtype=float)
        ok = np.isfinite(cost) & np.asarray(rows["feasible"], dtype=bool)
        if ok.any():
            self._shift = min(self._shift, float(cost[ok].min()))
        return np.where(ok, 1.0 / (1.0 + np.where(ok, cost - self._shift, 0.0)), 0.0)

    @staticmethod
    def _adaptive(f: np.ndarray, f_max: float, f_avg: float, ka: float,
                  kb: float) -> np.ndarray:
        spread = f_max - f_avg
        if spread <= 0:
            return np.where(f >= f_max, 0.0, kb)
        return np.where(f >= f_avg, ka * (f_max - f) / spread, kb)

    def _children(self) -> np.ndarray:
        rng, B, F, pop = self._rng, self._B, self._F, self.population
        k1, k2, k3, k4 = self.k
        n_bits = self.space.s * self.bits
        f_max, f_avg = float(F.max()), float(F.mean())
        prob = F / F.sum() if F.sum() > 0 else np.full(pop, 1 / pop)
        pairs = rng.choice(pop, size=(-(-pop // 2), 2), p=prob)
        children, parent_f = [], []
        for a, b in pairs:
            pc = float(self._adaptive(np.array([max(F[a], F[b])]), f_max, f_avg, k1, k3)[0])
            c1, c2 = B[a].copy(), B[b].copy()
            if rng.random() < pc:
                cut = int(rng.integers(1, n_bits))
                c1[cut:], c2[cut:] = B[b, cut:], B[a, cut:]
            children += [c1, c2]
            parent_f += [F[a], F[b]]
        C = np.array(children[:pop])
        pm = np.maximum(self._adaptive(np.array(parent_f[:pop]), f_max, f_avg, k2, k4),
                        self.floor)
        C ^= rng.random(C.shape) < pm[:, None]
        return C

    def ask(self, history: History) -> Batch | None:
        """The first (random) generation, then the children of each one."""
        if self._gen == 0:
            B = self._rng.random((self.population, self.space.s * self.bits)) < 0.5
        else:
            B = self._children()
        self._gen += 1
        self._pending = B
        return Batch(self._decode(B), self._gen)

    def tell(self, batch: Batch, rows: Rows) -> None:
        """Score the generation; keep the best individual if every child is worse."""
        Fc = self._fitness(rows)
        C = self._pending
        if self._gen == 1:
            self._B, self._F = C, Fc
            return
        if len(rows["cost"]) < self.population:  # cut to the budget: the last generation
            return
        best_old = int(np.argmax(self._F))
        if self._F[best_old] > Fc.max():  # keep the best individual
            worst = int(np.argmin(Fc))
            C[worst], Fc[worst] = self._B[best_old], self._F[best_old]
        self._B, self._F = C, Fc

    def info(self) -> dict[str, Any]:
        """``population``, ``bits``, ``k``, ``floor`` and ``generations``."""
        return {"population": self.population, "bits": self.bits, "k": list(self.k),
                "floor": self.floor, "generations": self._gen}
