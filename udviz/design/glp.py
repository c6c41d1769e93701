"""Good-lattice-point (GLP) tables, as in the paper's section 2 (equations 1-3).

For ``n`` runs and a generator ``h = (h_1, ..., h_s)`` with ``1 <= h_j < n`` and
``gcd(h_j, n) = 1``, the table is ``u_ij = i h_j mod n`` for ``i = 1..n``, a remainder of 0
written as ``n``. Every column is then a permutation of ``1..n``.

Which generator? The paper says "the table with the smallest CD2" but not how it searched.
udviz does what public practice does:

* every ``s``-subset of the admissible generators when that is cheap (at most
  ``EXHAUSTIVE_WORK`` kernel evaluations). Multiplying every ``h_j`` by the same unit ``c``
  only permutes the rows (row ``i`` becomes row ``c i mod n``), so subsets are searched with
  ``h_1 = 1`` without losing any design;
* otherwise the power (Korobov) generators ``h = (1, a, a^2, ..., a^(s-1)) mod n`` over every
  admissible ``a`` whose powers are distinct;
* and where no ``a`` has ``s`` distinct powers (e.g. n = 120, s = 9), random subsets with
  ``h_1 = 1`` drawn with a fixed seed, as many as the exhaustive budget allows.

The leave-one-out variant (``glp-loo``) builds the GLP table of ``N = n + 1`` runs and drops
its last row ``(N, ..., N)``, the corner point every plain GLP table contains; its
generators are searched the same way, scoring the ``n``-run table that is kept.
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np

from udviz._parallel import PARALLEL_LOCK
from udviz._validation import check_int
from udviz.design._kernels import glp_cd2_squared_many, level_kernels

__all__ = [
    "EXHAUSTIVE_WORK",
    "admissible_generators",
    "best_glp",
    "glp_table",
    "max_glp_factors",
    "power_generators",
]

#: Largest number of ``n^2 s / 2`` kernel evaluations spent on an exhaustive subset search.
EXHAUSTIVE_WORK = 4e8


def admissible_generators(n: int) -> np.ndarray:
    """Integers ``1 <= h < n`` coprime to ``n`` (for ``n = 2``: just 1).

    Parameters
    ----------
    n : int
        Number of runs (the modulus), ``n >= 2``.

    Returns
    -------
    numpy.ndarray
        The admissible generators in increasing order; there are Euler's phi(n) of them.
    """
    n = check_int("n", n, minimum=2)
    return np.array([h for h in range(1, n) if math.gcd(h, n) == 1], dtype=np.int64)


def max_glp_factors(n: int, *, leave_one_out: bool = False) -> int:
    """Largest ``s`` a GLP table of ``n`` runs can have (phi(n), or phi(n + 1) for LOO).

    Parameters
    ----------
    n : int
        Number of runs.
    leave_one_out : bool, optional
        For the leave-one-out construction from ``n + 1`` runs.

    Returns
    -------
    int
        The number of admissible generators.
    """
    return len(admissible_generators(n + 1 if leave_one_out else n))


def glp_table(n: int, h: np.ndarray | list[int], *, leave_one_out: bool = False) -> np.ndarray:
    """The GLP table ``u_ij = i h_j mod N`` (0 written as ``N``), levels ``1..n``.

    Parameters
    ----------
    n : int
        Number of runs of the returned table.
    h : sequence of int
        Generator; each entry in ``1..N-1`` and coprime to ``N``, where ``N = n`` (or
        ``n + 1`` with ``leave_one_out``).
    leave_one_out : bool, optional
        Build with ``N = n + 1`` and drop the last row ``(N, ..., N)``.

    Returns
    -------
    numpy.ndarray
        Integer table of shape (n, s).

    Examples
    --------
    >>> glp_table(5, [1, 2]).tolist()
    [[1, 2], [2, 4], [3, 1], [4, 3], [5, 5]]
    """
    n = check_int("n", n, minimum=2)
    modulus = n + 1 if leave_one_out else n
    h = np.asarray(h)
    if h.ndim != 1 or h.size < 1 or not np.issubdtype(h.dtype, np.integer):
        raise ValueError(f"h must be a non-empty 1-D sequence of integers, got {h!r}")
    h = h.astype(np.int64)
    bad = [int(v) for v in h if not (1 <= v < modulus and math.gcd(int(v), modulus) == 1)]
    if bad:
        raise ValueError(f"h must hold integers in 1..{modulus - 1} coprime to {modulus}, "
                         f"got {bad}")
    i = np.arange(1, n + 1, dtype=np.int64)[:, None]
    u = (i * h[None, :]) % modulus
    u[u == 0] = modulus
    return u


def power_generators(n: int, s: int) -> np.ndarray:
    """Power generators ``(1, a, ..., a^(s-1)) mod n`` with ``s`` distinct entries.

    Parameters
    ----------
    n : int
        Modulus (number of runs of the lattice).
    s : int
        Number of columns.

    Returns
    -------
    numpy.ndarray
        One generator per row, shape (m, s); ``m`` may be 0.
    """
    rows = []
    for a in admissible_generators(n):
        h = [1]
        for _ in range(s - 1):
            h.append(h[-1] * int(a) % n)
        if len(set(h)) == s:
            rows.append(h)
    if not rows and s == 1:
        rows.append([1])
    return np.array(rows, dtype=np.int64).reshape(-1, s)


def _subset_generators(n: int, s: int) -> np.ndarray | None:
    """Every admissible subset with ``h_1 = 1``, or None if that is too much work."""
    others = admissible_generators(n)[1:]
    count = math.comb(len(others), s - 1)
    if count == 0 or count * n * n * s / 2 > EXHAUSTIVE_WORK:
        return None
    rows = [(1, *c) for c in combinations(others.tolist(), s - 1)]
    return np.array(rows, dtype=np.int64).reshape(-1, s)


def _sampled_subsets(modulus: int, s: int, n_rows: int) -> np.ndarray:
    """As many random subsets with ``h_1 = 1`` as the work budget allows (fixed seed)."""
    others = admissible_generators(modulus)[1:]
    count = max(1, int(EXHAUSTIVE_WORK / (n_rows * n_rows * s / 2)))
    rng = np.random.default_rng(0)
    rows = [np.concatenate([[1], np.sort(rng.choice(others, s - 1, replace=False))])
            for _ in range(count)]
    return np.unique(np.array(rows, dtype=np.int64), axis=0)


def best_glp(n: int, s: int, *, leave_one_out: bool = False) -> tuple[np.ndarray, np.ndarray,
                                                                       float, str]:
    """The GLP table of least CD2 over the generators udviz searches (module docstring).

    Parameters
    ----------
    n : int
        Number of runs.
    s : int
        Number of columns, at most :func:`max_glp_factors`.
    leave_one_out : bool, optional
        Use the leave-one-out construction.

    Returns
    -------
    table : numpy.ndarray
        Integer table (n, s), levels 1..n.
    h : numpy.ndarray
        Its generator.
    cd2_squared : float
        Its squared centred L2 discrepancy.
    search : str
        ``"exhaustive"``, ``"power"`` or ``"sampled"``: which generators were searched.
    """
    modulus = n + 1 if leave_one_out else n
    H = _subset_generators(modulus, s)
    search = "exhaustive"
    if H is None:
        H = power_generators(modulus, s)
        search = "power"
        if len(H) == 0:  # no power generator has s distinct entries: sample subsets instead
            H = _sampled_subsets(modulus, s, n)
            search = "sampled"
    f, C = level_kernels(n)
    with PARALLEL_LOCK:
        values = glp_cd2_squared_many(np.ascontiguousarray(H), modulus, n, f, C)
    best = int(np.argmin(values))
    h = H[best].copy()
    return glp_table(n, h, leave_one_out=leave_one_out), h, float(values[best]), search
