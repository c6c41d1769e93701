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
# # Example 2: backstepping gains of a quadrotor
#
# Twelve gains k1..k12 of a backstepping controller (two per axis: roll, pitch, yaw, x, y, z)
# tracking a climbing circle. udviz's choices where the paper is silent or wrong (see
# `docs/choices.md`): the OS4 quadrotor's parameters, the corrected equation 15, the
# reference path, a 50 s horizon at 5 ms, and desired angles from a second-order command
# filter (20 rad/s). The cost is the sum of the six ITAE.

# %%
import holoviews as hv
import numpy as np
import pandas as pd

from udviz import quadrotor_backstepping
from udviz.paper import QUADROTOR_GAINS
from udviz.problems import BEST_KNOWN
from udviz.search import METHODS, search, sequential_ud, ud_search
from udviz.viz import Replay

hv.extension("bokeh")

# %%
quad = quadrotor_backstepping()
pd.DataFrame([{"gain": f.name, "min": f.low, "max": f.high} for f in quad.space.factors])

# %% [markdown]
# ## Search: UD with n = 301 and sequential UD with 601 runs

# %%
ud = ud_search(quad, 301)
seq = sequential_ud(quad, 601)
pd.DataFrame([{"search": name, "runs": len(r.runs), "seconds": r.timings["total"],
               "diverged": int(r.runs["diverged"].sum()), "best cost": r.best["cost"]}
              for name, r in [("UD n=301", ud), ("sequential UD, 601 runs", seq)]])

# %% [markdown]
# ## Best cost so far: every method against the best known
#
# Every registered method at 601 runs and seed 0, against the best known cost
# (`udviz.problems.BEST_KNOWN`: long CMA-ES restarts). Most random gain vectors of this
# problem diverge, so a method that starts at the centre (Nelder-Mead's simplex, COBYQA's
# first model) may never see a stable run. `benchmarks/bench_search.py` gives medians over
# seeds.

# %%
best_known, _ = BEST_KNOWN["quadrotor"]
every = {}
for name, spec in METHODS.items():
    try:
        every[spec.label] = search(quad, name, 601, seed=0)
    except ImportError as exc:  # an optional peer (Optuna) that is not installed
        print(f"skipped {spec.label}: {exc}")
pd.DataFrame([{"method": label, "best cost": r.best["cost"],
               "gap %": 100 * (r.best["cost"] / best_known - 1),
               "seconds": r.timings["total"]} for label, r in every.items()]
             ).sort_values("best cost").set_index("method").round(5)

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
    title="Quadrotor: best cost so far against the best known (601 runs each)")

# %% [markdown]
# The paper's quoted gains, under the two readings of which gain is which: one flips the
# vehicle, the other flies.

# %%
quad.evaluate(np.array(list(QUADROTOR_GAINS.values())))[["cost", "diverged", "itae_x",
                                                        "itae_z"]].set_index(
    pd.Index(list(QUADROTOR_GAINS), name="gains"))

# %% [markdown]
# ## Tracking: x, y, z and the angles of the best run

# %%
best = seq.best
K = np.array([[best[g] for g in quad.space.names]])
traj = quad.simulate(K)
traj.to_pandas(0).head(3)

# %%
# Outputs against references, with units; the four inputs come after them.
traj.plot(labels=["flown"], width=420, height=220, cols=3)

# %% [markdown]
# The path in the horizontal plane:

# %%
names = list(traj.output_names)
ix, iy = names.index("x"), names.index("y")
hv.Overlay([hv.Path((traj.references[0, :, ix], traj.references[0, :, iy]), label="reference")
            .opts(color="black", line_dash="dashed"),
            hv.Path((traj.outputs[0, :, ix], traj.outputs[0, :, iy]), label="flown")]).opts(
    width=400, height=400, title="x-y path", xlabel="x (m)", ylabel="y (m)")

# %% [markdown]
# ## The 3D replay
#
# The best run flying, with the reference path (black) and the path flown (red): play,
# scrub and change the speed in the bar at the bottom. The replay is self-contained (viser's
# client with the recording inside), so it plays without a server; `Replay(traj).to_html(path)`
# writes the same thing to a file, and `Replay(traj).show()` opens a live viewer with
# playback controls.

# %%
Replay(traj, ["best of sequential UD"]).embed(height=460)
