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
# # Uniform designs
#
# A uniform design U_n(n^s) is an n x s table whose columns are permutations of the levels
# 1..n, chosen so that the n points it gives in the unit cube are spread as evenly as
# possible: its centred L2 discrepancy (CD2) is small. This notebook builds good-lattice-point
# (GLP) tables by hand and with `uniform_design`, compares their CD2 with Latin hypercube,
# Sobol and random points of the same size, draws them, and shows how the optimiser lowers
# CD2.

# %%
import warnings

import holoviews as hv
import numpy as np
import pandas as pd
from scipy.stats import qmc

from udviz.design import cd2_squared, uniform_design
from udviz.design.glp import admissible_generators, best_glp
from udviz.design.optimize import optimize_table

hv.extension("bokeh")

# %% [markdown]
# ## A GLP table by hand
#
# The paper's equations 1-3: pick a generator h = (h_1, ..., h_s) of integers below n that are
# coprime with n; then u_ij = (i h_j) mod n, with 0 read as n. For n = 13 every integer
# 1..12 is coprime with 13.

# %%
n, s = 13, 4
print("admissible generators for n = 13:", admissible_generators(n))
h = np.array([1, 5, 8, 12])
i = np.arange(1, n + 1)[:, None]
by_hand = (i * h) % n
by_hand[by_hand == 0] = n
print(by_hand)

# %% [markdown]
# Points of the table: level u maps to (u - 0.5) / n, the centre of its cell. CD2 squared of
# those points, by udviz and by scipy's `qmc.discrepancy` (which computes the squared CD):

# %%
points = (by_hand - 0.5) / n
print(f"udviz CD2^2 = {cd2_squared(points):.8f}, scipy = {qmc.discrepancy(points):.8f}")

# %% [markdown]
# `best_glp` searches the generators (all subsets here: the search is small) for the least
# CD2; `uniform_design(..., method="glp")` returns that table. The stored table (`auto`) is
# the optimiser's, lower still.

# %%
table, gen, d2, how = best_glp(n, s)
print("best generator:", gen, f"CD2^2 = {d2:.8f} ({how} search)")
for method in ("glp", "glp-loo", "optimized", "auto"):
    d = uniform_design(n, s, method=method)
    print(f"{method:>10}: CD2^2 = {d.cd2_squared:.8f}")

# %% [markdown]
# ## CD2 against Latin hypercube, Sobol and random points
#
# For each size: the uniform design (stored or optimised), the best of 10 Latin hypercubes,
# scrambled Sobol points and uniform random points (10 seeds, median).

# %%
rows = []
for n, s in [(13, 4), (31, 3), (61, 6), (101, 6), (301, 6)]:
    ud = uniform_design(n, s).cd2_squared
    lhs = min(qmc.discrepancy(qmc.LatinHypercube(d=s, seed=k).random(n)) for k in range(10))
    with warnings.catch_warnings():  # Sobol prefers powers of two; we want the same n
        warnings.simplefilter("ignore")
        sob = np.median([qmc.discrepancy(qmc.Sobol(d=s, seed=k).random(n)) for k in range(10)])
    rnd = np.median([qmc.discrepancy(np.random.default_rng(k).random((n, s)))
                     for k in range(10)])
    rows.append({"n": n, "s": s, "UD": ud, "LHS (best of 10)": lhs, "Sobol (median)": sob,
                 "random (median)": rnd})
comparison = pd.DataFrame(rows)
comparison

# %% [markdown]
# ## Pictures
#
# Two columns of U_61(61^6) against Latin hypercube and random points of the same size.

# %%
ud_pts = uniform_design(61, 6).points[:, :2]
lhs_pts = qmc.LatinHypercube(d=2, seed=0).random(61)
rnd_pts = np.random.default_rng(0).random((61, 2))
opts = {"width": 280, "height": 280, "size": 5, "xlim": (0, 1), "ylim": (0, 1)}
hv.Layout([hv.Points(p, ["x1", "x2"]).opts(title=t, **opts)
           for p, t in [(ud_pts, "uniform design"), (lhs_pts, "Latin hypercube"),
                        (rnd_pts, "random")]])

# %% [markdown]
# ## How CD2 falls with the optimiser
#
# Threshold accepting from the best lattice of U_101(101^6), given more and more moves (each
# run is a fresh optimisation from the same start and seed).

# %%
start, _, start_d2, _ = best_glp(101, 6)
falls = []
for iterations in (0, 2_000, 10_000, 50_000, 200_000):
    r = optimize_table(start, iterations=iterations, seed=0) if iterations else None
    falls.append({"moves": iterations, "CD2^2": r.cd2_squared if r else start_d2})
falls = pd.DataFrame(falls)
print(falls)
hv.Curve(falls[falls["moves"] > 0], "moves", "CD2^2").opts(
    logx=True, width=500, height=300, title="U_101(101^6): CD2^2 against optimiser moves")
