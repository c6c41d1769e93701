"""Simulation: the compiled simulator, the numpy integrator and their response object.

The compiled batch simulator runs the built-in closed loops, the numpy integrator a
user's right-hand side; both return :class:`Trajectories` for full responses.

The simulator layer imports only what is below it (:mod:`udviz.metrics`,
:mod:`udviz.plants`, :mod:`udviz.control`): never :mod:`udviz.problems` or higher.
"""

from udviz.sim.compiled import (
    LOOPS,
    METRICS,
    CompiledLoop,
    simulate_metrics,
    simulate_trajectories,
    warm_up,
)
from udviz.sim.response import Trajectories
from udviz.sim.rhs import simulate_rhs

__all__ = ["LOOPS", "METRICS", "CompiledLoop", "Trajectories", "simulate_metrics",
           "simulate_rhs", "simulate_trajectories", "warm_up"]
