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
# # Robust tuning: the helicopter's PID gains on uncertain plants
#
# The gains of notebook 02 are tuned for one plant, the nominal model. A rig is only known
# to some percent, and gains that are best on the model can lose much of their edge on the
# rig. `problem.robust(uncertain, samples=..., aggregate=...)` scores every gain vector
# on a uniform design of plant variants over the box of the uncertain parameters; the
# search is unchanged. Here: nominal against robust tuning at the same gain budget, a
# held-out check on random plants the search never saw, and the responses' envelopes.

# %%
import time

import holoviews as hv
import numpy as np
import pandas as pd

from udviz import helicopter_pid
from udviz.problems import holdout
from udviz.search import search

hv.extension("bokeh")

# %% [markdown]
# ## Which parameters are uncertain, and why
#
# Factors of the nominal values (`relative=True`, the default):
#
# - **Kf**, the propeller force constant, +-20 %: it drifts with the motor's temperature
#   and the amplifier.
# - **Je** and **Jp**, the elevation and pitch inertias, +-20 %: the paper's Table 1
#   computes them from point masses.
# - **m**, the effective mass, +-10 %: it depends on the counterweight's position.
#
# The other parameters (arms, g) keep their nominal values. The controller is a PID and
# uses no model; a model-based law would keep the nominal model while the plant varies.

# %%
UNCERTAIN = {"Je": (0.8, 1.2), "Kf": (0.8, 1.2), "Jp": (0.8, 1.2), "m": (0.9, 1.1)}
SAMPLES, BUDGET, SEED = 25, 301, 0

heli = helicopter_pid()
robust = heli.robust(UNCERTAIN, samples=SAMPLES, aggregate="worst")
unc = robust.uncertainty
names = list(unc.names)
pd.DataFrame([{"parameter": p, "nominal": unc.nominal[names.index(p)],
               "factor low": lo, "factor high": hi,
               "low": unc.absolute()[p][0], "high": unc.absolute()[p][1]}
              for p, (lo, hi) in unc.ranges.items()]).set_index("parameter")

# %% [markdown]
# ## The plant variants
#
# A uniform design of 25 runs over the four-dimensional box (each gain vector is simulated
# on these 25 plants and on the nominal one; its cost is the worst of the 25).

# %%
print(f"{unc.samples} variants, CD2 = {np.sqrt(unc.cd2_squared):.4f}, "
      f"aggregate: {unc.aggregate}")
unc.variants_frame().round(5)

# %% [markdown]
# ## Nominal and robust tuning, same budget
#
# Sequential UD with 301 gain vectors each, seed 0. The robust search simulates 26 plants
# per gain vector, in one compiled batch.

# %%
results, seconds = {}, {}
for label, problem in (("nominal", heli), ("robust", robust)):
    t0 = time.perf_counter()
    results[label] = search(problem, "sequd", BUDGET, seed=SEED)
    seconds[label] = time.perf_counter() - t0
K = np.array([[r.best_gains[g] for g in heli.space.names] for r in results.values()])
labels = list(results)
tuned = pd.DataFrame(K, index=pd.Index(labels, name="tuning"), columns=heli.space.names)
tuned["seconds"] = [seconds[k] for k in labels]
tuned.round(4)

# %% [markdown]
# Both gain vectors scored by the robust problem: on the nominal plant and the worst over
# the 25 design variants (which the robust search minimised).

# %%
robust.evaluate(K)[["cost_nominal", "cost_worst", "diverged_variants", "overshoot_ele",
                    "overshoot_pit"]].set_axis(labels).round(4)

# %% [markdown]
# ## Held out: 500 random plants
#
# The design variants are what the robust search minimised over, so they flatter it. The
# fair check draws 500 plants uniformly at random in the same box, independently of the
# design (`holdout`), and simulates both gain vectors on each.

# %%
check = holdout(robust, K, plants=500, seed=1, labels=labels)
check.round(4)

