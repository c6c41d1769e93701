"""Search methods on a suite of problems: best cost against the best known, and wall time.

Run:
    .venv/bin/python benchmarks/bench_search.py [--seeds 5] [--budgets 301,601]
        [--problems helicopter,quadrotor|all|tuned|held-out] [--methods ud,sequd,...]
        [--quick]
        [--csv results.csv] [--refresh-best] [--update-best] [--best-only]
        [--sweep [--options n_first,radius]]

For each problem of the suite (``benchmarks/suite.py``; default all; ``tuned`` names the
problems sequential UD's defaults were chosen on, ``held-out`` the problems added after,
which no default was chosen on), budget and method
(default: every method registered in ``udviz.search.METHODS``; ``ud`` takes n = budget,
``tpe`` and ``optuna-cmaes`` are skipped when optuna, or cmaes, is missing), every seed
0..seeds-1 is run with ``udviz.search.search(problem, method, budget, seed=seed)``,
deterministic methods included. It prints markdown tables:

* per problem: per method and budget the median best cost over seeds, its gap to the best
  known (``100 (cost - best) / |best|`` in %, or ``cost - best`` where the best is 0), the
  min..max over seeds and the median wall time (the paper's own gains as extra rows on
  helicopter and quadrotor);
* a summary over the suite: per problem and budget, sequential UD's median gap, whether it
  is at most the median of every peer, each peer's median gap (W: sequential UD at least
  as good, L: worse), the peers that beat it and by how much;
* sequential UD's overhead ``(total - evaluation) / total`` from its timings, and
  CMA-ES's beside it (median over seeds), and on helicopter and quadrotor the floor: the
  same share for a method that only draws random points in stages of 1, 4 and 8 runs;
  UD vs GA wall time at equal budget; udviz's best against the paper's gains; the
  latency of cancelling a background run.

The best known cost of a problem is its exact minimum for the test functions, otherwise
the best of long pycma CMA-ES runs (:func:`best_known`), cached in ``best_known.json``
beside this file and computed again only with ``--refresh-best`` or when the problem's
definition changed. ``--best-only`` computes (or reads) them and prints them, nothing
else; ``--update-best`` stores a benchmark run that beats the best known.

``--sweep`` instead varies each option of ``udviz.search.SequentialUD`` one at a time
(values from its signature's defaults as an instance resolves them, or from ``SWEEP``
below) on helicopter and quadrotor at budget 601 with 3 seeds (``--problems``,
``--budgets`` and ``--seeds`` override; ``--options`` sweeps only the options named), and
prints the median best cost per setting and each option's spread ``max / min - 1`` of
those medians.

``--quick`` is 2 seeds, budget 301 and six problems (explicit options override). Raw
results of every run go to ``--csv`` when given. Everything is seeded: costs are the same
from run to run, wall times are not. Progress goes to stderr, the tables to stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import importlib.util
import inspect
import json
import math
import os
import statistics
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from suite import HELD_OUT, SUITE, TUNED, argmin, known_minimum, make

import udviz
from udviz.paper import HELICOPTER_RESULTS, QUADROTOR_GAINS
from udviz.problems import Problem
from udviz.search import METHODS, Batch, SearchMethod, SequentialUD, search, start, ud_search

BEST_KNOWN = Path(__file__).resolve().parent / "best_known.json"

_QUAD_FLIES = "paper gains, pairing of its commented text (phi 24/12.8, theta 20.8/17.6, ...)"
PAPER = {
    "helicopter": {f"paper {k}": HELICOPTER_RESULTS[k][0]
                   for k in ("UD case 2 (n=601)", "UD case 1 (n=301)")},
    "quadrotor": {"paper gains (commented-text pairing)": QUADROTOR_GAINS[_QUAD_FLIES]},
}

#: Preferred table order; methods registered later that are not listed come after.
ORDER = ["ud", "sequd", "cmaes", "nelder-mead", "cobyqa", "tpe", "optuna-cmaes", "de", "ga",
         "random", "lhs", "sobol"]
#: What sequential UD is compared with in the summary.
PEERS = ["cmaes", "nelder-mead", "cobyqa", "tpe", "optuna-cmaes", "de", "ga", "random", "lhs",
         "sobol", "ud"]
#: Methods that need a package udviz does not require.
NEEDS = {"tpe": ("optuna",), "optuna-cmaes": ("optuna", "cmaes")}
QUICK_PROBLEMS = ["helicopter", "quadrotor", "dcmotor", "cartpole", "rastrigin6",
                  "styblinski8"]

#: --sweep: values to try per option of SequentialUD. An option listed here gets exactly
#: these values; one not listed gets the multipliers below of its default, or, where the
#: default is None, of the value a run reports in its ``info`` (skipped if none does).
#: Options the class no longer takes are ignored.
SWEEP: dict[str, Sequence[Any]] = {
    # "n_first": (50, 100, 150, 200, 300),
    "design": ("auto", "glp", "glp-loo"),
}
INT_FACTORS = (0.5, 0.75, 1.0, 1.5, 2.0)
FLOAT_FACTORS = (0.5, 0.75, 1.0, 1.25, 1.5)
SWEEP_PROBLEMS = ["helicopter", "quadrotor"]


# ---------------------------------------------------------------- best known costs


def _fingerprint(name: str, problem: Problem) -> str:
    """Hash of what defines the problem: ranges, options and the suite's description."""
    spec = {"ranges": [[f.name, f.low, f.high] for f in problem.space.factors],
            "options": problem.options, "description": SUITE[name][1]}
    text = json.dumps(spec, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _read_cache() -> dict[str, dict]:
    if BEST_KNOWN.exists():
        return json.loads(BEST_KNOWN.read_text())
    return {}


def _write_cache(cache: dict[str, dict]) -> None:
    order = [n for n in SUITE if n in cache] + sorted(set(cache) - set(SUITE))
    text = json.dumps({n: cache[n] for n in order}, indent=1) + "\n"
    fd, tmp = tempfile.mkstemp(dir=BEST_KNOWN.parent, suffix=".json")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, BEST_KNOWN)


