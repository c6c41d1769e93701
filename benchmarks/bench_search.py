"""Search methods on the paper's two problems: best cost and wall time at equal budgets.

Run:  .venv/bin/python benchmarks/bench_search.py [--seeds 5]

For budgets 301 and 601: UD (one shot, n = budget), sequential UD, the adaptive GA,
differential evolution, random, Latin hypercube and Sobol search, all on the same
evaluator. Seeded methods are run with seeds 0..seeds-1 and the median best cost (and
median time) is shown; UD and sequential UD use stored designs and are deterministic. The
paper's own gains are evaluated in the same table. Also: cancellation latency of a
background run.
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time

import numpy as np

from udviz import helicopter_pid, quadrotor_backstepping
from udviz.paper import HELICOPTER_RESULTS, QUADROTOR_GAINS
from udviz.search import METHODS, start, ud_search

_QUAD_FLIES = "paper gains, pairing of its commented text (phi 24/12.8, theta 20.8/17.6, ...)"
PAPER = {
    "helicopter": {f"paper {k}": HELICOPTER_RESULTS[k][0]
                   for k in ("UD case 2 (n=601)", "UD case 1 (n=301)")},
    "quadrotor": {"paper gains (commented-text pairing)": QUADROTOR_GAINS[_QUAD_FLIES]},
}
ORDER = ["ud", "sequd", "ga", "de", "random", "lhs", "sobol"]


def run_method(problem, method, budget, seeds):
    costs, times = [], []
    for seed in (range(seeds) if method not in ("ud", "sequd") else [0]):
        t0 = time.perf_counter()
        r = METHODS[method](problem, budget, seed=seed)
        times.append(time.perf_counter() - t0)
        costs.append(float(r.best["cost"]))
    return statistics.median(costs), statistics.median(times), min(costs), max(costs)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    for problem in (helicopter_pid(), quadrotor_backstepping()):
        problem.evaluate(problem.space.scale(np.full((2, problem.space.s), 0.5)))  # compile
        paper = PAPER[problem.name]
        paper_cost = problem.evaluate(np.array(list(paper.values())))["cost"].to_numpy()
        print(f"\n{problem.name}: best cost (median over seeds; min..max) and wall time\n")
        print("| method | budget 301 cost | time s | budget 601 cost | time s |")
        print("|---|---|---|---|---|")
        rows = {m: [run_method(problem, m, b, args.seeds) for b in (301, 601)] for m in ORDER}
        for m in ORDER:
            cells = []
            for med, t, lo, hi in rows[m]:
                spread = f" ({lo:.4g}..{hi:.4g})" if lo != hi else ""
                cells.append(f"{med:.4g}{spread} | {t:.2f}")
            print(f"| {m} | " + " | ".join(cells) + " |")
        for (name, _), c in zip(paper.items(), paper_cost, strict=True):
            print(f"| {name} | {c:.4g} | - | {c:.4g} | - |")
        seq601 = rows["sequd"][1][0]
        first = next(iter(paper))
        print(f"\nsequential UD at 601 vs {first}: {100 * (seq601 / paper_cost[0] - 1):+.1f} %")
        for b, k in ((301, 0), (601, 1)):
            better = [m for m in ORDER if m != "sequd" and rows[m][k][0] < rows["sequd"][k][0]]
            print(f"budget {b}: methods better than sequential UD: {better or 'none'}")
        for b, k in ((301, 0), (601, 1)):
            print(f"UD vs GA wall time at budget {b}: GA {rows['ga'][k][1]:.2f} s, "
                  f"UD {rows['ud'][k][1]:.2f} s, ratio {rows['ga'][k][1] / rows['ud'][k][1]:.1f}")

    q = quadrotor_backstepping()
    latencies = []
    for _ in range(3):
        started = threading.Event()
        run = start(ud_search, q, 1001, on_progress=lambda *a, ev=started: ev.set())
        started.wait()
        t0 = time.perf_counter()
        run.cancel()
        run.result()
        latencies.append(time.perf_counter() - t0)
    print(f"\ncancellation latency of a background quadrotor UD (chunks of 256 runs): "
          f"max {max(latencies):.3f} s over 3 tries")


if __name__ == "__main__":
    main()
