"""udviz: controller gains by uniform-design search.

The layers, lowest first: :mod:`udviz.design` (uniform design tables and discrepancies),
:mod:`udviz.space` (gain ranges and levels) and :mod:`udviz.metrics` (performance
indices), :mod:`udviz.plants`, :mod:`udviz.control` and :mod:`udviz.sim` (models, control
laws, the batched simulator), :mod:`udviz.problems` (what a search evaluates) and
:mod:`udviz.search` (UD search, sequential UD, baselines, background runs, reports),
then :mod:`udviz.viz` (3D replays with viser) and :mod:`udviz.paper` (the paper's published
figures, as data). The dashboard (:mod:`udviz.app`) and the CLI (:mod:`udviz.cli`) sit on
top and only call these.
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
