"""The bearing friction's stick and slip phases of the pendulum kernels (:mod:`.codegen`,
:mod:`.base`): RK4 with the friction's sign fixed over each phase, the instant a phase ends
located by bisection.

:func:`bearing_stepper` binds the phases to a design's generated ``bearing_rates``: only the
design's equations are generated.  As in :mod:`.radau`, the returned functions are closures,
one compiled copy per design, cached inside the generated ``advance`` that calls them.
"""

from __future__ import annotations

import numpy as np

from ...cache import owned_njit

BISECTIONS = 50  # halvings locating a stick or a let-go of the bearing (2^-50 of the sub-step)
MAX_PHASES = 16  # stick and slip phases in one sub-step beyond which the slip is taken whole


def bearing_stepper(bearing_rates, nq: int, ny: int, ne: int, owner: str):
    """``advance_bearing(p, u, k, x, h, n_sub)`` for the design whose
    ``bearing_rates(p, u, k, y, s, sign, stuck, out)`` fill ``out`` (ne entries: the ny states
    then the ledger integrals' rates; the transducer joint's speed is ``y[nq]``) with the
    friction against ``sign`` and, if ``stuck``, the transducer joint held; ``owner``: the
    design's generated module, whose name the compiled closures carry
    (:func:`cosim.cache.owned_njit`)."""
    jit = owned_njit(owner)

    @jit
    def rk4_bearing(p, u, k, y, s, dt, sign, stuck, out, scratch):
        """One RK4 step of bearing_rates (the friction's sign and the stick fixed) from y (ne
        entries) at s over dt into out; scratch: (5, ne)."""
        k1, k2, k3, k4, yt = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
        bearing_rates(p, u, k, y, s, sign, stuck, k1)
        for i in range(ny):
            yt[i] = y[i] + 0.5 * dt * k1[i]
        bearing_rates(p, u, k, yt, s + 0.5 * dt, sign, stuck, k2)
        for i in range(ny):
            yt[i] = y[i] + 0.5 * dt * k2[i]
        bearing_rates(p, u, k, yt, s + 0.5 * dt, sign, stuck, k3)
        for i in range(ny):
            yt[i] = y[i] + dt * k3[i]
        bearing_rates(p, u, k, yt, s + dt, sign, stuck, k4)
        for i in range(ne):
            out[i] = y[i] + dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])

    @jit
    def slip_direction(p, u, k, y, s, rates):
        """The transducer joint at rest (y[nq] = 0) at s: +1 or -1 if the torque holding it
        (q0'' = 0) exceeds the bearing's mu_r |F_A| and it slips that way, 0 if the bearing
        holds it.  (q0'' with the friction against +1 is (q0'' free) - mu_r |F_A| (M^-1)_00:
        its sign against the holding torque's.)"""
        slipping = bool(0)  # not the literal False, which numba would compile a second
        # bearing_rates (and rhs_bearing) for: ~1 s CPU of a cold compile, for one branch
        bearing_rates(p, u, k, y, s, 1.0, slipping, rates)
        if rates[nq] > 0.0:
            return 1.0
        bearing_rates(p, u, k, y, s, -1.0, slipping, rates)
        if rates[nq] < 0.0:
            return -1.0
        return 0.0

    @jit
    def advance_bearing(p, u, k, x, h, n_sub):
        """The transducer joint with the bearing friction over [0, h] on n_sub sub-steps, each
        cut into phases: slipping (RK4 with the friction's sign fixed) up to the instant its
        speed reaches 0, located by bisection of the phase's length (BISECTIONS halvings); at
        rest, stuck (q0 fixed on the rim, q0' = 0, the other coordinates moving with q0'' = 0)
        while the bearing holds it, up to the instant it lets go, located by bisection, from
        which it slips the way the holding torque points.  A let-go is sought where the
        sub-step ends (one shorter than a sub-step inside it is missed); a state at rest
        carries the stick over to the next step.  Past MAX_PHASES phases in a sub-step the
        phase is taken whole (the friction chatters)."""
        y = np.empty(ne)
        out = np.empty(ne)
        rates = np.empty(ne)
        scratch = np.empty((5, ne))
        for i in range(ne):
            y[i] = x[i]
        dt = h / n_sub
        s = 0.0
        for j in range(n_sub):
            end = h if j == n_sub - 1 else (j + 1) * dt
            phases = 0
            while s < end:
                phases += 1
                if y[nq] != 0.0:
                    sign = 1.0 if y[nq] > 0.0 else -1.0
                else:
                    sign = slip_direction(p, u, k, y, s, rates)
                stuck = sign == 0.0
                rk4_bearing(p, u, k, y, s, end - s, sign, stuck, out, scratch)
                if stuck:
                    whole = slip_direction(p, u, k, out, end, rates) == 0.0
                else:
                    whole = sign * out[nq] >= 0.0
                if whole or phases > MAX_PHASES:
                    for i in range(ne):
                        y[i] = out[i]
                    s = end
                    continue
                lo, hi = 0.0, end - s
                for _ in range(BISECTIONS):
                    mid = 0.5 * (lo + hi)
                    rk4_bearing(p, u, k, y, s, mid, sign, stuck, out, scratch)
                    if stuck:
                        before = slip_direction(p, u, k, out, s + mid, rates) == 0.0
                    else:
                        before = sign * out[nq] > 0.0
                    if before:  # the phase goes on past mid
                        lo = mid
                    else:
                        hi = mid
                rk4_bearing(p, u, k, y, s, hi, sign, stuck, out, scratch)
                for i in range(ne):
                    y[i] = out[i]
                y[nq] = 0.0
                s = s + hi
        for i in range(ne):
            x[i] = y[i]

    return advance_bearing
