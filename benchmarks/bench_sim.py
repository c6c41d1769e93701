"""Batched simulation: the paper's gains, speed against solve_ivp and python-control, scaling.

Run:  .venv/bin/python benchmarks/bench_sim.py [--quick]
(python-control comes with the ``bench`` extra: ``pip install -e '.[bench]'``.)

Everything is measured in this one run on this machine; ratios compare methods measured
side by side. The helicopter batch is the real workload: the 601 candidates of the paper's
case 2 (U_601(601^6) over the default ranges).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from udviz import uniform_design
from udviz.paper import HELICOPTER_RESULTS, QUADROTOR_GAINS
from udviz.plants import HelicopterParams
from udviz.problems import helicopter_pid, quadrotor_backstepping

HP = HelicopterParams()

def paper_table() -> None:
    p = helicopter_pid()
    names = list(HELICOPTER_RESULTS)
    out = p.evaluate(np.array([HELICOPTER_RESULTS[k][0] for k in names]))
    print("Helicopter, the paper's own gains evaluated by udviz (20 s, RK4 0.01 s):\n")
    print("| gains | os ele % paper / udviz | os pit % paper / udviz | ITAE ele paper / "
          "udviz x100 | ITAE pit paper / udviz x100 | udviz cost | udviz rank |")
    print("|---|---|---|---|---|---|---|")
    ranks = out["cost"].rank().astype(int)
    for i, k in enumerate(names):
        _, ose, osp, ie, ip = HELICOPTER_RESULTS[k]
        r = out.iloc[i]
        print(f"| {k} | {ose:.2f} / {r.overshoot_ele:.2f} | {osp:.2f} / {r.overshoot_pit:.2f} | "
              f"{ie:.2f} / {100 * r.itae_ele:.2f} | {ip:.2f} / {100 * r.itae_pit:.2f} | "
              f"{r.cost:.4f} | {ranks.iloc[i]} |")
    print("\nWhy the figures differ:")
    print("- ITAE: the paper's numbers are about 100 x the SI integral (a sum over 0.01 s "
          "samples without the dt); udviz x100 is on the same footing but the paper's "
          "horizon and integration are unknown.")
    print("- Pitch overshoot: with k_pit_i ~ 0 the pitch loop is an exact second-order system "
          "(b = Kf Lh / Jp, derivative on the rate); udviz matches its closed form, so the "
          "paper's values come from a different simulation (step, solver or derivative form).")
    print("- Elevation overshoot: couples to pitch only through cos(beta) ~ 1 and depends on "
          "the integral gain's windup from rest at 0, which the paper does not describe.")
    q = quadrotor_backstepping()
    qo = q.evaluate(np.array(list(QUADROTOR_GAINS.values())))
    print("\nQuadrotor, the paper's gains (50 s, RK4 0.005 s):\n")
    print("| gains | diverged | cost (sum of six ITAE) | max |x err| m | max |z err| m |")
    print("|---|---|---|---|---|")
    for i, k in enumerate(QUADROTOR_GAINS):
        r = qo.iloc[i]
        print(f"| {k} | {bool(r.diverged)} | {r.cost:.5g} | {r.max_error_x:.4g} | "
              f"{r.max_error_z:.4g} |")
    print("- With the notes' pairing the attitude loops (7, 7) are slower than the position "
          "loops (x: 7, 24; z: 24, 12.8) and the quadrotor flips; the paper's commented-out "
          "text assigns the same numbers the other way round (fast attitude), which flies.")


def heli_rhs(t, s, K):
    a, da, b, db, ie, ip = s
    e_e, e_p = 0.4 - a, 0.02 - b
    u1 = K[0] * e_e + K[2] * ie - K[1] * da
    u2 = K[3] * e_p + K[5] * ip - K[4] * db
    return [da, (HP.Kf * HP.La * math.cos(b) * u1 - HP.m * HP.g * HP.La * math.cos(a)) / HP.Je,
            db, HP.Kf * HP.Lh * u2 / HP.Jp, e_e, e_p]


def solve_ivp_loop(K, rtol, atol):
    t_eval = np.arange(2001) * 0.01
    costs = []
    for k in K:
        sol = solve_ivp(heli_rhs, (0, 20), [0.0] * 6, args=(k,), t_eval=t_eval, rtol=rtol,
                        atol=atol)
        e = np.abs(np.array([[0.4], [0.02]]) - sol.y[[0, 2]])
        itae = np.trapezoid(t_eval * e, t_eval, axis=1)
        costs.append(itae[0] / 0.4 + itae[1] / 0.02)
    return np.array(costs)


def control_loop(K):
    import control as ct

    def update(t, x, u, params):
        return heli_rhs(t, x, params["K"])

    sys_ = ct.nlsys(update, None, states=6, inputs=0, outputs=6)
    t = np.arange(2001) * 0.01
    for k in K:
        ct.input_output_response(sys_, t, 0, X0=np.zeros(6), params={"K": k},
                                 solve_ivp_kwargs={"rtol": 1e-6, "atol": 1e-9})


def timed(fn, repeat=1):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


FIRST_CALL = """
import time, numpy as np
t0 = time.perf_counter()
from udviz import uniform_design
from udviz.problems import helicopter_pid
p = helicopter_pid()
K = p.space.candidates(uniform_design(601, 6)).to_numpy()
p.evaluate(K)
print(time.perf_counter() - t0)
"""

SCALING = """
import resource, sys, time, numpy as np
from udviz.problems import helicopter_pid
p = helicopter_pid()
p.evaluate(p.space.scale(np.full((2, 6), 0.5)))
n = int(sys.argv[1])
K = p.space.scale(np.random.default_rng(0).random((n, 6)))
t0 = time.perf_counter()
p.evaluate(K)
dt = time.perf_counter() - t0
print(dt, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def run_py(code, *args, env=None):
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                         text=True, check=True, env=env)
    return [float(v) for v in out.stdout.split()]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    paper_table()

    p = helicopter_pid()
    K = p.space.candidates(uniform_design(601, 6)).to_numpy()
    with tempfile.TemporaryDirectory() as cache:
        cold = run_py(FIRST_CALL, env={**os.environ, "NUMBA_CACHE_DIR": cache})[0]
    first = run_py(FIRST_CALL)[0]
    p.evaluate(K)
    warm = timed(lambda: p.evaluate(K), repeat=5)
    n_ivp = 30
    ivp = timed(lambda: solve_ivp_loop(K[:n_ivp], 1e-6, 1e-9)) / n_ivp * 601
    ivp_default = timed(lambda: solve_ivp_loop(K[:n_ivp], 1e-3, 1e-6)) / n_ivp * 601
    try:
        n_ct = 5
        ct_time = timed(lambda: control_loop(K[:n_ct])) / n_ct * 601
    except ImportError:
        ct_time = math.nan
    q = quadrotor_backstepping()
    Kq = q.space.candidates(uniform_design(601, 12)).to_numpy()
    q.evaluate(Kq[:2])
    quad = timed(lambda: q.evaluate(Kq), repeat=3)

    print("\nSpeed, 601 helicopter runs over 20 s (time for all 601; ratio to udviz warm):\n")
    print("| method | seconds | ratio |")
    print("|---|---|---|")
    rows = [("udviz evaluate, warm (best of 5)", warm),
            ("udviz evaluate, first call in a new process (numba cache present)", first),
            ("udviz evaluate, first call with an empty numba cache (compiles)", cold),
            (f"solve_ivp loop, RK45 rtol 1e-6 atol 1e-9 ({n_ivp} timed, scaled)", ivp),
            (f"solve_ivp loop, RK45 defaults rtol 1e-3 ({n_ivp} timed, scaled)", ivp_default),
            (f"python-control input_output_response ({n_ct} timed, scaled)", ct_time)]
    for name, sec in rows:
        print(f"| {name} | {sec:.3f} | {sec / warm:.1f} |")
    print(f"\nQuadrotor, 601 runs over 50 s (RK4 0.005 s), warm: {quad:.3f} s")

    sizes = [100, 1000, 10_000] if args.quick else [100, 1000, 10_000, 100_000]
    print("\nScaling (helicopter, one process per size; peak RSS of that process):\n")
    print("| runs | seconds | microseconds per run | peak RSS MiB |")
    print("|---|---|---|---|")
    for n in sizes:
        sec, rss = run_py(SCALING, n)
        print(f"| {n} | {sec:.3f} | {1e6 * sec / n:.0f} | {rss:.0f} |")
    print("\nrun: " + json.dumps({"cpu_count": os.cpu_count()}))


if __name__ == "__main__":
    main()
