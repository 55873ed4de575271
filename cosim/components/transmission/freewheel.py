"""Freewheel winding a spiral spring, released into the generator once wound: an event block.

The source's future work: "a freewheel mechanism can be added to the rotation to store elastic
energy into an helical spring.  A release mechanism is activated once the spring is completely
compressed.  It was proved that such a mechanism reduces energy leakage through damping"
(thesis, "Future works").  Here, as in a watch's barrel: the pendulum's shaft (port ``input``)
turns the spring's arbor through a one-way clutch (or, with ``two_way = 1``, a pair of
ratchets that wind on both swings); the spring's outer end, the barrel, is held by a pawl; once
the wound angle reaches ``release_angle_rad`` the pawl lets go and the barrel drives the
generator (port ``output``) through a gear of ratio n, until the wound angle is down to
``lock_angle_rad`` (> 0: the spring's set-up, as a mainspring's), where the pawl catches the
barrel again and the generator's rotor runs on through an overrunning clutch.  SI units, angles
and speeds relative to the housing (the rim)::

    theta  wound angle (arbor - barrel) [rad]       w  generator rotor speed [rad/s]
    tau_in = c k theta    torque on the driving shaft, c = 1 while the clutch drives (w_in > 0;
                          two-way: c = sign(w_in)), else 0                         [N m]
    P_in   power the driving shaft puts into the arbor over the step                 [W]
    locked:    d(k theta^2 / 2)/dt = P_in               J w' = -tau_g(w)
    released:  theta' = P_in / (k theta) - w / n        J w' = k theta / n - tau_g(w)

k [N m/rad] the spring's stiffness (linear, massless, no hysteresis), J the rotor's inertia (the
generator's ``output_inertia_kgm2`` input plus ``output_gear_inertia_kgm2``), tau_g the
generator's torque, linearised over the macro step as the pendulum does it:
tau_g(w) = tau_0 + d (w - w_0), with w_0 the speed the generator was given.  The barrel is
massless, so it stays on the rotor while the spring pushes (k theta > 0) and its catch by the
pawl is no impact; the arbor is massless too (its inertia an optional parameter the driving
shaft carries).  A release delivers 1/2 k (theta_rel^2 - theta_lock^2) from the spring [J].

Coupling at the input: the winding is the work the driving shaft did, not its angle.  Input
``input_work_J`` is the driver's own port energy (the pendulum's ``E_port_shaft_J``), so
P_in = -(its change over the step) / h (under Gauss-Seidel, where the pendulum steps first,
the step's own work; under Jacobi the previous step's).  The clutch's state c over a step is
decided from the shaft's latest speed when the previous step ended, a state, so the torque the
shaft is given and the winding agree.  The light pendulum (m r^2 = 4e-6 kg m2) is decelerated
by the spring's torque (~1e-3 N m) at ~300 rad/s^2: a winding from the held speed (w_in h) or
from the shaft's turn at a held torque made the bond create energy (on WLTC 1.2 and 0.4 times
the drive's work), the shaft reversing inside a step while the clutch still drives.  Booking the
work conserves energy across the bond (what NEPCE-type energy-preserving coupling corrects for;
Benedikt et al., Math. Comput. Model. Dyn. Syst. 19 (2013) 451); the co-simulation's error is
then in the wound angle: where the shaft reverses inside a step, the held torque unwinds the
spring by that backward turn (~1e-4 rad a swing) instead of the pawl holding it, and where it
turns forward inside a step the clutch engages a step late.  Both are first order in the macro
step: transmission_freewheel_wltc.toml's harvest goes 227, 299, 337, 338.5, 331 mJ at 1, 0.5,
0.25, 0.125, 0.0625 ms (within 2 % from 0.25 ms on), so that scenario runs at 0.25 ms.  (The
exact form would put the clutch inside the pendulum's integrator, as its joint spring is: not
done.)

Events inside a macro step (the inputs held over it): while locked, the stored energy is linear
in time, so the release instant is exact, t* = (k theta_rel^2 / 2 - k theta^2 / 2) / P_in, and
the rotor's coasting and its energy integral have closed forms (exponential in d/J); while
released, the spring-rotor system is integrated by RK4 on sub-steps of at most ``RATE_STEP``
over its fastest rate (sqrt(k / (n^2 J)), |d| / J, |P_in| / (k theta_lock^2)), and the lock
instant, where theta crosses theta_lock, is found within the crossing sub-step by regula falsi
(Illinois) on the RK4 step's length, to rounding.  So no energy is lost or made at an event:
the spring holds 1/2 k theta_rel^2 when it lets go (output ``release_spring_energy_J``), and
the ledger closes through a release to the RK4's error (tests/test_transmission.py: <= 1e-9
relative).

Ledger::

    E_port_input  = int P_in dt                E_port_output = -int tau_g(w) w dt       [J]
    E_stored_spring = 1/2 k theta^2            E_stored_rotor = 1/2 J w^2               [J]
"""

