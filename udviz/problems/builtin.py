"""The paper's two examples as Problems on the compiled simulator.

Each factory states its problem's facts once: gains with ranges and units, outputs and
inputs with units, the default horizon and step, the plant parameters and the 3D machine
that draws it. The registry (:mod:`udviz.problems.registry`) reads them from a default
instance; nothing else repeats them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from udviz._validation import check_steps
from udviz.control import backstepping_settings, pid_settings
from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.problems.base import Problem, Signal, _CostSpec, compiled_problem
from udviz.space import Factor, ParameterSpace

__all__ = ["BEST_KNOWN", "HELICOPTER_GAINS", "QUADROTOR_GAINS", "helicopter_pid",
           "quadrotor_backstepping"]

#: Best known cost and gains of the two problems at their defaults (``helicopter_pid()``
#: and ``quadrotor_backstepping()``): the best of long CMA-ES restarts, about 15,000 and
#: 30,000 runs (``benchmarks/bench_search.py --refresh-best`` finds them again and stores
#: them in ``benchmarks/best_known.json``). Gains are rounded to 10 digits; on a bound
#: they are the bound. The helicopter's has k_ele_p and k_pit_p on their upper bound and
#: k_pit_i on its lower one: its optimum may lie beyond the default ranges. The
#: quadrotor's cost hardly depends on k5 and k6 (the yaw loop, whose reference is 0).
BEST_KNOWN: dict[str, tuple[float, dict[str, float]]] = {
    "helicopter": (0.7088215504, {
        "k_ele_p": 60.0, "k_ele_d": 41.25188756, "k_ele_i": 20.5267865, "k_pit_p": 60.0,
        "k_pit_d": 16.96753107, "k_pit_i": 0.0}),
    "quadrotor": (0.00433639686, {
        "k1": 25.0, "k2": 25.0, "k3": 25.0, "k4": 25.0, "k5": 1.872658653,
        "k6": 23.4658383, "k7": 3.672168052, "k8": 11.30038127, "k9": 12.82013313,
        "k10": 6.353578115, "k11": 25.0, "k12": 25.0}),
}


def _check_rate(name: str, rate: float, dt: float, limit: float) -> None:
    """Refuse a filter whose bandwidth (rad/s) times the step exceeds what RK4 handles."""
    if rate * dt > limit:
        raise ValueError(f"{name} = {rate} rad/s is too fast for dt = {dt} s (RK4 needs "
                         f"{name} * dt <= {limit:g}); lower it or the step")


def _check_params(params: object, cls: type) -> object:
    """``params``, or the default ``cls()`` for None, after checking its type."""
    if params is None:
        return cls()
    if type(params) is not cls:
        raise ValueError(f"params must be {cls.__name__} (or None for the defaults), got "
                         f"{params!r} ({type(params).__name__})")
    return params


#: The helicopter's gains with their default ranges and units, in ``K``'s column order.
HELICOPTER_GAINS = ParameterSpace([
    Factor("k_ele_p", 0.0, 60.0, "V/rad"), Factor("k_ele_d", 0.0, 60.0, "V s/rad"),
    Factor("k_ele_i", 0.0, 30.0, "V/(rad s)"), Factor("k_pit_p", 0.0, 60.0, "V/rad"),
    Factor("k_pit_d", 0.0, 60.0, "V s/rad"), Factor("k_pit_i", 0.0, 6.0, "V/(rad s)"),
])
_HELI_INPUTS = (Signal("u1", "V"), Signal("u2", "V"))


def helicopter_pid(*, ranges: Mapping[str, Sequence[float]] | None = None,
                   horizon: float = 20.0, dt: float = 0.01, index: str = "itae",
                   weights: Mapping[str, float] | None = None, r_ele: float = 0.4,
                   r_pit: float = 0.02, params: HelicopterParams | None = None,
                   derivative_filter: float = 0.0, motor_limit: float = math.inf,
                   u1_limits: tuple[float, float] = (-math.inf, math.inf),
                   u2_limits: tuple[float, float] = (-math.inf, math.inf),
                   anti_windup: bool = True, strict: bool = True) -> Problem:
    """The paper's Example 1: PID on the 3-DOF helicopter's elevation and pitch.

    Gains, in ``K``'s column order: ``k_ele_p, k_ele_d, k_ele_i, k_pit_p, k_pit_d,
    k_pit_i``. Default ranges: [0, 60] for the proportional and derivative gains,
    ``k_ele_i`` in [0, 30] and ``k_pit_i`` in [0, 6]: the paper's Table 2 swaps the two
    integral ranges (its Table 3 gains lie on the grid of these ranges, not of its own).

    The helicopter starts at rest at 0; references are constant from t = 0 (0.4 rad
    elevation, 0.02 rad pitch). The paper gives neither horizon nor time step: udviz
    simulates 20 s with RK4 at 0.01 s. Default cost: ``ITAE_ele / 0.4 + ITAE_pit / 0.02``
    (each axis's index divided by its step; a plain sum is ruled by elevation and lets
    gains with 75 % pitch overshoot win). The paper's ITAE figures are about 100 times the
    SI integral (a sum over 0.01 s samples without the dt): compare rankings, not values.

    Parameters
    ----------
    ranges : mapping gain -> (low, high), optional
        Ranges replacing the defaults.
    horizon, dt : float
        Simulated time and RK4 step, s.
    index : {"ise", "iae", "itae", "itse", "overshoot"}
        Index summed (weighted) over the two axes for the cost.
    weights : mapping {"ele", "pit"} -> float, optional
        Weights of the axes (default 1 / step size for the integral indices, 1 for
        overshoot).
    r_ele, r_pit : float
        Step references, rad.
    params : HelicopterParams, optional
        Plant parameters (default: the paper's Table 1).
    derivative_filter, motor_limit, u1_limits, u2_limits, anti_windup
        PID options, see :func:`udviz.control.pid_settings` (all off by default).
    strict : bool
        Refuse gains outside the ranges.

    Returns
    -------
    Problem

    Raises
    ------
    ValueError
        For any argument of the wrong type or value (each message names it): e.g. a
        non-bool ``anti_windup`` or ``strict``, ``params`` that are not
        HelicopterParams, ranges that are not a mapping of pairs, or a horizon of more
        than :data:`udviz._validation.MAX_STEPS` steps.
    """
    horizon, dt, _ = check_steps(horizon, dt)
    settings = pid_settings(r_ele=r_ele, r_pit=r_pit, derivative_filter=derivative_filter,
                            u1_limits=u1_limits, u2_limits=u2_limits,
                            motor_limit=motor_limit, anti_windup=anti_windup)
    _check_rate("derivative_filter", derivative_filter, dt, 2.0)
    params = _check_params(params, HelicopterParams)
    space = HELICOPTER_GAINS.with_ranges(ranges)
    if index == "overshoot" and 0.0 in (float(r_ele), float(r_pit)):
        raise ValueError(f"index 'overshoot' needs non-zero steps, got r_ele={r_ele}, "
                         f"r_pit={r_pit}")
    default_w = ({"ele": 1.0, "pit": 1.0} if index == "overshoot"
                 else {"ele": 1.0 / abs(r_ele) if r_ele else 1.0,
                       "pit": 1.0 / abs(r_pit) if r_pit else 1.0})
    outputs = (Signal("ele", "rad", step=True), Signal("pit", "rad", step=True))
    spec = _CostSpec.make(outputs, index, weights, default_w)
    x0 = np.zeros(8)
    bounds = np.array([10.0, 100.0, 10.0, 100.0, 1e4, 1e4, 10.0, 10.0])
    options = {"problem": "helicopter", "horizon": horizon, "dt": dt, "index": index,
               "weights": spec.weights, "r_ele": r_ele, "r_pit": r_pit,
               "derivative_filter": derivative_filter, "motor_limit": motor_limit,
               "u1_limits": list(u1_limits), "u2_limits": list(u2_limits),
               "anti_windup": anti_windup, "params": params.__dict__}
    return compiled_problem("helicopter", "helicopter_pid", space, params, settings, x0,
                            bounds, spec, dt=dt, horizon=horizon, inputs=_HELI_INPUTS,
                            strict=strict, options=options, machine="helicopter")


#: The quadrotor's gains with their default ranges (the paper gives none).
QUADROTOR_GAINS = ParameterSpace([Factor(f"k{i}", 0.5, 25.0) for i in range(1, 13)])
_QUAD_OUTPUTS = (Signal("phi", "rad"), Signal("theta", "rad"), Signal("psi", "rad"),
                 Signal("x", "m"), Signal("y", "m"), Signal("z", "m"))
_QUAD_INPUTS = (Signal("U1", "N"), Signal("U2", "N"), Signal("U3", "N"), Signal("U4", "N m"))


def quadrotor_backstepping(*, ranges: Mapping[str, Sequence[float]] | None = None,
                           horizon: float = 50.0, dt: float = 0.005, index: str = "itae",
                           weights: Mapping[str, float] | None = None,
                           params: QuadrotorParams | None = None, radius: float = 0.5,
                           period: float = 50.0, climb: float = 1 / 6,
                           filter_bandwidth: float = 20.0, filter_damping: float = 1.0,
                           thrust_limit: float = math.inf, torque_limit: float = math.inf,
                           strict: bool = True) -> Problem:
    """The paper's Example 2: backstepping with 12 gains on a quadrotor.

    Gains ``k1..k12`` pair up as (phi: k1, k2), (theta: k3, k4), (psi: k5, k6),
    (x: k7, k8), (y: k9, k10), (z: k11, k12); the paper gives no ranges, udviz's default
    is [0.5, 25] for each. References: a climbing circle ``x_d = 0.5 sin(pi t / 25)``,
    ``y_d = 0.5 cos(pi t / 25)``, ``z_d = t / 6``, ``psi_d = 0``. The paper does not give
    the initial state: udviz starts at rest on the reference, (x, y, z) = (0, 0.5, 0), level.
    Default horizon 50 s, RK4 at 0.005 s (at 0.01 s the attitude loops with gains near 25
    put ITAE off the exact integral by up to 0.3 %; at 0.005 s by under 0.05 %). Default
    cost: the sum of the ITAE of the six tracking errors (phi and theta against their
    command-filtered desired values, see :func:`udviz.control.backstepping_settings`).

    Parameters
    ----------
    ranges : mapping gain -> (low, high), optional
        Ranges replacing the defaults.
    horizon, dt : float
        Simulated time and RK4 step, s.
    index : {"ise", "iae", "itae", "itse"}
        Index summed over the six outputs.
    weights : mapping output -> float, optional
        Weights of ``phi, theta, psi, x, y, z`` (default 1).
    params : QuadrotorParams, optional
        Plant parameters (default OS4).
    radius, period, climb, filter_bandwidth, filter_damping, thrust_limit, torque_limit
        See :func:`udviz.control.backstepping_settings`.
    strict : bool
        Refuse gains outside the ranges.

    Returns
    -------
    Problem

    Raises
    ------
    ValueError
        For any argument of the wrong type or value (each message names it), as for
        :func:`helicopter_pid`; ``params`` must be QuadrotorParams.
    """
    horizon, dt, _ = check_steps(horizon, dt)
    settings = backstepping_settings(radius=radius, period=period, climb=climb,
                                     filter_bandwidth=filter_bandwidth,
                                     filter_damping=filter_damping,
                                     thrust_limit=thrust_limit, torque_limit=torque_limit)
    _check_rate("filter_bandwidth", filter_bandwidth, dt, 1.0)
    params = _check_params(params, QuadrotorParams)
    space = QUADROTOR_GAINS.with_ranges(ranges)
    spec = _CostSpec.make(_QUAD_OUTPUTS, index, weights)
    x0 = np.zeros(16)
    x0[8] = radius
    bounds = np.array([math.pi / 2, 100.0, math.pi / 2, 100.0, math.pi, 100.0,
                       100.0, 100.0, 100.0, 100.0, 100.0, 100.0, math.pi, 1e3, math.pi, 1e3])
    options = {"problem": "quadrotor", "horizon": horizon, "dt": dt, "index": index,
               "weights": spec.weights, "radius": radius, "period": period, "climb": climb,
               "filter_bandwidth": filter_bandwidth, "filter_damping": filter_damping,
               "thrust_limit": thrust_limit, "torque_limit": torque_limit,
               "params": params.__dict__}
    return compiled_problem("quadrotor", "quadrotor_backstepping", space, params, settings,
                            x0, bounds, spec, dt=dt, horizon=horizon, inputs=_QUAD_INPUTS,
                            strict=strict, options=options, machine="quadrotor")
