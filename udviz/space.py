"""Parameter spaces: named gain ranges and their levels (the paper's step 1).

For a gain with range ``[low, high]`` and ``n`` levels, the step is
``lambda = (high - low) / (n - 1)`` and level ``j`` (1-based) is ``low + lambda (j - 1)``.
The paper states it the other way round: pick the steps ``lambda_i``, then
``n = (high_i - low_i) / lambda_i + 1``, which must give the same ``n`` for every gain;
:meth:`ParameterSpace.n_from_steps` does that and refuses steps that disagree.

Names. A gain's name becomes a column of every result and report, so it must be a
non-empty string with no comma (reports join gain names with ``,``) and no line break,
must not be one of :data:`RESERVED_NAMES` (udviz's own result columns) nor start with
:data:`RESERVED_PREFIX`, and must be distinct from the other gains. The same rule
(:func:`check_name`) applies to every name that becomes a column: the metrics of
:meth:`~udviz.problems.Problem.from_function` and the outputs and inputs of
:meth:`~udviz.problems.Problem.from_rhs`.

All checks raise :class:`ValueError`, for a wrong type as for a wrong value.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from udviz._validation import check_int, check_real, check_real_array, unpack_pair

__all__ = ["MAX_LEVELS", "RESERVED_NAMES", "RESERVED_PREFIX", "Factor", "ParameterSpace",
           "check_name", "check_names"]

#: Column names udviz's results and reports use for themselves: a search's ``stage``,
#: ``run``, ``rank`` and ``feasible``, every evaluation's ``cost`` and ``diverged``, and a
#: robust problem's columns (:data:`udviz.problems.ROBUST_COLUMNS`). No gain, metric,
#: output or input may take one of them.
RESERVED_NAMES: tuple[str, ...] = ("stage", "run", "rank", "feasible", "cost", "diverged",
                                   "cost_nominal", "cost_worst", "worst_variant",
                                   "diverged_variants")
#: Prefix of the design-level columns of a search (``level_<gain>``): reserved too.
RESERVED_PREFIX = "level_"
#: Most levels per gain (:meth:`Factor.levels`, :meth:`ParameterSpace.levels`): a million
#: levels of one gain are 8 MB; far more is a mistake, not a design.
MAX_LEVELS = 1_000_000


def check_name(what: str, name: object) -> str:
    """``name`` after checking it can be a result column.

    Parameters
    ----------
    what : str
        How the name is called in messages, e.g. ``"factor name"``.
    name : object
        The name.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        If ``name`` is not a non-empty string, holds a comma or a line break, is one of
        :data:`RESERVED_NAMES` or starts with :data:`RESERVED_PREFIX`.
    """
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"{what} must be a non-empty string, got {name!r}")
    if any(c in name for c in ",\n\r"):
        raise ValueError(f"{what} {name!r} must not contain a comma or a line break "
                         "(reports join names with ',')")
    if name in RESERVED_NAMES or name.startswith(RESERVED_PREFIX):
        raise ValueError(f"{what} {name!r} clashes with udviz's own column names; reserved "
                         f"are {list(RESERVED_NAMES)} and any name starting with "
                         f"{RESERVED_PREFIX!r}")
    return name


def check_names(what: str, names: Iterable[object], taken: Iterable[str] = (),
                taken_what: str = "names already used") -> list[str]:
    """Check every name with :func:`check_name`, and that none repeats or is ``taken``.

    Parameters
    ----------
    what : str
        What the names are, for messages (``"gain name"``, ``"output name"``, ...).
    names : iterable
        The names to check.
    taken : iterable of str
        Names they must not reuse (e.g. the gains, for metric names).
    taken_what : str
        What the ``taken`` names are, for messages.

    Returns
    -------
    list of str
        The names, in order.

    Raises
    ------
    ValueError
        For a name that breaks :func:`check_name`, repeats, or is taken.
    """
    names = [check_name(what, n) for n in names]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"{what}s must be distinct, duplicated: {dupes}")
    taken = list(taken)
    clash = [n for n in names if n in taken]
    if clash:
        raise ValueError(f"{what}s {clash} clash with {taken_what} {taken}")
    return names


def _check_levels(n: object) -> int:
    """``n`` levels per gain: an integer in ``[2, MAX_LEVELS]``."""
    n = check_int("n", n, minimum=2)
    if n > MAX_LEVELS:
        raise ValueError(f"n must be <= {MAX_LEVELS} levels per gain (MAX_LEVELS), got {n}")
    return n


@dataclass(frozen=True)
class Factor:
    """One gain: a name and a closed range ``[low, high]``.

    Parameters
    ----------
    name : str
        Identifier of the gain, e.g. ``"k_ele_p"``: non-empty, no comma or line break,
        not reserved (see :func:`check_name`).
    low, high : float
        Range ends, finite, ``low < high``.
    unit : str, optional
        Unit for labels, e.g. ``"V/rad"``.
    """

    name: str
    low: float
    high: float
    unit: str = ""

    def __post_init__(self) -> None:
        check_name("factor name", self.name)
        low = check_real(f"low of factor {self.name!r}", self.low)
        high = check_real(f"high of factor {self.name!r}", self.high)
        if not low < high:
            raise ValueError(f"factor {self.name!r} needs low < high, got low={low}, "
                             f"high={high}")
        if not isinstance(self.unit, str):
            raise ValueError(f"unit of factor {self.name!r} must be a string, "
                             f"got {self.unit!r}")
        if not math.isfinite(high - low):
            raise ValueError(f"factor {self.name!r} has a range too wide to represent: "
                             f"[{low:g}, {high:g}]")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @property
    def width(self) -> float:
        """``high - low``."""
        return self.high - self.low

    def step(self, n: int) -> float:
        """Level step ``lambda = (high - low) / (n - 1)`` for ``2 <= n <= MAX_LEVELS``."""
        n = _check_levels(n)
        return self.width / (n - 1)

    def levels(self, n: int) -> np.ndarray:
        """The ``n`` levels ``low + lambda (j - 1)``, ``j = 1..n`` (ends exact).

        ``n`` must be an integer in ``[2, MAX_LEVELS]``.
        """
        n = _check_levels(n)
        j = np.arange(n)
        out = self.low + self.step(n) * j
        out[-1] = self.high
        return out


class ParameterSpace:
    """An ordered set of factors with distinct names.

    Parameters
    ----------
    factors : iterable of Factor
        At least one factor; names must be distinct.

    Raises
    ------
    ValueError
        If ``factors`` is not an iterable of Factor objects (a string or a mapping is
        refused), is empty, or repeats a name.

    Examples
    --------
    >>> space = ParameterSpace([Factor("kp", 0, 60), Factor("ki", 0, 30)])
    >>> space.levels(4)[1].tolist()
    [0.0, 10.0, 20.0, 30.0]
    >>> space.n_from_steps([0.2, 0.1])
    301
    """

    def __init__(self, factors: Iterable[Factor]) -> None:
        if isinstance(factors, str | bytes | Mapping | Factor) or not isinstance(factors,
                                                                                 Iterable):
            raise ValueError(f"factors must be an iterable of Factor objects, got "
                             f"{factors!r} ({type(factors).__name__})")
        factors = tuple(factors)
        if not factors:
            raise ValueError("factors must hold at least one Factor, got none")
        for f in factors:
            if not isinstance(f, Factor):
                raise ValueError(f"factors must be Factor objects, got {f!r}")
        names = [f.name for f in factors]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"factor names must be distinct, duplicated: {dupes}")
        self._factors = factors
        # what the searches read at every stage, made once (factors are immutable)
        self._names = tuple(names)
        self._lows = np.array([f.low for f in factors])
        self._highs = np.array([f.high for f in factors])
        for a in (self._lows, self._highs):
            a.setflags(write=False)

    @classmethod
    def from_ranges(cls, ranges: Mapping[str, Sequence[float]],
                    units: Mapping[str, str] | None = None) -> ParameterSpace:
        """Build from ``{"name": (low, high), ...}`` (order kept) and optional units."""
        if not isinstance(ranges, Mapping):
            raise ValueError(f"ranges must be a mapping name -> (low, high), got "
                             f"{type(ranges).__name__}")
        if units is None:
            units = {}
        if not isinstance(units, Mapping):
            raise ValueError(f"units must be a mapping name -> str, got "
                             f"{type(units).__name__}")
        unknown = sorted(set(units) - set(ranges), key=str)
        if unknown:
            raise ValueError(f"units names factors that are not in ranges: {unknown}")
        factors = []
        for name, rng in ranges.items():
            low, high = _pair(name, rng)
            factors.append(Factor(name, low, high, units.get(name, "")))
        return cls(factors)

    @property
    def factors(self) -> tuple[Factor, ...]:
        """The factors, in order."""
        return self._factors

    @property
    def names(self) -> list[str]:
        """Factor names, in order."""
        return list(self._names)

    @property
    def s(self) -> int:
        """Number of factors."""
        return len(self._factors)

    @property
    def lows(self) -> np.ndarray:
        """Lower ends, shape (s,), read-only."""
        return self._lows

    @property
    def highs(self) -> np.ndarray:
        """Upper ends, shape (s,), read-only."""
        return self._highs

    def __len__(self) -> int:
        return self.s

    def __getitem__(self, name: str) -> Factor:
        for f in self._factors:
            if f.name == name:
                return f
        raise KeyError(f"no factor named {name!r}; factors are {self.names}")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ParameterSpace) and self._factors == other._factors

    def __hash__(self) -> int:
        return hash(self._factors)

    def __repr__(self) -> str:
        inner = ", ".join(f"{f.name}=[{f.low:g}, {f.high:g}]" for f in self._factors)
        return f"ParameterSpace({inner})"

    def with_range(self, name: str, low: float, high: float) -> ParameterSpace:
        """A copy with the range of ``name`` replaced (unit kept).

        Raises
        ------
        ValueError
            If ``name`` is not a gain of this space, or the range is not valid.
        """
        if name not in self.names:
            raise ValueError(f"name must be a gain of this space, got {name!r}; gains are "
                             f"{self.names}")
        return self.with_ranges({name: (low, high)})

    def with_ranges(self, ranges: Mapping[str, Sequence[float]] | None) -> ParameterSpace:
        """A copy with several ranges replaced, ``{name: (low, high)}`` (units kept).

        Raises
        ------
        ValueError
            If ``ranges`` is not a mapping (or None), names a gain the space does not
            have, or a range is not a pair of numbers with low < high.
        """
        if ranges is None:
            ranges = {}
        if not isinstance(ranges, Mapping):
            raise ValueError(f"ranges must be a mapping gain -> (low, high), got "
                             f"{ranges!r} ({type(ranges).__name__})")
        unknown = sorted(set(ranges) - set(self.names), key=str)
        if unknown:
            raise ValueError(f"ranges name unknown gains {unknown}; gains are {self.names}")
        factors = []
        for f in self._factors:
            if f.name not in ranges:
                factors.append(f)
                continue
            low, high = _pair(f.name, ranges[f.name])
            factors.append(Factor(f.name, low, high, f.unit))
        return ParameterSpace(factors)

    def steps(self, n: int) -> np.ndarray:
        """Level steps ``lambda_i`` for ``n`` levels (``2 <= n <= MAX_LEVELS``), shape (s,)."""
        n = _check_levels(n)
        return (self.highs - self.lows) / (n - 1)

    def levels(self, n: int) -> list[np.ndarray]:
        """The levels of every factor for ``n`` levels (one array of length n each).

        ``n`` must be an integer in ``[2, MAX_LEVELS]``.
        """
        n = _check_levels(n)
        return [f.levels(n) for f in self._factors]

    def n_from_steps(self, steps: Sequence[float] | Mapping[str, float], *,
                     rtol: float = 1e-9) -> int:
        """Number of levels ``n = (high_i - low_i) / lambda_i + 1`` implied by the steps.

        Parameters
        ----------
        steps : sequence of float or mapping name -> float
            One positive step per factor.
        rtol : float, optional
            Relative tolerance for ``(high - low) / lambda`` to count as an integer, a
            real number with ``0 <= rtol < 1``.

        Returns
        -------
        int
            The common ``n``.

        Raises
        ------
        ValueError
            If a step is not positive and finite, does not divide its range into a whole
            number of intervals, two factors give different ``n``, ``n`` exceeds
            :data:`MAX_LEVELS`, or ``rtol`` is not a real number in ``[0, 1)``.
        """
        rtol = check_real("rtol", rtol)
        if not 0 <= rtol < 1:
            raise ValueError(f"rtol must be a real number with 0 <= rtol < 1, got {rtol}")
        if isinstance(steps, Mapping):
            missing = [n for n in self.names if n not in steps]
            extra = sorted(set(steps) - set(self.names))
            if missing or extra:
                raise ValueError(f"steps must name every factor exactly: missing {missing}, "
                                 f"unknown {extra}")
            steps = [steps[n] for n in self.names]
        if isinstance(steps, str | bytes) or not isinstance(steps, Iterable):
            raise ValueError(f"steps must be a sequence of numbers or a mapping name -> "
                             f"number, got {steps!r}")
        steps = list(steps)
        if len(steps) != self.s:
            raise ValueError(f"steps must have one entry per factor ({self.s}), "
                             f"got {len(steps)}")
        ns = {}
        for f, lam in zip(self._factors, steps, strict=True):
            lam = check_real(f"step of {f.name!r}", lam, positive=True)
            q = f.width / lam
            if not math.isfinite(q) or q >= MAX_LEVELS:
                raise ValueError(f"step {lam:g} of {f.name!r} gives {q:g} intervals on "
                                 f"[{f.low:g}, {f.high:g}]; at most {MAX_LEVELS - 1} "
                                 f"(MAX_LEVELS = {MAX_LEVELS} levels)")
            k = round(q)
            if k < 1 or not math.isclose(q, k, rel_tol=rtol, abs_tol=0.0):
                raise ValueError(f"step {lam:g} of {f.name!r} does not divide its range "
                                 f"[{f.low:g}, {f.high:g}] into a whole number of intervals "
                                 f"({q:g})")
            ns[f.name] = k + 1
        if len(set(ns.values())) > 1:
            raise ValueError(f"steps give different numbers of levels per factor: {ns}; "
                             "every factor must have the same n")
        return next(iter(ns.values()))

    def candidates(self, design: object) -> pd.DataFrame:
        """Gains of every run of a design: ``K[j, i] = a_{i, M(j, i)}`` (step 3).

        Parameters
        ----------
        design : UniformDesign or array_like of int, shape (n, s)
            Table with levels 1..n, one column per factor in this space's order.

        Returns
        -------
        pandas.DataFrame
            One row per run (index ``run`` from 1), one column per factor.
        """
        table = np.asarray(getattr(design, "table", design))
        if table.ndim != 2 or table.shape[1] != self.s:
            raise ValueError(f"design must have shape (n, {self.s}) for this space's "
                             f"{self.s} factors, got shape {table.shape}")
        if not np.issubdtype(table.dtype, np.integer):
            raise ValueError(f"design table must hold integer levels, got {table.dtype}")
        n = table.shape[0]
        check_int("n (rows of design)", n, minimum=2)
        if table.min() < 1 or table.max() > n:
            raise ValueError(f"design levels must lie in 1..{n}, got "
                             f"{table.min()}..{table.max()}")
        K = np.column_stack([lv[table[:, i] - 1] for i, lv in enumerate(self.levels(n))])
        return pd.DataFrame(K, columns=self.names, index=pd.RangeIndex(1, n + 1, name="run"))

    def scale(self, points: np.ndarray) -> np.ndarray:
        """Map points of the unit cube onto the box: ``low + (high - low) x``.

        Parameters
        ----------
        points : array_like, shape (m, s)
            Real numbers in ``[0, 1]``, one column per factor.

        Returns
        -------
        numpy.ndarray, shape (m, s)

        Raises
        ------
        ValueError
            If ``points`` is not an array of finite real numbers (complex, boolean,
            non-numeric, masked and ragged input is refused, not converted) of shape
            (m, s) with entries in ``[0, 1]``.
        """
        x = check_real_array("points", points, finite=False)
        if x.ndim != 2 or x.shape[1] != self.s:
            raise ValueError(f"points must have shape (m, {self.s}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("points must be finite (found NaN or inf)")
        if x.size and (x.min() < 0 or x.max() > 1):
            raise ValueError(f"points must lie in [0, 1], got values in "
                             f"[{x.min():g}, {x.max():g}]")
        return self.lows + (self.highs - self.lows) * x

    def contains(self, K: np.ndarray) -> np.ndarray:
        """Boolean per row of ``K`` (m, s): every gain within its range.

        Parameters
        ----------
        K : array_like, shape (m, s)
            Real numbers, one column per factor (a NaN is in no range).

        Returns
        -------
        numpy.ndarray of bool, shape (m,)

        Raises
        ------
        ValueError
            If ``K`` is not an array of real numbers (complex, boolean, non-numeric,
            masked and ragged input is refused) of shape (m, s).
        """
        K = check_real_array("K", K, finite=False)
        if K.ndim != 2 or K.shape[1] != self.s:
            raise ValueError(f"K must have shape (m, {self.s}), got {K.shape}")
        return np.all((K >= self.lows) & (K <= self.highs), axis=1)


def _pair(name: object, rng: object) -> tuple[object, object]:
    """``rng`` unpacked as ``(low, high)`` (their values are checked by Factor).

    Only an ordered pair is a range: a tuple, a list or a 1-D array of two. A set (no
    order), a mapping or a string unpacks too, but is refused.
    """
    return unpack_pair(rng, f"range of {name!r} must be a pair (low, high), got {rng!r} "
                            f"({type(rng).__name__}); a tuple, list or 1-D array of two "
                            "numbers is allowed", series=False)
