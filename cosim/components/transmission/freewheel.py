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
    tau_in                torque of the clutch on the driving shaft, by its mode:  [N m]
        slipping forward (w_in > 0)      tau_in = k theta  (two-way, backward: -k theta)
        free (one-way, w_in < 0)         tau_in = 0
        stuck (w_in = 0)                 |tau_in| <= k theta, two-way; 0 <= tau_in <= k theta,
                                         one-way: whatever holds the shaft at rest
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
the step's own work; under Jacobi the previous step's).  The clutch's mode over a step is
decided when the previous step ended, a state, so the torque the shaft is given and the winding
agree.  Booking the work conserves energy across the bond (what NEPCE-type energy-preserving
coupling corrects for; Benedikt et al., Math. Comput. Model. Dyn. Syst. 19 (2013) 451).

The stick phase. The one-way clutch is a Coulomb element with the band [0, k theta] (two-way:
[-k theta, k theta]): while the shaft's driving torque lies in the band the shaft stays at rest
(Filippov's sliding solution; Leine & Nijmeijer, *Dynamics and Bifurcations of Non-Smooth
Mechanical Systems*, Springer 2004, ch. 2-3). The double pendulum's joint is light (effective
inertia 1/(M^-1)_00 ~ 1.3e-7 kg m2 with the elbow free), so a held k theta = 0.3-1.3e-3 N m
changes its speed by 2-10 rad/s in a 1 ms step: with only the two slipping modes, the clutch
chattered through every stick phase, each engaged step reversing the shaft and unwinding the
spring (on the first 120 s of transmission_freewheel_wltc.toml, 23 000 one-step engagements at 1
ms; 15.2 mJ of unwinding against 65.9 mJ wound), and the wound work went 50.67, 57.20, 57.63,
57.24 mJ at 1, 0.5, 0.25, 0.125 ms, converging to a wrong limit. Here the stick is a mode of its
own, held over the step as a stiff viscous lock tau_in = D w_in (the ``input_torque_Nm`` D
w_hold and ``input_damping_Nms_per_rad`` D, the pendulum's linearisation tau0 + d (w - w_hold)
being then exactly D w), D = k theta_rel / ``stick_creep_speed_rad_s``: Karnopp's idea of a
stick band in speed (Karnopp, J. Dyn. Syst. Meas. Control 107 (1985) 100), its torque found by
the driver's own integrator (the pendulum takes its L-stable Radau IIA for the stiff D). The
mode is switched where a step ends, from the shaft's speed w there and the torque the lock held,
D w::

    slipping forward, w <= 0 (reversed inside the step)   -> stuck
    free, w > 0 (it turned forward inside the step)       -> stuck
    stuck, D w > k theta                                  -> slipping forward
    stuck, D w < 0 (one-way; two-way: < -k theta)         -> free (two-way: slipping backward)

