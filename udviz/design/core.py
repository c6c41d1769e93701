"""`uniform_design`: U-type uniform design tables U_n(n^s) of low centred L2 discrepancy."""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from udviz._validation import check_choice, check_int, check_real
from udviz.design._kernels import level_kernels, table_cd2_squared
from udviz.design.glp import best_glp, max_glp_factors
from udviz.design.optimize import optimize_table
from udviz.design.tables import load_table

__all__ = ["MAX_FACTORS", "MAX_RUNS", "METHODS", "UniformDesign", "max_factors", "uniform_design"]

METHODS = ("auto", "glp", "glp-loo", "optimized")

#: Largest s accepted by the optimiser (a design with more factors than this is not useful).
MAX_FACTORS = 1000

#: Largest n accepted: optimisation keeps an n x n matrix, the GLP search costs O(n^3 s).
MAX_RUNS = 5000


@dataclass(frozen=True, eq=False)
class UniformDesign:
    """A U-type design table and its uniformity.

    Attributes
    ----------
    table : numpy.ndarray
        Integer array (n, s); every column is a permutation of 1..n.
    method : str
        How it was made: ``"glp"``, ``"glp-loo"``, ``"optimized"`` or ``"stored"``
        (a table from ``data/``, made by the optimiser).
    generator : numpy.ndarray or None
        The GLP generator h for lattice designs, else None.
    cd2_squared : float
        Squared centred L2 discrepancy (the scale of published tables and scipy).
    details : dict
        How the table was obtained (search used, start discrepancy, iterations, seconds).
    """

    table: np.ndarray
    method: str
    generator: np.ndarray | None = None
    cd2_squared: float = field(default=math.nan)
    details: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        table = np.array(self.table)  # a copy: the caller's array is left alone
        if table.ndim != 2 or table.shape[0] < 2 or table.shape[1] < 1:
            raise ValueError(f"table must be a 2-D array with n >= 2 rows and s >= 1 "
                             f"columns, got shape {table.shape}")
        if not np.issubdtype(table.dtype, np.integer):
            raise ValueError(f"table must hold integer levels, got dtype {table.dtype}")
        table = table.astype(np.int64)
        n = table.shape[0]
        if not np.array_equal(np.sort(table, axis=0),
                              np.broadcast_to(np.arange(1, n + 1)[:, None], table.shape)):
            raise ValueError(f"table must be U-type: every column a permutation of 1..{n}")
        table.setflags(write=False)
        object.__setattr__(self, "table", table)
        if math.isnan(self.cd2_squared):
            f, C = level_kernels(self.n)
            object.__setattr__(self, "cd2_squared",
                               float(table_cd2_squared(np.ascontiguousarray(table - 1), f, C)))

    @property
    def n(self) -> int:
        """Number of runs (rows)."""
        return int(self.table.shape[0])

    @property
    def s(self) -> int:
        """Number of factors (columns)."""
        return int(self.table.shape[1])

    @property
    def points(self) -> np.ndarray:
        """The design in the unit cube, ``(2 u - 1) / (2 n)``, shape (n, s)."""
        return (2.0 * self.table - 1.0) / (2.0 * self.n)

    @property
    def cd2(self) -> float:
        """The paper's CD2 (equation 4): the square root of :attr:`cd2_squared`."""
        return math.sqrt(max(self.cd2_squared, 0.0))

    def to_frame(self) -> pd.DataFrame:
        """The table as a DataFrame: index ``run`` 1..n, columns ``x1..xs`` (levels)."""
        return pd.DataFrame(self.table, columns=[f"x{k + 1}" for k in range(self.s)],
                            index=pd.RangeIndex(1, self.n + 1, name="run"))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, UniformDesign):
            return NotImplemented
        same_gen = (self.generator is None) == (other.generator is None) and (
            self.generator is None or np.array_equal(self.generator, other.generator))
        return (self.method == other.method and same_gen
                and np.array_equal(self.table, other.table))

    def __hash__(self) -> int:
        return hash((self.method, self.table.shape, self.table.tobytes()))

    def __repr__(self) -> str:
        return (f"UniformDesign(n={self.n}, s={self.s}, method={self.method!r}, "
                f"cd2_squared={self.cd2_squared:.6g})")


def max_factors(n: int, method: str = "auto") -> int:
    """Largest number of columns ``s`` that ``method`` can give for ``n`` runs.

    ``"glp"``: phi(n) admissible generators; ``"glp-loo"``: phi(n + 1); ``"optimized"`` and
    ``"auto"``: the number of distinct level permutations, ``n!``, capped at
    :data:`MAX_FACTORS`.

    Parameters
    ----------
    n : int
        Number of runs, ``n >= 2``.
    method : str, optional
        One of :data:`METHODS`.

    Returns
    -------
    int
        The largest admissible ``s``.
    """
    n = check_int("n", n, minimum=2, maximum=MAX_RUNS)
    method = check_choice("method", method, METHODS)
    if method == "glp":
        return max_glp_factors(n)
    if method == "glp-loo":
        return max_glp_factors(n, leave_one_out=True)
    return min(math.factorial(n), MAX_FACTORS)