def cma_search(problem: Problem, *, restarts: int = 3, evals: int = 6000, polish: int = 3000,
               seed: int = 0) -> dict[str, Any]:
    """Best cost of long pycma CMA-ES runs in the unit cube of the gain ranges.

    IPOP-style: ``restarts`` strategies with population ``lambda0 * 2^k`` (k = 0, 1, ...),
    the first from the centre and the others from uniform random points, sigma0 0.3, seed
    ``k + 1``, ``evals`` evaluations each, run in lockstep (one batch per generation for
    all of them: the simulators are much faster on big batches); then a polish run from
    the best point (sigma0 0.02, ``polish`` evaluations); then the best point with every
    coordinate within 1e-3 of a bound put on it. Diverged runs count 1e9 inside CMA-ES.
    The result is the best of everything evaluated.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycma warns that matplotlib is missing
        import cma
    space, d = problem.space, problem.space.s
    rng = np.random.default_rng(seed)
    lam0 = 4 + int(3 * math.log(d))
    best = {"cost": math.inf, "u": np.full(d, 0.5)}
    count = 0

    def options(k: int, popsize: int, maxfevals: int) -> dict[str, Any]:
        return {"bounds": [0, 1], "seed": k + 1, "verbose": -9, "maxfevals": maxfevals,
                "tolfun": 1e-13, "tolx": 1e-13, "popsize": popsize}

    def evaluate(U: np.ndarray) -> np.ndarray:
        nonlocal count
        U = np.clip(U, 0.0, 1.0)
        cost = problem.evaluate(space.scale(U))["cost"].to_numpy(dtype=float)
        count += len(U)
        i = int(np.argmin(cost))
        if cost[i] < best["cost"]:
            best["cost"], best["u"] = float(cost[i]), U[i].copy()
        return cost

    def lockstep(strategies: list) -> list[float]:
        bests = [math.inf] * len(strategies)
        active = list(range(len(strategies)))
        while active:
            asks = [strategies[j].ask() for j in active]
            cost = evaluate(np.vstack([np.asarray(a) for a in asks]))
            pos = 0
            for j, a in zip(active, asks, strict=True):
                c = cost[pos:pos + len(a)]
                pos += len(a)
                bests[j] = min(bests[j], float(np.min(c)))
                strategies[j].tell(a, np.where(np.isfinite(c), c, 1e9).tolist())
            active = [j for j in active if not strategies[j].stop()]
        return bests

    t0 = time.perf_counter()
    x0s = [np.full(d, 0.5)] + [rng.uniform(0.1, 0.9, d) for _ in range(restarts - 1)]
    pops = [lam0 * 2**k for k in range(restarts)]
    firsts = lockstep([cma.CMAEvolutionStrategy(x0, 0.3, options(k, pop, evals))
                       for k, (x0, pop) in enumerate(zip(x0s, pops, strict=True))])
    polished = lockstep([cma.CMAEvolutionStrategy(best["u"], 0.02,
                                                  options(restarts, lam0, polish))])
    u = best["u"]
    evaluate(np.where(u < 1e-3, 0.0, np.where(u > 1 - 1e-3, 1.0, u))[None, :])
    K = space.scale(best["u"][None, :])[0]
    how = (f"pycma {cma.__version__} CMA-ES in the unit cube: {restarts} IPOP-style restarts "
           f"in lockstep (popsize {'/'.join(map(str, pops))}, x0 centre then uniform "
           f"random, sigma0 0.3, seeds 1..{restarts}, {evals} evaluations each), a polish "
           f"run from the best (sigma0 0.02, {polish} evaluations), near-bound coordinates "
           "snapped; best of all evaluations (diverged = 1e9)")
    return {"cost": best["cost"], "gains": dict(zip(space.names, K.tolist(), strict=True)),
            "unit_gains": best["u"].tolist(), "how": how, "evaluations": count,
            "seconds": round(time.perf_counter() - t0, 1),
            "restart_bests": firsts + polished}


def best_known_record(name: str, refresh: bool = False) -> dict[str, Any]:
    """The best known cost of a suite problem with how it was found (see :func:`best_known`)."""
    problem = make(name)
    exact = known_minimum(name)
    if exact is not None:
        gains = dict(zip(problem.space.names, argmin(name).tolist(), strict=True))
        return {"cost": exact, "gains": gains, "how": "exact minimum", "evaluations": 0}
    cache = _read_cache()
    fp = _fingerprint(name, problem)
    rec = cache.get(name)
    if rec is not None and rec.get("fingerprint") == fp and not refresh:
        return rec
    why = "--refresh-best" if refresh else ("not cached" if rec is None else "problem changed")
    print(f"best known of {name}: running CMA-ES ({why}) ...", file=sys.stderr, flush=True)
    rec = {**cma_search(problem), "fingerprint": fp, "description": SUITE[name][1],
           "udviz_version": udviz.__version__}
    cache = _read_cache()  # another process may have written meanwhile
    cache[name] = rec
    _write_cache(cache)
    print(f"best known of {name}: {rec['cost']:.10g} ({rec['evaluations']} evaluations, "
          f"{rec['seconds']} s)", file=sys.stderr, flush=True)
    return rec


def best_known(name: str, refresh: bool = False) -> float:
    """Best known cost of a suite problem.

    The exact minimum of a test function; otherwise the best of long CMA-ES runs
    (:func:`cma_search`), cached in ``best_known.json`` and computed again when
    ``refresh`` is true, when it is missing or when the problem's definition changed.
    """
    return float(best_known_record(name, refresh)["cost"])


def update_best(name: str, cost: float, gains: dict[str, float], how: str) -> None:
    """Store a better run as the best known of a (non-exact) problem."""
    cache = _read_cache()
    rec = dict(cache[name])
    rec.update(cost=cost, gains=gains, how=f"{how}; before: {rec['how']}")
    rec.pop("unit_gains", None)
    cache[name] = rec
    _write_cache(cache)


# ---------------------------------------------------------------- runs


@dataclasses.dataclass
class Run:
    """One search: problem, budget, method, seed and what came out."""

    problem: str
    budget: int
    method: str
    seed: int
    cost: float = math.nan
    wall: float = math.nan
    design: float = math.nan
    evaluation: float = math.nan
    total: float = math.nan
    runs: int = 0
    diverged: float = math.nan
    gains: dict[str, float] = dataclasses.field(default_factory=dict)
    info: dict[str, Any] = dataclasses.field(default_factory=dict)
    options: dict[str, Any] = dataclasses.field(default_factory=dict)
    error: str = ""


def run_one(problem: Problem, name: str, method: str, budget: int, seed: int,
            **options: Any) -> Run:
    r = Run(name, budget, method, seed, options=options)
    t0 = time.perf_counter()
    try:
        res = search(problem, method, budget, seed=seed, **options)
    except Exception as exc:  # a method being rewritten may fail: report, go on
        r.error = f"{type(exc).__name__}: {exc}"
        return r
    r.wall = time.perf_counter() - t0
    r.cost = float(res.best["cost"])
    r.design, r.evaluation, r.total = (float(res.timings.get(k, math.nan))
                                       for k in ("design", "evaluation", "total"))
    r.runs = len(res.runs)
    r.diverged = float(res.runs["diverged"].mean())
    r.gains = res.best_gains
    r.info = {k: v for k, v in res.info.items()
              if isinstance(v, (int, float, str, bool)) or v is None}
    return r


def warm(problem: Problem) -> None:
    """Compile the simulator (numba caches it) before anything is timed."""
    problem.evaluate(problem.space.scale(np.full((2, problem.space.s), 0.5)))


def warm_methods(methods: list[str]) -> None:
    """One small untimed search per method (imports, compiled kernels)."""
    p = make("helicopter")
    warm(p)
    for m in methods:
        with contextlib.suppress(Exception):
            search(p, m, 30, seed=0)


def gap(cost: float, best: float) -> float:
    """Gap to the best known: relative in % where the best is not 0, else absolute."""
    if not math.isfinite(cost):
        return math.inf
    return 100 * (cost - best) / abs(best) if best != 0 else cost - best


def fmt(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def fmt_gap(g: float, best: float) -> str:
    if math.isnan(g):
        return "-"
    if best == 0:
        return fmt(g, 3)
    return f"{g:.3g}%" if math.isfinite(g) else "inf"


@dataclasses.dataclass
class Cell:
    """Median and spread of one method at one budget on one problem."""

    cost: float
    lo: float
    hi: float
    wall: float
    overhead: float
    errors: list[str]


def summarize(runs: list[Run]) -> Cell:
    ok = [r for r in runs if not r.error]
    errors = sorted({r.error for r in runs if r.error})
    if not ok:
        return Cell(math.nan, math.nan, math.nan, math.nan, math.nan, errors)
    costs = [r.cost for r in ok]
    over = [(r.total - r.evaluation) / r.total for r in ok if r.total > 0]
    return Cell(statistics.median(costs), min(costs), max(costs),
                statistics.median(r.wall for r in ok),
                statistics.median(over) if over else math.nan, errors)


def method_list(requested: str | None) -> tuple[list[str], list[str]]:
    """Methods to run and notes on those skipped."""
    notes = []
    if requested:
        names = [m.strip() for m in requested.split(",") if m.strip()]
        unknown = [m for m in names if m not in METHODS]
        if unknown:
            raise SystemExit(f"unknown methods {unknown}; registered: {', '.join(METHODS)}")
    else:
        names = [m for m in ORDER if m in METHODS] + [m for m in METHODS if m not in ORDER]
        missing = [m for m in ORDER if m not in METHODS]
        if missing:
            notes.append(f"not registered in udviz.search.METHODS, skipped: {missing}")
    keep = []
    for m in names:
        lacking = [n for n in NEEDS.get(m, ()) if importlib.util.find_spec(n) is None]
        if lacking:
            notes.append(f"{m} skipped: {' and '.join(lacking)} not installed")
        else:
            keep.append(m)
    return keep, notes


def problem_list(requested: str | None, default: list[str]) -> list[str]:
    if not requested:
        return list(default)
    groups = {"all": list(SUITE), "held-out": list(HELD_OUT), "tuned": list(TUNED)}
    names = [q for p in requested.split(",") if p.strip()
             for q in groups.get(p.strip(), [p.strip()])]
    unknown = [p for p in names if p not in SUITE]
    if unknown:
        raise SystemExit(f"unknown problems {unknown}; the suite has {', '.join(SUITE)} "
                         "(groups: all, tuned, held-out)")
    return names


def simd_kernels() -> str:
    """The CPU extensions numpy picked its kernels by, and any it was told to leave out.

    numpy's vectorised ``exp``, ``log``, ``cos`` and ``**`` round some arguments
    differently in the last bit with AVX-512 (``X86_V4``, ``AVX512_ICL``) than without,
    and the test functions are numpy expressions: a seed can part at a near-tie.
    """
    found = np.show_config(mode="dicts").get("SIMD Extensions", {}).get("found", [])
    text = "numpy SIMD " + (" ".join(found) or "baseline only")
    disabled = os.environ.get("NPY_DISABLE_CPU_FEATURES")
    return f"{text} (NPY_DISABLE_CPU_FEATURES={disabled})" if disabled else text


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------- the benchmark


def bench(problems: list[str], methods: list[str], budgets: list[int], seeds: int,
          refresh: bool) -> tuple[list[Run], dict[str, dict]]:
    bests = {}
    for name in problems:
        bests[name] = best_known_record(name, refresh)
    warm_methods(methods)
    runs: list[Run] = []
    for name in problems:
        problem = make(name)
        warm(problem)
        for budget in budgets:
            for m in methods:
                t0 = time.perf_counter()
                got = [run_one(problem, name, m, budget, seed) for seed in range(seeds)]
                runs += got
                errs = sum(bool(r.error) for r in got)
                log(f"{name} {budget} {m}: {time.perf_counter() - t0:.1f} s"
                    + (f" ({errs} failed: {got[0].error or got[-1].error})" if errs else ""))
    return runs, bests


def cells(runs: list[Run]) -> dict[tuple[str, int, str], Cell]:
    groups: dict[tuple[str, int, str], list[Run]] = {}
    for r in runs:
        groups.setdefault((r.problem, r.budget, r.method), []).append(r)
    return {k: summarize(v) for k, v in groups.items()}


def print_problem(name: str, methods: list[str], budgets: list[int], table: dict,
                  best: dict, seeds: int) -> None:
    b = float(best["cost"])
    unit = "%" if b != 0 else "f - f*"
    how = ("exact minimum" if best["how"] == "exact minimum"
           else f"best known, {best['evaluations']} CMA-ES evaluations")
    print(f"\n### {name}: {SUITE[name][1]}\n")
    print(f"{how}: {b:.10g}; median best cost over {seeds} seeds, gap to it ({unit}), "
          "min..max over seeds, median wall time\n")
    head = " | ".join(f"{bu} cost | {bu} gap | {bu} min..max | {bu} s" for bu in budgets)
    print(f"| method | {head} |")
    print("|---" * (1 + 4 * len(budgets)) + "|")
    for m in methods:
        parts = []
        for bu in budgets:
            c = table.get((name, bu, m))
            if c is None or math.isnan(c.cost):
                parts.append("error | - | - | -")
                continue
            spread = f"{fmt(c.lo)}..{fmt(c.hi)}" if c.lo != c.hi else "="
            parts.append(f"{fmt(c.cost)} | {fmt_gap(gap(c.cost, b), b)} | {spread} | "
                         f"{c.wall:.2f}")
        print(f"| {m} | " + " | ".join(parts) + " |")
    problem = make(name)
    for label, gains in PAPER.get(name, {}).items():
        c = float(problem.evaluate(np.array([gains]))["cost"].iloc[0])
        parts = [f"{fmt(c)} | {fmt_gap(gap(c, b), b)} | - | -" for _ in budgets]
        print(f"| {label} | " + " | ".join(parts) + " |")
    errors = sorted({e for (p, _, _), c in table.items() if p == name for e in c.errors})
    for e in errors:
        print(f"\nfailed runs: {e}")


def print_summary(problems: list[str], methods: list[str], budgets: list[int], table: dict,
                  bests: dict) -> None:
    if "sequd" not in methods:
        return
    peers = [p for p in PEERS if p in methods]
    print("\n## Summary: sequential UD against its peers (median best cost over seeds)\n")
    print("Cells: the peer's median gap to the best known; W = sequential UD's median is at "
          "most the peer's, L = it is worse. Gaps are in % of |best known|, or f - f* (no %) "
          "where the minimum is 0. 'beaten by' lists each peer better than sequential UD "
          "and by how much (the difference of the gaps).\n")
    print("| problem | budget | sequd gap | <= all peers | " + " | ".join(peers)
          + " | beaten by |")
    print("|---" * (5 + len(peers)) + "|")
    wins = dict.fromkeys(peers, 0)
    losses = dict.fromkeys(peers, 0)
    all_ok = total = 0
    for name in problems:
        b = float(bests[name]["cost"])
        for bu in budgets:
            s = table.get((name, bu, "sequd"))
            if s is None or math.isnan(s.cost):
                continue
            gs = gap(s.cost, b)
            row, beaten = [], []
            for p in peers:
                c = table.get((name, bu, p))
                if c is None or math.isnan(c.cost):
                    row.append("-")
                    continue
                gp = gap(c.cost, b)
                win = s.cost <= c.cost
                wins[p] += win
                losses[p] += not win
                row.append(f"{fmt_gap(gp, b)} {'W' if win else 'L'}")
                if not win:
                    diff = gs - gp if math.isfinite(gs) else math.inf
                    beaten.append(f"{p} by {fmt_gap(diff, b)}")
            ok = not beaten
            all_ok += ok
            total += 1
            print(f"| {name} | {bu} | {fmt_gap(gs, b)} | {'yes' if ok else 'no'} | "
                  + " | ".join(row) + f" | {', '.join(beaten) or '-'} |")
    print(f"\nsequential UD at most every peer's median in {all_ok} of {total} "
          "problem x budget cells")
    print("wins / losses of sequential UD per peer: "
          + ", ".join(f"{p} {wins[p]}/{losses[p]}" for p in peers))


def print_overhead(problems: list[str], budgets: list[int], table: dict) -> None:
    """Sequential UD's overhead, and CMA-ES's measured the same way (where it ran)."""
    methods = [m for m in ("sequd", "cmaes") if any(k[2] == m for k in table)]
    print("\n## Overhead: (total - evaluation) / total, median over seeds\n")
    print("| problem | " + " | ".join(f"{m} {b}" for m in methods for b in budgets) + " |")
    print("|---" * (1 + len(methods) * len(budgets)) + "|")
    for name in problems:
        cs = [table.get((name, b, m)) for m in methods for b in budgets]
        print(f"| {name} | " + " | ".join("-" if c is None or math.isnan(c.overhead)
                                          else f"{100 * c.overhead:.1f}%" for c in cs) + " |")


class _Floor(SearchMethod):
    """Uniform random points in stages of ``m`` runs: the protocol's cost, nothing designed.

    What any ask/tell method pays per stage on top of its own design (the orchestrator's
    checks, the evaluation's columns, the history and the report), for the overhead
    table's floor rows.
    """

    name = "floor"
    size = "budget"

    def __init__(self, m: int) -> None:
        self.m = m

    def start(self, space: Any, total: int, seed: int, constraints: Sequence = ()) -> None:
        super().start(space, total, seed, constraints)
        self._rng = np.random.default_rng(seed)
        self._stage = 0

    def ask(self, history: Any) -> Batch:
        self._stage += 1
        return Batch(self.space.scale(self._rng.random((self.m, self.space.s))), self._stage)


#: Problems and stage sizes of the overhead table's floor rows.
FLOOR_PROBLEMS = ("helicopter", "quadrotor")
FLOOR_STAGES = (1, 4, 8)


def print_floor(problems: list[str], budgets: list[int]) -> None:
    """The overhead of stages that design nothing (:class:`_Floor`), median of 3 seeds."""
    names = [n for n in FLOOR_PROBLEMS if n in problems]
    if not names:
        return
    print("\nFloor: the same share for uniform random points in stages of m runs "
          "(the protocol alone)\n")
    print("| problem | " + " | ".join(f"m = {m}, {b}" for b in budgets for m in FLOOR_STAGES)
          + " |")
    print("|---" * (1 + len(budgets) * len(FLOOR_STAGES)) + "|")
    for name in names:
        p = make(name)
        warm(p)
        cells = []
        for b in budgets:
            for m in FLOOR_STAGES:
                shares = []
                for seed in range(3):
                    t = search(p, _Floor(m), b, seed=seed).timings
                    shares.append((t["total"] - t["evaluation"]) / t["total"])
                cells.append(f"{100 * statistics.median(shares):.1f}%")
        print(f"| {name} | " + " | ".join(cells) + " |")


def print_ud_vs_ga(problems: list[str], budgets: list[int], table: dict) -> None:
    rows = []
    for name in problems:
        for b in budgets:
            g, u = table.get((name, b, "ga")), table.get((name, b, "ud"))
            if g is None or u is None or math.isnan(g.wall) or math.isnan(u.wall):
                continue
            ratio = g.wall / u.wall if u.wall > 0 else math.inf
            rows.append(f"| {name} | {b} | {g.wall:.3f} | {u.wall:.3f} | {ratio:.1f} |")
    if rows:
        print("\n## UD vs GA wall time at equal budget (median over seeds)\n")
        print("| problem | budget | GA s | UD s | GA / UD |")
        print("|---|---|---|---|---|")
        print("\n".join(rows))


def print_paper(problems: list[str], budgets: list[int], runs: list[Run], table: dict,
                bests: dict) -> None:
    shown = [p for p in problems if p in PAPER]
    if not shown:
        return
    print("\n## udviz's best vs the paper's gains\n")
    for name in shown:
        problem = make(name)
        b = float(bests[name]["cost"])
        rows = []
        for label, gains in PAPER[name].items():
            rows.append((label, float(problem.evaluate(np.array([gains]))["cost"].iloc[0])))
        paper_cost = rows[0][1]
        for bu in budgets:
            c = table.get((name, bu, "sequd"))
            if c is not None and not math.isnan(c.cost):
                rows.append((f"sequential UD, median at budget {bu}", c.cost))
        mine = [r for r in runs if r.problem == name and not r.error]
        if mine:
            top = min(mine, key=lambda r: r.cost)
            rows.append((f"best of all runs ({top.method}, budget {top.budget}, seed "
                         f"{top.seed})", top.cost))
        rows.append(("best known", b))
        print(f"{name}:\n")
        print(f"| gains | cost | vs {rows[0][0]} | gap to best known |")
        print("|---|---|---|---|")
        for label, c in rows:
            print(f"| {label} | {fmt(c, 6)} | {100 * (c / paper_cost - 1):+.1f}% | "
                  f"{fmt_gap(gap(c, b), b)} |")
        print()


def print_cancel() -> None:
    q = make("quadrotor")
    warm(q)
    latencies = []
    for _ in range(3):
        started = threading.Event()
        run = start(ud_search, q, 1001, on_progress=lambda *a, ev=started: ev.set())
        started.wait()
        t0 = time.perf_counter()
        run.cancel()
        run.result()
        latencies.append(time.perf_counter() - t0)
    print(f"\ncancellation latency of a background quadrotor UD (n = 1001): max "
          f"{max(latencies):.3f} s over 3 tries")


def print_surprises(runs: list[Run], bests: dict, update: bool) -> None:
    lines = []
    for name, rec in bests.items():
        b = float(rec["cost"])
        mine = [r for r in runs if r.problem == name and not r.error]
        if not mine:
            continue
        top = min(mine, key=lambda r: r.cost)
        if top.cost < b - 1e-12 * max(1.0, abs(b)):
            lines.append(f"{name}: {top.method} (budget {top.budget}, seed {top.seed}) found "
                         f"{top.cost:.10g} < best known {b:.10g}")
            if update and rec["how"] != "exact minimum":
                update_best(name, top.cost, top.gains, f"run of {top.method} budget "
                            f"{top.budget} seed {top.seed}")
                lines[-1] += " (stored in best_known.json)"
        if all(not math.isfinite(r.cost) for r in mine):
            lines.append(f"{name}: every run of every method diverged")
            continue
        for m in dict.fromkeys(r.method for r in mine):
            if all(not math.isfinite(r.cost) for r in mine if r.method == m):
                lines.append(f"{name}: every run of {m} diverged, at every budget and seed")
    if lines:
        print("\n## Notes\n")
        for line in lines:
            print(f"- {line}")


def write_csv(path: str, runs: list[Run], bests: dict) -> None:
    rows = []
    for r in runs:
        b = float(bests[r.problem]["cost"]) if r.problem in bests else math.nan
        rows.append({"problem": r.problem, "budget": r.budget, "method": r.method,
                     "options": json.dumps(r.options, default=str), "seed": r.seed,
                     "cost": r.cost, "best_known": b, "gap": gap(r.cost, b),
                     "wall_s": r.wall, "design_s": r.design, "evaluation_s": r.evaluation,
                     "total_s": r.total, "runs": r.runs, "diverged_share": r.diverged,
                     "gains": json.dumps(r.gains), "error": r.error})
    pd.DataFrame(rows).to_csv(path, index=False)
    log(f"wrote {len(rows)} runs to {path}")


# ---------------------------------------------------------------- --sweep


def _valid(space: Any, budget: int, option: str, value: Any) -> bool:
    try:
        METHODS["sequd"].check(space, budget, **{option: value})
    except (ValueError, TypeError):
        return False
    return True


def sweep_values(option: str, base: Any, space: Any, budget: int) -> tuple[list, str]:
    """Values to try for one option, and a note on how they were chosen."""
    if option in SWEEP:
        vals = [v for v in SWEEP[option] if _valid(space, budget, option, v)]
        return vals, "from SWEEP"
    if isinstance(base, bool):
        return [False, True], "both"
    if isinstance(base, int):
        vals = sorted({max(1, round(base * f)) for f in INT_FACTORS})
        bad = [v for v in vals if not _valid(space, budget, option, v)]
        return ([v for v in vals if v not in bad],
                f"x{'/'.join(map(str, INT_FACTORS))} of {base}"
                + (f", invalid values dropped: {bad}" if bad else ""))
    if isinstance(base, float):
        vals = []
        for f in FLOAT_FACTORS:
            v = base * f
            for _ in range(10):  # pull an invalid value back towards the default
                if _valid(space, budget, option, v):
                    break
                v = base + (v - base) / 2
            v = float(f"{v:.6g}")
            if v not in vals and _valid(space, budget, option, v):
                vals.append(v)
        return sorted(vals), f"x{'/'.join(map(str, FLOAT_FACTORS))} of {base} (clipped)"
    return [], "skipped: no numeric default (add values to SWEEP)"


def sweep(problems: list[str], budget: int, seeds: int,
          options: list[str] | None = None) -> list[Run]:
    params = [p for p in inspect.signature(SequentialUD).parameters.values()
              if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if options is not None:
        unknown = sorted(set(options) - {p.name for p in params})
        if unknown:
            raise SystemExit(f"--options: {unknown} are not options of SequentialUD; it "
                             f"takes {', '.join(p.name for p in params)}")
        params = [p for p in params if p.name in options]
    runs: list[Run] = []
    spreads: dict[str, dict[str, str]] = {}
    print(f"\n## Sweep of SequentialUD's options at budget {budget}, {seeds} seeds\n")
    print("signature: SequentialUD" + str(inspect.signature(SequentialUD)))
    for name in problems:
        problem = make(name)
        warm(problem)
        b = best_known(name)
        defaults = [run_one(problem, name, "sequd", budget, s) for s in range(seeds)]
        runs += defaults
        resolved = defaults[0].info
        base_cell = summarize(defaults)
        print(f"\n### {name} (best known {b:.10g}); default options: median "
              f"{fmt(base_cell.cost)}, gap {fmt_gap(gap(base_cell.cost, b), b)}\n")
        print("| option | value | median cost | gap | min..max | median s |")
        print("|---|---|---|---|---|---|")
        for p in params:
            base = p.default
            if base is None or base is inspect.Parameter.empty:
                base = resolved.get(p.name)
            vals, how = sweep_values(p.name, base, problem.space, budget)
            if not vals:
                print(f"| {p.name} | {how} | - | - | - | - |")
                continue
            medians = []
            for v in vals:
                if v == base:
                    got = defaults
                else:
                    got = [run_one(problem, name, "sequd", budget, s, **{p.name: v})
                           for s in range(seeds)]
                    runs += got
                c = summarize(got)
                medians.append(c.cost)
                mark = " (default)" if v == base else ""
                spread = f"{fmt(c.lo)}..{fmt(c.hi)}" if c.lo != c.hi else "="
                print(f"| {p.name} | {v}{mark} | {fmt(c.cost)} | "
                      f"{fmt_gap(gap(c.cost, b), b)} | {spread} | {c.wall:.2f} |")
            ok = [m for m in medians if math.isfinite(m)]
            if len(ok) >= 2 and min(ok) > 0:
                spread = f"{100 * (max(ok) / min(ok) - 1):.3g}%"
            elif len(ok) >= 2:
                spread = f"{max(ok) - min(ok):.3g} (abs)"
            else:
                spread = "-"
            best_v = vals[int(np.nanargmin(medians))] if ok else "-"
            spreads.setdefault(p.name, {})[name] = f"{spread} (best {best_v})"
            log(f"sweep {name} {p.name}: {how}")
    print("\n### Spread per option: max / min - 1 of the medians over its values\n")
    print("| option | " + " | ".join(problems) + " |")
    print("|---" * (1 + len(problems)) + "|")
    for opt, per in spreads.items():
        print(f"| {opt} | " + " | ".join(per.get(n, "-") for n in problems) + " |")
    return runs


# ---------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, help="seeds 0..seeds-1 (default 5; quick 2; "
                        "sweep 3)")
    parser.add_argument("--budgets", help="comma-separated budgets (default 301,601; quick "
                        "301; sweep 601)")
    parser.add_argument("--problems", help="comma-separated suite names or groups 'all', "
                        "'tuned', 'held-out' (default "
                        f"all; quick {','.join(QUICK_PROBLEMS)}; sweep "
                        f"{','.join(SWEEP_PROBLEMS)}); names: {', '.join(SUITE)}")
    parser.add_argument("--methods", help="comma-separated registered methods (default "
                        "all registered)")
    parser.add_argument("--quick", action="store_true", help="2 seeds, budget 301, a few "
                        "problems")
    parser.add_argument("--sweep", action="store_true", help="sweep sequential UD's options")
    parser.add_argument("--options", help="with --sweep: comma-separated options to sweep "
                        "(default all)")
    parser.add_argument("--csv", help="write every run to this CSV file")
    parser.add_argument("--refresh-best", action="store_true", help="recompute the best "
                        "known costs of the selected problems (CMA-ES; minutes)")
    parser.add_argument("--update-best", action="store_true", help="store a run that beats "
                        "the best known in best_known.json")
    parser.add_argument("--best-only", action="store_true", help="only compute or read the "
                        "best known costs and print them")
    args = parser.parse_args(argv)
    if args.options and not args.sweep:
        parser.error("--options selects what --sweep varies: pass --sweep too")

    if args.sweep:
        seeds, budgets, default = 3, [601], SWEEP_PROBLEMS
    elif args.quick:
        seeds, budgets, default = 2, [301], QUICK_PROBLEMS
    elif args.best_only:
        seeds, budgets, default = 0, [], list(SUITE)
    else:
        seeds, budgets, default = 5, [301, 601], list(SUITE)
    seeds = args.seeds if args.seeds is not None else seeds
    if args.budgets:
        budgets = [int(b) for b in args.budgets.split(",")]
    problems = problem_list(args.problems, default)
    t0 = time.perf_counter()

    if args.best_only:
        print("| problem | gains | best known | how | evaluations | seconds |")
        print("|---|---|---|---|---|---|")
        for name in problems:
            rec = best_known_record(name, args.refresh_best)
            how = "exact" if rec["how"] == "exact minimum" else "CMA-ES"
            print(f"| {name} | {len(rec['gains'])} | {rec['cost']:.10g} | {how} | "
                  f"{rec['evaluations']} | {rec.get('seconds', '-')} |")
        return

    print(f"udviz {udviz.__version__}; numpy {np.__version__}; {simd_kernels()}")
    if args.sweep:
        for name in problems:
            best_known_record(name, args.refresh_best)
        runs = sweep(problems, budgets[0], seeds,
                     args.options.split(",") if args.options else None)
        bests = {n: best_known_record(n) for n in problems}
    else:
        methods, notes = method_list(args.methods)
        for note in notes:
            print(f"note: {note}")
        print(f"problems {', '.join(problems)}; budgets {budgets}; seeds 0..{seeds - 1}; "
              f"methods {', '.join(methods)}")
        runs, bests = bench(problems, methods, budgets, seeds, args.refresh_best)
        table = cells(runs)
        for name in problems:
            print_problem(name, methods, budgets, table, bests[name], seeds)
        print_summary(problems, methods, budgets, table, bests)
        print_overhead(problems, budgets, table)
        print_floor(problems, budgets)
        print_ud_vs_ga(problems, budgets, table)
        print_paper(problems, budgets, runs, table, bests)
        print_surprises(runs, bests, args.update_best)
        print_cancel()
    if args.csv:
        write_csv(args.csv, runs, bests)
    log(f"done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
