"""udviz: controller gains by uniform-design search.

The layers, lowest first: :mod:`udviz.design` (uniform design tables and discrepancies),
:mod:`udviz.space` (gain ranges and levels) and :mod:`udviz.metrics` (what each
performance index means, and the accumulator every simulation path calls),
:mod:`udviz.plants`, :mod:`udviz.control` and :mod:`udviz.sim` (models, control laws, the
compiled batch simulator, the numpy integrator of user right-hand sides, the response
object), :mod:`udviz.problems` (what a search evaluates, and the registry of named
problems) and :mod:`udviz.search` (the search protocol, its methods and registry, the
orchestrator, background runs, reports), then :mod:`udviz.viz` (3D replays with viser)
and :mod:`udviz.paper` (the paper's published figures, as data). The dashboard
(:mod:`udviz.app`) and the CLI (:mod:`udviz.cli`) sit on top and only call these. See
``docs/architecture.md``.
"""

from udviz.design import UniformDesign, uniform_design
from udviz.problems import Problem, helicopter_pid, quadrotor_backstepping
from udviz.search import SearchResult, read_report
from udviz.space import Factor, ParameterSpace

__version__ = "0.1.0"

__all__ = [
    "Factor",
    "ParameterSpace",
    "Problem",
    "SearchResult",
    "UniformDesign",
    "__version__",
    "helicopter_pid",
    "quadrotor_backstepping",
    "read_report",
    "uniform_design",
]