def _start_table(n: int, s: int, seed: int) -> tuple[np.ndarray, str]:
    """Best GLP or GLP-LOO table; extra columns beyond what a lattice gives are random."""
    cands = []
    for loo, name in ((False, "glp"), (True, "glp-loo")):
        m = max_glp_factors(n, leave_one_out=loo)
        if m >= 1:
            table, _, value, _ = best_glp(n, min(s, m), leave_one_out=loo)
            cands.append((table.shape[1], -value, name, table))
    width, _, name, table = max(cands, key=lambda c: (c[0], c[1]))
    if width == s:
        return table, name
    rng = np.random.default_rng(seed)
    columns = [tuple(c) for c in table.T]
    seen = set(columns)
    while len(columns) < s:  # s <= n!, and s is small next to n! unless n is tiny
        col = tuple(int(v) for v in rng.permutation(n) + 1)
        if col not in seen:
            seen.add(col)
            columns.append(col)
    return np.array(columns, dtype=np.int64).T, f"{name}+random"


def uniform_design(n: int, s: int, *, method: str = "auto", seed: int = 0,
                   time_budget: float | None = None) -> UniformDesign:
    """A uniform design table U_n(n^s) of low centred L2 discrepancy.

    Parameters
    ----------
    n : int
        Number of runs (and levels per factor), ``2 <= n <= MAX_RUNS``.
    s : int
        Number of factors (columns), ``1 <= s <= max_factors(n, method)``.
    method : {"auto", "glp", "glp-loo", "optimized"}, optional
        ``"glp"``: the paper's good-lattice-point table (equations 1-3), the generator of
        least CD2 over every generator subset when that is cheap, else over the power
        generators (see :mod:`udviz.design.glp`). ``"glp-loo"``: the leave-one-out lattice
        (n + 1 runs, last row dropped). ``"optimized"``: threshold-accepting level swaps
        (:mod:`udviz.design.optimize`) from the better of the two lattices; never worse
        than that start. ``"auto"``: the stored table when ``data/`` has one for
        ``(n, s)``, else ``"optimized"``.
    seed : int, optional
        Seed of the optimiser; the lattice methods use no randomness.
    time_budget : float, optional
        Seconds the optimiser may spend, the search for its lattice start included (only
        ``"optimized"``, and ``"auto"`` when no table is stored, use it; the lattice
        search itself is not interrupted). Without it the result depends on ``seed``
        alone; with it, also on the machine's speed.

    Returns
    -------
    UniformDesign
        The table, its points and its discrepancy.

    Raises
    ------
    ValueError
        For a non-integer or out-of-range ``n``, ``s`` or ``seed``, an unknown method, or a
        non-positive ``time_budget``.

    Examples
    --------
    >>> d = uniform_design(13, 4, method="glp")
    >>> d.table.shape, sorted(d.table[:, 0]) == list(range(1, 14))
    ((13, 4), True)
    """
    n = check_int("n", n, minimum=2, maximum=MAX_RUNS)
    method = check_choice("method", method, METHODS)
    s = check_int("s", s, minimum=1)
    limit = max_factors(n, method)
    if s > limit:
        what = {"glp": f"the {limit} integers below {n} coprime to it",
                "glp-loo": f"the {limit} integers below {n + 1} coprime to it"}.get(
                    method, f"the {limit} distinct permutations of 1..{n}"
                    if limit < MAX_FACTORS else f"udviz's limit MAX_FACTORS = {MAX_FACTORS}")
        raise ValueError(f"s must be <= {limit} for n = {n} with method={method!r} "
                         f"({what}), got {s}")
    seed = check_int("seed", seed, minimum=0, maximum=2**63 - 1)
    if time_budget is not None:
        time_budget = check_real("time_budget", time_budget, positive=True)

    if time_budget is None:  # deterministic: the same arguments give the same design
        return _cached_design(n, s, method, seed)
    return _make_design(n, s, method, seed, time_budget)


@functools.lru_cache(maxsize=64)
def _cached_design(n: int, s: int, method: str, seed: int) -> UniformDesign:
    return _make_design(n, s, method, seed, None)


def _make_design(n: int, s: int, method: str, seed: int,
                 time_budget: float | None) -> UniformDesign:
    if method == "auto":
        stored = load_table(n, s)
        if stored is not None:
            table, info = stored
            # The index's CD2 squared was computed from this very table when it was built
            # (the tests recompute every one), so it is not computed again here.
            return UniformDesign(table, "stored", cd2_squared=info.cd2_squared, details={
                "start": info.start, "iterations": info.iterations,
                "restarts": info.restarts, "seed": info.seed})
        method = "optimized"
    if method in ("glp", "glp-loo"):
        table, h, value, search = best_glp(n, s, leave_one_out=method == "glp-loo")
        return UniformDesign(table, method, generator=h, cd2_squared=value,
                             details={"search": search})
    t0 = time.perf_counter()
    start, start_name = _start_table(n, s, seed)
    if time_budget is not None:  # the lattice search counts against the budget too
        time_budget = max(time_budget - (time.perf_counter() - t0), 1e-9)
    res = optimize_table(start, seed=seed, time_budget=time_budget)
    return UniformDesign(res.table, "optimized", cd2_squared=res.cd2_squared, details={
        "start": start_name, "start_cd2_squared": res.start_cd2_squared,
        "iterations": res.iterations, "seconds": res.seconds, "seed": seed})