from __future__ import annotations

import math

from numba import njit

from ...block import energy, inp, out, param
from ...errors import ConfigError
from ...kernel import Kernel, KernelBlock

RATE_STEP = 0.01  # RK4 sub-step x fastest rate while released: local error ~ 1e-12
LOCATE_TOL = 1e-14  # regula falsi stops when theta is within this x theta_rel of theta_lock
MAX_LOCATE = 100

K, THETA_REL, THETA_LOCK, RATIO, J_GEAR, J_ARBOR, TWO_WAY, THETA0 = range(8)
W_IN, WORK_IN, TAU_OUT, D_OUT, INERTIA_OUT = range(5)
TH, W, RELEASED, COUNT, E_LAST, E_IN, E_OUT, WORK_REF, ENGAGED = range(9)


@njit(cache=True)
def _engaged(p, w_in):
    """+1 while the clutch drives the arbor forward, -1 backward (two-way), 0 while it slips."""
    if w_in > 0.0:
        return 1.0
    return -1.0 if w_in < 0.0 and p[TWO_WAY] != 0.0 else 0.0


@njit(cache=True)
def _coast(w_a, tau0, d, w0, inertia, s):
    """The rotor alone for s seconds from w_a, torque tau0 + d (w - w0): (w after, int tau w)."""
    if d != 0.0:
        rate = d / inertia
        w_inf = w0 - tau0 / d
        delta = w_a - w_inf
        e1 = -math.expm1(-rate * s) / rate
        e2 = -math.expm1(-2.0 * rate * s) / (2.0 * rate)
        return w_inf + delta * math.exp(-rate * s), d * (w_inf * delta * e1 + delta * delta * e2)
    return w_a - tau0 * s / inertia, tau0 * (w_a * s - tau0 * s * s / (2.0 * inertia))


@njit(cache=True)
def _released_rates(p, th, w, power, tau0, d, w0, inertia):
    """d/dt of (theta, w, E_in, E_out) while the barrel drives the rotor, the arbor wound at the
    power ``power`` [W] (theta >= theta_lock > 0)."""
    tau = tau0 + d * (w - w0)
    return (
        power / (p[K] * th) - w / p[RATIO],
        (p[K] * th / p[RATIO] - tau) / inertia,
        power,
        -tau * w,
    )


@njit(cache=True)
def _rk4(p, y, dt, power, tau0, d, w0, inertia):
    """One RK4 step of the released system from y = (theta, w, E_in, E_out)."""
    k1 = _released_rates(p, y[0], y[1], power, tau0, d, w0, inertia)
    k2 = _released_rates(
        p, y[0] + 0.5 * dt * k1[0], y[1] + 0.5 * dt * k1[1], power, tau0, d, w0, inertia
    )
    k3 = _released_rates(
        p, y[0] + 0.5 * dt * k2[0], y[1] + 0.5 * dt * k2[1], power, tau0, d, w0, inertia
    )
    k4 = _released_rates(p, y[0] + dt * k3[0], y[1] + dt * k3[1], power, tau0, d, w0, inertia)
    return (
        y[0] + dt / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        y[1] + dt / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        y[2] + dt / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        y[3] + dt / 6.0 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
    )


