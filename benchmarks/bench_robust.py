"""Robust tuning: does it matter, and what does it cost?

Run:  .venv/bin/python benchmarks/bench_robust.py [--quick] [--seeds N]

Three parts, all measured in this one run on this machine:

1. Speed of the compiled simulator, cost per run from 100 to 100,000 runs, against the
   kernel as it was before robust tuning (the closed loop called through a dispatching
   function; rebuilt here from the same control laws), and the robust evaluation the
   dashboard and the search do: 301 gain vectors x 25 plant variants.
2. An estimate of the floating-point work per helicopter run (counted from the equations)
   and its ratio to what the machine's cores can do at most.
3. Nominal against robust tuning of the helicopter at the same gain budget, both checked on
   500 random plants drawn independently of the robust problem's uniform design of
   variants: nominal cost, median, 95th percentile, worst and share diverged.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from numba import literally, njit, prange

from udviz.control import helicopter_pid_closed_loop, quadrotor_backstepping_closed_loop
from udviz.metrics import N_ACC, RISE_LEVELS, SETTLING_BAND, acc_start, acc_step
from udviz.problems import helicopter_pid, holdout, quadrotor_backstepping
from udviz.search import search
from udviz.sim.compiled import LOOPS, _init, _outputs

# A narrow box of the two least certain parameters, and the ranges a lab rig has (the
# helicopter's Table 1 values are computed from point masses; Kf drifts with motor
# temperature and the amplifier; the effective mass with the counterweight's position).
NARROW_RANGES = {"Je": (0.8, 1.2), "Kf": (0.85, 1.15)}
RIG_RANGES = {"Je": (0.8, 1.2), "Kf": (0.8, 1.2), "Jp": (0.8, 1.2), "m": (0.9, 1.1)}
_LOW, _HIGH = RISE_LEVELS


# -- the kernel as it was: the closed loop behind a dispatching function --------------------
@njit(nogil=True, error_model="numpy")
def _dispatch(kind, t, x, K, p, pm, c, dx, u):  # pragma: no cover - compiled
    if kind == 0:
        helicopter_pid_closed_loop(t, x, K, p, pm, c, dx, u)
    else:
        quadrotor_backstepping_closed_loop(t, x, K, p, pm, c, dx, u)


@njit(nogil=True, error_model="numpy")
def _before_one(kind, K, p, c, x0, dt, n_steps, bounds, n_in, n_out,
                acc):  # pragma: no cover - compiled
    nx = x0.shape[0]
    x = x0.copy()
    _init(kind, x, K, p, c)
    xs, k1, k2, k3, k4 = np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx)
    u, ut, y, r = np.empty(n_in), np.empty(n_in), np.empty(n_out), np.empty(n_out)
    _outputs(kind, 0.0, x, c, y, r)
    prev_y, prev_r = y.copy(), r.copy()
    for j in range(n_out):
        acc_start(acc[j], y[j], r[j])
    h2 = 0.5 * dt
    for i in range(n_steps):
        t = i * dt
        _dispatch(kind, t, x, K, p, p, c, k1, u)
        for q in range(nx):
            xs[q] = x[q] + h2 * k1[q]
        _dispatch(kind, t + h2, xs, K, p, p, c, k2, ut)
        for q in range(nx):
            xs[q] = x[q] + h2 * k2[q]
        _dispatch(kind, t + h2, xs, K, p, p, c, k3, ut)
        for q in range(nx):
            xs[q] = x[q] + dt * k3[q]
        _dispatch(kind, t + dt, xs, K, p, p, c, k4, ut)
        bad = False
        for q in range(nx):
            x[q] += dt / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
            if not (abs(x[q]) <= bounds[q]):
                bad = True
        if bad:
            acc[:, :] = np.nan
            return False
        _outputs(kind, t + dt, x, c, y, r)
        for j in range(n_out):
            acc_step(acc[j], t, dt, prev_y[j], prev_r[j], y[j], r[j], _LOW, _HIGH,
                     SETTLING_BAND)
            prev_y[j] = y[j]
            prev_r[j] = r[j]
    return True


@njit(parallel=True, nogil=True, error_model="numpy")
def _before_batch(kind, K, p, c, x0, dt, n_steps, bounds, n_in, n_out,
                  acc, diverged):  # pragma: no cover - compiled
    literally(kind)
    for run in prange(K.shape[0]):
        diverged[run] = not _before_one(kind, K[run], p, c, x0, dt, n_steps, bounds, n_in,
                                        n_out, acc[run])


def _before(problem, K):
    ev = problem._evaluate
    loop = LOOPS[ev.kind]
    acc = np.empty((len(K), loop.outputs, N_ACC))
    div = np.zeros(len(K), dtype=bool)
    _before_batch(loop.kid, K, ev.params, ev.settings, ev.x0, ev.dt,
                  round(ev.horizon / ev.dt), ev.bounds, loop.inputs, loop.outputs, acc, div)
    return acc, div


def _timed(fn, repeat=3):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def speed(quick: bool) -> None:
    print(f"## Cost per run ({os.cpu_count()} cores; best of 3, warm)\n")
    print("| problem | runs | before, us/run | now, us/run | speed-up | now, s |")
    print("|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    sizes = {"helicopter": [100, 1_000, 10_000] + ([] if quick else [100_000]),
             "quadrotor": [100, 1_000] + ([] if quick else [10_000])}
    for name, make in (("helicopter", helicopter_pid), ("quadrotor", quadrotor_backstepping)):
        p = make()
        K = p.space.scale(rng.random((max(sizes[name]), p.space.s)))
        p.evaluate(K[:2])
        _before(p, K[:2])
        for n in sizes[name]:
            repeat = 1 if n >= 10_000 else 3
            tb, (_, div_b) = _timed(lambda n=n, p=p, K=K: _before(p, K[:n]), repeat)
            tn, out = _timed(lambda n=n, p=p, K=K: p.evaluate(K[:n]), repeat)
            same = np.array_equal(div_b, out["diverged"].to_numpy())
            print(f"| {name} | {n:,} | {1e6 * tb / n:.0f} | {1e6 * tn / n:.0f} | "
                  f"{tb / tn:.2f}x | {tn:.2f} |" + ("" if same else " (diverged differ!)"))
    p = helicopter_pid()
    rp = p.robust(NARROW_RANGES, samples=25)
    K = p.space.scale(rng.random((301, 6)))
    rp.evaluate(K[:2])
    flat = np.repeat(K, 25, axis=0)
    t_flat, _ = _timed(lambda: p.evaluate(flat))
    t_rob, _ = _timed(lambda: rp.evaluate(K))
    print(f"\nHelicopter, 301 gains x 25 variants: the 7,525 runs as one nominal batch "
          f"{t_flat:.2f} s; the robust evaluation (7,525 variant runs and 301 nominal ones, "
          f"aggregated) {t_rob:.2f} s.")


def flops() -> None:
    """Floating-point operations per helicopter run, counted from the equations."""
    per_eval = {"two PID loops (error, P + I + D, clip)": 14,
                "plant (two accelerations, two divisions)": 11,
                "two cosines (about 20 each, range reduction and polynomial)": 40}
    per_step = {"4 closed-loop evaluations": 4 * sum(per_eval.values()),
                "RK4 stages and update (8 states)": 3 * 16 + 8 * 7,
                "index accumulation (2 outputs)": 2 * 35}
    step = sum(per_step.values())
    steps = round(20.0 / 0.01)
    p = helicopter_pid()
    rng = np.random.default_rng(1)
    K = p.space.scale(rng.random((20_000, 6)))
    p.evaluate(K[:2])
    t, _ = _timed(lambda: p.evaluate(K), 1)
    rate = step * steps * len(K) / t
    ghz = _clock_ghz()
    peak = (os.cpu_count() or 1) * ghz * 1e9 * 32  # AVX-512: 2 FMA units x 8 doubles x 2
    print("\n## Floating-point work per helicopter run (20 s at 0.01 s: 2,000 RK4 steps)\n")
    for k, v in {**per_eval}.items():
        print(f"- per closed-loop evaluation, {k}: {v}")
    for k, v in per_step.items():
        print(f"- per step, {k}: {v}")
    print(f"- per run: {step} x {steps:,} = {step * steps / 1e6:.2f} MFLOP")
    print(f"- measured on 20,000 runs: {1e6 * t / len(K):.0f} us/run, {rate / 1e9:.1f} GFLOP/s;"
          f" the {os.cpu_count()} cores at {ghz:.2f} GHz can do at most {peak / 1e9:.0f} "
          f"GFLOP/s (AVX-512 FMA), a ratio of {100 * rate / peak:.1f} %.")
    print("  Each run is a chain of dependent scalar steps (RK4 stages need the one before);"
          " runs in SIMD lanes would need vectorised cosines, which this numba build lacks "
          "(no SVML).")


def _clock_ghz() -> float:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("cpu MHz"):
                    return float(line.split(":")[1]) / 1000
    except OSError:
        pass
    return math.nan


def tuning(seeds: int, budget: int, samples: int, plants: int) -> None:
    print(f"\n## Nominal against robust tuning (helicopter, sequd, {budget} gain vectors "
          f"each, robust: {samples} variants, aggregate worst; checked on {plants} random "
          "plants drawn apart from the variants)\n")
    p = helicopter_pid()
    for label, ranges in (("narrow ranges", NARROW_RANGES), ("lab-rig ranges", RIG_RANGES)):
        rp = p.robust(ranges, samples=samples, aggregate="worst")
        text = ", ".join(f"{k} x [{lo:g}, {hi:g}]" for k, (lo, hi) in ranges.items())
        print(f"### {label}: {text}\n")
        print("| seed | tuning | nominal cost | median | p95 | worst | diverged |")
        print("|---|---|---|---|---|---|---|")
        wins = {"p95": 0, "worst": 0}
        rows = []
        for seed in range(seeds):
            nominal = search(p, "sequd", budget, seed=seed).best_gains
            robust = search(rp, "sequd", budget, seed=seed).best_gains
            K = np.array([list(nominal.values()), list(robust.values())])
            h = holdout(rp, K, plants=plants, seed=10_000 + seed, labels=["nominal", "robust"])
            rows.append(h)
            for tag, r in h.iterrows():
                print(f"| {seed} | {tag} | {r.nominal:.4f} | {r['median']:.4f} | "
                      f"{r.p95:.4f} | {r.worst:.4f} | {100 * r.diverged:.1f} % |")
            for k in wins:
                wins[k] += h.loc["robust", k] < h.loc["nominal", k]
        med = {tag: np.median([[h.loc[tag, c] for c in ("nominal", "median", "p95", "worst")]
                               for h in rows], axis=0) for tag in ("nominal", "robust")}
        for tag, m in med.items():
            print(f"| median | {tag} | {m[0]:.4f} | {m[1]:.4f} | {m[2]:.4f} | {m[3]:.4f} | |")
        print(f"\nRobust gains lower: p95 on {wins['p95']} of {seeds} seeds, worst on "
              f"{wins['worst']} of {seeds}.\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes, 2 seeds, budget 301")
    ap.add_argument("--seeds", type=int, help="seeds of the tuning comparison (default 5)")
    args = ap.parse_args()
    seeds = args.seeds or (2 if args.quick else 5)
    speed(args.quick)
    flops()
    tuning(seeds, 301 if args.quick else 601, 25, 500)


if __name__ == "__main__":
    main()
