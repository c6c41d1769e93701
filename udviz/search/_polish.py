"""Sequential UD's last phase: a least-change quadratic trust region from the best run.

The model interpolates the ``m`` runs of its set (``2 s + 1`` at most) by the quadratic
whose Hessian changes least, in the Frobenius norm, from the last model's (Powell 2004,
2006: the update of NEWUOA and COBYQA). Its step minimises the model over the box
trust region ``|u - best| <= radius`` cut to the unit cube (the box minimiser of
:mod:`udviz.search._quadratic`), one run a stage; the radius doubles after a step that
reached the box's edge and did what the model predicted (``rho >= 0.7``), halves after
one that fell short (``rho < 0.1``). A failed step while a run of the set lies more
than ``REPAIR`` (4) radii from the best halves nothing: the next run repairs the set
instead (Powell's geometry step: the farthest run is replaced by the point of the trust
region where its Lagrange function is largest in magnitude), since the model, not the
radius, may be at fault. Without it the radius shrank while runs from far back still
shaped the model, and on a 4-gain Rosenbrock valley one of three seeds stalled 0.03
above the minimum (4e-6 with the repair). A run that diverged or broke a constraint is
a failed step and stays out of the model.

References
----------
.. [1] M. J. D. Powell, "Least Frobenius norm updating of quadratic models that satisfy
   interpolation conditions", Mathematical Programming 100, 183-215, 2004.
.. [2] M. J. D. Powell, "The NEWUOA software for unconstrained optimization without
   derivatives", in Large-Scale Nonlinear Optimization, Springer, 255-297, 2006.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from udviz.search._quadratic import ITERATIONS, TOL, _minimize_box

__all__ = ["Polish", "least_change", "start_points"]

#: Radius below which the phase starts again from the best run, with half its first radius.
CONVERGED = 1e-9

#: After a failed step, the set is repaired (not the radius halved) while a run of it lies
#: beyond this many radii from the best.
REPAIR = 4.0


@njit(cache=True, error_model="numpy")
def least_change(S, f, H0):  # pragma: no cover - compiled
    """Gradient and Hessian of the least-change quadratic through the points ``S``.

    ``S`` (m, s): the points less the model's centre; ``f`` (m,): the values less the
    centre's value; ``H0`` (s, s): the last model's Hessian. The model ``g.x + x.H.x / 2``
    interpolates every point (the centre is one of them, with ``S`` 0 and ``f`` 0), with
    ``H = H0 + sum_k lambda_k s_k s_k^T`` and ``lambda`` solving Powell's KKT system
    ``[A 1 S; 1^T 0 0; S^T 0 0] [lambda; c; g] = [f - s.H0.s / 2; 0; 0]``,
    ``A_jk = (s_j.s_k)^2 / 2``: of all quadratics through the points, the one whose
    Hessian is nearest ``H0`` in the Frobenius norm. Least squares where the system is
    singular (points that do not determine it).
    """
    m, s = S.shape
    n = m + s + 1
    K = np.zeros((n, n))
    rhs = np.zeros(n)
    for j in range(m):
        for k in range(m):
            d = 0.0
            for i in range(s):
                d += S[j, i] * S[k, i]
            K[j, k] = 0.5 * d * d
        K[j, m] = 1.0
        K[m, j] = 1.0
        for i in range(s):
            K[j, m + 1 + i] = S[j, i]
            K[m + 1 + i, j] = S[j, i]
        q = 0.0
        for a in range(s):
            for b in range(s):
                q += S[j, a] * H0[a, b] * S[j, b]
        rhs[j] = f[j] - 0.5 * q
    ok = np.all(np.isfinite(K)) and np.all(np.isfinite(rhs))
    if not ok:
        return np.zeros(s), H0.copy(), False
    sol = np.linalg.lstsq(K, rhs)[0]
    H = H0.copy()
    for k in range(m):
        for a in range(s):
            for b in range(s):
                H[a, b] += sol[k] * S[k, a] * S[k, b]
    g = sol[m + 1:].copy()
    return g, H, bool(np.all(np.isfinite(g)) and np.all(np.isfinite(H)))


@njit(cache=True, error_model="numpy")
def _step(u, g, H, radius):  # pragma: no cover - compiled
    """The model's minimiser over the box ``|x - u| <= radius`` in the unit cube, its value."""
    s = u.shape[0]
    lo = np.empty(s)
    hi = np.empty(s)
    for i in range(s):
        lo[i] = (max(u[i] - radius, 0.0) - u[i]) / radius
        hi[i] = (min(u[i] + radius, 1.0) - u[i]) / radius
    z, value = _minimize_box(radius * g, radius * radius * H, lo, hi, ITERATIONS, TOL)
    x = np.empty(s)
    for i in range(s):
        x[i] = min(max(u[i] + radius * z[i], 0.0), 1.0)
    return x, value