so each stick is entered and left once, a step late at most, instead of chattered through.  The
lock's work, int D w^2 dt (the shaft's residual speed caught, and its creep at tau/D), winds
nothing: ``E_loss_clutch_J``, the port's work in a stuck step.  It goes to 0 with the step and
the creep speed (0.02 mJ of 55 mJ on WLTC's first 120 s).  Against the exact event-located
stick-slip of the double pendulum (tests/components/transmission/test_transmission.py, 2 s at
30 rad/s, 38 sticks) the spring's wound energy is -0.52 % off at 1 ms and -0.05 % at 0.25 ms
(chattered: -6.9 % and +0.6 %; two-way, 34 sticks: -0.19 % and -0.02 %); on WLTC's first
120 s it is 54.99, 54.98, 54.99, 54.99 mJ at 1, 0.5, 0.25, 0.125 ms.
A shaft reversing inside a slipping step still unwinds the spring by its backward turn, once
per stick (second order in the step).  (With the pendulum's ``bearing_friction_radius_m`` > 0
its located bearing stick takes RK4 sub-steps fine enough for D: slow, not measured.)

Events inside a macro step (the inputs held over it): while locked, the stored energy is linear
in time, so the release instant is exact, t* = (k theta_rel^2 / 2 - k theta^2 / 2) / P_in, and
the rotor's coasting and its energy integral have closed forms (exponential in d/J); while
released, the spring-rotor system is integrated by RK4 on sub-steps of at most ``RATE_STEP``
over its fastest rate (sqrt(k / (n^2 J)), |d| / J, |P_in| / (k theta_lock^2)), and the lock
instant, where theta crosses theta_lock, is found within the crossing sub-step by regula falsi
(Illinois) on the RK4 step's length, to rounding.  So no energy is lost or made at an event:
the spring holds 1/2 k theta_rel^2 when it lets go (output ``release_spring_energy_J``), and
the ledger closes through a release to the RK4's error
(tests/components/transmission/test_transmission.py: <= 1e-9 relative).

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
from ..stepping import illinois, rk4

RATE_STEP = 0.01  # RK4 sub-step x fastest rate while released: local error ~ 1e-12
LOCATE_TOL = 1e-14  # regula falsi stops when theta is within this x theta_rel of theta_lock
MAX_LOCATE = 100

K, THETA_REL, THETA_LOCK, RATIO, J_GEAR, J_ARBOR, TWO_WAY, THETA0, CREEP = range(9)
W_IN, WORK_IN, TAU_OUT, D_OUT, INERTIA_OUT = range(5)
TH, W, RELEASED, COUNT, E_LAST, E_IN, E_OUT, WORK_REF, CLUTCH, W_HOLD, E_CLUTCH = range(11)
FREE, FORWARD, BACKWARD, STUCK = 0.0, 1.0, -1.0, 2.0  # the clutch's modes (x[CLUTCH])


@njit(cache=True)
def _stick_damping(p):
    """D [N m s/rad]: the stuck clutch carries its largest torque k theta_rel at the creep speed."""
    return p[K] * p[THETA_REL] / p[CREEP]


@njit(cache=True)
def _next_mode(p, mode, w_in, theta):
    """The clutch's mode over the next step, from its mode over this one and the shaft's speed
    w_in where this one ended (the spring's torque k theta there the clutch's limit)."""
    two_way = p[TWO_WAY] != 0.0
    if mode == STUCK:
        hold, limit = _stick_damping(p) * w_in, p[K] * theta  # the torque it held at the end
        if hold > limit:
            return FORWARD
        if two_way and hold < -limit:
            return BACKWARD
        return FREE if hold < 0.0 and not two_way else STUCK
    if mode == FORWARD:
        return FORWARD if w_in > 0.0 else STUCK  # reversed inside the step: the clutch catches
    if mode == BACKWARD:
        return BACKWARD if w_in < 0.0 else STUCK
    return STUCK if w_in > 0.0 or (two_way and w_in < 0.0) else FREE  # turned forward: caught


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
def _released_rates(p, y, power, tau0, d, w0, inertia):
    """d/dt of y = (theta, w, E_in, E_out) while the barrel drives the rotor, the arbor wound at
    the power ``power`` [W] (theta >= theta_lock > 0)."""
    th, w = y[0], y[1]
    tau = tau0 + d * (w - w0)
    return (
        power / (p[K] * th) - w / p[RATIO],
        (p[K] * th / p[RATIO] - tau) / inertia,
        power,
        -tau * w,
    )


# one RK4 step of the released system from y = (theta, w, E_in, E_out)
_rk4 = rk4(_released_rates, f"{__name__}.released")


@njit(cache=True)
def _past_lock(p, y):
    """theta - theta_lock [rad]: > 0 while the barrel drives the rotor (the lock's event)."""
    return y[0] - p[THETA_LOCK]


# theta back to theta_lock in an RK4 step
_locate_lock = illinois(_rk4, _past_lock, MAX_LOCATE, f"{__name__}.lock")


@njit(cache=True)
def _outputs(p, x, u, y):
    if x[CLUTCH] == STUCK:  # tau = D w: tau0 = D w_hold, w_hold the shaft's speed at the start
        y[0] = _stick_damping(p) * x[W_HOLD]  # input_torque_Nm
        y[1] = _stick_damping(p)  # input_damping_Nms_per_rad
    else:
        y[0] = x[CLUTCH] * p[K] * x[TH]
        y[1] = 0.0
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
    y[12] = x[E_CLUTCH]  # E_loss_clutch_J
    y[13] = 1.0 if x[CLUTCH] == STUCK else 0.0  # clutch_stuck


@njit(cache=True)
def _advance(p, x, u, t, h):
    if math.isnan(x[WORK_REF]):  # the first step: the driver's work so far is not known yet
        x[WORK_REF] = u[WORK_IN]
    power = -(u[WORK_IN] - x[WORK_REF]) / h  # what the driving shaft did on the arbor [W]
    x[WORK_REF] = u[WORK_IN]
    if x[CLUTCH] == STUCK:  # received at the port, but the stick's D w^2 winds nothing: a loss
        x[E_IN] += power * h
        x[E_CLUTCH] += power * h
        power = 0.0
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
                args = (power, tau0, d, w0, inertia)
                dt, end = _locate_lock(p, y, dt, args, (), LOCATE_TOL * p[THETA_REL], 0.0)
                x[RELEASED] = 0.0
            x[TH], x[W], x[E_IN], x[E_OUT] = end
            if x[RELEASED] == 0.0:
                x[TH] = p[THETA_LOCK]  # the lock point, to the location's tolerance
            s += dt
    x[CLUTCH] = _next_mode(p, x[CLUTCH], u[W_IN], x[TH])  # for the next step
    x[W_HOLD] = u[W_IN]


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
        param(
            "stick_creep_speed_rad_s",
            1e-3,
            "rad/s",
            "shaft speed at which the stuck clutch carries k theta_rel (its lock D = k theta_rel "
            "/ this, a regularisation: smaller is stiffer)",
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
        energy("loss", "clutch", "work the stuck clutch's regularisation D w took (winds nothing)"),
        out("clutch_stuck", "1", "1 while the clutch holds the shaft at rest (tau = D w)"),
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
        "clutch",
        "w_hold",
        "E_clutch",
    )

    def validate_parameters(self):
        self.require_positive(
            "spring_stiffness_Nm_per_rad",
            "release_angle_rad",
            "lock_angle_rad",
            "output_ratio",
            "stick_creep_speed_rad_s",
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
        return [start, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, FREE, 0.0, 0.0]
