"""A named suite of test problems for the search benchmarks.

Run:  .venv/bin/python benchmarks/suite.py      (checks that every problem evaluates)

Three families, each a function returning a udviz :class:`~udviz.problems.Problem`:

* the paper's two plants on the compiled simulator, at their defaults and at other
  settings (another index, a shorter horizon with narrower ranges, a filtered derivative
  with motor limits, narrower quadrotor ranges);
* user plants under PID written as vectorised right-hand sides
  (:meth:`Problem.from_rhs`): the CTMS DC motor speed loop with a saturated input, and the
  CTMS inverted pendulum on a cart, where gains that do not stabilise it make it fall
  (diverged runs);
* standard test functions on the gain box (:meth:`Problem.from_function`), shifted so that
  the minimiser is not at the centre of the box (where it is not off-centre already);
  their minima are exact (:func:`known_minimum`).

``HELD_OUT`` names the problems (two user plants, seven test functions) that no default of
sequential UD was chosen on: they were added after the defaults were fixed, to check them
on problems the choice did not see (``bench_search.py --problems held-out``). The rest,
``TUNED``, are the problems the defaults were chosen on.

``SUITE`` maps each name to ``(factory, description)``; :func:`known_minimum` gives the
exact minimum where there is one (the test functions) and None otherwise (the plants: see
``best_known`` in ``bench_search.py``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

from udviz import Problem, helicopter_pid, quadrotor_backstepping
from udviz.space import Factor, ParameterSpace

__all__ = ["HELD_OUT", "SUITE", "TUNED", "argmin", "known_minimum", "make"]

_GOLDEN = (math.sqrt(5) - 1) / 2


def shifted_optimum(d: int) -> np.ndarray:
    """Where a shifted test function has its minimiser, in the unit cube of its box.

    Coordinate ``i = 1..d`` sits at ``0.5 +- (0.05 + 0.15 frac(i g))`` (``g`` the golden
    ratio's conjugate, ``+`` for odd ``i``): every coordinate in [0.3, 0.7], at least 0.05
    from the centre, no two alike (d = 6: 0.643, 0.415, 0.678, 0.379, 0.564, 0.344).
    """
    i = np.arange(1, d + 1)
    offset = 0.05 + 0.15 * np.mod(i * _GOLDEN, 1.0)
    return 0.5 + np.where(i % 2 == 1, offset, -offset)


# ---------------------------------------------------------------- the paper's plants

# all proportional and derivative gains of the helicopter in [5, 40]
_HELI_PD_5_40 = {g: (5.0, 40.0) for g in ("k_ele_p", "k_ele_d", "k_pit_p", "k_pit_d")}


def _named(problem: Problem, name: str) -> Problem:
    return dataclasses.replace(problem, name=name)


def helicopter() -> Problem:
    return _named(helicopter_pid(), "helicopter")


def helicopter_ise() -> Problem:
    return _named(helicopter_pid(index="ise"), "helicopter-ise")


def helicopter_iae() -> Problem:
    return _named(helicopter_pid(index="iae"), "helicopter-iae")


def helicopter_short() -> Problem:
    return _named(helicopter_pid(horizon=10.0, ranges=_HELI_PD_5_40), "helicopter-short")


def helicopter_limited() -> Problem:
    return _named(helicopter_pid(derivative_filter=50.0, motor_limit=8.0), "helicopter-limited")


def quadrotor() -> Problem:
    return _named(quadrotor_backstepping(), "quadrotor")


def quadrotor_ise() -> Problem:
    return _named(quadrotor_backstepping(index="ise"), "quadrotor-ise")


def quadrotor_narrow() -> Problem:
    ranges = {f"k{i}": (1.0, 15.0) for i in range(1, 13)}
    return _named(quadrotor_backstepping(ranges=ranges), "quadrotor-narrow")


# ---------------------------------------------------------------- user plants (from_rhs)

# CTMS DC motor (Carnegie Mellon's Control Tutorials for MATLAB and Simulink, "DC Motor
# Speed"): rotor inertia J kg m^2, viscous friction b N m s, motor constant K (V s/rad and
# N m/A), armature resistance R ohm and inductance L H.
MOTOR = {"J": 0.01, "b": 0.1, "K": 0.01, "R": 1.0, "L": 0.5}
MOTOR_SPEED = 1.0  # rad/s, the step reference
MOTOR_VMAX = 24.0  # V, the drive's limit (holding 1 rad/s takes (bR/K + K) = 10.01 V)


def _motor_voltage(X: np.ndarray, K: np.ndarray) -> np.ndarray:
    """PID voltage through a smooth saturation ``Vmax tanh(u / Vmax)``.

    ``u = kp e + ki z - kd dw/dt`` with ``e = r - w``, ``z`` its integral: the derivative
    acts on the measured acceleration (no kick at t = 0). The saturation is smooth, so that
    RK4 keeps its order (a hard clip makes the error first order in dt); no anti-windup.
    """
    J, b, Km = MOTOR["J"], MOTOR["b"], MOTOR["K"]
    w, i, z = X[:, 0], X[:, 1], X[:, 2]
    u = K[:, 0] * (MOTOR_SPEED - w) + K[:, 1] * z - K[:, 2] * (Km * i - b * w) / J
    return MOTOR_VMAX * np.tanh(u / MOTOR_VMAX)


def _motor_rhs(t: float, X: np.ndarray, K: np.ndarray) -> np.ndarray:
    J, b, Km, R, L = (MOTOR[k] for k in ("J", "b", "K", "R", "L"))
    w, i = X[:, 0], X[:, 1]
    dX = np.empty_like(X)
    dX[:, 0] = (Km * i - b * w) / J
    dX[:, 1] = (_motor_voltage(X, K) - R * i - Km * w) / L
    dX[:, 2] = MOTOR_SPEED - w
    return dX


def _motor_speed(t: float, X: np.ndarray) -> np.ndarray:
    return X[:, 0]


def _motor_input(t: float, X: np.ndarray, K: np.ndarray) -> np.ndarray:
    return _motor_voltage(X, K)


def dcmotor() -> Problem:
    space = ParameterSpace([Factor("kp", 0.0, 200.0, "V s/rad"), Factor("ki", 0.0, 400.0, "V/rad"),
                            Factor("kd", 0.0, 20.0, "V s^2/rad")])
    return Problem.from_rhs(_motor_rhs, [0.0, 0.0, 0.0], space,
                            outputs={"speed": _motor_speed}, references={"speed": MOTOR_SPEED},
                            inputs={"V": _motor_input}, name="dcmotor", horizon=2.0,
                            dt=0.01, units={"speed": "rad/s", "V": "V"})


# CTMS inverted pendulum ("Inverted Pendulum: System Modeling"): cart mass M kg, pendulum
# mass m kg, cart friction b N s/m, pendulum inertia about its centre I kg m^2, distance to
# its centre l m, g m/s^2.
CART = {"M": 0.5, "m": 0.2, "b": 0.1, "I": 0.006, "l": 0.3, "g": 9.8}
CART_TILT = 0.2  # rad, initial angle from upright
# The divergence bound |x| <= pi/2 acts on the state (theta, omega / 100, x / 100, v / 100,
# z / 10): a run diverges when the pendulum falls past horizontal (or the cart leaves
# +-157 m, or it spins at 157 rad/s). The controller is u = kp theta + ki z + kd omega.
_CART_SCALE = np.array([1.0, 100.0, 100.0, 100.0, 10.0])


def _cart_rhs(t: float, X: np.ndarray, K: np.ndarray) -> np.ndarray:
    M, m, b, inertia, l, g = (CART[k] for k in ("M", "m", "b", "I", "l", "g"))
    th, om, _, v, z = (X * _CART_SCALE).T
    force = K[:, 0] * th + K[:, 1] * z + K[:, 2] * om
    s, c = np.sin(th), np.cos(th)
    # (M + m) xdd + m l c thdd = a and m l c xdd + (I + m l^2) thdd = m g l s
    a = force - b * v + m * l * om**2 * s
    det = (M + m) * (inertia + m * l**2) - (m * l * c) ** 2
    xdd = ((inertia + m * l**2) * a - m * l * c * m * g * l * s) / det
    thdd = ((M + m) * m * g * l * s - m * l * c * a) / det
    dX = np.empty_like(X)
    dX[:, 0], dX[:, 1], dX[:, 2], dX[:, 3], dX[:, 4] = om, thdd, v, xdd, th
    return dX / _CART_SCALE


def _cart_angle(t: float, X: np.ndarray) -> np.ndarray:
    return X[:, 0]


def _upright(t: float) -> float:
    return 0.0


def _cart_force(t: float, X: np.ndarray, K: np.ndarray) -> np.ndarray:
    th, om, _, _, z = (X * _CART_SCALE).T
    return K[:, 0] * th + K[:, 1] * z + K[:, 2] * om


def cartpole() -> Problem:
    space = ParameterSpace([Factor("kp", 0.0, 100.0, "N/rad"),
                            Factor("ki", 0.0, 100.0, "N/(rad s)"),
                            Factor("kd", 0.0, 10.0, "N s/rad")])
    return Problem.from_rhs(_cart_rhs, [CART_TILT, 0.0, 0.0, 0.0, 0.0], space,
                            outputs={"theta": _cart_angle}, references={"theta": _upright},
                            inputs={"F": _cart_force}, name="cartpole", horizon=4.0, dt=0.01,
                            bound=math.pi / 2, units={"theta": "rad", "F": "N"})


# Held out (HELD_OUT): two more user plants under PID.
#
# Astrom and Hagglund's benchmark process G(s) = 1 / (s + 1)^4 (PID Controllers, 1995;
# its ultimate gain is 4 at 1 rad/s, so kp beyond it or too much ki destabilise the loop)
# to a unit step, u = kp e + ki z - kd dy/dt (derivative on the measurement, exact from the
# states: dy/dt = x3 - x4), no input limit. The chain x1 -> x4 with y = x4.
LAG4_STEP = 1.0


def _lag4_input(t: float, X: np.ndarray, K: np.ndarray) -> np.ndarray:
    return (K[:, 0] * (LAG4_STEP - X[:, 3]) + K[:, 1] * X[:, 4]
            - K[:, 2] * (X[:, 2] - X[:, 3]))


def _lag4_rhs(t: float, X: np.ndarray, K: np.ndarray) -> np.ndarray:
    dX = np.empty_like(X)
    dX[:, 0] = _lag4_input(t, X, K) - X[:, 0]
    dX[:, 1:4] = X[:, 0:3] - X[:, 1:4]
    dX[:, 4] = LAG4_STEP - X[:, 3]
    return dX


def _lag4_output(t: float, X: np.ndarray) -> np.ndarray:
    return X[:, 3]


def lag4() -> Problem:
    space = ParameterSpace([Factor("kp", 0.0, 5.0), Factor("ki", 0.0, 2.0),
                            Factor("kd", 0.0, 5.0)])
    return Problem.from_rhs(_lag4_rhs, [0.0] * 5, space, outputs={"y": _lag4_output},
                            references={"y": LAG4_STEP}, inputs={"u": _lag4_input},
                            name="lag4", horizon=40.0, dt=0.05, bound=1e3)


# CTMS ball and beam ("Ball & Beam: System Modeling"): ball mass m = 0.111 kg, radius
# R = 0.015 m, lever arm d = 0.03 m, beam length L = 1 m, ball inertia J = 9.99e-6 kg m^2;
# linearised, r'' = -m g d / (L (J / R^2 + m)) theta = BEAM_GAIN theta for the servo angle
# theta (rad; its sign folded into the gain; 0.21 m/s^2 per rad). PID on the ball position
# to 0.25 m from 0, theta = THETA_MAX tanh(u / THETA_MAX) (the servo's reach, smooth so
# that RK4 keeps its order), u = kp e + ki z - kd dr/dt. A run diverges when a state passes
# 1e3; the beam's length is not a bound (a run that overshoots past its end is scored by
# its ITAE).
BEAM = {"m": 0.111, "R": 0.015, "d": 0.03, "L": 1.0, "J": 9.99e-6, "g": 9.8}
BEAM_GAIN = BEAM["m"] * BEAM["g"] * BEAM["d"] / (BEAM["L"] * (BEAM["J"] / BEAM["R"] ** 2
                                                              + BEAM["m"]))
BEAM_STEP = 0.25
THETA_MAX = 0.5


def _beam_angle(t: float, X: np.ndarray, K: np.ndarray) -> np.ndarray:
    u = K[:, 0] * (BEAM_STEP - X[:, 0]) + K[:, 1] * X[:, 2] - K[:, 2] * X[:, 1]
    return THETA_MAX * np.tanh(u / THETA_MAX)


def _beam_rhs(t: float, X: np.ndarray, K: np.ndarray) -> np.ndarray:
    dX = np.empty_like(X)
    dX[:, 0] = X[:, 1]
    dX[:, 1] = BEAM_GAIN * _beam_angle(t, X, K)
    dX[:, 2] = BEAM_STEP - X[:, 0]
    return dX


def _beam_position(t: float, X: np.ndarray) -> np.ndarray:
    return X[:, 0]


def ballbeam() -> Problem:
    space = ParameterSpace([Factor("kp", 0.0, 30.0, "rad/m"),
                            Factor("ki", 0.0, 10.0, "rad/(m s)"),
                            Factor("kd", 0.0, 40.0, "rad s/m")])
    return Problem.from_rhs(_beam_rhs, [0.0, 0.0, 0.0], space,
                            outputs={"r": _beam_position}, references={"r": BEAM_STEP},
                            inputs={"theta": _beam_angle}, name="ballbeam", horizon=10.0,
                            dt=0.01, bound=1e3, units={"r": "m", "theta": "rad"})


# ---------------------------------------------------------------- test functions


def _ackley(z: np.ndarray) -> np.ndarray:
    d = z.shape[1]
    r = np.sqrt(np.sum(z**2, axis=1) / d)
    return (-20 * np.exp(-0.2 * r) - np.exp(np.sum(np.cos(2 * np.pi * z), axis=1) / d)
            + 20 + math.e)


def _rastrigin(z: np.ndarray) -> np.ndarray:
    return 10 * z.shape[1] + np.sum(z**2 - 10 * np.cos(2 * np.pi * z), axis=1)


def _levy(z: np.ndarray) -> np.ndarray:  # minimiser z = 1
    w = 1 + (z - 1) / 4
    head = np.sin(np.pi * w[:, 0]) ** 2
    mid = np.sum((w[:, :-1] - 1) ** 2 * (1 + 10 * np.sin(np.pi * w[:, :-1] + 1) ** 2), axis=1)
    tail = (w[:, -1] - 1) ** 2 * (1 + np.sin(2 * np.pi * w[:, -1]) ** 2)
    return head + mid + tail


def _rosenbrock(z: np.ndarray) -> np.ndarray:  # minimiser z = 1
    return np.sum(100 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (1 - z[:, :-1]) ** 2, axis=1)


def _rotation(d: int, seed: int = 2024) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).standard_normal((d, d)))
    return q * np.sign(np.diag(r))


_ELLIPSOID_R = _rotation(10)
_ELLIPSOID_W = 10.0 ** (6 * np.arange(10) / 9)  # condition number 1e6


def _ellipsoid(z: np.ndarray) -> np.ndarray:
    return np.sum(_ELLIPSOID_W * (z @ _ELLIPSOID_R.T) ** 2, axis=1)


def _styblinski(z: np.ndarray) -> np.ndarray:
    return 0.5 * np.sum(z**4 - 16 * z**2 + 5 * z, axis=1)


def _griewank(z: np.ndarray) -> np.ndarray:
    i = np.arange(1, z.shape[1] + 1)
    return 1 + np.sum(z**2, axis=1) / 4000 - np.prod(np.cos(z / np.sqrt(i)), axis=1)


def _schwefel(z: np.ndarray) -> np.ndarray:  # deceptive: the next best basins lie far off
    return _SCHWEFEL_PEAK * z.shape[1] - np.sum(z * np.sin(np.sqrt(np.abs(z))), axis=1)


def _zakharov(z: np.ndarray) -> np.ndarray:  # a narrow quartic valley across every gain
    a = np.sum(0.5 * np.arange(1, z.shape[1] + 1) * z, axis=1)
    return np.sum(z**2, axis=1) + a**2 + a**4


def _dixon_price(z: np.ndarray) -> np.ndarray:
    i = np.arange(2, z.shape[1] + 1)
    return (z[:, 0] - 1) ** 2 + np.sum(i * (2 * z[:, 1:] ** 2 - z[:, :-1]) ** 2, axis=1)


def _trid(z: np.ndarray) -> np.ndarray:  # convex, all gains coupled
    return np.sum((z - 1) ** 2, axis=1) - np.sum(z[:, 1:] * z[:, :-1], axis=1)


def _dixon_price_argmin(d: int) -> np.ndarray:
    i = np.arange(1, d + 1)
    return 2.0 ** (-(2.0**i - 2) / 2.0**i)


def _trid_argmin(d: int) -> np.ndarray:
    i = np.arange(1, d + 1)
    return (i * (d + 1 - i)).astype(float)


#: The minimiser of one Schwefel coordinate in [-500, 500]: x = t^2 with t the root of
#: d/dx (x sin sqrt(x)) = sin t + (t / 2) cos t in [20, 21] (x = 420.9687...).
SCHWEFEL_ARGMIN = brentq(lambda t: math.sin(t) + 0.5 * t * math.cos(t), 20.0, 21.0,
                         xtol=1e-14) ** 2
#: The largest x sin sqrt(x) there (418.98288727...; tables round it to 418.9829, which
#: leaves a minimum of 7.6e-5 for d = 6): the exact one makes the minimum 0.
_SCHWEFEL_PEAK = SCHWEFEL_ARGMIN * math.sin(math.sqrt(SCHWEFEL_ARGMIN))

#: The minimiser of one Styblinski-Tang coordinate: the root of 4x^3 - 32x + 5 in [-5, 0].
ST_ARGMIN = float(min(np.roots([4.0, 0.0, -32.0, 5.0]).real))
_ST_MIN_1D = 0.5 * (ST_ARGMIN**4 - 16 * ST_ARGMIN**2 + 5 * ST_ARGMIN)  # -39.16616570377...


@dataclasses.dataclass(frozen=True)
class _Shifted:
    """``f(K) = base(K - shift)``: moves the base function's minimiser ``z*`` to ``x*``."""

    base: Callable[[np.ndarray], np.ndarray]
    shift: np.ndarray

    def __call__(self, K: np.ndarray) -> np.ndarray:
        return self.base(np.asarray(K, dtype=float) - self.shift)


@dataclasses.dataclass(frozen=True)
class _TestFunction:
    base: Callable[[np.ndarray], np.ndarray]
    d: int
    low: float
    high: float
    zstar: float | np.ndarray  # the base function's minimiser (per coordinate or one value)
    minimum: float
    shifted: bool = True

    def argmin(self) -> np.ndarray:
        """The minimiser in real units (the gain box)."""
        if not self.shifted:
            return np.broadcast_to(np.asarray(self.zstar, dtype=float), (self.d,)).copy()
        return self.low + (self.high - self.low) * shifted_optimum(self.d)

    def problem(self, name: str) -> Problem:
        space = ParameterSpace(Factor(f"x{i + 1}", self.low, self.high) for i in range(self.d))
        func = _Shifted(self.base, self.argmin() - self.zstar) if self.shifted else self.base
        return Problem.from_function(func, space, name=name, vectorized=True)


_FUNCTIONS = {
    "ackley6": _TestFunction(_ackley, 6, -32.768, 32.768, 0.0, 0.0),
    "rastrigin6": _TestFunction(_rastrigin, 6, -5.12, 5.12, 0.0, 0.0),
    "levy8": _TestFunction(_levy, 8, -10.0, 10.0, 1.0, 0.0),
    "rosenbrock6": _TestFunction(_rosenbrock, 6, -5.0, 10.0, 1.0, 0.0),
    "ellipsoid10": _TestFunction(_ellipsoid, 10, -5.0, 5.0, 0.0, 0.0),
    "styblinski8": _TestFunction(_styblinski, 8, -5.0, 5.0, ST_ARGMIN, 8 * _ST_MIN_1D,
                                 shifted=False),
    # held out (HELD_OUT)
    "griewank8": _TestFunction(_griewank, 8, -600.0, 600.0, 0.0, 0.0),
    "schwefel6": _TestFunction(_schwefel, 6, -500.0, 500.0, SCHWEFEL_ARGMIN, 0.0,
                               shifted=False),
    "zakharov10": _TestFunction(_zakharov, 10, -5.0, 10.0, 0.0, 0.0),
    "dixonprice8": _TestFunction(_dixon_price, 8, -10.0, 10.0, _dixon_price_argmin(8), 0.0,
                                 shifted=False),
    "trid8": _TestFunction(_trid, 8, -64.0, 64.0, _trid_argmin(8), -8 * 12 * 7 / 6,
                           shifted=False),
    "rastrigin10": _TestFunction(_rastrigin, 10, -5.12, 5.12, 0.0, 0.0),
    "ackley12": _TestFunction(_ackley, 12, -32.768, 32.768, 0.0, 0.0),
}

def _function(name: str) -> Callable[[], Problem]:
    """The factory of the test function ``name`` of ``_FUNCTIONS``."""
    return lambda: _FUNCTIONS[name].problem(name)


_SHIFT_NOTE = "minimiser shifted to unit-cube coordinates 0.5 +- (0.05..0.2), see shifted_optimum"
SUITE: dict[str, tuple[Callable[[], Problem], str]] = {
    "helicopter": (helicopter, "paper's helicopter PID, defaults: 6 gains, ITAE, 20 s"),
    "helicopter-ise": (helicopter_ise, "helicopter PID, index ISE"),
    "helicopter-iae": (helicopter_iae, "helicopter PID, index IAE"),
    "helicopter-short": (helicopter_short,
                         "helicopter PID, 10 s horizon, P and D gains in [5, 40]"),
    "helicopter-limited": (helicopter_limited,
                           "helicopter PID, derivative filter 50 rad/s, motors limited to "
                           "+-8 V (hover needs 3.6 V each), anti-windup"),
    "quadrotor": (quadrotor, "paper's quadrotor backstepping, defaults: 12 gains in "
                             "[0.5, 25], ITAE, 50 s"),
    "quadrotor-ise": (quadrotor_ise, "quadrotor backstepping, index ISE"),
    "quadrotor-narrow": (quadrotor_narrow, "quadrotor backstepping, all gains in [1, 15]"),
    "dcmotor": (dcmotor, "CTMS DC motor speed loop (J=0.01, b=0.1, K=0.01, R=1, L=0.5), "
                         "PID to a 1 rad/s step, V = 24 tanh(u / 24) V, no anti-windup, ITAE, "
                         "2 s, RK4 at 10 ms; kp [0,200], ki [0,400], kd [0,20]"),
    "cartpole": (cartpole, "CTMS inverted pendulum on a cart (M=0.5, m=0.2, b=0.1, I=0.006, "
                           "l=0.3), PID on the angle from 0.2 rad, ITAE, 4 s, RK4 at 10 ms; "
                           "kp [0,100], ki [0,100], kd [0,10]; unstable when kp < 6.9 or kd "
                           "too small for ki, diverged when it falls past horizontal"),
    "ackley6": (_function("ackley6"),
                f"Ackley, d=6, box [-32.768, 32.768], f*=0; {_SHIFT_NOTE}"),
    "rastrigin6": (_function("rastrigin6"),
                   f"Rastrigin, d=6, box [-5.12, 5.12], f*=0; {_SHIFT_NOTE}"),
    "levy8": (_function("levy8"),
              f"Levy, d=8, box [-10, 10], f*=0; {_SHIFT_NOTE}"),
    "rosenbrock6": (_function("rosenbrock6"),
                    f"Rosenbrock, d=6, box [-5, 10], f*=0; {_SHIFT_NOTE}"),
    "ellipsoid10": (_function("ellipsoid10"),
                    "rotated ellipsoid, d=10, condition 1e6, box [-5, 5], f*=0; "
                    f"{_SHIFT_NOTE}"),
    "styblinski8": (_function("styblinski8"),
                    f"Styblinski-Tang, d=8, box [-5, 5], minimiser {ST_ARGMIN:.6f} per "
                    f"coordinate (unit cube 0.2096), f*={8 * _ST_MIN_1D:.10g}"),
    # held out: no default was chosen on these
    "lag4": (lag4, "held out; Astrom-Hagglund process 1/(s+1)^4 under PID to a unit step, "
                   "derivative on the measurement, no input limit, ITAE, 40 s, RK4 at "
                   "50 ms; kp [0,5], ki [0,2], kd [0,5] (unstable for some: diverged)"),
    "ballbeam": (ballbeam, "held out; CTMS ball and beam (linearised, r'' = 0.21 theta), "
                           "PID on the ball position to 0.25 m, servo angle 0.5 tanh(u / "
                           "0.5) rad, ITAE, 10 s, RK4 at 10 ms; kp [0,30], ki [0,10], kd "
                           "[0,40]"),
    "griewank8": (_function("griewank8"),
                  f"held out; Griewank, d=8, box [-600, 600], f*=0; {_SHIFT_NOTE}"),
    "schwefel6": (_function("schwefel6"),
                  f"held out; Schwefel, d=6, box [-500, 500], minimiser {SCHWEFEL_ARGMIN:.6f} "
                  "per coordinate (unit cube 0.921), the next best basins at the far side "
                  "of the box, f*=0 (the constant 418.98288727... unrounded)"),
    "zakharov10": (_function("zakharov10"),
                   f"held out; Zakharov, d=10, box [-5, 10], f*=0; {_SHIFT_NOTE}"),
    "dixonprice8": (_function("dixonprice8"),
                    "held out; Dixon-Price, d=8, box [-10, 10], minimiser 2^-((2^i - 2) / "
                    "2^i), f*=0; a local minimum of 2/3 at x_1 = 1/3, x_i = 0 otherwise"),
    "trid8": (_function("trid8"),
              "held out; Trid, d=8, box [-64, 64], minimiser i (9 - i), f*=-112"),
    "rastrigin10": (_function("rastrigin10"),
                    f"held out; Rastrigin, d=10, box [-5.12, 5.12], f*=0; {_SHIFT_NOTE}"),
    "ackley12": (_function("ackley12"),
                 f"held out; Ackley, d=12, box [-32.768, 32.768], f*=0; {_SHIFT_NOTE}"),
}

#: Problems added after sequential UD's defaults were chosen (none was chosen on them).
HELD_OUT = ("lag4", "ballbeam", "griewank8", "schwefel6", "zakharov10", "dixonprice8",
            "trid8", "rastrigin10", "ackley12")
#: The problems the defaults were chosen on.
TUNED = tuple(n for n in SUITE if n not in HELD_OUT)


def make(name: str) -> Problem:
    """The suite's problem ``name`` (a new instance)."""
    if name not in SUITE:
        raise ValueError(f"unknown problem {name!r}; the suite has {', '.join(SUITE)}")
    return SUITE[name][0]()


def known_minimum(name: str) -> float | None:
    """The exact minimum of a test function, None for a plant (no closed form)."""
    if name not in SUITE:
        raise ValueError(f"unknown problem {name!r}; the suite has {', '.join(SUITE)}")
    f = _FUNCTIONS.get(name)
    return None if f is None else f.minimum


def argmin(name: str) -> np.ndarray | None:
    """The exact minimiser of a test function in real units, None for a plant."""
    f = _FUNCTIONS.get(name)
    return None if f is None else f.argmin()


def check(rows: int = 64, seed: int = 0) -> None:
    """Evaluate every problem on a few random gain vectors and the known minimisers."""
    rng = np.random.default_rng(seed)
    print("| problem | gains | known minimum | f(argmin) | cost range of random runs | "
          "diverged |")
    print("|---|---|---|---|---|---|")
    for name in SUITE:
        p = make(name)
        K = p.space.scale(rng.random((rows, p.space.s)))
        cost = p.evaluate(K)["cost"].to_numpy()
        fmin = known_minimum(name)
        at = "-"
        if fmin is not None:
            val = float(p.evaluate(argmin(name)[None, :])["cost"].iloc[0])
            assert abs(val - fmin) <= 1e-9 * max(1.0, abs(fmin)), (name, val, fmin)
            at = f"{val:.10g}"
        ok = cost[np.isfinite(cost)]
        span = f"{ok.min():.4g} .. {ok.max():.4g}" if ok.size else "all diverged"
        print(f"| {name} | {p.space.s} | {'-' if fmin is None else f'{fmin:.10g}'} | {at} | "
              f"{span} | {np.mean(~np.isfinite(cost)):.0%} |")


if __name__ == "__main__":
    check()