# %%
nom, rob = check.loc["nominal"], check.loc["robust"]
for col in ("nominal", "median", "p95", "worst"):
    winner = "robust" if rob[col] < nom[col] else "nominal"
    print(f"{col:>8}: nominal tuning {nom[col]:.4f}, robust tuning {rob[col]:.4f} "
          f"({100 * (rob[col] / nom[col] - 1):+.1f} %): {winner} tuning wins")

# The claims of the next cell, checked on these results:
assert (check["diverged"] == 0).all()
assert rob["p95"] < nom["p95"]
assert rob["worst"] < nom["worst"]
assert rob["nominal"] > nom["nominal"]

# %% [markdown]
# The trade, as printed above: the robust gains give up cost on the nominal plant and buy
# a lower 95th percentile and a lower worst case over plants they were not tuned on (the
# typical, median plant may go either way: it is printed, not asserted). Neither tuning
# diverges on any of the 500 plants.
#
# ## Envelopes over the variants
#
# For each tuning: the nominal response (line) and the band from the smallest to the
# largest output over the 25 variants, for the elevation and the pitch.

# %%
nominal_traj = robust.simulate(K)
variant_traj = robust.simulate_variants(K)  # run i * SAMPLES + j: gains i, variant j
t = variant_traj.t
Y = variant_traj.outputs.reshape(len(K), SAMPLES, len(t), -1)
lo, hi = np.nanmin(Y, axis=1), np.nanmax(Y, axis=1)
WINDOW = {"ele": 10.0, "pit": 3.0}  # s: where the responses differ
COLORS = {"nominal": "#1f77b4", "robust": "#d62728"}


def envelope(j, name):
    unit = variant_traj.output_units[j]
    tdim = hv.Dimension("t", unit="s")
    ydim = hv.Dimension(name, label=f"{name} ({unit})" if unit else name)
    keep = t <= WINDOW[name]
    parts = [hv.Curve((t[keep], nominal_traj.references[0, keep, j]), tdim, ydim,
                      label="reference").opts(color="black", line_dash="dashed")]
    for i, label in enumerate(labels):
        c = COLORS[label]
        parts.append(hv.Area((t[keep], lo[i, keep, j], hi[i, keep, j]), tdim,
                             [ydim, f"{name}_hi"], label=f"{label} tuning: variants").opts(
            color=c, alpha=0.25, line_alpha=0))
        parts.append(hv.Curve((t[keep], nominal_traj.outputs[i, keep, j]), tdim, ydim,
                              label=f"{label} tuning: nominal plant").opts(color=c))
    return hv.Overlay(parts).opts(title=f"{name}: nominal plant and the variants' band",
                                  width=700, height=300, legend_position="right")


hv.Layout([envelope(j, name) for j, name in enumerate(variant_traj.output_names)]).cols(1)

# %% [markdown]
# How wide the bands are: the largest spread (max - min over the variants) of each
# output, and the worst absolute error after 5 s.

# %%
pd.DataFrame({
    f"{name} spread max": (hi - lo)[:, :, j].max(axis=1)
    for j, name in enumerate(variant_traj.output_names)} | {
    f"{name} |error| max after 5 s": np.nanmax(np.abs(
        Y[:, :, t >= 5, j] - nominal_traj.references[0, t >= 5, j]), axis=(1, 2))
    for j, name in enumerate(variant_traj.output_names)}, index=labels).round(5)

# %% [markdown]
# ## Conclusion
#
# At the same budget of 301 gain vectors, scoring each one on the worst of 25 plant
# variants trades nominal performance for robustness: the robust gains cost more on the
# model, and less in the tail (95th percentile and worst) over 500 random plants that
# neither search saw, which the asserts above check on every run of this notebook. Which
# to prefer depends on how well the rig is known: the box of the uncertain parameters
# is a modelling choice, and a box that leaves out what actually drifts (here Kf, the
# inertias and the mass) buys less. `aggregate="mean"` or a quantile (e.g. `0.9`) trade
# less nominal cost for less worst-case protection.