def start_points(u: np.ndarray, radius: float) -> np.ndarray:
    """The ``2 s`` runs around ``u`` that start a model: two along each gain.

    ``u + radius e_i`` and ``u - radius e_i``; where one leaves the unit cube, the point
    twice as far on the other side instead (``radius`` is at most 1/4, so it fits).
    """
    s = len(u)
    P = np.repeat(u[None], 2 * s, axis=0)
    for i in range(s):
        up, down = u[i] + radius <= 1.0, u[i] - radius >= 0.0
        a = radius if up else -radius
        b = -radius if down else radius
        if a == b:
            b = 2 * a
        P[2 * i, i] += a
        P[2 * i + 1, i] += b
    return P


class Polish:
    """The phase's state: the interpolation set, the model's Hessian and the radius.

    Parameters
    ----------
    u, value : numpy.ndarray, float
        The best run (unit cube) and its cost.
    radius : float
        The first radius (a fraction of each range), at most 1/4.
    """

    def __init__(self, u: np.ndarray, value: float, radius: float) -> None:
        self.first_radius = radius
        self.restarts = 0
        self._reset(u, value, radius)

    def _reset(self, u: np.ndarray, value: float, radius: float) -> None:
        s = len(u)
        self.best, self.value, self.radius = u.copy(), float(value), radius
        self.Y, self.F = [u.copy()], [float(value)]
        self.H = np.zeros((s, s))
        self.predicted = np.nan  # the model's decrease for the step asked
        self.repair = False  # the next run improves the set's geometry, not the cost

    def restart(self) -> None:
        """Start again from the best run, with half the last start's radius."""
        self.restarts += 1
        self._reset(self.best, self.value, self.first_radius / 2**self.restarts)

    @property
    def need(self) -> int:
        """Runs the model still lacks (``2 s`` after a start, then 0)."""
        return 0 if len(self.Y) > 1 else 2 * len(self.best)

    def add(self, u: np.ndarray, value: float) -> None:
        """A run's result: kept in the set (and the best if it is) where it is finite."""
        if math.isfinite(value):
            self.Y.append(u.copy())
            self.F.append(float(value))
            if value < self.value:
                self.best, self.value = u.copy(), float(value)

    def propose(self) -> np.ndarray:
        """The next run (unit cube): a trust-region step, or the set's repair.

        The step minimises the model, updated first. The repair (asked by :meth:`told`
        after a failed step while a run of the set lies beyond ``REPAIR`` radii) takes
        that farthest run out and puts in its place the point of the trust region where
        its Lagrange function (the least-change quadratic that is 1 there and 0 at the
        set's other runs) is largest in magnitude: Powell's geometry step, which keeps
        the set able to determine a model instead of collapsing along a valley.
        """
        S = np.array(self.Y) - self.best
        f = np.array(self.F) - self.value
        if self.repair:
            t = int(np.argmax(self._distances()))
            e = np.zeros(len(f))
            e[t] = 1.0
            g, H, ok = least_change(S, e, np.zeros((len(self.best),) * 2))
            del self.Y[t], self.F[t]
            if ok:
                x_lo, v_lo = _step(self.best, g, H, self.radius)
                x_hi, v_hi = _step(self.best, -g, -H, self.radius)
                return x_lo if -v_lo >= -v_hi else x_hi
            self.repair = False  # no Lagrange function: a step after all
        g, H, ok = least_change(S, f, self.H)
        if ok:
            self.H = H
        else:
            g = np.zeros(len(self.best))
        x, value = _step(self.best, g, self.H, self.radius)
        self.predicted = -value
        return x

    def told(self, u: np.ndarray, value: float) -> None:
        """The step's result: move, grow or :meth:`shrink`; the farthest run leaves a full set."""
        if self.repair:  # a repair run: joins the set, the radius stays
            self.repair = False
            self.add(u, value)
            return
        step = np.abs(u - self.best).max()
        ok = math.isfinite(value) and self.predicted > 0
        rho = (self.value - value) / self.predicted if ok else -1.0
        self.add(u, value)
        d = self._distances()
        if len(d) > 2 * len(self.best) + 1:
            far = int(np.argmax(d))
            del self.Y[far], self.F[far]
            d = np.delete(d, far)
        if rho >= 0.7 and step >= 0.9 * self.radius:
            self.radius = min(2 * self.radius, 0.25)
        elif rho < 0.1:
            if d.max() > REPAIR * self.radius:
                self.repair = True  # the model may be at fault: mend the set first
            else:
                self.shrink()

    def _distances(self) -> np.ndarray:
        """Each run of the set's distance from the best (max-norm), in the set's order."""
        return np.abs(np.array(self.Y) - self.best).max(axis=1)

    def shrink(self) -> None:
        """Halve the radius (a failed step, or runs repeated); :meth:`restart` once converged."""
        self.radius /= 2
        if self.radius < CONVERGED:
            self.restart()
