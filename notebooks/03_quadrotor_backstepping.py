# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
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
from udviz.search import sequential_ud, ud_search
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
