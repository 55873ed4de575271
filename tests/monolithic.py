"""Monolithic reference of the default chain: one ODE system, tight-tolerance scipy.

Written by hand, independently of the blocks and of sympy (LSODA, which agrees
with Radau to 1e-10 relative on the harvested energy): wheel profile
(thesis eq. 2.1-2.3), simple pendulum with the generator rotor on its joint,
RL armature closed on a resistor.

    (m r^2 + J) a'' = -m r R (th'^2 sin a + th'' cos a) - (m r^2 + J) th''
                      - m r g cos(th + a) + m r x0'' sin(th + a) - c a' - tau
    tau = kT i + Tc tanh(a'/ws) + b a'
    L i' = kE a' - (R_G + R_L) i
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp


def thesis_chain(params: dict, duration_s: float, rtol=1e-10, atol=1e-13, method="LSODA"):
    """Return (solution, harvested electrical energy [J]) of the default chain (``method``:
    solve_ivp's, e.g. "Radau" for the converged stiff solve of bench/bench_coupling.py)."""
    w, p, g_, ld = params["wheel"], params["pendulum"], params["generator"], params["load"]
    v0, k, r0 = w["cruise_speed_kmh"] / 3.6, w["accel_rate_per_s"], w["rolling_radius_m"]
    big_r, r, m, c = p["pivot_radius_m"], p["length_m"], p["mass_kg"], p["damping_Nms_per_rad"]
    grav = p["gravity_m_s2"]
    ke, kt, rg, ind = (
        g_[n]
        for n in (
            "emf_constant_Vs_per_rad",
            "torque_constant_Nm_per_A",
            "resistance_ohm",
            "inductance_H",
        )
    )
    inertia, tc, ws, b = (
        g_[n]
        for n in (
            "rotor_inertia_kgm2",
            "friction_torque_Nm",
            "friction_smoothing_rad_s",
            "viscous_friction_Nms_per_rad",
        )
    )
    rl = ld["resistance_ohm"]
    joint_inertia = m * r * r + inertia

    def rhs(t, y):
        a, ad, i, _ = y
        decay = np.exp(-k * t)
        x0 = v0 / k * (decay + k * t - 1)
        xd, xdd = v0 * (1 - decay), v0 * k * decay
        th, thd, thdd = -x0 / r0, -xd / r0, -xdd / r0
        tau = kt * i + tc * np.tanh(ad / ws) + b * ad
        add = (
            -m * r * big_r * (thd**2 * np.sin(a) + thdd * np.cos(a))
            - joint_inertia * thdd
            - m * r * grav * np.cos(th + a)
            + m * r * xdd * np.sin(th + a)
            - c * ad
            - tau
        ) / joint_inertia
        di = (ke * ad - (rg + rl) * i) / ind
        return [ad, add, di, rl * i * i]

    y0 = [p["alpha0_rad"], p.get("alpha_rate0_rad_s", 0.0), 0.0, 0.0]
    sol = solve_ivp(
        rhs, (0.0, duration_s), y0, method=method, rtol=rtol, atol=atol, dense_output=True
    )
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol, float(sol.y[3, -1])


def scenario_params(system) -> dict:
    """Parameter values of the built system's components, as plain floats."""
    return {
        name: {k: float(v) for k, v in comp.params.items()}
        for name, comp in system.components.items()
    }


def chain_constants(params: dict) -> tuple:
    """The default chain's parameters as the flat float tuple :func:`fixed_step_chain` takes."""
    w, p, g_, ld = params["wheel"], params["pendulum"], params["generator"], params["load"]
    return (
        w["cruise_speed_kmh"] / 3.6,
        w["accel_rate_per_s"],
        w["rolling_radius_m"],
        p["pivot_radius_m"],
        p["length_m"],
        p["mass_kg"],
        p["damping_Nms_per_rad"],
        p["gravity_m_s2"],
        g_["emf_constant_Vs_per_rad"],
        g_["torque_constant_Nm_per_A"],
        g_["resistance_ohm"],
        g_["rotor_inertia_kgm2"],
        g_["friction_torque_Nm"],
        g_["friction_smoothing_rad_s"],
        g_["viscous_friction_Nms_per_rad"],
        ld["resistance_ohm"],
        p["alpha0_rad"],
        p.get("alpha_rate0_rad_s", 0.0),
    )


def fixed_step_chain(constants: tuple, duration_s: float, h: float) -> float:
    """Harvested energy [J] of the default chain by classical RK4 at the fixed step ``h``:
    the equations of :func:`thesis_chain` with the armature current quasi-static,
    i = kE a' / (R_G + R_L) (its time constant L/(R_G + R_L) = 20 us is 1e-3 of the
    fastest mechanical period; dropping it changes the harvest by ~(w L/R)^2 ~ 1e-5).

    Scalar ``math`` only, so that numba can compile it unchanged (bench/bench_default.py:
    the compiled fixed-step loop, the practical speed limit of this chain).
    """
    (v0, k, r0, big_r, r, m, c, grav, ke, kt, rg, inertia, tc, ws, b, rl, a, ad) = constants
    joint_inertia = m * r * r + inertia
    rtot = rg + rl
    energy = 0.0
    n = int(round(duration_s / h))
    for step in range(n):
        t = step * h
        k1a, k1d, k1e = _chain_rhs(
            t, a, ad, v0, k, r0, big_r, r, m, c, grav, ke, kt, rtot, tc, ws, b, rl, joint_inertia
        )
        k2a, k2d, k2e = _chain_rhs(
            t + h / 2,
            a + h / 2 * k1a,
            ad + h / 2 * k1d,
            v0,
            k,
            r0,
            big_r,
            r,
            m,
            c,
            grav,
            ke,
            kt,
            rtot,
            tc,
            ws,
            b,
            rl,
            joint_inertia,
        )
        k3a, k3d, k3e = _chain_rhs(
            t + h / 2,
            a + h / 2 * k2a,
            ad + h / 2 * k2d,
            v0,
            k,
            r0,
            big_r,
            r,
            m,
            c,
            grav,
            ke,
            kt,
            rtot,
            tc,
            ws,
            b,
            rl,
            joint_inertia,
        )
        k4a, k4d, k4e = _chain_rhs(
            t + h,
            a + h * k3a,
            ad + h * k3d,
            v0,
            k,
            r0,
            big_r,
            r,
            m,
            c,
            grav,
            ke,
            kt,
            rtot,
            tc,
            ws,
            b,
            rl,
            joint_inertia,
        )
        a += h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        ad += h / 6 * (k1d + 2 * k2d + 2 * k3d + k4d)
        energy += h / 6 * (k1e + 2 * k2e + 2 * k3e + k4e)
    return energy


def _chain_rhs(
    t, a, ad, v0, k, r0, big_r, r, m, c, grav, ke, kt, rtot, tc, ws, b, rl, joint_inertia
):
    """(a', a'', load power) of :func:`fixed_step_chain` (the wheel profile is analytic)."""
    decay = math.exp(-k * t)
    x0 = v0 / k * (decay + k * t - 1)
    xd, xdd = v0 * (1 - decay), v0 * k * decay
    th, thd, thdd = -x0 / r0, -xd / r0, -xdd / r0
    i = ke * ad / rtot
    tau = kt * i + tc * math.tanh(ad / ws) + b * ad
    add = (
        -m * r * big_r * (thd * thd * math.sin(a) + thdd * math.cos(a))
        - joint_inertia * thdd
        - m * r * grav * math.cos(th + a)
        + m * r * xdd * math.sin(th + a)
        - c * ad
        - tau
    ) / joint_inertia
    return ad, add, rl * i * i