@njit(cache=True)
def _locate_lock(p, y, dt, power, tau0, d, w0, inertia):
    """The RK4 step length in (0, dt] that brings theta to theta_lock (Illinois regula falsi on
    f(s) = theta(RK4(y, s)) - theta_lock, f(0) > 0 >= f(dt)): (length, state there)."""
    lo, f_lo, hi = 0.0, y[0] - p[THETA_LOCK], dt
    end = _rk4(p, y, hi, power, tau0, d, w0, inertia)
    f_hi = end[0] - p[THETA_LOCK]
    side = 0
    tol = LOCATE_TOL * p[THETA_REL]
    for _ in range(MAX_LOCATE):
        if abs(f_hi) <= tol:
            break
        s = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        trial = _rk4(p, y, s, power, tau0, d, w0, inertia)
        f = trial[0] - p[THETA_LOCK]
        if f > 0.0:
            lo, f_lo = s, f
            if side == 1:
                f_hi *= 0.5
            side = 1
        else:
            hi, f_hi, end = s, f, trial
            if side == -1:
                f_lo *= 0.5
            side = -1
    return hi, end


@njit(cache=True)
def _outputs(p, x, u, y):
    y[0] = x[ENGAGED] * p[K] * x[TH]  # input_torque_Nm
    y[1] = 0.0  # input_damping_Nms_per_rad
    y[2] = p[J_ARBOR]  # input_inertia_kgm2
    y[3] = x[W]  # output_speed_rad_s
    y[4] = x[TH]  # wound_angle_rad
    y[5] = x[RELEASED]  # releasing
    y[6] = x[COUNT]  # release_count
    y[7] = x[E_LAST]  # release_spring_energy_J
    y[8] = x[E_IN]  # E_port_input_J
    y[9] = x[E_OUT]  # E_port_output_J
    y[10] = 0.5 * p[K] * x[TH] * x[TH]  # E_stored_spring_J
    y[11] = 0.5 * (u[INERTIA_OUT] + p[J_GEAR]) * x[W] * x[W]  # E_stored_rotor_J


@njit(cache=True)
def _advance(p, x, u, t, h):
    if math.isnan(x[WORK_REF]):  # the first step: the driver's work so far is not known yet
        x[WORK_REF] = u[WORK_IN]
    power = -(u[WORK_IN] - x[WORK_REF]) / h  # what the driving shaft did on the arbor [W]
    x[WORK_REF] = u[WORK_IN]
    x[ENGAGED] = _engaged(p, u[W_IN])  # for the next step, from the latest shaft speed
    tau0, d, inertia = u[TAU_OUT], u[D_OUT], u[INERTIA_OUT] + p[J_GEAR]
    if not inertia > 0.0:  # a massless rotor has no motion of its own here: fail the run
        x[W] = math.nan
        return
    w0 = x[W]  # the speed the generator was given, the linearisation's point
    rate = max(
        math.sqrt(p[K] / (p[RATIO] * p[RATIO] * inertia)),
        abs(d) / inertia,
        abs(power) / (p[K] * p[THETA_LOCK] ** 2),
    )
    dt_max = min(h, RATE_STEP / rate) if rate > 0.0 else h
    s = 0.0
    while h - s > 1e-12 * h:
        if x[RELEASED] == 0.0:
            stored = 0.5 * p[K] * x[TH] * x[TH]
            span, fire = h - s, x[TH] >= p[THETA_REL]
            if fire:
                span = 0.0
            elif power > 0.0 and stored + power * span >= 0.5 * p[K] * p[THETA_REL] ** 2:
                span, fire = (0.5 * p[K] * p[THETA_REL] ** 2 - stored) / power, True
            x[W], work = _coast(x[W], tau0, d, w0, inertia, span)
            x[E_OUT] -= work
            wound = max(stored + power * span, 0.0)  # a spring cannot give more than it holds
            x[E_IN] += wound - stored
            x[TH] = math.sqrt(2.0 * wound / p[K])
            s += span
            if not fire:
                break
            x[TH] = max(x[TH], p[THETA_REL])  # the release point, to rounding
            x[RELEASED], x[COUNT] = 1.0, x[COUNT] + 1.0
            x[E_LAST] = 0.5 * p[K] * x[TH] * x[TH]
        else:
            dt = min(dt_max, h - s)
            y = (x[TH], x[W], x[E_IN], x[E_OUT])
            end = _rk4(p, y, dt, power, tau0, d, w0, inertia)
            if end[0] <= p[THETA_LOCK]:
                dt, end = _locate_lock(p, y, dt, power, tau0, d, w0, inertia)
                x[RELEASED] = 0.0
            x[TH], x[W], x[E_IN], x[E_OUT] = end
            if x[RELEASED] == 0.0:
                x[TH] = p[THETA_LOCK]  # the lock point, to the location's tolerance
            s += dt


