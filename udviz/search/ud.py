"""Uniform-design methods: the paper's one-shot UD search and sequential UD."""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from udviz._validation import check_bool, check_choice, check_int, check_real
from udviz.design import METHODS as DESIGN_METHODS
from udviz.design import UniformDesign, max_factors, uniform_design
from udviz.search import _quadratic, _region
from udviz.search._penalty import violations
from udviz.search._polish import Polish, start_points
from udviz.search.evaluation import Constraint, _order
from udviz.search.protocol import Batch, History, Rows, SearchMethod, check_size
from udviz.space import ParameterSpace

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


#: Most trust regions a sequential UD may run side by side.
MAX_REGIONS = 100


class SequentialUD(SearchMethod):
    """Sequential uniform design: a UD over the ranges, then UD trust regions with a metamodel.

    Stage 1 is a UD of ``n_first`` runs over the full ranges (global coverage): the
    U_n(n^s) table of :func:`udviz.uniform_design` with its columns permuted and reflected
    (level ``l`` to ``n + 1 - l``) by the seed. Every such orientation has the table's
    centred L2 discrepancy, and each seed starts from its own (as scrambling makes a
    quasi-Monte Carlo design per seed in :mod:`scipy.stats.qmc`): seeds are independent
    tries, and a result does not hang on how one table happens to lie on a cost. With
    ``probe``, stage 2 is one run: the minimiser over the ranges of a quadratic
    metamodel of stage 1 (where the trend of the whole design points to). Then ``regions``
    trust regions start at the best runs that lie apart (each differs from the others
    by more than ``2 * radius`` of the range in some gain); with two regions or more,
    the last of them starts at the probe's run instead, where that run is feasible and
    more than ``2 * radius`` from every start, however its cost ranks. The classical UD workflow
    confirms the metamodel's optimum; a trust region from it follows the trend of the
    whole design, which the best runs of a multimodal cost may not (Styblinski-Tang's
    best first-stage runs lie in costlier basins along some gains while the trend of
    its quartic points to the best basin along all of them; successive halving drops
    whichever region does worse). Each later stage is one batch
    holding, for every region, ``n_per_stage`` runs in a box of half-width ``r`` (a
    fraction of each range) around the region's best run:

    - the minimisers, over the box and over the box twice as wide, of a quadratic
      metamodel fitted by weighted least squares to every run so far (weights
      ``exp(-(d - 1)^2 / 4)`` for a run ``d`` half-widths from the centre, 1 inside the
      box: a run three half-widths out still counts 0.37, so that the fit has the runs
      to determine a full quadratic long before the box holds them; with
      ``exp(-2 (d - 1)^2)`` the fit saw too few runs, kept to the separable model, and
      sequential UD stalled on a rotated ellipsoid and on Levy's function, chosen on the
      benchmark suite): full or separable (no cross terms), of the cost or of its log,
      whichever predicts the runs left out of its own fit best (the PRESS statistic,
      Allen 1974; a full quadratic in 12 gains has 91 coefficients, which the runs
      near a region determine only late, the separable one 25); with
      constraints, keeping to the side of their linear metamodels where they hold (the
      classical UD workflow's "fit a metamodel, optimise it, confirm", Fang, Li and
      Sudjianto 2006, ch. 7);
    - without constraints, a long step: the wider minimiser with every gain along which
      the metamodel has no minimum within twice the box (no curvature, or a slope that
      outruns it) moved to the bound of its range it descends to. Optimal gains often
      sit on a bound (three of the helicopter's six best known gains, six of the
      quadrotor's twelve), and a trust region creeping there along a shallow slope
      would spend many stages on it. Gains in a curved valley stay where the metamodel
      has them;
    - after a stage that moved the region's best run from ``u0`` to ``u1``, the pattern
      move ``u1 + (u1 - u0)`` cut to the ranges: the last step once more (Hooke and
      Jeeves 1961). Along a narrow valley oblique to the gains, or with a kink the
      quadratic cannot fit (the DC motor's ITAE), the box's points seldom land where the
      cost is lower, while successive steps line up with the valley. It follows the
      metamodel's points (so it is the first of them cut where a stage has fewer runs)
      and, unlike the metamodel's minimisers, does not keep to the constraints' linear
      metamodels (a run that breaks a constraint ranks after the feasible ones, and the
      region does not move there);
    - the rest a stored UD table laid over the box (its columns reflected and permuted
      for each region and stage by the seed, which keeps its discrepancy; uniform random
      points where the runs are too few for a table of ``s`` columns) and cut to the
      ranges, so runs on a bound are tried. A gain whose best run sits on a bound the
      metamodel would take it beyond stays on that bound in these points (an active
      bound, as in bound-constrained trust-region methods): the table spreads the
      points over the gains still free.

    A region whose stage improved on its best run moves there and, if the move reached
    ``0.8 r``, doubles ``r`` (at most 0.5); otherwise ``r`` is multiplied by ``shrink``
    (trust-region rule, Conn, Gould and Toint 2000). A region's box is not a cube: each
    gain's half-width is ``r`` times a factor of its own, moved at every stage halfway
    (geometrically) to the factors that would give the metamodel the same curvature
    along every gain (``1 / sqrt(H_ii)`` in the box's coordinates; the widest factor
    where it has no curvature), their geometric mean 1 and each within [1/20, 20], when
    the metamodel predicts the runs left out of its fit well (``q2`` at least 0.5: the
    fit to a rippled cost, as Ackley's, would shape the box by its ripples). In a
    valley narrow across one gain and long along another (a derivative gain the cost is
    sensitive to beside a flat integral gain) the box then reaches along the valley
    instead of shrinking to its width and stalling there: a diagonal scaling of the trust
    region (Conn, Gould and Toint 2000, sec. 6.7), as separable CMA-ES learns one step
    size per coordinate (Ros and Hansen 2008). The regions are halved
    successively: the worst stops after ``1 / (regions - 1)`` of the first half of the
    later runs, and so on, so that in the second half only the region holding the best
    run goes on. A region shrunk below 1e-4 of the ranges has converged: it starts again
    with half-width ``radius`` at the best run lying at least 0.1 of the ranges from
    every converged and running region, twice as far at each later restart (a restart,
    as IPOP-CMA-ES restarts with a doubled population, Auger and Hansen 2005), so that a
    budget left after a local minimum goes to another basin. The last ``polish`` share of
    the budget goes to a least-change quadratic trust region from the best run, one run
    a stage (see ``polish``): Powell's interpolation model gets the last digits of a
    smooth optimum that the regions' boxes approach slowly.
    Gain vectors already run are not run again. Ranking, and so every "best", puts
    feasible runs first (:meth:`History.best`); the metamodel is fitted to the feasible
    runs when there are enough of them.

    The zoom into a box around the best run follows SeqUD (Yang and Zhang, JMLR 22(149),
    2021); the metamodel and the trust-region radius make it converge on smooth costs
    instead of halving a fixed box.

    Parameters
    ----------
    n_first : int, optional
        Runs of the first, global stage. Default ``min(10 s, budget // 3, 100)``, at
        least ``2 s + 2``, for ``s`` gains: enough for global coverage (a costly basin
        is not mistaken for the best one), little enough to leave most runs to zoom in.
    n_per_stage : int, optional
        Runs per region and stage, at least 3: up to three metamodel points, then the
        pattern move's, then UD points fill the rest (in that precedence);
        default 4 whatever the number of gains: more, smaller steps (chosen on the
        benchmark suite: 4 against ``s // 2 + 2`` took the quadrotor's median over 20
        seeds from 8.3 % to 5.0 % above its best known at 301 runs, and from 2.1 % to
        0.84 % at 601).
    radius : float
        Starting half-width of a trust region, a fraction of each range, in (0, 0.5];
        default 0.1.
    shrink : float
        Factor of the half-width after a stage without improvement, in (0, 1); default
        0.5.
    regions : int
        Trust regions run side by side at first (successively halved), >= 1; default 2.
    probe : bool
        Whether stage 2 tries the minimiser of a metamodel of stage 1 over the ranges
        (and, with ``regions`` >= 2, a region starts there); default True.
    design : {"auto", "glp", "glp-loo", "optimized"}
        How the first stage's table is made (:func:`udviz.uniform_design`); the later
        stages use stored tables (``"auto"``).
    polish : float
        Share of the budget, in [0, 0.5], for the last phase (default 0.3; 0 for none):
        once the runs left are ``round(polish * budget)``, the regions stop and a
        least-change quadratic trust region (:mod:`udviz.search._polish`; Powell's least
        Frobenius norm update, as in NEWUOA and COBYQA) starts from the best feasible run
        with a radius of 0.02 of the ranges: ``2 s`` runs around it in one batch, then one
        trust-region step a stage, starting again from the best run with half the first
        radius each time its radius falls below 1e-9. A run already made joins its model
        without running again. It gets the last digits of a smooth optimum that the
        regions' boxes approach slowly; after a failed step, while a run of its set lies
        more than four radii away, the next run repairs the set instead (Powell's geometry
        step). The share was chosen on the benchmark suite (25 problems at 301 and 601
        runs, 5 seeds; 0, 0.1, 0.2 and 0.3 measured, before the geometry step): 0.3 was the
        best of the four (ties counted for each) in 36 of the 50 cells (0 in 15). With it
        the helicopter at 301 runs ends 0.00013 % above the best known (0.0158 % without)
        and the quadrotor 2.14 % (4.98 %); it costs the regions' last runs where those
        still find better basins or converge faster (the rotated ellipsoid at 601 from
        0.0034 to 0.039, Schwefel from 250 to 336, the cart-pole at 301 from 0.029 % to
        0.10 %). It also takes most of the first stage's size out of the result: on the
        quadrotor at 301 (20 seeds), ``n_first`` from 50 to 200 ends 2.5 to 5.7 % above the
        best known, against 2.5 to 12.8 % without it.

    References
    ----------
    .. [1] Z. Yang and A. Zhang, "Hyperparameter optimization via sequential uniform
       designs", JMLR 22(149), 2021.
    .. [2] K.-T. Fang, R. Li and A. Sudjianto, "Design and Modeling for Computer
       Experiments", Chapman & Hall/CRC, 2006.
    .. [3] A. R. Conn, N. I. M. Gould and Ph. L. Toint, "Trust-Region Methods", SIAM,
       2000.
    .. [4] A. Auger and N. Hansen, "A restart CMA evolution strategy with increasing
       population size", IEEE CEC 2005.
    .. [5] D. M. Allen, "The relationship between variable selection and data
       augmentation and a method for prediction", Technometrics 16(1), 1974.
    .. [6] R. Ros and N. Hansen, "A simple modification in CMA-ES achieving linear time
       and space complexity", PPSN X, 2008.
    .. [7] R. Hooke and T. A. Jeeves, "'Direct search' solution of numerical and
       statistical problems", Journal of the ACM 8(2), 1961.
    .. [8] M. J. D. Powell, "Least Frobenius norm updating of quadratic models that
       satisfy interpolation conditions", Mathematical Programming 100, 2004.
    """

    name = "sequd"
    label = "Sequential UD"
    size = "budget"
    # Metamodel weights exp(-falloff (d - 1)^2) for a run d half-widths from the centre
    # (1 inside the box); a ridge on its curvature, relative to the weights' sum, that only
    # keeps an under-determined fit solvable; its minimisers over the box times these.
    _falloff = 0.25
    _ridge = 1e-6
    _scales = (1.0, 2.0)
    # A region's box shaped by its metamodel's curvature: each gain's half-width within
    # [1/_widest, _widest] times the radius (0: square boxes), by a model whose left-out
    # q2 is at least _shape_q2 (a poor fit, as of a rippled cost, leaves the shape).
    _widest = 20.0
    _shape_q2 = 0.5
    # A region this small (a fraction of the ranges) has converged and restarts at the best
    # run at least _restart_gap from every converged and running region.
    _converged_radius = 1e-4
    _restart_gap = 0.1
    # Share of the later runs (after stage 1) by which all regions but one have stopped.
    _split_share = 0.5
    # The last phase's first radius (a fraction of the ranges).
    _polish_radius = 0.02

    def __init__(self, *, n_first: int | None = None, n_per_stage: int | None = None,
                 radius: float = 0.1, shrink: float = 0.5, regions: int = 2,
                 probe: bool = True, design: str = "auto", polish: float = 0.3) -> None:
        # n_first and n_per_stage are checked against the gains and budget in start()
        self.n_first = None if n_first is None else check_int("n_first", n_first)
        self.n_per_stage = None if n_per_stage is None else check_int("n_per_stage",
                                                                       n_per_stage)
        self.radius = check_real("radius", radius, positive=True)
        if self.radius > 0.5:
            raise ValueError(f"radius must be in (0, 0.5], got {self.radius}")
        self.shrink = check_real("shrink", shrink, positive=True)
        if self.shrink >= 1:
            raise ValueError(f"shrink must be in (0, 1), got {self.shrink}")
        self.regions = check_int("regions", regions, minimum=1, maximum=MAX_REGIONS)
        self.probe = check_bool("probe", probe)
        self.design = check_choice("design", design, DESIGN_METHODS)
        self.polish = check_real("polish", polish)
        if not 0 <= self.polish <= 0.5:
            raise ValueError(f"polish must be in [0, 0.5], got {self.polish}")
        self._stage = 0
        self._cd2_first: float | None = None
        self._first = self.n_first
        self._per_stage = self.n_per_stage
        self._ended: str | None = None

    def start(self, space: ParameterSpace, total: int, seed: int,
              constraints: Sequence[Constraint] = ()) -> None:
        """Check the budget and stage sizes; see :meth:`SearchMethod.start`."""
        super().start(space, total, seed, constraints)
        s = space.s
        budget = check_size("budget", total, s)
        first = self.n_first
        if first is None:
            first = min(budget, max(2 * s + 2, min(10 * s, budget // 3, 100)))
        self._first = check_int("n_first", check_size("n_first", first, s), maximum=budget)
        if self.n_per_stage is None:  # the default, cut to a small budget
            self._per_stage = max(3, min(4, budget))
        else:
            self._per_stage = check_int("n_per_stage", self.n_per_stage, minimum=3,
                                        maximum=budget)
        self._lows, self._highs = space.lows, space.highs
        self._span = self._highs - self._lows
        self._stage, self._cd2_first, self._ended = 0, None, None
        self._seen: set[bytes] = set()
        # the first table's orientation and the later stages draw from streams of their own
        orient, stages = np.random.SeedSequence(seed).spawn(2)
        self._orient = np.random.default_rng(orient)
        self._rng = np.random.default_rng(stages)
        self._regions: list[_Region] = []
        # Successive halving of the regions: with R regions, the worst one stops after
        # 1/(R - 1), 2/(R - 1), ... of the first half of the later runs.
        later = budget - self._first
        self._drops = [self._first + int(later * self._split_share * k / (self.regions - 1))
                       for k in range(1, self.regions)] if self.regions > 1 else []
        self._asked: list[tuple[_Region, int, int]] = []  # region, first and end row
        self._probed = False
        self._probe_row: int | None = None  # the probe's position in the history
        self._base = 0  # history length when the last batch was asked
        self._violations: list[np.ndarray] = []
        self._converged: list[np.ndarray] = []
        self._n_polish = round(self.polish * budget)
        self._polisher: Polish | None = None
        self._polish_asked: tuple[str, np.ndarray] | None = None

    # -- unit cube <-> gains ------------------------------------------------------------
    def _to_unit(self, K: np.ndarray) -> np.ndarray:
        return (K - self._lows) / self._span

    def _to_gains(self, U: np.ndarray) -> np.ndarray:
        return self._lows + U * self._span

    def _fresh(self, U: np.ndarray) -> np.ndarray:
        """Rows of ``U`` not run (nor asked in this batch) before; marks them as seen."""
        keep = np.zeros(len(U), dtype=bool)
        data = _rounded(U).tobytes()
        size = 8 * U.shape[1]
        for k in range(len(U)):
            key = data[k * size:(k + 1) * size]
            if key not in self._seen:
                self._seen.add(key)
                keep[k] = True
        return keep

    def ask(self, history: History) -> Batch | None:
        """Stage 1's UD over the ranges, then one batch of every trust region's runs."""
        if self._ended is not None:
            return None
        s = self.space.s
        if self._stage == 0:
            t0 = time.perf_counter()
            d = _oriented(uniform_design(self._first, s, method=self.design, seed=self.seed),
                          self._orient)
            self.design_seconds += time.perf_counter() - t0
            self._cd2_first = d.cd2_squared
            self._stage = 1
            K = self.space.candidates(d).to_numpy()  # the paper's level mapping, as "ud"
            self._fresh(self._to_unit(K))
            return Batch(K, 1, d.table)
        if self._n_polish and len(history) >= self.total - self._n_polish:
            batch = self._polish_ask(history)
            if batch is not None or self._ended is not None:
                return batch
        t0 = time.perf_counter()
        U = self._to_unit(history.K)
        order = _order(history.cost, history.feasible)
        rank = np.empty(len(order), dtype=int)  # position of each run in the ranking
        rank[order] = np.arange(len(order))
        target = _region.fit_target(history.cost, history.feasible, s)
        if not self._regions and not self._probed and self.probe:
            self._probed = True
            P = self._probe(U, target)
            keep = self._fresh(P)
            if keep.any():
                self._stage += 1
                self._probe_row = len(history)
                self.design_seconds += time.perf_counter() - t0
                return Batch(self._to_gains(P[keep]), self._stage)
        if not self._regions:
            self._regions = self._open(U, order, history.cost, history.feasible)
        else:
            self._update(U, rank, order)
        keep = self.regions - sum(len(history) >= d for d in self._drops)
        if len(self._regions) > keep:
            self._regions = sorted(self._regions, key=lambda g: rank[g.best])[:keep]
        V = np.vstack(self._violations) if self.constraints else None
        left = self.total - len(history)
        parts, self._asked, row = [], [], 0
        self._base = len(history)
        for region in self._regions:
            for _ in range(60):  # shrink until the region offers something new
                m = min(self._per_stage, left - row)
                Ur = self._propose(region, U, target, V, m)
                keep = self._fresh(Ur)
                if 0 < keep.sum() < m:  # fill with UD points what the metamodel repeated
                    more = self._propose(region, U, target, V, m - int(keep.sum()),
                                         model=False)
                    Ur, keep = np.vstack([Ur, more]), np.concatenate([keep, self._fresh(more)])
                if keep.any():
                    break
                region.radius *= self.shrink
                if region.radius < self._converged_radius:
                    self._restart(region, U, order)
            else:
                continue
            Ur = Ur[keep]
            parts.append(Ur)
            self._asked.append((region, row, row + len(Ur)))
            row += len(Ur)
            if row >= left:
                break
        self.design_seconds += time.perf_counter() - t0
        if not parts:
            self._ended = "no new gain vector could be proposed"
            return None
        self._stage += 1
        return Batch(self._to_gains(np.vstack(parts)), self._stage)

    def _probe(self, U: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The minimiser over the whole box of a quadratic metamodel of every run so far."""
        use = np.isfinite(target[0])
        c = np.full(self.space.s, 0.5)
        if use.sum() <= self.space.s + 1:
            return np.empty((0, self.space.s))
        g, H, _ = _quadratic.best_fit((U[use] - c) / 0.5, target[:, use],
                                      np.ones(use.sum()), ridge=self._ridge)
        z, _ = _quadratic.minimize_box(g, H, -np.ones_like(c), np.ones_like(c))
        return np.clip(c + 0.5 * z, 0.0, 1.0)[None]  # rounding may step out by 1e-17

    def _restart(self, region: _Region, U: np.ndarray, order: np.ndarray) -> None:
        """A converged region starts again at the best run away from every converged one.

        "Away" is ``_restart_gap`` of the ranges (max-norm) at the first restart and
        twice as far at each later one (the whole range at most; nearer where no run is
        that far): a restart that converged into a known basin again looks further
        next time, as IPOP-CMA-ES doubles its population at each restart.
        """
        self._converged.append(U[region.best].copy())
        region.radius = self.radius
        region.widths, region.shaped, region.move = None, -1, None
        others = np.array([U[g.best] for g in self._regions if g is not region]
                          + self._converged)
        far = np.max(np.abs(U[order][:, None, :] - others[None]), axis=2).min(axis=1)
        gap = min(self._restart_gap * 2.0 ** (len(self._converged) - 1), 1.0)
        while gap > self._restart_gap and not (far > gap).any():
            gap = max(gap / 2, self._restart_gap)
        ok = np.flatnonzero(far > gap)
        if len(ok):  # else it starts again where it is
            region.best = int(order[ok[0]])

    def _open(self, U: np.ndarray, order: np.ndarray, cost: np.ndarray,
              feasible: np.ndarray) -> list[_Region]:
        """The trust regions' starts: best runs no closer than 2 radius to each other.

        With two or more, the last is the probe's run instead, if it was run, is feasible
        with a finite cost, and lies more than 2 radius from every start (the one it
        replaces too: a probe that close to it adds nothing).
        """
        regions: list[_Region] = []

        def apart(k: int) -> bool:
            return all(np.abs(U[k] - U[g.best]).max() > 2 * self.radius for g in regions)

        for k in order:
            if apart(k):
                regions.append(_Region(int(k), self.radius))
            if len(regions) == self.regions:
                break
        k = self._probe_row
        if (len(regions) > 1 and k is not None and k < len(U) and feasible[k]
                and np.isfinite(cost[k]) and apart(k)):
            regions[-1] = _Region(int(k), self.radius)
        return regions

    def _update(self, U: np.ndarray, rank: np.ndarray, order: np.ndarray) -> None:
        """Move, grow or shrink each region from the runs it asked for last."""
        start = self._base
        for region, a, b in self._asked:
            rows = np.arange(start + a, min(start + b, len(U)))
            if not len(rows):
                continue
            k = int(rows[np.argmin(rank[rows])])
            if rank[k] < rank[region.best]:
                region.move = U[k] - U[region.best]
                step = (np.abs(region.move) / _widths(region, U.shape[1])).max()
                region.best = k
                if step > 0.8 * region.radius:
                    region.radius = min(2 * region.radius, 0.5)
            else:
                region.move = None
                region.radius *= self.shrink
                if region.radius < self._converged_radius:
                    self._restart(region, U, order)

    def _propose(self, region: _Region, U: np.ndarray, target: np.ndarray,
                 V: np.ndarray | None, m: int, model: bool = True) -> np.ndarray:
        """``m`` points of a region: metamodel points (with ``model``), then a UD.

        The metamodel points are :func:`udviz.search._region.model_points` (in one
        compiled call). With constraints (``V``: their values per run, > 0 where broken),
        the minimisers keep to the side of each constraint's linear metamodel where it
        holds.
        """
        s = self.space.s
        c = U[region.best]
        r = region.radius * _widths(region, s)  # each gain's half-width
        points, held = np.empty((0, s)), np.zeros(s, dtype=bool)
        if model:
            LB, LA = np.empty(0), np.empty((0, s))
            if V is not None:
                w, use = _region.weights(U, target, c, r, self._falloff)
                if use.sum() > s + 1:  # the model is fitted, and its minimisers keep to these
                    LB, LA = _linear_limits((U - c) / r, V, w)
            move = np.empty(0) if region.move is None else region.move
            shape = bool(self._widest) and region.shaped != self._stage
            points, held, widths, shaped = _region.model_points(
                U, target, c, r, self._falloff, self._ridge, self._scales, move, LB, LA,
                shape, _widths(region, s), self._widest, self._shape_q2)
            if shaped:  # the next stage's box, shaped once a stage (whatever the retries)
                region.widths, region.shaped = widths, self._stage
            points = points[:m]
        n = m - len(points)
        if n > 0:
            P = _region.in_box(_stage_design(n, s, self._rng), c, r, held)
            points = np.vstack([points, P]) if len(points) else P
        return points

    def _polish_ask(self, history: History) -> Batch | None:
        """The last phase's next batch: a model's start points, or one trust-region step.

        Returns None (and the regions go on) where no run is feasible with a finite cost
        to start from.
        """
        t0 = time.perf_counter()
        cost, feasible = history.cost, history.feasible
        if self._polisher is None:
            k = int(_order(cost, feasible)[0])
            if not (feasible[k] and np.isfinite(cost[k])):
                self._n_polish = 0
                return None
            self._polisher = Polish(self._to_unit(history.K[k]), float(cost[k]),
                                    self._polish_radius)
        P = self._polisher
        for _ in range(60):
            if P.need:
                kind, pts = "start", start_points(P.best, P.radius)
            else:
                kind, pts = "step", P.propose()[None]
            keep = self._fresh(pts)
            if kind == "start" and not keep.all():  # run before: joins the model, not rerun
                U = self._to_unit(history.K)
                for u in pts[~keep]:
                    P.add(u, self._value_of(U, cost, feasible, u))
            if keep.any():
                break
            if kind == "step" or P.need:  # nothing new (nor, at a start, any value)
                P.shrink()
        else:
            self.design_seconds += time.perf_counter() - t0
            self._ended = "no new gain vector could be proposed"
            return None
        self._polish_asked = (kind, pts[keep])
        self._stage += 1
        self.design_seconds += time.perf_counter() - t0
        return Batch(self._to_gains(pts[keep]), self._stage)

    @staticmethod
    def _value_of(U: np.ndarray, cost: np.ndarray, feasible: np.ndarray,
                  u: np.ndarray) -> float:
        """The cost of the run at ``u`` (as :meth:`_fresh` rounds), inf if infeasible."""
        same = np.all(_rounded(U) == _rounded(u), axis=1)
        k = np.flatnonzero(same)
        if not len(k) or not feasible[k[0]]:
            return np.inf
        return float(cost[k[0]])

    def tell(self, batch: Batch, rows: Rows) -> None:
        """Keep the constraints' values (for their metamodels); tell the last phase its runs."""
        if self.constraints:
            self._violations.append(violations(rows, self.constraints))
        if self._polish_asked is not None:
            kind, pts = self._polish_asked
            self._polish_asked = None
            cost = np.asarray(rows["cost"], dtype=float)
            ok = np.asarray(rows["feasible"], dtype=bool) & np.isfinite(cost)
            values = np.where(ok, cost, np.inf)
            P = self._polisher
            if kind == "start":
                for u, v in zip(pts, values, strict=False):
                    P.add(u, float(v))
            elif len(values):
                P.told(pts[0], float(values[0]))

    def info(self) -> dict[str, Any]:
        """The resolved options, ``stages``, and the first stage's ``cd2_squared``.

        ``ended`` says why the search stopped before its budget (None if it did not).
        """
        return {"n_first": self._first, "n_per_stage": self._per_stage,
                "radius": self.radius, "shrink": self.shrink, "regions": self.regions,
                "probe": self.probe, "stages": self._stage, "design": self.design,
                "polish": self.polish,
                "cd2_squared": self._cd2_first, "ended": self._ended}


@dataclass
class _Region:
    """A trust region: its best run (position in the history) and half-width."""

    best: int
    radius: float
    widths: np.ndarray | None = None  # half-width of each gain / radius (None: all 1)
    shaped: int = -1  # the stage whose metamodel last shaped the widths
    move: np.ndarray | None = None  # the last stage's improving step (None: it failed)


def _rounded(U: np.ndarray) -> np.ndarray:
    """Unit-cube points rounded to 12 decimals, -0.0 made 0.0: what makes two runs the same."""
    return U.round(12) + 0.0


def _widths(region: _Region, s: int) -> np.ndarray:
    """Each gain's half-width in the region, relative to its radius."""
    return np.ones(s) if region.widths is None else region.widths


def _linear_limits(Z: np.ndarray, V: np.ndarray,
                   w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted linear fits ``b + a.z`` of each constraint's value, scaled to unit spread.

    Returns the ``b`` (limits,) and ``a`` (limits, s) of the constraints that have more
    than ``s + 1`` runs near the region (weight above 1e-3, not diverged), are broken by
    one of them, vary there, and whose fit is finite.
    """
    bs, As = [], []
    for v in V.T:
        use = (w > 1e-3) & (np.abs(v) < 1e29)  # not diverged
        if use.sum() <= Z.shape[1] + 1 or not (v[use] > 0).any():
            continue  # too few runs, or never broken here: nothing to keep to
        A = np.hstack([np.ones((use.sum(), 1)), Z[use]])
        Aw = A * w[use, None]
        spread = float(np.sqrt(w[use] @ (v[use] - v[use].mean()) ** 2 / w[use].sum()))
        if not spread > 1e-9 * max(1.0, float(np.abs(v[use]).max())):
            continue  # the same value everywhere: no side to keep to
        theta = np.linalg.solve(Aw.T @ A + 1e-10 * np.eye(A.shape[1]), Aw.T @ v[use])
        if np.all(np.isfinite(theta)):
            bs.append(theta[0] / spread)
            As.append(theta[1:] / spread)
    return np.array(bs).reshape(-1), np.array(As).reshape(-1, Z.shape[1])


def _permute_reflect(A: np.ndarray, top: float, rng: np.random.Generator,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A``'s columns permuted, then each reflected (``x`` to ``top - x``) with chance 1/2.

    For a design (levels with ``top = n + 1``, or points in the unit cube with ``top =
    1``) both keep the centred L2 discrepancy (Hickernell 1998: it depends on each
    coordinate's distance to the centre and on the distances between runs, coordinate by
    coordinate, and is a product over the columns). Returns the new array (a copy), the
    permutation and the reflected columns.
    """
    order = rng.permutation(A.shape[1])
    out = A[:, order]  # a copy
    flip = rng.random(A.shape[1]) < 0.5
    out[:, flip] = top - out[:, flip]
    return out, order, flip


def _oriented(d: UniformDesign, rng: np.random.Generator) -> UniformDesign:
    """``d`` with its columns permuted and reflected (level ``l`` to ``n + 1 - l``) by ``rng``.

    The same CD2 (:func:`_permute_reflect`); the orientation is kept in ``details``.
    """
    table, order, flip = _permute_reflect(d.table, d.n + 1, rng)
    return UniformDesign(table, d.method, None, d.cd2_squared,
                         {**d.details, "columns": order.tolist(), "reflected": flip.tolist()})


def _stage_design(n: int, s: int, rng: np.random.Generator) -> np.ndarray:
    """A stored ``n``-run UD in the unit cube, columns permuted and reflected by ``rng``.

    The same CD2 as the table (:func:`_permute_reflect`); the table is read from the
    stored ones (optimised once and cached where none is stored).
    """
    if n == 1 or s > max_factors(n):  # too few runs for s distinct columns (and a
        return rng.random((n, s))       # one-run "design" would be the centre, which has run)
    return _permute_reflect(_stored_points(n, s), 1.0, rng)[0]


@functools.lru_cache(maxsize=256)
def _stored_points(n: int, s: int) -> np.ndarray:
    """The points of the stored ``n``-run UD of ``s`` columns (read-only, kept per size)."""
    points = uniform_design(n, s, method="auto", seed=0).points
    points.setflags(write=False)
    return points
