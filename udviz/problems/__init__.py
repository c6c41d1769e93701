"""Problems: a parameter space with a way to score a batch of gain vectors.

* :func:`helicopter_pid` and :func:`quadrotor_backstepping`: the paper's two examples,
  simulated by the compiled batch simulator (:mod:`udviz.sim`).
* :meth:`Problem.from_rhs`: a user's plant and controller as one vectorised closed-loop
  right-hand side, integrated by the same fixed-step RK4 scheme in numpy.
* :meth:`Problem.from_function`: any black-box function of the gains.
* :func:`robust` (or :meth:`Problem.robust`): a built-in problem scored on a uniform
  design of plant variants (uncertain parameters).
* :func:`register_problem`: a named problem the CLI and the dashboard offer.

``evaluate(K)`` returns one row per gain vector, in order, with ``cost``, ``diverged`` and
metrics named ``<metric>_<output>`` (``itae_ele``, ``overshoot_pit``, ...). A diverged
run has cost ``inf`` and NaN metrics.
"""

from udviz.problems.base import INDICES, Problem, Signal
from udviz.problems.builtin import (
    BEST_KNOWN,
    HELICOPTER_GAINS,
    QUADROTOR_GAINS,
    helicopter_pid,
    quadrotor_backstepping,
)
from udviz.problems.registry import (
    PROBLEMS,
    ProblemSpec,
    problem_names,
    problem_spec,
    register_problem,
    unregister_problem,
)
from udviz.problems.robust import (
    AGGREGATES,
    MAX_HOLDOUT_RUNS,
    ROBUST_COLUMNS,
    Uncertainty,
    holdout,
    parse_aggregate,
    robust,
)

register_problem("helicopter", helicopter_pid, label="3-DOF helicopter, PID",
                 description="The paper's Example 1: PID on elevation and pitch (6 gains).")
register_problem("quadrotor", quadrotor_backstepping, label="Quadrotor, backstepping",
                 description="The paper's Example 2: backstepping on a quadrotor (12 gains).")

__all__ = ["AGGREGATES", "BEST_KNOWN", "HELICOPTER_GAINS", "INDICES", "MAX_HOLDOUT_RUNS",
           "PROBLEMS", "QUADROTOR_GAINS", "ROBUST_COLUMNS", "Problem", "ProblemSpec", "Signal",
           "Uncertainty", "helicopter_pid", "holdout", "parse_aggregate", "problem_names",
           "problem_spec", "quadrotor_backstepping", "register_problem", "robust",
           "unregister_problem"]
