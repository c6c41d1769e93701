"""Robust problems: gains scored on a uniform design of plant variants.

A plant's parameters are known only to some percent. :func:`robust` turns a problem on
the compiled simulator into one whose every gain vector is simulated on ``samples``
plant variants, laid by a uniform design (:func:`udviz.uniform_design`) over the box of
the uncertain parameters, and on the nominal plant; the variants of all the gain vectors
of a batch are one flat batch of the compiled simulator. The cost is an aggregate of the
variants' costs: their mean, their worst, or a quantile.

The controller is built from the nominal model whatever the variant: a model-based law
(the quadrotor's backstepping cancels the mass, the arm and the inertias) keeps the
nominal values while the plant has the variant's, as on a real rig.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
import pandas as pd

from udviz._validation import check_bool, check_int, check_labels, check_pair, check_real
from udviz.design.core import MAX_RUNS
from udviz.problems.base import CompiledEvaluator, Problem
from udviz.sim import Trajectories, simulate_metrics, simulate_trajectories

__all__ = ["AGGREGATES", "MAX_HOLDOUT_RUNS", "MAX_VARIANT_TRAJECTORIES", "ROBUST_COLUMNS",
           "Uncertainty", "holdout", "parse_aggregate", "robust"]

#: The named aggregates; a number q in (0, 1) is the q-quantile over the variants.
AGGREGATES = ("mean", "worst")
#: Columns a robust evaluation adds after ``cost`` and ``diverged``, before the metrics.
ROBUST_COLUMNS = ("cost_nominal", "cost_worst", "worst_variant", "diverged_variants")
#: Most trajectories one :meth:`Problem.simulate_variants` keeps, ``len(K) * samples``
#: (those of :func:`udviz.sim.simulate_trajectories`).
MAX_VARIANT_TRAJECTORIES = 1000
#: Most runs one :func:`holdout` simulates, ``len(K) * (plants + 1)`` (the nominal plant
#: too): a million runs keep its arrays within a few hundred MB; more is refused.
MAX_HOLDOUT_RUNS = 1_000_000


@dataclass(frozen=True)
class Uncertainty:
    """The uncertain parameters of a robust problem and its plant variants.

    Attributes
    ----------
    ranges : dict name -> (low, high)
        Each uncertain parameter's range as given (factors of the nominal value when
        ``relative``, else absolute values).
    relative : bool
        Whether ``ranges`` are relative to the nominal values.
    samples : int
        Number of plant variants.
    aggregate : str or float
        ``"mean"``, ``"worst"`` or a quantile in (0, 1).
    names : tuple of str
        Every plant parameter, in the order of ``nominal`` and ``variants``' columns.
    nominal : numpy.ndarray, shape (params,)
        The nominal parameters (also the controller's model).
    variants : numpy.ndarray, shape (samples, params)
        Each variant's parameters.
    cd2_squared : float
        Squared centred L2 discrepancy of the variants' design.
    """

    ranges: dict[str, tuple[float, float]]
    relative: bool
    samples: int
    aggregate: str | float
    names: tuple[str, ...]
    nominal: np.ndarray
    variants: np.ndarray
    cd2_squared: float

    def absolute(self) -> dict[str, tuple[float, float]]:
        """Each uncertain parameter's range in its own unit.

        Returns
        -------
        dict name -> (low, high)
            The ranges as absolute values: those of :attr:`ranges` times the nominal
            value when :attr:`relative`, else :attr:`ranges` themselves.
        """
        out = {}
        for name, (lo, hi) in self.ranges.items():
            v = self.nominal[self.names.index(name)] if self.relative else 1.0
            out[name] = (lo * v, hi * v)
        return out

    def variants_frame(self) -> pd.DataFrame:
        """The variants' values of the uncertain parameters, one row per variant.

        Returns
        -------
        pandas.DataFrame
            One column per uncertain parameter (absolute values, in the order of
            :attr:`ranges`), one row per variant (index ``variant``: 0 to
            ``samples - 1``, the rows of :attr:`variants`).
        """
        cols = {n: self.variants[:, self.names.index(n)] for n in self.ranges}
        return pd.DataFrame(cols, index=pd.RangeIndex(len(self.variants), name="variant"))

    def describe(self) -> dict[str, Any]:
        """What a report records: ranges, ``relative``, ``samples`` and ``aggregate``.

        Returns
        -------
        dict
            ``uncertain`` (name -> [low, high], as given), ``relative``, ``samples`` and
            ``aggregate``: the arguments of :func:`robust` that rebuild the variants,
            every value JSON.
        """
        return {"uncertain": {k: list(v) for k, v in self.ranges.items()},
                "relative": self.relative, "samples": self.samples,
                "aggregate": self.aggregate}


def parse_aggregate(aggregate: object) -> str | float:
    """``"mean"``, ``"worst"``, or a quantile q with 0 < q < 1 (as a float).

    Parameters
    ----------
    aggregate : str or float
        ``"mean"``, ``"worst"``, a real number q with ``0 < q < 1``, or a string that is
        such a number (``"0.9"``, from a command line), written plainly: no ``_`` and no
        spaces around it.

    Returns
    -------
    str or float
        ``"mean"`` or ``"worst"``, or the quantile as a float.

    Raises
    ------
    ValueError
        For anything else: another string (``" 0.9"`` and ``"0.9_9"`` included), a
        bool, a number outside (0, 1) or NaN.
    """
    if isinstance(aggregate, str):
        if aggregate in AGGREGATES:
            return aggregate
        text = aggregate
        try:
            if "_" in text or text != text.strip():
                raise ValueError(text)
            aggregate = float(text)
        except ValueError:
            raise ValueError(f"aggregate must be 'mean', 'worst' or a quantile in (0, 1), "
                             f"got {text!r}") from None
    if isinstance(aggregate, bool) or not isinstance(aggregate, numbers.Real) or not (
            0.0 < float(aggregate) < 1.0):
        raise ValueError(f"aggregate must be 'mean', 'worst' or a quantile in (0, 1), got "
                         f"{aggregate!r}")
    return float(aggregate)


def robust(problem: Problem, uncertain: Mapping[str, Sequence[float]], *,
           samples: int = 16, aggregate: str | float = "worst",
           relative: bool = True) -> Problem:
    """A robust version of a problem: every gain vector scored on plant variants.

    Parameters
    ----------
    problem : Problem
        A problem on the compiled simulator (a built-in one), nominal (not robust).
    uncertain : mapping name -> (low, high)
        The uncertain plant parameters, by their own names (those of
        ``problem.params``, e.g. ``"Je"``, ``"Kf"`` for the helicopter) and their ranges:
        factors of the nominal value (``relative``, e.g. ``(0.8, 1.2)`` for +-20 %) or
        absolute values. Every parameter must stay positive.
    samples : int
        Number of plant variants, ``2 <= samples <= udviz.design.MAX_RUNS``: a uniform
        design of ``samples`` runs over the box of the uncertain parameters (the other
        parameters keep their nominal values).
    aggregate : {"mean", "worst"} or float
        How the variants' costs become the cost: their mean, their largest, or their
        q-quantile for a number ``0 < q < 1`` (linear interpolation,
        :func:`numpy.quantile`). Each metric column is aggregated the same way, column by
        column (so a worst cost need not be the weighted sum of the worst metrics).
    relative : bool
        Whether the ranges are factors of the nominal values (default) or absolute.

    Returns
    -------
    Problem
        A problem with the same name, gains, outputs and machine, whose ``evaluate``
        returns ``cost`` (the aggregate), ``diverged`` (any variant, or the nominal
        plant, diverged), ``cost_nominal`` (on the nominal plant), ``cost_worst`` (the
        largest over the variants), ``worst_variant`` (its row of
        ``uncertainty.variants``), ``diverged_variants`` (how many diverged) and the
        aggregated metrics. A diverged gain vector has cost ``inf`` and NaN metrics.
        ``uncertainty`` describes the variants; ``options`` record them, so reports do.

    Raises
    ------
    ValueError
        For a problem without plant parameters or already robust, an unknown parameter
        name, a range that is not (low, high) with 0 < low < high, ``samples`` not an
        integer in ``[2, MAX_RUNS]``, or an unknown aggregate.

    Examples
    --------
    >>> from udviz.problems import helicopter_pid
    >>> p = helicopter_pid(horizon=2.0).robust({"Je": (0.8, 1.2)}, samples=4)
    >>> p.uncertainty.variants_frame()["Je"].round(4).tolist()
    [0.8789, 0.9823, 1.0857, 1.1891]
    """
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be a udviz Problem, got {type(problem).__name__}")
    if problem.uncertainty is not None:
        raise ValueError(f"problem {problem.name!r} is already robust; make a robust "
                         "problem from the nominal one")
    base = problem._evaluate
    if not isinstance(base, CompiledEvaluator) or problem.params is None:
        raise ValueError(f"problem {problem.name!r} has no plant parameters to vary (only "
                         "problems on the compiled simulator, such as the built-in ones, "
                         "can be made robust)")
    names = tuple(f.name for f in fields(problem.params))
    relative = check_bool("relative", relative)
    samples = check_int("samples", samples, minimum=2)
    if samples > MAX_RUNS:
        raise ValueError(f"samples must be <= {MAX_RUNS} (udviz.design.MAX_RUNS, the largest "
                         f"uniform design of plant variants), got {samples}")
    aggregate = parse_aggregate(aggregate)
    ranges = _check_ranges(uncertain, names, relative)
    nominal = np.array(base.params, dtype=float)

    from udviz.design import uniform_design

    design = uniform_design(samples, len(ranges), method="auto", seed=0)
    variants = np.tile(nominal, (samples, 1))
    for j, (name, (lo, hi)) in enumerate(ranges.items()):
        scale = nominal[names.index(name)] if relative else 1.0
        variants[:, names.index(name)] = scale * (lo + design.points[:, j] * (hi - lo))
    unc = Uncertainty(ranges, relative, samples, aggregate, names, nominal, variants,
                      float(design.cd2_squared))
    ev = RobustEvaluator(base, variants, aggregate)
    options = {**problem.options, **unc.describe()}
    return replace(problem, _evaluate=ev, _simulate=base.simulate, options=options,
                   metrics=(*ROBUST_COLUMNS, *(problem.metrics or ())), uncertainty=unc)


def _check_ranges(uncertain: object, names: tuple[str, ...],
                  relative: bool) -> dict[str, tuple[float, float]]:
    if not isinstance(uncertain, Mapping) or not uncertain:
        raise ValueError(f"uncertain must map one or more plant parameters ({', '.join(names)}) "
                         f"to (low, high), got {uncertain!r}")
    out: dict[str, tuple[float, float]] = {}
    for name, rng in uncertain.items():
        if name not in names:
            raise ValueError(f"uncertain names an unknown plant parameter {name!r}; the "
                             f"parameters are {', '.join(names)}")
        pair = check_pair(f"uncertain[{name!r}]", rng)
        try:
            lo, hi = (check_real(f"uncertain[{name!r}]", v) for v in pair)
        except ValueError:
            raise ValueError(f"uncertain[{name!r}] must be a pair (low, high) of numbers, "
                             f"got {rng!r}") from None
        if not 0 < lo < hi:
            what = "factors of the nominal value" if relative else "values"
            raise ValueError(f"uncertain[{name!r}] must be (low, high) {what} with "
                             f"0 < low < high, got ({lo:g}, {hi:g})")
        out[name] = (lo, hi)
    return out


@dataclass(frozen=True)
class RobustEvaluator:
    """Evaluator of a robust problem: the nominal plant and every variant, one batch.

    Plain data (it pickles, so executors can run it).
    """

    base: CompiledEvaluator
    variants: np.ndarray
    aggregate: str | float

    def per_plant(self, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Every gain vector on the nominal plant (column 0), then on each variant.

        Returns the cost, the divergence flags and each metric column, each of shape
        (runs, 1 + variants): one flat batch of the compiled simulator.
        """
        b = self.base
        m, v = len(K), len(self.variants)
        P = np.tile(np.vstack([b.params[None], self.variants]), (m, 1))
        acc, div = simulate_metrics(b.kind, np.repeat(K, v + 1, axis=0), P, b.settings, b.x0,
                                    b.bounds, dt=b.dt, horizon=b.horizon, model=b.params)
        cost, cols = b.spec.arrays(acc, div)
        return (cost.reshape(m, v + 1), div.reshape(m, v + 1),
                {name: col.reshape(m, v + 1) for name, col in cols.items()})

    def __call__(self, K: np.ndarray) -> pd.DataFrame:
        return pd.DataFrame(self.columns(K))

    def columns(self, K: np.ndarray) -> dict[str, np.ndarray]:
        cost, div, cols = self.per_plant(K)
        any_div = div.any(axis=1)
        out: dict[str, Any] = {
            "cost": np.where(any_div, np.inf, self._reduce(cost[:, 1:])),
            "diverged": any_div,
            "cost_nominal": cost[:, 0],
            "cost_worst": cost[:, 1:].max(axis=1),
            "worst_variant": np.argmax(cost[:, 1:], axis=1),  # the first of equal ones
            "diverged_variants": div[:, 1:].sum(axis=1),
        }
        for name, col in cols.items():
            out[name] = np.where(any_div, np.nan, self._reduce(col[:, 1:]))
        return out

    def _reduce(self, X: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):  # inf - inf in a row that diverged: replaced
            if self.aggregate == "mean":
                return X.mean(axis=1)
            if self.aggregate == "worst":
                return X.max(axis=1)
        return _quantile(X, float(self.aggregate))

    def simulate(self, K: np.ndarray) -> Trajectories:
        return self.base.simulate(K)

    def simulate_variants(self, K: np.ndarray) -> Trajectories:
        b = self.base
        v = len(self.variants)
        if len(K) * v > MAX_VARIANT_TRAJECTORIES:
            fit = MAX_VARIANT_TRAJECTORIES // v
            hint = (f"pass at most {fit} gain vector{'' if fit == 1 else 's'} at a time"
                    if fit else "make the problem with fewer samples")
            raise ValueError(f"K has {len(K)} gain vector{'' if len(K) == 1 else 's'} and the "
                             f"problem samples = {v} plant variants: simulate_variants keeps "
                             f"len(K) * samples = {len(K) * v} trajectories, at most "
                             f"{MAX_VARIANT_TRAJECTORIES}; {hint}")
        outs, ins = b.spec.outputs, b.inputs
        return simulate_trajectories(
            b.kind, np.repeat(K, v, axis=0), np.tile(self.variants, (len(K), 1)), b.settings,
            b.x0, b.bounds, dt=b.dt, horizon=b.horizon, model=b.params,
            output_names=tuple(o.name for o in outs), input_names=tuple(i.name for i in ins),
            output_units=tuple(o.unit for o in outs), input_units=tuple(i.unit for i in ins),
            max_runs=MAX_VARIANT_TRAJECTORIES)


def _quantile(X: np.ndarray, q: float) -> np.ndarray:
    """The q-quantile of each row of ``X`` (linear, as :func:`numpy.quantile`), inf-aware.

    ``np.quantile`` interpolates ``inf - inf`` into NaN where a row holds infs (diverged
    plants, settling times never reached). Here infs count as the largest values: the
    quantile is ``inf`` where the interpolation gives an inf any weight (more than
    ``(1 - q)`` of the row, about), and NaN only where the row holds a NaN.
    """
    X = np.asarray(X, dtype=float)
    n = X.shape[1]
    big = np.finfo(float).max
    infs = np.isposinf(X)
    with np.errstate(invalid="ignore", over="ignore"):
        out = np.quantile(np.where(infs, big, X), q, axis=1)
    # sorted, a row's k infs take the places n - k .. n - 1; the quantile's virtual index
    # (n - 1) q gives one of them weight iff it lies beyond place n - k - 1
    k = infs.sum(axis=1)
    on_inf = (k > 0) & ((n - 1) * q > n - 1 - k)
    return np.where(np.isnan(out), np.nan, np.where(on_inf | (out >= big), np.inf, out))


def holdout(problem: Problem, K: np.ndarray, *, plants: int = 500, seed: int = 0,
            labels: Sequence[str] | None = None) -> pd.DataFrame:
    """Gain vectors on random plants drawn independently of a robust problem's variants.

    The check a robust tuning must pass: ``plants`` plants drawn uniformly at random in
    the box of the uncertain parameters (a generator seeded by ``seed``, not the uniform
    design the search scored), every gain vector simulated on each.

    Parameters
    ----------
    problem : Problem
        A robust problem (:func:`robust`): its box, nominal plant and cost are used.
    K : array_like, shape (runs, s)
        The gain vectors to check.
    plants : int
        Number of random plants, >= 1, with ``len(K) * (plants + 1)`` at most
        :data:`MAX_HOLDOUT_RUNS`.
    seed : int
        Seed of the draw.
    labels : sequence of str, optional
        A distinct name per gain vector (default ``"0"``, ``"1"``, ...).

    Returns
    -------
    pandas.DataFrame
        One row per gain vector (index: the labels): ``nominal`` (cost on the nominal
        plant), ``median``, ``p95`` and ``worst`` of the costs over the random plants
        (``inf`` where a plant diverged: a share of divergence shows in them; the
        median and ``p95`` are ``inf`` once more than half, or 5 %, of the plants
        diverge, never NaN) and
        ``diverged`` (share of the plants on which the run diverged).

    Raises
    ------
    ValueError
        If ``problem`` is not robust, ``K`` is not valid gains, ``plants`` is not an
        integer >= 1 or gives more than :data:`MAX_HOLDOUT_RUNS` runs, ``seed`` is not an
        integer >= 0, or ``labels`` is not a sequence of distinct strings, one per gain
        vector.
    """
    if not isinstance(problem, Problem) or problem.uncertainty is None:
        raise ValueError("problem must be a robust problem (problem.robust(...))")
    K = problem.check_gains(K)
    plants = check_int("plants", plants, minimum=1)
    if 2 * len(K) > MAX_HOLDOUT_RUNS:
        raise ValueError(f"K must have at most {MAX_HOLDOUT_RUNS // 2} gain vectors: holdout "
                         f"simulates len(K) * (plants + 1) runs, at most MAX_HOLDOUT_RUNS = "
                         f"{MAX_HOLDOUT_RUNS}; got {len(K)}")
    if len(K) * (plants + 1) > MAX_HOLDOUT_RUNS:
        raise ValueError(f"plants must be <= {MAX_HOLDOUT_RUNS // len(K) - 1} for {len(K)} "
                         f"gain vectors: holdout simulates len(K) * (plants + 1) runs (the "
                         f"nominal plant too), at most MAX_HOLDOUT_RUNS = {MAX_HOLDOUT_RUNS}; "
                         f"got plants={plants}")
    seed = check_int("seed", seed, minimum=0, maximum=2**63 - 1)
    labels = ([str(i) for i in range(len(K))] if labels is None
              else check_labels(labels, len(K), each="gain vector"))
    u = problem.uncertainty
    rng = np.random.default_rng(seed)
    drawn = np.tile(u.nominal, (plants, 1))
    for name, (lo, hi) in u.absolute().items():
        drawn[:, u.names.index(name)] = rng.uniform(lo, hi, plants)
    cost = RobustEvaluator(problem._evaluate.base, drawn, "worst").per_plant(K)[0]
    on = cost[:, 1:]
    return pd.DataFrame({"nominal": cost[:, 0], "median": _quantile(on, 0.5),
                         "p95": _quantile(on, 0.95), "worst": on.max(axis=1),
                         "diverged": (~np.isfinite(on)).mean(axis=1)},
                        index=pd.Index(labels, name="gains"))
