"""udviz: controller gains by uniform-design search.

The layers, lowest first: :mod:`udviz.design` (uniform design tables and discrepancies)
and :mod:`udviz.space` (gain ranges and levels).
"""

from udviz.design import UniformDesign, uniform_design
from udviz.space import Factor, ParameterSpace

__version__ = "0.1.0"

__all__ = ["Factor", "ParameterSpace", "UniformDesign", "__version__", "uniform_design"]
