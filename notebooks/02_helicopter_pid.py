# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Example 1: PID gains of the 3-DOF lab helicopter
#
# The paper's first example end to end: two PID loops (elevation and pitch, six gains), the
# gain ranges, UD search at n = 301 and 601, sequential UD, the adaptive GA, the paper's
# Tables 3-4 beside udviz's figures, every search method's best cost so far against the
# best known, responses, and the CSV report.
#
# udviz's choices where the paper is wrong or silent (all in `docs/choices.md`): the model
# divides by the inertias Je and Jp, which the paper's equations drop; the two integral
# gains' ranges are swapped back (k_ele_i in [0, 30], k_pit_i in [0, 6]); steps of 0.4 rad
# elevation and 0.02 rad pitch from rest, 20 s, RK4 at 0.01 s; the cost is the sum of the
# two ITAE, each divided by its step.

# %%
from pathlib import Path

import holoviews as hv
import numpy as np
import pandas as pd

from udviz import helicopter_pid
from udviz.paper import HELICOPTER_RESULTS, helicopter_table
from udviz.problems import BEST_KNOWN
from udviz.search import METHODS, adaptive_ga, read_report, search, sequential_ud, ud_search

hv.extension("bokeh")

# %% [markdown]
# ## The problem and its ranges

# %%
heli = helicopter_pid()
pd.DataFrame([{"gain": f.name, "min": f.low, "max": f.high, "unit": f.unit}
              for f in heli.space.factors])

# %% [markdown]
# ## Searches on the same problem
#
# UD at n = 301 and 601 (stored tables of minimal CD2), sequential UD with a budget of 601
# (a UD over the ranges, then UD trust regions around the best runs with a quadratic
# metamodel, then a least-change quadratic trust region for the last 30 % of the runs),
# and the paper's adaptive GA with the same budget.

# %%
results = {
    "UD n=301": ud_search(heli, 301),
    "UD n=601": ud_search(heli, 601),
    "sequential UD, 601 runs": sequential_ud(heli, 601),
    "adaptive GA, 601 runs": adaptive_ga(heli, 601, seed=0),
}
summary = pd.DataFrame([
    {"search": name, "runs": len(r.runs), "seconds": r.timings["total"],
     "best cost": r.best["cost"], **{g: r.best[g] for g in heli.space.names}}
    for name, r in results.items()]).set_index("search")
summary

# %% [markdown]
# ## The paper's Tables 3-4 beside udviz's figures
#
# The paper's gains evaluated by udviz. Its ITAE figures are about 100 times the SI integral,
# so udviz's are shown times 100. Its pitch overshoots do not match the closed form of the
# pitch loop (an exact second-order system when k_pit_i = 0), which udviz does match.

# %%
paper = helicopter_table()
K = np.array([gains for gains, *_ in HELICOPTER_RESULTS.values()])
ours = heli.evaluate(K)
side = pd.DataFrame({
    "overshoot ele % (paper)": paper["overshoot_ele"].to_numpy(),
    "overshoot ele % (udviz)": ours["overshoot_ele"].to_numpy(),
    "overshoot pit % (paper)": paper["overshoot_pit"].to_numpy(),
    "overshoot pit % (udviz)": ours["overshoot_pit"].to_numpy(),
    "ITAE ele x100 (paper)": paper["itae_ele_x100"].to_numpy(),
    "ITAE ele x100 (udviz)": 100 * ours["itae_ele"].to_numpy(),
    "ITAE pit x100 (paper)": paper["itae_pit_x100"].to_numpy(),
    "ITAE pit x100 (udviz)": 100 * ours["itae_pit"].to_numpy(),
    "udviz cost": ours["cost"].to_numpy(),
}, index=paper.index)
side["udviz rank"] = side["udviz cost"].rank().astype(int)
side.round(3)

# %% [markdown]
# And udviz's own best runs, on the same footing:

# %%
best = pd.DataFrame([{"search": name, "overshoot ele %": r.best["overshoot_ele"],
                      "overshoot pit %": r.best["overshoot_pit"],
                      "ITAE ele x100": 100 * r.best["itae_ele"],
                      "ITAE pit x100": 100 * r.best["itae_pit"], "cost": r.best["cost"]}
                     for name, r in results.items()]).set_index("search")
best.round(3)

# %% [markdown]
# A one-shot UD is only as good as the points of its table: udviz's U_301 and U_601 (least
# CD2 found) are not the paper's tables, and their best points cost more than the paper's
# UD case 1 does under udviz's cost (0.90). Sequential UD, with the same 601 runs, gets
# below it. ITAE alone does not penalise overshoot: add a constraint such as
# `constraints=["overshoot_pit<=5"]` to any search to rank such runs last.
#
# ## Best cost so far: every method against the best known
#
# Every registered method at the same budget of 601 runs and seed 0, against the best
# known cost (`udviz.problems.BEST_KNOWN`: long CMA-ES restarts). The gap is
# `cost / best known - 1`; `benchmarks/bench_search.py` gives medians over seeds.

# %%
best_known, _ = BEST_KNOWN["helicopter"]
every = {}
for name, spec in METHODS.items():
    try:
        every[spec.label] = search(heli, name, 601, seed=0)
    except ImportError as exc:  # an optional peer (Optuna) that is not installed
        print(f"skipped {spec.label}: {exc}")
gaps = pd.DataFrame([{"method": label, "best cost": r.best["cost"],
                      "gap %": 100 * (r.best["cost"] / best_known - 1),
                      "seconds": r.timings["total"]} for label, r in every.items()])
gaps.sort_values("best cost").set_index("method").round(4)

# %%
def gap_curve(r, label):
    """Best cost so far over the best known, minus 1 (NaN until a run has not diverged)."""
    gap = r.best_so_far() / best_known - 1
    gap = np.where(np.isfinite(gap), np.maximum(gap, 1e-9), np.nan)
    return hv.Curve((np.arange(1, len(gap) + 1), gap), "runs", "gap to the best known",
                    label=label)


hv.Overlay([gap_curve(r, label) for label, r in every.items()
            if np.isfinite(r.best["cost"])]).opts(
    logy=True, width=750, height=360, legend_position="right",
    title="Helicopter: best cost so far against the best known (601 runs each)")

# %% [markdown]
# ## Responses: udviz's UD n=601 best against the paper's UD case 2

# %%
ud601 = results["UD n=601"].best
K2 = np.array([[ud601[g] for g in heli.space.names], HELICOPTER_RESULTS["UD case 2 (n=601)"][0]])
traj = heli.simulate(K2)
traj.plot(labels=["udviz UD n=601 best", "paper UD case 2"], width=450, height=240)

# %% [markdown]
# ## The CSV report
#
# One file per search: every run (stage, levels, gains, metrics, feasibility, rank) and, in
# its header, the problem, method, design and timings. `read_report` reads it back.

# %%
path = Path("helicopter_ud601.csv")
results["UD n=601"].to_csv(path)
back = read_report(path)
print(path, f"{path.stat().st_size / 1024:.0f} kB,", len(back.runs), "runs; best run",
      int(back.best["run"]), f"cost {back.best['cost']:.5f}")
back.runs.head()
