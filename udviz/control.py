"""Control laws for the batched simulator: PID and quadrotor backstepping.

PID follows the paper's equations 12-13, backstepping its equations 16-21.

Both are written as closed-loop right-hand sides: given the time, the closed-loop state
(plant states followed by the controller's own states), the gains and the settings, they
write the state derivative and the plant inputs. Settings are float arrays built by
:func:`pid_settings` and :func:`backstepping_settings`, which document each entry.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from udviz._validation import check_bool, check_interval, check_limit, check_real
from udviz.plants import helicopter_plant, quadrotor_plant

__all__ = ["backstepping_settings", "pid_settings"]

# ---------------------------------------------------------------- helicopter PID

#: Closed-loop state of the helicopter with PID: plant (4), integrals of the two errors,
#: and the two derivative-filter states.
HELI_STATES = 8


def pid_settings(*, r_ele: float = 0.4, r_pit: float = 0.02, derivative_filter: float = 0.0,
                 u1_limits: tuple[float, float] = (-math.inf, math.inf),
                 u2_limits: tuple[float, float] = (-math.inf, math.inf),
                 motor_limit: float = math.inf, anti_windup: bool = True) -> np.ndarray:
    """Settings of the helicopter's two PID loops (elevation ``u1``, pitch ``u2``).

    Each loop is ``u = kp e + ki int e dt + D`` with ``e = r - y``. With a constant
    reference ``de/dt = -dy/dt``, so the derivative acts on the measured rate,
    ``D = -kd dy/dt`` (no kick at t = 0). With ``derivative_filter = N > 0`` it is filtered,
    ``D = -kd N (y - w)``, ``dw/dt = N (y - w)``, ``w(0) = y(0)`` (the transfer function
    ``kd N s / (s + N)`` on the measurement).

    Parameters
    ----------
    r_ele, r_pit : float
        Constant references, rad (paper: 0.4 and 0.02 from t = 0).
    derivative_filter : float
        Filter bandwidth N in rad/s; 0 (default) for the unfiltered derivative.
    u1_limits, u2_limits : (float, float)
        Output limits of each loop, V (default none).
    motor_limit : float
        Limit on each motor voltage ``|Vf|, |Vb|``, V (default none, as in the paper).
    anti_windup : bool
        With limits: hold an integrator while its loop is saturated and the error would
        drive it further (conditional integration).

    Returns
    -------
    numpy.ndarray
        ``[r_ele, r_pit, N, u1_min, u1_max, u2_min, u2_max, motor_limit, anti_windup]``.

    Raises
    ------
    ValueError
        If a reference or the filter bandwidth is not a finite real number (the
        bandwidth >= 0), a pair of limits is not real numbers with low < high (ends may be
        infinite), ``motor_limit`` is not a real number > 0 (inf for none) or
        ``anti_windup`` is not a bool. Wrong types raise ValueError too.
    """
    r_ele = check_real("r_ele", r_ele)
    r_pit = check_real("r_pit", r_pit)
    derivative_filter = check_real("derivative_filter", derivative_filter)
    if derivative_filter < 0:
        raise ValueError(f"derivative_filter must be >= 0 (0 for none), got "
                         f"{derivative_filter}")
    u1 = check_interval("u1_limits", u1_limits)
    u2 = check_interval("u2_limits", u2_limits)
    motor_limit = check_limit("motor_limit", motor_limit)
    anti_windup = check_bool("anti_windup", anti_windup)
    return np.array([r_ele, r_pit, derivative_filter, *u1, *u2, motor_limit,
                     float(anti_windup)], dtype=np.float64)


@njit(cache=True, error_model="numpy")
def _clip(v, lo, hi):  # pragma: no cover - compiled
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True, error_model="numpy")
def _pid_loop(e, y, rate, integ, w, kp, kd, ki, N, lo, hi, aw):  # pragma: no cover
    """One PID loop: returns (u, d integral/dt, d filter/dt)."""
    if N > 0.0:
        d = -kd * N * (y - w)
        dw = N * (y - w)
    else:
        d = -kd * rate
        dw = 0.0
    u = kp * e + ki * integ + d
    uc = _clip(u, lo, hi)
    de = e
    if aw > 0.0 and ((uc >= hi and e > 0.0) or (uc <= lo and e < 0.0)):
        de = 0.0
    return uc, de, dw


@njit(cache=True, error_model="numpy")
def helicopter_pid_closed_loop(t, x, K, p, pm, c, dx, u):  # pragma: no cover - compiled
    """Closed loop: ``K = (k_ele_p, k_ele_d, k_ele_i, k_pit_p, k_pit_d, k_pit_i)``.

    ``p`` are the plant's parameters; PID uses no model, so ``pm`` is not read.
    """
    r_e, r_p, N = c[0], c[1], c[2]
    u1, die, dwe = _pid_loop(r_e - x[0], x[0], x[1], x[4], x[6], K[0], K[1], K[2], N,
                             c[3], c[4], c[8])
    u2, dip, dwp = _pid_loop(r_p - x[2], x[2], x[3], x[5], x[7], K[3], K[4], K[5], N,
                             c[5], c[6], c[8])
    vmax = c[7]
    if vmax < math.inf:
        vf = _clip(0.5 * (u1 + u2), -vmax, vmax)
        vb = _clip(0.5 * (u1 - u2), -vmax, vmax)
        u1, u2 = vf + vb, vf - vb
    helicopter_plant(x, u1, u2, p, dx)
    dx[4] = die
    dx[5] = dip
    dx[6] = dwe
    dx[7] = dwp
    u[0] = u1
    u[1] = u2


@njit(cache=True, error_model="numpy")
def helicopter_outputs(t, x, c, y, r):  # pragma: no cover - compiled
    """Outputs (elevation, pitch) and their references."""
    y[0] = x[0]
    y[1] = x[2]
    r[0] = c[0]
    r[1] = c[1]


# ---------------------------------------------------------------- quadrotor backstepping

#: Closed-loop state of the quadrotor: plant (12) and the command filters of the desired
#: roll and pitch (value and rate each).
QUAD_STATES = 16


def backstepping_settings(*, radius: float = 0.5, period: float = 50.0, climb: float = 1 / 6,
                          filter_bandwidth: float = 20.0, filter_damping: float = 1.0,
                          thrust_limit: float = math.inf,
                          torque_limit: float = math.inf) -> np.ndarray:
    """Settings of the quadrotor's backstepping law and its reference trajectory.

    References (the paper's): ``x_d = radius sin(2 pi t / period)``,
    ``y_d = radius cos(2 pi t / period)``, ``z_d = climb t``, ``psi_d = 0``.

    The desired roll and pitch come from equations 20-21 and their derivatives are not
    given by the paper. udviz passes each through a second-order command filter,
    ``d2 p = wf^2 (a_d - p) - 2 zeta wf dp``, and uses the filtered ``p`` as the angle
    reference with its exact derivatives ``dp`` and ``d2 p`` (command-filtered
    backstepping); the filter starts at the desired angle of the initial state, at rest.

    Parameters
    ----------
    radius, period, climb : float
        Reference circle radius (m), period (s) and climb rate (m/s).
    filter_bandwidth, filter_damping : float
        ``wf`` (rad/s) and ``zeta`` of the command filters.
    thrust_limit : float
        Upper limit on ``U1`` (N), default none; ``U1`` is always >= 0.
    torque_limit : float
        Limit on ``|U2|, |U3|, |U4|``, default none.

    Returns
    -------
    numpy.ndarray
        ``[radius, period, climb, wf, zeta, thrust_limit, torque_limit]``.

    Raises
    ------
    ValueError
        If a value is not a finite real number (period, bandwidth and damping > 0) or a
        limit is not a real number > 0 (inf for none). Wrong types raise ValueError too.
    """
    radius = check_real("radius", radius)
    period = check_real("period", period, positive=True)
    climb = check_real("climb", climb)
    filter_bandwidth = check_real("filter_bandwidth", filter_bandwidth, positive=True)
    filter_damping = check_real("filter_damping", filter_damping, positive=True)
    thrust_limit = check_limit("thrust_limit", thrust_limit)
    torque_limit = check_limit("torque_limit", torque_limit)
    return np.array([radius, period, climb, filter_bandwidth, filter_damping, thrust_limit,
                     torque_limit], dtype=np.float64)


@njit(cache=True, error_model="numpy")
def _position_refs(t, c):  # pragma: no cover - compiled
    """(x_d, dx_d, d2x_d), (y_d, ...), (z_d, ...) at time t."""
    w = 2.0 * math.pi / c[1]
    a = c[0]
    s, co = math.sin(w * t), math.cos(w * t)
    return ((a * s, a * w * co, -a * w * w * s),
            (a * co, -a * w * s, -a * w * w * co),
            (c[2] * t, c[2], 0.0))


@njit(cache=True, error_model="numpy")
def _backstep(a, da, ad, dad, ddad, ka, kb):  # pragma: no cover - compiled
    """One backstepping pair on a double integrator: returns ``-kb z2 + d chi_d - z1``.

    ``z1 = a - a_d``, virtual control ``chi_d = -ka z1 + d a_d``, ``z2 = da - chi_d``.
    """
    z1 = a - ad
    z2 = da - (-ka * z1 + dad)
    dchi_d = -ka * (da - dad) + ddad
    return -kb * z2 + dchi_d - z1


@njit(cache=True, error_model="numpy")
def _translational(x, K, pm, refs):  # pragma: no cover - compiled
    """U_x, U_y, U_z: backstepping on m d2(x, y, z) = (U_x, U_y, U_z - m g), model ``pm``."""
    m, g = pm[0], pm[5]
    rx, ry, rz = refs
    Ux = m * _backstep(x[6], x[7], rx[0], rx[1], rx[2], K[6], K[7])
    Uy = m * _backstep(x[8], x[9], ry[0], ry[1], ry[2], K[8], K[9])
    Uz = m * (_backstep(x[10], x[11], rz[0], rz[1], rz[2], K[10], K[11]) + g)
    return Ux, Uy, Uz


@njit(cache=True, error_model="numpy")
def _desired_angles(Ux, Uy, Uz):  # pragma: no cover - compiled
    """U1 and the desired roll and pitch (eqs. 19-21) for psi_d = 0."""
    U1 = math.sqrt(Ux * Ux + Uy * Uy + Uz * Uz)
    arg = -Uy / U1 if U1 > 0.0 else 0.0
    arg = _clip(arg, -1.0, 1.0)
    return U1, math.asin(arg), math.atan2(Ux, Uz)


@njit(cache=True, error_model="numpy")
def quadrotor_backstepping_closed_loop(t, x, K, p, pm, c, dx, u):  # pragma: no cover
    """Closed loop with gains ``K = (k1..k12)``.

    Pairs: (phi k1, k2), (theta k3, k4), (psi k5, k6), (x k7, k8), (y k9, k10), (z k11, k12).
    The law cancels the model ``pm`` (mass, arm, inertias, gravity); the plant has ``p``.
    """
    l, Ix, Iy, Iz = pm[1], pm[2], pm[3], pm[4]
    Ux, Uy, Uz = _translational(x, K, pm, _position_refs(t, c))
    U1, phi_d, theta_d = _desired_angles(Ux, Uy, Uz)
    U1 = _clip(U1, 0.0, c[5])
    wf, zf = c[3], c[4]
    # Command filters: (p, dp) for phi_d in x[12:14], theta_d in x[14:16].
    dd_phi = wf * wf * (phi_d - x[12]) - 2.0 * zf * wf * x[13]
    dd_th = wf * wf * (theta_d - x[14]) - 2.0 * zf * wf * x[15]
    # Attitude backstepping (eq. 21): U = (-k_i z_i - f + d chi_id - z_{i-1}) / g.
    dphi, dth, dpsi = x[1], x[3], x[5]
    f_phi = dth * dpsi * (Iy - Iz) / Ix
    f_th = dphi * dpsi * (Iz - Ix) / Iy
    f_psi = dphi * dth * (Ix - Iy) / Iz
    lim = c[6]
    u[0] = U1
    u[1] = _clip((_backstep(x[0], dphi, x[12], x[13], dd_phi, K[0], K[1]) - f_phi)
                 * Ix / l, -lim, lim)
    u[2] = _clip((_backstep(x[2], dth, x[14], x[15], dd_th, K[2], K[3]) - f_th)
                 * Iy / l, -lim, lim)
    u[3] = _clip((_backstep(x[4], dpsi, 0.0, 0.0, 0.0, K[4], K[5]) - f_psi) * Iz, -lim, lim)
    quadrotor_plant(x, U1, u[1], u[2], u[3], p, dx)
    dx[12] = x[13]
    dx[13] = dd_phi
    dx[14] = x[15]
    dx[15] = dd_th


@njit(cache=True, error_model="numpy")
def quadrotor_init(t, x, K, pm, c):  # pragma: no cover - compiled
    """Start both command filters at the desired angles of the state ``x``, at rest."""
    Ux, Uy, Uz = _translational(x, K, pm, _position_refs(t, c))
    _, phi_d, theta_d = _desired_angles(Ux, Uy, Uz)
    x[12] = phi_d
    x[13] = 0.0
    x[14] = theta_d
    x[15] = 0.0


@njit(cache=True, error_model="numpy")
def quadrotor_outputs(t, x, c, y, r):  # pragma: no cover - compiled
    """Outputs (phi, theta, psi, x, y, z) and references (filtered phi_d, theta_d, 0, ...)."""
    rx, ry, rz = _position_refs(t, c)
    for j in range(6):
        y[j] = x[2 * j]
    r[0] = x[12]
    r[1] = x[14]
    r[2] = 0.0
    r[3] = rx[0]
    r[4] = ry[0]
    r[5] = rz[0]