class FreewheelSpring(KernelBlock):
    """One-way clutch, spiral spring and release into the generator (see the module docstring)."""

    variables = (
        param(
            "spring_stiffness_Nm_per_rad",
            1e-4,
            "N.m/rad",
            "spiral spring stiffness k (illustrative: the source gives none)",
        ),
        param("release_angle_rad", 12.566370614359172, "rad", "wound angle that releases (4 pi)"),
        param(
            "lock_angle_rad",
            3.141592653589793,
            "rad",
            "wound angle at which the pawl locks the barrel again (> 0: the spring's set-up)",
        ),
        param("output_ratio", 1.0, "1", "generator turns per barrel turn n"),
        param("output_gear_inertia_kgm2", 0.0, "kg.m2", "gear inertia turning with the rotor"),
        param("arbor_inertia_kgm2", 0.0, "kg.m2", "arbor inertia the driving shaft carries"),
        param("two_way", 0.0, "1", "1: wind on both swing directions (ratchet pair), 0: one way"),
        param(
            "initial_wound_angle_rad",
            3.141592653589793,
            "rad",
            "wound angle at t0 (at least the lock angle)",
        ),
        inp("input_speed_rad_s", "rad/s", "driving shaft speed (the pendulum's shaft speed)"),
        inp(
            "input_work_J",
            "J",
            "energy the driving shaft's port received so far (the pendulum's E_port_shaft_J)",
        ),
        inp("output_torque_Nm", "N.m", "generator torque against the rotor"),
        inp("output_damping_Nms_per_rad", "N.m.s/rad", "d(generator torque)/d(rotor speed)"),
        inp("output_inertia_kgm2", "kg.m2", "generator rotor inertia"),
        out("input_torque_Nm", "N.m", "torque the arbor exerts against the driving shaft"),
        out("input_damping_Nms_per_rad", "N.m.s/rad", "d(input torque)/d(input speed): 0"),
        out("input_inertia_kgm2", "kg.m2", "inertia the driving shaft carries (the arbor)"),
        out("output_speed_rad_s", "rad/s", "generator rotor speed"),
        out("wound_angle_rad", "rad", "wound angle of the spring theta"),
        out("releasing", "1", "1 while the barrel drives the generator, 0 while locked"),
        out("release_count", "1", "releases so far"),
        out("release_spring_energy_J", "J", "spring energy 1/2 k theta^2 at the last release"),
        energy("port", "input", "mechanical work received from the driving shaft"),
        energy("port", "output", "mechanical work received at the rotor (negative: delivered)"),
        energy("stored", "spring", "elastic energy 1/2 k theta^2"),
        out(
            "E_stored_rotor_J",
            "J",
            "rotor kinetic energy 1/2 J w^2",
            ("output_inertia_kgm2",),
        ),
    )
    kernel = Kernel(_outputs, _advance)
    state_names = (
        "theta",
        "w",
        "released",
        "count",
        "E_last",
        "E_input",
        "E_output",
        "work_ref",
        "engaged",
    )

    def validate_parameters(self):
        self.require_positive(
            "spring_stiffness_Nm_per_rad", "release_angle_rad", "lock_angle_rad", "output_ratio"
        )
        self.require_non_negative(
            "output_gear_inertia_kgm2",
            "arbor_inertia_kgm2",
            "initial_wound_angle_rad",
        )
        p = self.params
        if not (p["lock_angle_rad"] < p["release_angle_rad"]).all():
            raise ConfigError(
                f"{self.name}.lock_angle_rad ({p['lock_angle_rad']}) must be below "
                f"release_angle_rad ({p['release_angle_rad']})"
            )
        if not (p["initial_wound_angle_rad"] >= p["lock_angle_rad"]).all():
            raise ConfigError(
                f"{self.name}.initial_wound_angle_rad ({p['initial_wound_angle_rad']}) must be at "
                f"least lock_angle_rad ({p['lock_angle_rad']}): the pawl holds the set-up"
            )
        if not ((p["two_way"] == 0) | (p["two_way"] == 1)).all():
            raise ConfigError(f"{self.name}.two_way must be 0 or 1, got {p['two_way']}")

    def kernel_initial_state(self):
        start = self.params["initial_wound_angle_rad"]
        return [start, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, 0.0]
