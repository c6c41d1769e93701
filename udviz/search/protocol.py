"""The ask/tell protocol every search method follows.

A search method proposes batches of gain vectors and learns from their results; the
orchestrator (:func:`udviz.search.search`) owns everything else: the budget, chunking,
executors, progress, cancellation, constraints, ranking and the report. One search goes

1. ``method.start(space, total, seed, constraints)``, once;
2. ``batch = method.ask(history)``; ``None`` ends the search;
3. the orchestrator evaluates ``batch`` (cut to the runs left in the budget) and calls
   ``method.tell(batch, rows)``; back to 2 while runs are left;
4. ``method.info()`` for the report, and ``method.close()`` in all cases.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from udviz._validation import check_int
from udviz.search.evaluation import Constraint, _order

if TYPE_CHECKING:
    from udviz.space import ParameterSpace

__all__ = ["Batch", "History", "MissingDependencyError", "Rows", "SearchMethod", "SizeKind",
           "check_size"]

class MissingDependencyError(ImportError):
    """A method needs an optional package that is not installed (the message says which)."""


#: What the run count of a method is: the UD's ``n`` or a ``budget``.
SizeKind = Literal["n", "budget"]

#: The rows of an evaluated batch as :meth:`SearchMethod.tell` gets them: one numpy array
#: per column, each of the batch's length (``pandas.DataFrame(rows)`` makes a frame).
Rows = Mapping[str, np.ndarray]


@dataclass(frozen=True, eq=False)
class Batch:
    """Gain vectors a method asks to have evaluated.

    Parameters
    ----------
    K : array_like, shape (m, s)
        One gain vector per row, in real units, columns in the space's order.
    stage : int
        Stage (or generation) number reported in the ``stage`` column, >= 1.
    levels : array_like of int, shape (m, s), optional
        Design levels of each row (reported as ``level_<gain>`` columns).
    """

    K: np.ndarray
    stage: int = 1
    levels: np.ndarray | None = None

    def __post_init__(self) -> None:
        try:
            K = np.asarray(self.K, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("Batch K must be a numeric array of shape (m, s)") from None
        if K.ndim != 2:
            raise ValueError(f"Batch K must be a 2-D array of shape (m, s), got shape {K.shape}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "stage", check_int("stage", self.stage, minimum=1))
        if self.levels is not None:
            levels = np.asarray(self.levels)
            if levels.shape != K.shape:
                raise ValueError(f"Batch levels must have the shape of K {K.shape}, got "
                                 f"{levels.shape}")
            object.__setattr__(self, "levels", levels)

    def __len__(self) -> int:
        return len(self.K)

    def head(self, m: int) -> Batch:
        """The first ``m`` rows (the orchestrator cuts a batch to the budget left)."""
        return Batch(self.K[:m], self.stage, None if self.levels is None else self.levels[:m])


class History:
    """The runs of a search so far, in run order (what :meth:`SearchMethod.ask` sees).

    Parameters
    ----------
    s : int
        Number of gains.
    """

    def __init__(self, s: int) -> None:
        self._s = s
        self._n = 0
        # columns grown by doubling (appending a stage is amortised O(its runs)); the
        # properties are read-only views of the filled part
        self._K = np.empty((16, s))
        self._cost = np.empty(16)
        self._feasible = np.empty(16, dtype=bool)
        self._stage = np.empty(16, dtype=int)

    def add(self, K: np.ndarray, cost: np.ndarray, feasible: np.ndarray,
            stage: int) -> None:
        """Append evaluated runs (called by the orchestrator)."""
        K = np.asarray(K, dtype=float).reshape(-1, self._s)
        a, b = self._n, self._n + len(K)
        if b > len(self._cost):
            size = max(b, 2 * len(self._cost))
            for name in ("_K", "_cost", "_feasible", "_stage"):
                old = getattr(self, name)
                new = np.empty((size, *old.shape[1:]), dtype=old.dtype)
                new[:a] = old[:a]
                setattr(self, name, new)
        self._K[a:b] = K
        self._cost[a:b] = cost
        self._feasible[a:b] = feasible
        self._stage[a:b] = stage
        self._n = b

    def _view(self, a: np.ndarray) -> np.ndarray:
        v = a[:self._n]
        v.setflags(write=False)
        return v

    def __len__(self) -> int:
        return self._n

    @property
    def K(self) -> np.ndarray:
        """Gains of every run so far, shape (runs, s), read-only."""
        return self._view(self._K)

    @property
    def cost(self) -> np.ndarray:
        """Cost of every run (``inf`` for a diverged run), read-only."""
        return self._view(self._cost)

    @property
    def feasible(self) -> np.ndarray:
        """Whether each run kept every constraint and did not diverge, read-only."""
        return self._view(self._feasible)

    @property
    def stage(self) -> np.ndarray:
        """Stage number of each run, read-only."""
        return self._view(self._stage)

    def best(self) -> int:
        """Position (0-based) of the best run: feasible first, then cost, then run order.

        Raises
        ------
        ValueError
            If no run has been evaluated yet.
        """
        if not len(self):
            raise ValueError("the history holds no runs yet")
        return int(_order(self.cost, self.feasible)[0])


class SearchMethod(abc.ABC):
    """Base class of search methods: propose batches (``ask``), learn results (``tell``).

    Subclasses set the class attributes, take their own options as keyword-only
    constructor arguments (checked there), and implement at least :meth:`ask`. An
    instance serves one search at a time; :meth:`start` resets it.

    Attributes
    ----------
    name : str
        Short name written to the report (``info["method"]``).
    label : str
        Human label, e.g. ``"Sequential UD"``.
    size : {"n", "budget"}
        Whether the run count is the UD's ``n`` or a budget (the report's key for it).
    design_seconds : float
        Seconds spent making designs (reported as ``timings["design"]``).
    """

    name: str = ""
    label: str = ""
    size: SizeKind = "budget"
    design_seconds: float = 0.0

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Prepare a search; called once by the orchestrator before any :meth:`ask`.

        Subclasses extend it (calling ``super().start(...)``) to check ``total`` against
        their own limits and to reset their state.

        Parameters
        ----------
        space : ParameterSpace
            The gains and their ranges.
        total : int
            Runs the search may evaluate in all (``n`` or the budget).
        seed : int
            Seed of every random choice the method makes.
        constraints : sequence of Constraint
            The search's constraints (``rows["feasible"]`` in :meth:`tell` already
            accounts for them).
        """
        self.space = space
        self.total = total
        self.seed = seed
        self.constraints = tuple(constraints)
        self.design_seconds = 0.0

    @abc.abstractmethod
    def ask(self, history: History) -> Batch | None:
        """The next batch to evaluate given the runs so far, or None when finished.

        A batch larger than the runs left is cut to them by the orchestrator.
        """

    def tell(self, batch: Batch, rows: Rows) -> None:  # noqa: B027 (optional hook)
        """Learn the results of ``batch``.

        Parameters
        ----------
        batch : Batch
            The batch as evaluated (cut to the budget left, if it was too large).
        rows : mapping of str to numpy.ndarray
            The batch's runs, one array per column, in the batch's order: ``stage``,
            ``run``, levels, gains, ``cost``, ``diverged``, the metrics and
            ``feasible`` (``len(rows["cost"])`` runs). Columns rather than a DataFrame:
            a search of many small batches would spend as long building frames as
            simulating; ``pandas.DataFrame(rows)`` makes one where it helps.
        """

    def info(self) -> dict[str, Any]:
        """Method-specific fields of the report (``SearchResult.info``).

        They go between ``method``, ``n``/``budget`` and ``seed``, which the orchestrator
        writes (and which a method's fields of those names do not replace).
        """
        return {}

    def close(self) -> None:  # noqa: B027 (optional hook)
        """Release resources (threads, files); called by the orchestrator in all cases."""


#: Most runs one search may evaluate (a million helicopter runs take about 2.5 min here).
MAX_BUDGET = 1_000_000


def check_size(name: str, size: object, s: int) -> int:
    """``size`` (a UD's ``n`` or a budget) as an int in [gains + 1, MAX_BUDGET].

    The one owner of this rule: the UD methods check it when they start, and
    :meth:`~udviz.search.MethodSpec.check` (what the CLI and the dashboard call before
    a run) for every method; the orchestrator checks the upper limit for every search.
    """
    size = check_int(name, size, minimum=1, maximum=MAX_BUDGET)
    if size < s + 1:  # a space has one gain at least: s + 1 >= 2
        raise ValueError(f"{name} must be >= {s + 1} (gains + 1) for {s} gains, got {size}")
    return size
