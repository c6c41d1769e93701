"""Uniform designs: wall time and CD2 squared of every method, beside scipy's LHS.

Run:  .venv/bin/python benchmarks/bench_design.py [--quick]

For each size, every udviz method (glp, glp-loo, optimized at its default effort, auto)
and scipy's ``LatinHypercube(optimization="random-cd")`` (best of 5 seeds, total time of
the 5) are timed in the same process. A second table compares udviz with the published
best-known CD2 squared where ``../shared/reference/ud_cd2_best_known.csv`` is present.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np
from scipy.stats import qmc

from udviz.design import uniform_design

SIZES = [(13, 4), (30, 3), (50, 5), (101, 6), (301, 6), (601, 6), (1000, 8)]
METHODS = ["glp", "glp-loo", "optimized", "auto"]
REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "reference" / "ud_cd2_best_known.csv"


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def scipy_random_cd(n, s, seeds=5):
    best = np.inf
    t0 = time.perf_counter()
    for seed in range(seeds):
        x = qmc.LatinHypercube(d=s, optimization="random-cd", rng=seed).random(n)
        best = min(best, qmc.discrepancy(x, method="CD"))
    return best, time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="only the first four sizes")
    args = parser.parse_args()
    sizes = SIZES[:4] if args.quick else SIZES

    _, compile_s = timed(lambda: uniform_design(17, 3, method="optimized"))
    print(f"warm-up (numba compile or cache load): {compile_s:.2f} s\n")
    print("| n | s | method | CD2^2 | time s | vs scipy random-cd |")
    print("|---|---|---|---|---|---|")
    for n, s in sizes:
        ref, ref_t = scipy_random_cd(n, s)
        for method in METHODS:
            d, t = timed(lambda m=method, n=n, s=s: uniform_design(n, s, method=m))
            label = method if method != "auto" else f"auto ({d.method})"
            print(f"| {n} | {s} | {label} | {d.cd2_squared:.6g} | {t:.2f} | "
                  f"{d.cd2_squared / ref:.3f} |")
        print(f"| {n} | {s} | scipy random-cd (best of 5) | {ref:.6g} | {ref_t:.2f} | 1.000 |")

    if not REFERENCE.exists():
        print(f"\n(best-known reference not found at {REFERENCE}; skipped)")
        return
    rows = [r for r in csv.DictReader(REFERENCE.open()) if int(r["n"]) > 30 or int(r["s"]) > 6]
    rows = [r for r in rows if int(r["s"]) <= 12]
    print("\nBest-known CD2^2 (published) against udviz's auto design, larger sizes:")
    print("| n | s | best known | udviz | method | udviz / best - 1 | time s |")
    print("|---|---|---|---|---|---|---|")
    ratios = []
    for r in rows:
        n, s, best = int(r["n"]), int(r["s"]), float(r["cd2_squared"])
        if args.quick and n > 200:
            continue
        d, t = timed(lambda n=n, s=s: uniform_design(n, s))
        ratios.append(d.cd2_squared / best - 1)
        print(f"| {n} | {s} | {best:.6g} | {d.cd2_squared:.6g} | {d.method} | "
              f"{ratios[-1]:+.2%} | {t:.2f} |")
    print(f"\nmedian {np.median(ratios):+.2%}, worst {max(ratios):+.2%}, best {min(ratios):+.2%} "
          f"over {len(ratios)} sizes")


if __name__ == "__main__":
    main()
