"""scipy's COBYQA (Powell's derivative-free trust-region method) behind the ask/tell protocol.

``scipy.optimize.minimize(method="COBYQA")`` runs in a helper thread, one run a batch
(:class:`udviz.search._local.LocalScipy`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import minimize

from udviz._validation import check_real
from udviz.search._local import LocalScipy

__all__ = ["COBYQA"]


class COBYQA(LocalScipy):
    """COBYQA, scipy's derivative-free trust-region method, in the unit cube.

    scipy's ``minimize(method="COBYQA")`` (Ragonneau and Zhang's method after Powell:
    a quadratic model interpolating ``2 s + 1`` runs, its Hessian updated by the least
    Frobenius-norm change, one trust-region step a run) with ``bounds`` ``[0, 1]`` per
    gain (it never evaluates outside them), ``maxfev`` the runs left and scipy's default
    trust-region radii: ``initial_tr_radius`` 1 (the whole cube) and ``final_tr_radius``
    ``1e-6``. It starts near the centre of the box, ``x0 = 0.5 + 0.05 (u - 0.5)`` with
    ``u`` uniform from ``numpy.random.default_rng(seed)`` (the seed's only use). With the
    default radius the first steps dwarf that offset, so seeds mostly take the same path.

    COBYQA evaluates one point at a time, so each run is a batch of one and the stage is
    the restart: 1 for the first call, ``k + 1`` after ``k`` restarts. If scipy stops
    before the budget is spent (its radius fell to ``final_radius``: a local minimum),
    it restarts from the best point so far with the starting radius ``radius / 2**k`` at
    restart ``k``, so that the runs it would leave unspent search near the minimum
    again, wider first; once that radius would be below ``final_radius`` the search ends,
    with the budget not all spent.

    Diverged runs are told ``1e30`` and runs breaking a constraint
    ``1e15 (1 + violation) + cost``, as for Nelder-Mead; the report keeps the real
    costs. (COBYQA's own constraint handling needs the constraints as functions of the
    gains, which a simulation gives only with the cost.)

    Parameters
    ----------
    radius : float
        Starting trust-region radius in the unit cube, in (0, 1]; default 1.0 (scipy's
        ``initial_tr_radius``).
    final_radius : float
        Radius at which scipy stops, in (0, ``radius``]; default 1e-6 (scipy's
        ``final_tr_radius``).

    References
    ----------
    T. M. Ragonneau, "Model-Based Derivative-Free Optimization Methods and Software",
    PhD thesis, The Hong Kong Polytechnic University, 2022.

    M. J. D. Powell, "The NEWUOA software for unconstrained optimization without
    derivatives", in Large-Scale Nonlinear Optimization, Springer, 255-297, 2006.
    """

    name = "cobyqa"
    label = "COBYQA (scipy)"
    size = "budget"

    _thread_name = "udviz-cobyqa"

    def __init__(self, *, radius: float = 1.0, final_radius: float = 1e-6) -> None:
        super().__init__()
        self.radius = check_real("radius", radius, positive=True)
        if self.radius > 1:
            raise ValueError(f"radius must be in (0, 1], got {self.radius}")
        self.final_radius = check_real("final_radius", final_radius, positive=True)
        if self.final_radius > self.radius:
            raise ValueError(f"final_radius must be in (0, radius] = (0, {self.radius}], "
                             f"got {self.final_radius}")

    def _minimize(self, x0: np.ndarray, restart: int) -> bool:
        radius = self.radius / 2**restart
        if radius < self.final_radius:
            return False
        minimize(self._objective, x0, method="COBYQA", bounds=[(0.0, 1.0)] * self.space.s,
                 options={"maxfev": self.total - self._evals, "initial_tr_radius": radius,
                          "final_tr_radius": self.final_radius})
        return True

    def info(self) -> dict[str, Any]:
        """``radius``, ``final_radius`` and ``restarts`` (of the runs evaluated)."""
        return {"radius": self.radius, "final_radius": self.final_radius, **super().info()}
