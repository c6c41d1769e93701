"""Plant models: the 3-DOF helicopter and the 6-DOF quadrotor of the paper's examples.

Each plant is a frozen dataclass of parameters with ``as_array()`` for the compiled
kernels, and a compiled right-hand side ``*_plant(x, u, p, dx)`` that writes the state
derivative into ``dx``. The equations, with the paper's errata corrected as udviz's notes
choose, are in the docstrings; every choice is a default a user can change.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields

import numpy as np
from numba import njit

from udviz._validation import check_real

__all__ = ["HelicopterParams", "QuadrotorParams", "helicopter_plant", "quadrotor_plant"]


class _Params:
    def __post_init__(self) -> None:
        for f in fields(self):
            check_real(f"{type(self).__name__}.{f.name}", getattr(self, f.name), positive=True)

    def as_array(self) -> np.ndarray:
        """The parameters in field order, as float64 (what the kernels read)."""
        return np.array(astuple(self), dtype=np.float64)


@dataclass(frozen=True)
class HelicopterParams(_Params):
    """The 3-DOF lab helicopter (Quanser), the paper's Table 1.

    States ``x = (alpha, d alpha/dt, beta, d beta/dt)``: elevation and pitch in rad and
    rad/s. Inputs ``u1 = Vf + Vb`` and ``u2 = Vf - Vb`` (V, front and back motor voltages)::

        d2 alpha = (Kf La cos(beta) u1 - m g La cos(alpha)) / Je
        d2 beta  = Kf Lh u2 / Jp

    The paper's equation 11 drops ``Je`` and ``Jp``; its equations 9-10 have them, and only
    the divided form reproduces its results (0.84 % pitch overshoot with the case-1 gains,
    about 60 % without ``1/Jp``), so udviz divides. Its ``x4 = beta double-dot`` is read as
    the pitch rate.

    Attributes
    ----------
    Kf : float
        Propeller force constant, N/V.
    La : float
        Distance from the pivot to the motors, m.
    Je : float
        Moment of inertia about the elevation axis, kg m^2.
    Jp : float
        Moment of inertia about the pitch axis, kg m^2.
    g : float
        Gravity, m/s^2 (the paper uses 9.8).
    m : float
        Effective mass, kg.
    Lh : float
        Distance from the pitch axis to each motor, m.
    """

    Kf: float = 0.1188
    La: float = 0.660
    Je: float = 1.034
    Jp: float = 0.045
    g: float = 9.8
    m: float = 0.094
    Lh: float = 0.178

    def hover_voltage(self, alpha: float) -> float:
        """``u1`` (V) that holds elevation ``alpha`` (rad) at level pitch: m g cos(alpha) / Kf."""
        return self.m * self.g * math.cos(alpha) / self.Kf


@dataclass(frozen=True)
class QuadrotorParams(_Params):
    """A quadrotor, the paper's equation 15 with its typos corrected.

    States ``(phi, dphi, theta, dtheta, psi, dpsi, x, dx, y, dy, z, dz)`` (rad, rad/s, m,
    m/s); inputs ``U1`` (total thrust, N) and ``U2, U3, U4`` (roll, pitch and yaw
    actuation; roll and pitch in N, scaled by the arm ``l``; yaw in N m)::

        d2 phi   = dtheta dpsi (Iy - Iz) / Ix + l U2 / Ix
        d2 theta = dphi dpsi (Iz - Ix) / Iy + l U3 / Iy       (paper: l / Ix)
        d2 psi   = dphi dtheta (Ix - Iy) / Iz + U4 / Iz       (paper: l / Ix)
        d2 x = U1 (cos psi sin theta cos phi + sin psi sin phi) / m
        d2 y = U1 (sin psi sin theta cos phi - cos psi sin phi) / m
        d2 z = U1 cos theta cos phi / m - g                   (paper: cos psi cos phi)

    The paper calls phi pitch and theta roll; udviz uses the usual names (phi roll, theta
    pitch) and keeps the equations. The paper gives no parameters: the defaults are the
    OS4 quadrotor as commonly quoted from Bouabdallah and Siegwart (2005), not checked
    against that article.

    Attributes
    ----------
    m : float
        Mass, kg.
    l : float
        Distance from the centre of mass to each rotor, m.
    Ix, Iy, Iz : float
        Moments of inertia, kg m^2.
    g : float
        Gravity, m/s^2.
    """

    m: float = 0.52
    l: float = 0.232
    Ix: float = 6.228e-3
    Iy: float = 6.228e-3
    Iz: float = 1.121e-2
    g: float = 9.81


@njit(cache=True, error_model="numpy")
def helicopter_plant(x, u1, u2, p, dx):  # pragma: no cover - compiled
    """Write d/dt of ``x[0:4]`` into ``dx[0:4]``; ``p`` is ``HelicopterParams.as_array()``."""
    Kf, La, Je, Jp, g, m, Lh = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    dx[0] = x[1]
    dx[1] = (Kf * La * math.cos(x[2]) * u1 - m * g * La * math.cos(x[0])) / Je
    dx[2] = x[3]
    dx[3] = Kf * Lh * u2 / Jp


@njit(cache=True, error_model="numpy")
def quadrotor_plant(x, U1, U2, U3, U4, p, dx):  # pragma: no cover - compiled
    """Write d/dt of ``x[0:12]`` into ``dx[0:12]``; ``p`` is ``QuadrotorParams.as_array()``."""
    m, l, Ix, Iy, Iz, g = p[0], p[1], p[2], p[3], p[4], p[5]
    phi, dphi, th, dth, psi, dpsi = x[0], x[1], x[2], x[3], x[4], x[5]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(th), math.sin(th)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    dx[0] = dphi
    dx[1] = dth * dpsi * (Iy - Iz) / Ix + l * U2 / Ix
    dx[2] = dth
    dx[3] = dphi * dpsi * (Iz - Ix) / Iy + l * U3 / Iy
    dx[4] = dpsi
    dx[5] = dphi * dth * (Ix - Iy) / Iz + U4 / Iz
    dx[6] = x[7]
    dx[7] = U1 * (cpsi * sth * cphi + spsi * sphi) / m
    dx[8] = x[9]
    dx[9] = U1 * (spsi * sth * cphi - cpsi * sphi) / m
    dx[10] = x[11]
    dx[11] = U1 * cth * cphi / m - g
