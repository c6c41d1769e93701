"""The compiled fixed-step simulator against scipy's solve_ivp on the same equations.

The reference closed loops here are written again from the equations in the docstrings
(not by calling udviz's kernels), integrated by DOP853 with rtol 1e-10 and atol 1e-12; ITAE
is integrated as extra states and overshoot read off the dense output on a 0.5 ms grid.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from udviz import metrics
from udviz.plants import HelicopterParams, QuadrotorParams
from udviz.problems import BEST_KNOWN, helicopter_pid, quadrotor_backstepping

HP = HelicopterParams()
QP = QuadrotorParams()


def heli_rhs(t, s, K):
    a, da, b, db, ie, ip = s[:6]
    kep, ked, kei, kpp, kpd, kpi = K
    e_e, e_p = 0.4 - a, 0.02 - b
    u1 = kep * e_e + kei * ie - ked * da
    u2 = kpp * e_p + kpi * ip - kpd * db
    dda = (HP.Kf * HP.La * math.cos(b) * u1 - HP.m * HP.g * HP.La * math.cos(a)) / HP.Je
    ddb = HP.Kf * HP.Lh * u2 / HP.Jp
    return [da, dda, db, ddb, e_e, e_p, t * abs(e_e), t * abs(e_p)]


def bs(a, da, ad, dad, ddad, k1, k2):
    z1 = a - ad
    z2 = da - (-k1 * z1 + dad)
    return -k2 * z2 + (-k1 * (da - dad) + ddad) - z1


def quad_refs(t):
    w = math.pi / 25
    return ((0.5 * math.sin(w * t), 0.5 * w * math.cos(w * t), -0.5 * w * w * math.sin(w * t)),
            (0.5 * math.cos(w * t), -0.5 * w * math.sin(w * t), -0.5 * w * w * math.cos(w * t)),
            (t / 6, 1 / 6, 0.0))


def quad_command(t, s, K, model=QP):
    (xd, yd, zd) = quad_refs(t)
    Ux = model.m * bs(s[6], s[7], *xd, K[6], K[7])
    Uy = model.m * bs(s[8], s[9], *yd, K[8], K[9])
    Uz = model.m * (bs(s[10], s[11], *zd, K[10], K[11]) + model.g)
    U1 = math.sqrt(Ux**2 + Uy**2 + Uz**2)
    return U1, math.asin(-Uy / U1), math.atan2(Ux, Uz)


def quad_rhs(t, s, K, wf=20.0, zf=1.0, plant=QP, model=QP):
    """The closed loop; the law is built from ``model``, the plant has ``plant``."""
    phi, dphi, th, dth, psi, dpsi, x, dx, y, dy, z, dz, pp, dpp, pt, dpt = s[:16]
    U1, phi_d, th_d = quad_command(t, s, K, model)
    ddpp = wf**2 * (phi_d - pp) - 2 * zf * wf * dpp
    ddpt = wf**2 * (th_d - pt) - 2 * zf * wf * dpt
    Ix, Iy, Iz, arm = model.Ix, model.Iy, model.Iz, model.l
    U2 = (bs(phi, dphi, pp, dpp, ddpp, K[0], K[1]) - dth * dpsi * (Iy - Iz) / Ix) * Ix / arm
    U3 = (bs(th, dth, pt, dpt, ddpt, K[2], K[3]) - dphi * dpsi * (Iz - Ix) / Iy) * Iy / arm
    U4 = (bs(psi, dpsi, 0.0, 0.0, 0.0, K[4], K[5]) - dphi * dth * (Ix - Iy) / Iz) * Iz
    Ix, Iy, Iz, m, g, arm = plant.Ix, plant.Iy, plant.Iz, plant.m, plant.g, plant.l
    f1 = dth * dpsi * (Iy - Iz) / Ix
    f2 = dphi * dpsi * (Iz - Ix) / Iy
    f3 = dphi * dth * (Ix - Iy) / Iz
    (xd, yd, zd) = quad_refs(t)
    errs = (pp - phi, pt - th, -psi, xd[0] - x, yd[0] - y, zd[0] - z)
    c, sn = math.cos, math.sin
    deriv = [dphi, f1 + arm * U2 / Ix, dth, f2 + arm * U3 / Iy, dpsi, f3 + U4 / Iz,
             dx, U1 * (c(psi) * sn(th) * c(phi) + sn(psi) * sn(phi)) / m,
             dy, U1 * (sn(psi) * sn(th) * c(phi) - c(psi) * sn(phi)) / m,
             dz, U1 * c(th) * c(phi) / m - g, dpp, ddpp, dpt, ddpt]
    return deriv + [t * abs(e) for e in errs]


def reference(rhs, s0, K, horizon):
    sol = solve_ivp(rhs, (0, horizon), s0, args=(K,), method="DOP853", rtol=1e-10,
                    atol=1e-12, dense_output=True)
    assert sol.success
    return sol


def test_helicopter_matches_solve_ivp():
    problem = helicopter_pid()
    rng = np.random.default_rng(2024)
    K = problem.space.scale(rng.random((40, 6)))
    ours = problem.evaluate(K)
    stable = np.flatnonzero(~ours["diverged"].to_numpy())[:20]
    assert len(stable) == 20  # some random PID gains are unstable (ki > b kp kd)
    t = np.linspace(0, 20, 40001)
    for k, row in zip(K[stable], ours.iloc[stable].itertuples(), strict=True):
        sol = reference(heli_rhs, [0.0] * 8, k, 20.0)
        itae_e, itae_p = sol.y[6, -1], sol.y[7, -1]
        dense = sol.sol(t)
        os_e = 100 * max(dense[0].max() - 0.4, 0) / 0.4
        os_p = 100 * max(dense[2].max() - 0.02, 0) / 0.02
        assert row.itae_ele == pytest.approx(itae_e, rel=1e-3)
        assert row.itae_pit == pytest.approx(itae_p, rel=1e-3)
        assert row.overshoot_ele == pytest.approx(os_e, abs=0.05)
        assert row.overshoot_pit == pytest.approx(os_p, abs=0.05)
        assert row.rise_time_ele == pytest.approx(
            metrics.rise_time(t, dense[0], 0.4), abs=2e-3, nan_ok=True)
        assert row.rise_time_pit == pytest.approx(
            metrics.rise_time(t, dense[2], 0.02), abs=2e-3, nan_ok=True)


def test_quadrotor_matches_solve_ivp():
    problem = quadrotor_backstepping()
    rng = np.random.default_rng(7)
    K = problem.space.scale(rng.random((400, 12)))
    ours = problem.evaluate(K)
    stable = np.flatnonzero(~ours["diverged"].to_numpy())[:20]
    assert len(stable) == 20
    names = ["phi", "theta", "psi", "x", "y", "z"]
    for i in stable:
        s0 = [0.0] * 22
        s0[8] = 0.5
        _, s0[12], s0[14] = quad_command(0.0, s0, K[i])
        sol = reference(quad_rhs, s0, K[i], 50.0)
        for j, name in enumerate(names):
            assert ours.loc[i, f"itae_{name}"] == pytest.approx(sol.y[16 + j, -1], rel=1e-3,
                                                                abs=1e-10), (i, name)


def test_quadrotor_on_a_plant_its_controller_does_not_know():
    """Robust evaluation: the plant has a variant's parameters, the law the nominal ones."""
    problem = quadrotor_backstepping().robust(
        {"m": (0.85, 1.2), "Ix": (0.7, 1.3), "Iz": (0.8, 1.25), "l": (0.9, 1.1)}, samples=3)
    u = problem.uncertainty
    best = np.array(list(BEST_KNOWN["quadrotor"][1].values()))
    K = np.array([0.9 * best, 0.6 * best])  # stable on every variant
    tr_names = ["phi", "theta", "psi", "x", "y", "z"]
    ours = problem.simulate_variants(K)
    for i in range(2):
        for j in range(3):
            plant = QuadrotorParams(**dict(zip(u.names, u.variants[j], strict=True)))
            s0 = [0.0] * 22
            s0[8] = 0.5
            _, s0[12], s0[14] = quad_command(0.0, s0, K[i])
            sol = solve_ivp(lambda t, s, k, p=plant: quad_rhs(t, s, k, plant=p), (0, 50.0), s0,
                            args=(K[i],), method="DOP853", rtol=1e-10, atol=1e-12,
                            dense_output=True)
            assert sol.success
            run = i * 3 + j
            assert not ours.diverged[run]
            y = sol.sol(ours.t)
            for q, name in enumerate(tr_names):
                np.testing.assert_allclose(ours.outputs[run, :, q], y[2 * q], atol=2e-6,
                                           err_msg=f"{name} of run {i} on variant {j}")
