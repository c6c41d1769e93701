"""Uniform designs: GLP tables, discrepancies, level-swap optimisation, stored tables."""

from udviz.design.core import MAX_RUNS, METHODS, UniformDesign, max_factors, uniform_design
from udviz.design.discrepancy import cd2, cd2_squared, md2, md2_squared, wd2, wd2_squared
from udviz.design.glp import admissible_generators, glp_table

__all__ = [
    "MAX_RUNS",
    "METHODS",
    "UniformDesign",
    "admissible_generators",
    "cd2",
    "cd2_squared",
    "glp_table",
    "max_factors",
    "md2",
    "md2_squared",
    "uniform_design",
    "wd2",
    "wd2_squared",
]
