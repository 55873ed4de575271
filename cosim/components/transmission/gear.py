"""Gear train between the pendulum's transducer shaft and the generator, with optional backlash.

The source's future work proposes "a gear train ... to increase the output rotation speed from
the pendulum" (thesis, "Future works").  A gear of ratio n (output turns per input turn) and
efficiency eta, on the input side (port ``input``) a driving shaft, on the output side (port
``output``) a driven one, the generator's.  SI units; speeds relative to the housing.

Rigid gear (``backlash_rad`` b = 0, the default)::

    w_out = n w_in                                                  [rad/s]
    tau_in = n tau_out / eta    if tau_out w_out >= 0 (input drives output)   [N m]
    tau_in = n tau_out eta      otherwise (the output drives the input back)
    d_in  = n^2 d_out / eta  (or x eta)   the interface Jacobian d(tau_in)/d(w_in)
    J_in  = J_gear,in + n^2 (J_gear,out + J_out)   inertia reflected to the input

``tau_out``, ``d_out``, ``J_out`` are the generator's shaft torque, its Jacobian and its rotor
inertia.  The loss is eta's share of the power that crosses the mesh, in whichever direction
it flows, so it is never negative: (1/eta - 1) P_out forward, (1 - eta) |P_out| backward.

Assumptions: a constant efficiency (no load-independent drag torque, no speed dependence;
the default 0.9 is an assumption, not a value of the source); rigid teeth; the
gear's and rotor's inertia reflected as one inertia on the input shaft.  The driving pendulum
carries that inertia as a body turning with its joint (``shaft_inertia_kgm2``, pendulum/base.py):
so the rotor's rotation with the rim is counted once instead of n times, an error of
J_out (n^2 - n) theta'' in the joint torque (1.18e-7 kg m2 x 20 x 10 rad/s^2 ~ 2e-5 N m at
n = 5 in a hard WLTC acceleration, against the pendulum's m g r = 2e-3 N m); with n = 1 use the
pendulum's own ``gear_ratio`` for the exact form.

Backlash (b > 0): the teeth have a free play of b [rad, measured at the input shaft], a dead
band |phi| <= b/2 of the lash angle phi = theta_in - theta_out / n [rad] (0: mid-gap, where a
run starts, the rotor at rest).  The output side (output gear and rotor, inertia
J = J_gear,out + J_out [kg m2]) is then a body of its own, integrated here; the driving shaft
carries only J_gear,in.  Inside the band no torque crosses the mesh; beyond it a flank
sigma = sign(phi) is in contact, a stiff one-sided spring-damper (Kelvin-Voigt) on the
penetration s = |phi| - b/2 [rad]::

    T = sigma max(0, k_c s + c_c s')     contact torque on the input shaft (against the drive) [N m]
    c_c = 2 zeta sqrt(k_c n^2 J)         contact damping [N m s/rad], zeta = contact_damping_ratio
    phi' = w_in - w_out / n              J w_out' = eta_f T / n - tau_g(w_out)
    tau_in = T,   d_in = c_c in contact (else 0),   J_in = J_gear,in

k_c [N m/rad, at the input shaft] the mesh's contact stiffness; the flank never pulls (the
max), so it lets go when k_c s + c_c s' falls to 0, and an overlap left then relaxes with no
torque, its elastic energy lost.  Against a driver at a held speed, an undamped contact
(zeta = 0) lasts pi / omega_c, omega_c = sqrt(eta k_c / (n^2 J)), and returns the rotor at the
relative speed it came in with (restitution 1); with zeta > 0 less (restitution below
exp(-pi zeta / sqrt(1 - zeta^2)) because of the flank's letting go early).  eta_f = eta when the
input drives the output through the flank (sigma w_out >= 0), else 1/eta, decided at every
sub-step's start.  The generator's torque is linearised over the macro step as the pendulum does
it, tau_g(w) = tau_out + d_out (w - w0), w0 the speed it was given.  Over a macro step the input
speed is held; the output side is integrated by RK4 on sub-steps of at most ``RATE_STEP`` over
its fastest rate (omega_c, c_c / (n^2 J eta), |d_out| / J), and every touch-down and
lift-off is located inside its sub-step by regula falsi (Illinois) on the RK4 step's length, so
each piece has a smooth right-hand side and the ledger closes to the RK4's error
(tests/components/transmission/test_transmission.py).

The contact couples the pendulum and the rotor through torques held over the macro step
(explicit coupling of a spring), so the contact mode, at least omega_c, must be resolved by the
macro step: the run's step check (:meth:`GearTrain.step_check`) compares its period with the
macro step.  That bounds k_c far below a real mesh's stiffness (the default 0.2 N m/rad, at 5:1
and eta 0.9 on the 16N78, gives omega_c ~ 250 rad/s, 25 macro steps of 1 ms per period, and a
static deflection ~ 5e-3 rad under 1e-3 N m): illustrative, as are b and zeta (the source gives
no gear), and not validated.  A real mesh is ~10^3 stiffer: ISO 6336-1's single-tooth stiffness
c' ~ 14 N/(mm um) per mm of face width gives, for a pinion of 3 mm face and 3 mm base radius,
14e9 N/m2 * 3e-3 m * (3e-3 m)^2 ~ 400 N m/rad.  That check is a lower bound: the contact torque
held over a macro step also lags the driving shaft's own deceleration in an impact, an error
first order in the step that a light driver makes large, so with backlash the run's energy
residual is the guard.  Give the input gear an inertia: the rigid gear's reflected rotor is no
longer on the driving shaft, and the WLTC chain's double pendulum (transmission_gear_wltc.toml,
b = 1 deg, the defaults) with a massless input side runs ~25x slower and its first 20 s have an
energy residual of -88 % at 1 ms (the bond to the pendulum makes 17 mJ).  With
``input_gear_inertia_kgm2`` = 1.18e-7 kg m2 (about the rotor's) its first 60 s harvest 0.363,
0.328, 0.338, 0.330 mJ at 1, 0.5, 0.25, 0.1 ms (residual -1.2, -1.0, -0.39, -0.04 %), against
1.017 mJ rigid.  See also docs/physics.md §Transmissions.

Ledger (inputs held over the step, as the generator holds its speed)::

    E_port_input  += tau_in w_in h        E_port_output -= tau_out w_out h     rigid      [J]
    E_loss_gear   += tau_in w_in h - tau_out w_out h
    E_port_input = int T w_in dt          E_port_output = -int tau_g w_out dt   backlash
    E_loss_gear = int (1 - eta_f) T w_out / n dt
    E_loss_contact = int (T phi' - d/dt(k_c s+^2 / 2)) dt  (c_c s'^2 in contact)
    E_stored_contact = k_c s+^2 / 2       E_stored_rotor = J w_out^2 / 2     (0 when rigid)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...block import Capability, energy, inp, out, param
from ...errors import ConfigError
from ...kernel import Kernel, KernelBlock
from ..stepping import illinois, rk4

RATE_STEP = 0.02  # RK4 sub-step x fastest rate of the output side: local error ~ 1e-10
LOCATE_TOL = 1e-13  # regula falsi stops within this x (b + |phi|) of a touch-down / lift-off
MAX_LOCATE = 100
MAX_PIECES = 1000  # pieces of one macro step before events are no longer located (grazing)

RATIO, EFFICIENCY, J_IN, J_OUT, BACKLASH, K_C, ZETA = range(7)
W_IN, TAU_OUT, D_OUT, INERTIA_OUT = range(4)
E_IN, E_OUT, E_LOSS, PHI, W, E_CONTACT = range(6)


@njit(cache=True)
def _efficiency_factor(p, u):
    """1/eta when the input drives the output (tau_out w_out >= 0), eta when it is driven."""
    forward = u[TAU_OUT] * u[W_IN] * p[RATIO] >= 0.0
    return 1.0 / p[EFFICIENCY] if forward else p[EFFICIENCY]


@njit(cache=True)
def _contact_damping(p, inertia):
    """c_c = 2 zeta sqrt(k_c n^2 J) [N m s/rad]."""
    return 2.0 * p[ZETA] * math.sqrt(p[K_C] * p[RATIO] * p[RATIO] * inertia)


@njit(cache=True)
def _flank(p, phi, rel, c):
    """The flank in contact: +1 driving, -1 reverse, 0 none (inside the band, or letting go:
    k_c s + c_c s' <= 0); ``rel`` = phi' [rad/s]."""
    half = 0.5 * p[BACKLASH]
    sigma = 1.0 if phi > half else (-1.0 if phi < -half else 0.0)
    if sigma != 0.0 and p[K_C] * (sigma * phi - half) + c * sigma * rel <= 0.0:
        return 0.0
    return sigma


@njit(cache=True)
def _contact_torque(p, phi, rel, c):
    """T [N m] on the input shaft, the clipped law of the module docstring."""
    sigma = _flank(p, phi, rel, c)
    if sigma == 0.0:
        return 0.0
    return sigma * (p[K_C] * (sigma * phi - 0.5 * p[BACKLASH])) + c * rel


@njit(cache=True)
def _overlap(p, phi):
    """s+ = max(|phi| - b/2, 0) [rad]."""
    return max(abs(phi) - 0.5 * p[BACKLASH], 0.0)


@njit(cache=True)
def _rates(p, y, sigma, eta_f, w_in, c, tau0, d, w0, inertia):
    """d/dt of y = (phi, w, E_in, E_out, E_gear, E_contact) with flank ``sigma`` held (its law
    unclipped: the smooth extension between located events)."""
    n = p[RATIO]
    phi, w = y[0], y[1]
    rel = w_in - w / n
    if sigma != 0.0:
        torque = sigma * p[K_C] * (sigma * phi - 0.5 * p[BACKLASH]) + c * rel
        contact_loss = c * rel * rel
    else:  # free; an overlap left by a lift-off relaxes with no torque, its energy lost
        torque = 0.0
        contact_loss = -p[K_C] * _overlap(p, phi) * (1.0 if phi > 0.0 else -1.0) * rel
    tau_g = tau0 + d * (w - w0)
    return (
        rel,
        (eta_f * torque / n - tau_g) / inertia,
        torque * w_in,
        -tau_g * w,
        (1.0 - eta_f) * torque * w / n,
        contact_loss,
    )


# one RK4 step of the output side from y (a 6-tuple, :func:`_rates`)
_rk4 = rk4(_rates, f"{__name__}.output_side")


@njit(cache=True)
def _event(p, y, sigma, w_in, c):
    """> 0 while the piece's flank state holds, crossing 0 at its event [rad]: in contact the
    contact force over k_c (lift-off); free, minus the larger of min(s, s + c_c s' / k_c) over
    both flanks (touch-down)."""
    half, rel, ratio = 0.5 * p[BACKLASH], w_in - y[1] / p[RATIO], c / p[K_C]
    if sigma != 0.0:
        return sigma * y[0] - half + ratio * sigma * rel
    drive = min(y[0] - half, y[0] - half + ratio * rel)
    back = min(-y[0] - half, -y[0] - half - ratio * rel)
    return -max(drive, back)


# a touch-down or lift-off inside an RK4 step
_locate = illinois(_rk4, _event, MAX_LOCATE, f"{__name__}.contact")


@njit(cache=True)
def _outputs(p, x, u, y):
    n = p[RATIO]
    if p[BACKLASH] == 0.0:
        factor = _efficiency_factor(p, u)
        y[0] = n * u[TAU_OUT] * factor  # input_torque_Nm
        y[1] = n * n * u[D_OUT] * factor  # input_damping_Nms_per_rad
        y[2] = p[J_IN] + n * n * (p[J_OUT] + u[INERTIA_OUT])  # input_inertia_kgm2
        y[3] = n * u[W_IN]  # output_speed_rad_s
        y[10], y[11] = 0.0, 1.0  # lash_angle_rad, contact_flank: always engaged
    else:
        c = _contact_damping(p, p[J_OUT] + u[INERTIA_OUT])
        rel = u[W_IN] - x[W] / n
        sigma = _flank(p, x[PHI], rel, c)
        y[0] = _contact_torque(p, x[PHI], rel, c)
        y[1] = c if sigma != 0.0 else 0.0
        y[2] = p[J_IN]
        y[3] = x[W]
        y[10], y[11] = x[PHI], sigma
    y[4], y[5], y[6], y[7] = x[E_IN], x[E_OUT], x[E_LOSS], x[E_CONTACT]
    s = _overlap(p, x[PHI])
    y[8] = 0.5 * p[K_C] * s * s  # E_stored_contact_J
    y[9] = 0.5 * (p[J_OUT] + u[INERTIA_OUT]) * x[W] * x[W]  # E_stored_rotor_J


@njit(cache=True)
def _advance(p, x, u, t, h):
    if p[BACKLASH] == 0.0:
        _advance_rigid(p, x, u, h)
    else:
        _advance_backlash(p, x, u, h)


@njit(cache=True)
def _advance_rigid(p, x, u, h):
    n = p[RATIO]
    p_in = n * u[TAU_OUT] * _efficiency_factor(p, u) * u[W_IN]  # [W]
    p_out = u[TAU_OUT] * n * u[W_IN]
    x[E_IN] += p_in * h
    x[E_OUT] -= p_out * h
    x[E_LOSS] += (p_in - p_out) * h


@njit(cache=True)
def _advance_backlash(p, x, u, h):
    n, inertia = p[RATIO], p[J_OUT] + u[INERTIA_OUT]
    if not inertia > 0.0:  # a massless output side has no motion of its own: fail the run
        x[W] = math.nan
        return
    w_in, tau0, d, w0 = u[W_IN], u[TAU_OUT], u[D_OUT], x[W]
    c = _contact_damping(p, inertia)
    eta = p[EFFICIENCY]
    rate = max(
        math.sqrt(p[K_C] / (eta * n * n * inertia)), c / (eta * n * n * inertia), abs(d) / inertia
    )
    dt_max = min(h, RATE_STEP / rate)
    y = (x[PHI], x[W], x[E_IN], x[E_OUT], x[E_LOSS], x[E_CONTACT])
    s, pieces, forced = 0.0, 0, math.nan
    while h - s > 1e-12 * h:
        pieces += 1
        # after a located event its new flank state (the state is at the event, to the
        # location's tolerance, where re-deriving it could give the old one back)
        sigma = forced if not math.isnan(forced) else _flank(p, y[0], w_in - y[1] / n, c)
        forced = math.nan
        eta_f = eta if sigma * y[1] >= 0.0 else 1.0 / eta
        dt = min(dt_max, h - s)
        end = _rk4(p, y, dt, sigma, eta_f, w_in, c, tau0, d, w0, inertia)
        crossed = _event(p, end, sigma, w_in, c) <= 0.0 <= _event(p, y, sigma, w_in, c)
        if crossed and pieces <= MAX_PIECES:  # past that, a grazing contact: plain sub-steps
            dt, end = _locate(
                p,
                y,
                dt,
                (sigma, eta_f, w_in, c, tau0, d, w0, inertia),
                (sigma, w_in, c),
                LOCATE_TOL * (p[BACKLASH] + abs(y[0])),
                0.0,
            )
            forced = 0.0 if sigma != 0.0 else (1.0 if end[0] > 0.0 else -1.0)
        y = end
        s += dt
    x[PHI], x[W], x[E_IN], x[E_OUT], x[E_LOSS], x[E_CONTACT] = y


class GearTrain(KernelBlock):
    """Gear train of ratio n and efficiency eta, rigid or with backlash (module docstring)."""

    capabilities = KernelBlock.capabilities | {Capability.STEP_CHECK}

    variables = (
        param("ratio", 5.0, "1", "gear ratio n: output (generator) turns per input turn"),
        param(
            "efficiency",
            0.9,
            "1",
            "mesh efficiency eta in either direction (an assumption: one small gear stage)",
        ),
        param("input_gear_inertia_kgm2", 0.0, "kg.m2", "gear inertia turning with the input"),
        param("output_gear_inertia_kgm2", 0.0, "kg.m2", "gear inertia turning with the output"),
        param(
            "backlash_rad",
            0.0,
            "rad",
            "free play b at the input shaft (dead band +-b/2); 0: rigid teeth",
        ),
        param(
            "contact_stiffness_Nm_per_rad",
            0.2,
            "N.m/rad",
            "tooth contact stiffness k_c at the input shaft, with backlash (illustrative: "
            "bounded by the macro step, see the step check)",
        ),
        param(
            "contact_damping_ratio",
            0.5,
            "1",
            "tooth contact damping zeta: c_c = 2 zeta sqrt(k_c n^2 J), with backlash "
            "(illustrative)",
        ),
        inp("input_speed_rad_s", "rad/s", "input shaft speed (the pendulum's shaft speed)"),
        inp("output_torque_Nm", "N.m", "torque the output shaft's load exerts against it"),
        inp("output_damping_Nms_per_rad", "N.m.s/rad", "d(output torque)/d(output speed)"),
        inp("output_inertia_kgm2", "kg.m2", "inertia turning with the output shaft (the rotor)"),
        out(
            "input_torque_Nm",
            "N.m",
            "torque the input shaft exerts against its drive",
            ("input_speed_rad_s", "output_torque_Nm", "output_inertia_kgm2"),
        ),
        out(
            "input_damping_Nms_per_rad",
            "N.m.s/rad",
            "d(input torque)/d(input speed) (interface Jacobian)",
            (
                "input_speed_rad_s",
                "output_torque_Nm",
                "output_damping_Nms_per_rad",
                "output_inertia_kgm2",
            ),
        ),
        out(
            "input_inertia_kgm2",
            "kg.m2",
            "inertia reflected to the input shaft",
            ("output_inertia_kgm2",),
        ),
        out(
            "output_speed_rad_s",
            "rad/s",
            "output shaft speed (n w_in when rigid)",
            ("input_speed_rad_s",),
        ),
        energy("port", "input", "mechanical work received at the input shaft"),
        energy("port", "output", "mechanical work received at the output shaft (negative)"),
        energy("loss", "gear", "mesh loss (1 - eta share of the power through the mesh)"),
        energy("loss", "contact", "tooth contact damping loss (backlash)"),
        energy("stored", "contact", "elastic energy of the tooth contact (backlash)"),
        out(
            "E_stored_rotor_J",
            "J",
            "kinetic energy of the output side 1/2 J w_out^2 (backlash; 0 when rigid: the "
            "driving shaft carries the rotor)",
            ("output_inertia_kgm2",),
        ),
        out("lash_angle_rad", "rad", "lash angle phi = theta_in - theta_out / n (0: mid-gap)"),
        out(
            "contact_flank",
            "1",
            "+1 driving flank, -1 reverse flank, 0 free (rigid: 1)",
            ("input_speed_rad_s", "output_inertia_kgm2"),
        ),
    )
    kernel = Kernel(_outputs, _advance)
    state_names = ("E_input", "E_output", "E_gear", "phi", "w_out", "E_contact")

    def validate_parameters(self):
        self.require_positive("ratio", "efficiency", "contact_stiffness_Nm_per_rad")
        self.require_non_negative(
            "input_gear_inertia_kgm2",
            "output_gear_inertia_kgm2",
            "backlash_rad",
            "contact_damping_ratio",
        )
        if not (self.params["efficiency"] <= 1.0).all():
            raise ConfigError(
                f"{self.name}.efficiency must be in (0, 1], got {self.params['efficiency']}"
            )
        if not (np.isfinite(self.params["backlash_rad"])).all():
            raise ConfigError(
                f"{self.name}.backlash_rad must be finite, got {self.params['backlash_rad']}"
            )

    def kernel_initial_state(self):
        return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

    def step_check(self, statistics, macro_step_s: float) -> dict | None:
        """With backlash, how finely the macro step resolves the tooth contact's mode, which
        couples the rotor and the driving shaft across macro steps: omega_c =
        sqrt(eta k_c / (n^2 J)), a lower bound of the coupled mode (the driving shaft's own
        inertia raises it).  None when rigid or for a batch."""
        if self.batch_shape or float(self.params["backlash_rad"]) == 0.0:
            return None
        p = {k: float(v) for k, v in self.params.items() if np.ndim(v) == 0}
        if "output_inertia_kgm2" in statistics.index:
            rotor = float(statistics.loc["output_inertia_kgm2", "max"])
        else:  # the generator's rotor inertia, as handed back at the run's end
            rotor = float(self.inputs.get("output_inertia_kgm2", 0.0))
        inertia = p["ratio"] ** 2 * (p["output_gear_inertia_kgm2"] + rotor)
        if not inertia > 0.0:
            return None
        omega = math.sqrt(p["efficiency"] * p["contact_stiffness_Nm_per_rad"] / inertia)
        period = 2.0 * math.pi / omega
        stiffness = inertia * (2.0 * math.pi / (20.0 * macro_step_s)) ** 2 / p["efficiency"]
        return {
            "component": self.name,
            "what": "tooth contact mode (backlash), coupled across the macro step",
            "period_s": period,
            "integration_step_s": macro_step_s,
            "steps_per_period": period / macro_step_s,
            "remedy": (
                f"--step {period / 20:.2g} or --set "
                f"{self.name}.contact_stiffness_Nm_per_rad={stiffness:.2g}"
            ),
        }
