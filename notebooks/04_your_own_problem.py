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
# # Your own problem: PID speed control of a DC motor
#
# udviz tunes any plant you can write as a vectorised closed-loop right-hand side. Here a
# DC motor (armature current i, speed w) driven by a PID speed controller; the state carries
# the integral of the error. Every array has one row per run, so a whole design is simulated
# at once by the same fixed-step RK4 that drives the paper's examples.

# %%
from pathlib import Path

import holoviews as hv
import numpy as np
import pandas as pd

from udviz import Factor, ParameterSpace
from udviz.problems import Problem
from udviz.search import read_report, ud_search

hv.extension("bokeh")

# %% [markdown]
# ## The plant and the controller, in a few lines
#
# Motor: L di/dt = V - R i - Ke w, J dw/dt = Kt i - b w; voltage limited to +-24 V. The
# controller is PID on the speed error, with the derivative on the measured acceleration
# (no kick on the step).

# %%
R, L, KT, KE, J, B, V_MAX = 1.0, 0.5, 0.05, 0.05, 0.01, 0.001, 24.0
W_REF = 10.0  # rad/s


def motor_pid(t, X, K):
    i, w, z = X[:, 0], X[:, 1], X[:, 2]  # current, speed, integral of the error
    kp, ki, kd = K[:, 0], K[:, 1], K[:, 2]
    e = W_REF - w
    dw = (KT * i - B * w) / J
    v = np.clip(kp * e + ki * z - kd * dw, -V_MAX, V_MAX)
    return np.column_stack([(v - R * i - KE * w) / L, dw, e])


space = ParameterSpace([Factor("kp", 0.0, 20.0, unit="V s/rad"),
                        Factor("ki", 0.0, 50.0, unit="V/rad"),
                        Factor("kd", 0.0, 1.0, unit="V s^2/rad")])
motor = Problem.from_rhs(motor_pid, [0.0, 0.0, 0.0], space,
                         outputs={"w": lambda t, X: X[:, 1]},
                         references={"w": lambda t: W_REF},
                         units={"w": "rad/s"}, horizon=3.0, dt=0.001, index="itae",
                         name="dc motor")
motor.evaluate([[5.0, 10.0, 0.05], [15.0, 40.0, 0.2]])

# %% [markdown]
# ## Tune it with a uniform design
#
# 101 runs of the stored U_101(101^3) table over the three ranges; the best one wins.

# %%
result = ud_search(motor, 101)
print(f"{len(result.runs)} runs in {result.timings['total']:.2f} s; best:")
result.best[["run", "kp", "ki", "kd", "cost", "iae_w", "max_error_w", "final_error_w"]]

# %% [markdown]
# Cost (ITAE) of every run, and the best and worst responses:

# %%
runs = result.runs
bars = hv.Bars(runs[["run", "cost"]], "run", "cost").opts(
    width=700, height=250, logy=True, ylim=(runs["cost"].min() / 2, None), xaxis=None,
    title="ITAE per run")
order = runs.sort_values("cost")
K = order[list(space.names)].to_numpy()[[0, len(order) // 2, -1]]
traj = motor.simulate(K)
speed = traj.plot(labels=["best", "median", "worst"], width=700, height=300)
(bars + speed).cols(1)

# %% [markdown]
# ## The report
#
# The same CSV as for the paper's problems: every run, its gains and metrics, and the
# settings that reproduce the search.

# %%
path = Path("dc_motor_ud101.csv")
result.to_csv(path)
back = read_report(path)
print(path, len(back.runs), "runs; header:", {k: back.info[k] for k in list(back.info)[:5]})
pd.read_csv(path, comment="#").head()
