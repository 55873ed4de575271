"""DC generator with RL armature: Portescap 16N78 Athlonix (coreless, brushed).

Equations (SI; thesis eq. 3.1, 3.6, 3.7; docs/physics.md §DC generator)::

    L di/dt = kE*w - R_G*i - v               armature mesh   [V]
    tau     = kT*i + T_c*tanh(w/w_s) + b*w   shaft torque    [N m]

``w`` is the shaft speed relative to the housing [rad/s], ``v`` the terminal
voltage [V], ``i`` the armature current [A] flowing out of the + terminal.
The Coulomb friction ``T_c`` is smoothed over ``w_s``; the viscous part ``b``
is fitted to the datasheet's no-load current (4.0 mA at 8200 rpm:
b = (kT*I0 - T_c)/w0).  The rotor turns with the driving shaft, so its inertia
J is not applied here as a delayed torque: it is an output
(``shaft_inertia_kgm2``) that the driving mechanism adds to its own equations
exactly (the pendulum's rigid-body model includes it, with the rim's
rotation), and the rotor's kinetic energy is booked there.

Stiff coupling
--------------
L/(R_G + R_load) is ~20 us.  The load is seen through its Thevenin equivalent
at the terminals, v = v_th + R_th*i (inputs ``terminal_source_voltage_V`` and
``terminal_resistance_ohm``; a resistor is (0, R), a nonlinear load gives the
tangent of its characteristic, a load that only knows its voltage gives (v, 0),
a held voltage).  Over a step the mesh equation is then linear with constant
coefficients and is solved *exactly* (exponential), so it is stable and
accurate at any macro step.  The energy integrals over the step (charge, i^2)
are exact too, so the generator's own ledger closes to rounding.  The
mechanical side gets the same treatment: the output
``shaft_damping_Nms_per_rad`` = d(tau)/dw (quasi-static electrical damping
kE*kT/(R_G + R_th) plus the friction slope) lets the driver linearise the
torque over its step instead of holding it.  A nonlinear load (rectifier,
PMIC) reads the generator's own pair (``emf_V``, ``source_resistance_ohm``)
to place its tangent at the operating point it will reach.  See docs/coupling.md.

A load that turns off
---------------------
The speed is held over the step, so the current relaxes to each step's point
within L/(R_G + R_th) (~40 us through a conducting bridge) and lags it by that
much: the charge that lag withholds while a pulse rises (tau*i per step's rise)
is owed back as the current runs down.  When a bridge stops conducting, its
new tangent is the off-state one (MOhm): against it, at the held EMF below the
threshold, the armature's current would collapse within nanoseconds and the
lag's charge would never reach the terminals, once per pulse, an error of
tau*(the last conducting current) that a step of h makes ~h/2*|di/dt|: first
order (-0.52 % of the harvest at 1 ms for the active bridge on a 94 Hz EMF of
5 V peak into 2.5 V).  So in the step where the load's line turns off (its
mesh time constant TURN_OFF_RATIO times shorter than the last step's, the two
tangent points on either side of the lines' crossing, the current still on the
conducting side), the current runs down along the last step's line at the EMF
where the two lines meet (the bridge's threshold): as the real current does
around the EMF's crossing.  The step's shaft work is booked at that EMF, so the
generator's own ledger still closes; the difference to the held speed's work
shows as the shaft bond's coupling error.  The state keeps the last step's
line (v_th, R_th) and its tangent point's current for this.

The load's torque law (opt-in)
------------------------------
With ``[coupling] shaft_law = true`` a scenario runs :class:`ShaftLawGenerator` instead: the
driving pendulum evaluates at every stage, on the rectifier's lines (v_k [V], R_k [Ohm])::

    tau(w) = T_c*tanh(w/w_s) + b*w + kT*sign(w)*|i|(w)                 [N m]
    |i|(w) = max(0, max_k (kE*|w| - v_k)/(R_G + R_k))  (quasi-static)  [A]

and the generator books the stages' integrals (:mod:`cosim.components.shaft_law`,
docs/design_notes/load_torque_law.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..block import energy, inp, out, param
from ..kernel import Kernel, KernelBlock, Staged
from ..provenance import ds
from .shaft_law import (
    INTEGRALS,
    LAW_INPUTS,
    LAW_UNITS,
    LINE_NAMES,
    LINE_UNITS,
    TERMINAL_INTEGRALS,
)

RPM = 2 * np.pi / 60  # rad/s per rpm
PORTESCAP = "Portescap 16N78 Athlonix datasheet (thesis Table 3.1)"

# the law's outputs that pass the rectifier's lines on, and the line input each depends on
LINE_DEPENDS = {law: (line,) for law, line in zip(LAW_INPUTS[6:], LINE_NAMES, strict=True)}

_DATASHEET = {
    "emf_constant_Vs_per_rad": 2.90e-3 / RPM,
    "torque_constant_Nm_per_A": 27.7e-3,
    "resistance_ohm": 60.5,
    "inductance_H": 2.40e-3,
    "rotor_inertia_kgm2": 1.18e-7,
    "friction_torque_Nm": 0.08e-3,
    "viscous_friction_Nms_per_rad": (27.7e-3 * 4.0e-3 - 0.08e-3) / (8200 * RPM),
}
_K_OMEGA_59 = 1.576e-3 / RPM  # V s/rad at 59 ohm, thesis bench characterisation
_MEASURED_KE = (1 + 63.4 / 59.0) * _K_OMEGA_59  # thesis eq. 3.8


# Kernel layout (cosim.kernel): p = the parameters in declaration order,
# u = (shaft speed, v_th, R_th), y = the outputs in declaration order, x = the current, the
# ledger's integrals, then the last step's load line (v_th, R_th; R_th = inf: none yet) and
# the current of its tangent point (see "A load that turns off").
KE, KT, RG, L, J, TC, B, WS, I0 = range(9)
X_I, E_SHAFT, E_TERMINAL, E_COPPER, E_FRICTION, E_CONVERSION, V_LAST, R_LAST, I_LAST = range(9)
# a load line whose mesh time constant is this many times shorter than the last step's is a
# load turning off (a bridge's switches or diodes ceasing to conduct), not the smooth bend of a
# diode's characteristic from one step to the next
TURN_OFF_RATIO = 10.0


@njit(cache=True)
def _friction(p, w):
    """Coulomb (smoothed) plus viscous friction torque [N m] at shaft speed w [rad/s], and its
    slope d(torque)/dw [N m s/rad] (sech^2 = 1 - tanh^2: one transcendental)."""
    smooth = math.tanh(w / p[WS])
    return p[TC] * smooth + p[B] * w, p[TC] / p[WS] * (1.0 - smooth * smooth) + p[B]


@njit(cache=True)
def _shaft(p, w, r_th):
    """The friction torque [N m] at shaft speed w [rad/s] and the shaft's damping
    d(tau)/dw [N m s/rad] into a load of Thevenin resistance r_th [Ohm]."""
    friction, slope = _friction(p, w)
    return friction, p[KE] * p[KT] / (p[RG] + r_th) + slope


@njit(cache=True)
def _outputs(p, x, u, y):
    friction, damping = _shaft(p, u[0], u[2])
    _outputs_at(p, x, u, friction, damping, y)


@njit(cache=True)
def _outputs_at(p, x, u, friction, damping, y):
    """The outputs, given :func:`_shaft` of the inputs."""
    w, v_th, r_th = u[0], u[1], u[2]
    y[0] = p[KT] * x[X_I] + friction  # shaft_torque_Nm
    y[1] = damping  # shaft_damping_Nms_per_rad
    y[2] = p[J]  # shaft_inertia_kgm2
    y[3] = x[X_I]  # terminal_current_A
    y[4] = (
        v_th + r_th * x[X_I] if r_th < math.inf else p[KE] * w - p[RG] * x[X_I]
    )  # terminal_voltage_V (open: EMF)
    y[5] = p[KE] * w  # emf_V
    y[6] = p[RG]  # source_resistance_ohm
    y[7], y[8], y[9], y[10], y[11] = (
        x[E_SHAFT],
        x[E_TERMINAL],
        x[E_COPPER],
        x[E_FRICTION],
        x[E_CONVERSION],
    )
    y[12] = 0.5 * p[L] * x[X_I] ** 2  # E_stored_magnetic_J


@njit(cache=True)
def _relax(p, i0, e, v_th, r_th, s):
    """The mesh from current i0 [A] against the line v = v_th + r_th*i for s [s] at EMF e [V]:
    (end current [A], charge [C], integral of i^2 [A^2 s]), exact (an exponential)."""
    r_total = p[RG] + r_th
    tau = p[L] / r_total
    i_inf = (e - v_th) / r_total
    one_minus_d = -math.expm1(-s / tau)
    one_minus_d2 = -math.expm1(-2 * s / tau)
    di = i0 - i_inf
    charge = i_inf * s + di * tau * one_minus_d
    i_sq = i_inf**2 * s + 2 * i_inf * di * tau * one_minus_d + di**2 * tau / 2 * one_minus_d2
    return i_inf + di * math.exp(-s / tau), charge, i_sq


@njit(cache=True)
def _turn_off_emf(p, x, e, v_th, r_th):
    """The EMF [V] at which the last step's load line meets this one's, when the load has turned
    off since: the armature's time constant TURN_OFF_RATIO times shorter on the new line, the two
    tangent points on either side of the lines' crossing and the current still on the last
    line's side (a bridge ceasing to conduct); else NaN."""
    v_last, r_last = x[V_LAST], x[R_LAST]
    if not (p[RG] + r_th) > TURN_OFF_RATIO * (p[RG] + r_last):
        return math.nan
    knee = (v_th - v_last) / (r_last - r_th)  # [A]
    beyond = ((e - v_th) / (p[RG] + r_th) - knee) * (x[I_LAST] - knee) < 0
    if beyond and (x[X_I] - knee) * (x[I_LAST] - knee) > 0:
        return v_last + (p[RG] + r_last) * knee
    return math.nan


@njit(cache=True)
def _advance(p, x, u, t, h):
    """Exact solution of the mesh over the step at the held speed, with exact charge and i^2
    integrals, against the load's line; in the step where the load turns off, against the last
    step's line at the EMF where the two lines meet (module docstring)."""
    _advance_at(p, x, u, _friction(p, u[0])[0], t, h)


@njit(cache=True)
def _advance_at(p, x, u, friction, t, h):
    """:func:`_advance`, given the friction torque at the shaft speed."""
    w, v_th, r_th = u[0], u[1], u[2]
    x[E_FRICTION] += friction * w * h
    if r_th == math.inf:  # an open circuit: no current (tau = 0), nothing crosses the terminals
        x[E_SHAFT] += friction * h * w
        x[X_I] = 0.0
        x[R_LAST] = math.inf
        return
    e = p[KE] * w
    e_off = _turn_off_emf(p, x, e, v_th, r_th)
    v_mesh, r_mesh, e_mesh, w_mesh = v_th, r_th, e, w
    if e_off == e_off:
        # the armature's current runs down through the load as it conducted, at the EMF of
        # its turning off: the charge of its lag, which a held EMF below it would cut short
        v_mesh, r_mesh, e_mesh, w_mesh = x[V_LAST], x[R_LAST], e_off, e_off / p[KE]
    x[V_LAST], x[R_LAST], x[I_LAST] = v_th, r_th, (e - v_th) / (p[RG] + r_th)
    i, charge, i_sq = _relax(p, x[X_I], e_mesh, v_mesh, r_mesh, h)
    x[E_SHAFT] += (p[KT] * charge + friction * h) * w + p[KT] * charge * (w_mesh - w)
    x[E_TERMINAL] -= v_mesh * charge + r_mesh * i_sq
    x[E_COPPER] += p[RG] * i_sq
    x[E_CONVERSION] += (p[KT] - p[KE]) * w_mesh * charge
    x[X_I] = i


# the staged kernel (cosim.kernel.Staged): w = _shaft of the inputs, which the compiled loop
# evaluates once per change of them (a tanh and a division; outputs ran twice and advance once
# a step in the WLTC chains' iterated group, each with its own tanh)
@njit(cache=True)
def _stage(p, u, w):
    w[0], w[1] = _shaft(p, u[0], u[2])


@njit(cache=True)
def _staged_outputs(p, x, u, w, y):
    _outputs_at(p, x, u, w[0], w[1], y)


@njit(cache=True)
def _staged_advance(p, x, u, w, t, h):
    _advance_at(p, x, u, w[0], t, h)


class DCGenerator(KernelBlock):
    """Permanent-magnet DC generator with RL armature (see module docstring)."""

    role = "generator"
    shaft_law_variant = "generator:ShaftLawGenerator"  # [coupling] shaft_law (below)

    parameter_sets = {
        "datasheet": {
            "source": "Portescap 16N78 Athlonix datasheet (thesis Table 3.1)",
            **_DATASHEET,
        },
        "measured": {
            "source": "thesis ch. 3.2.3 bench: R_G = 63.4 ohm, K_w = 1.576 mV/rpm at 59 ohm; "
            "kE from eq. 3.8, kT = kE (lossless conversion); L, J, friction from datasheet",
            **_DATASHEET,
            "emf_constant_Vs_per_rad": _MEASURED_KE,
            "torque_constant_Nm_per_A": _MEASURED_KE,
            "resistance_ohm": 63.4,
        },
    }

    variables = (
        param(
            "emf_constant_Vs_per_rad",
            _DATASHEET["emf_constant_Vs_per_rad"],
            "V.s/rad",
            "back-EMF constant kE",
            source=ds(f"{PORTESCAP}: 2.90 mV/rpm"),
        ),
        param(
            "torque_constant_Nm_per_A",
            _DATASHEET["torque_constant_Nm_per_A"],
            "N.m/A",
            "torque constant kT",
            source=ds(f"{PORTESCAP}: 27.7 mN.m/A"),
        ),
        param(
            "resistance_ohm",
            _DATASHEET["resistance_ohm"],
            "Ohm",
            "armature resistance R_G",
            source=ds(f"{PORTESCAP}: 60.5 ohm"),
        ),
        param(
            "inductance_H",
            _DATASHEET["inductance_H"],
            "H",
            "armature inductance L",
            source=ds(f"{PORTESCAP}: 2.40 mH"),
        ),
        param(
            "rotor_inertia_kgm2",
            _DATASHEET["rotor_inertia_kgm2"],
            "kg.m2",
            "rotor inertia J, handed to the driving shaft",
            source=ds(f"{PORTESCAP}: 1.18 g.cm2"),
        ),
        param(
            "friction_torque_Nm",
            _DATASHEET["friction_torque_Nm"],
            "N.m",
            "Coulomb friction T_c",
            source=ds(f"{PORTESCAP}: 0.08 mN.m"),
        ),
        param(
            "viscous_friction_Nms_per_rad",
            _DATASHEET["viscous_friction_Nms_per_rad"],
            "N.m.s/rad",
            "viscous friction b",
            source=ds(f"{PORTESCAP}: fitted to the no-load current, 4.0 mA at 8200 rpm"),
        ),
        param(
            "friction_smoothing_rad_s",
            1.0,
            "rad/s",
            "speed w_s over which Coulomb friction is smoothed",
        ),
        param("initial_current_A", 0.0, "A", "armature current at t0"),
        inp("shaft_speed_rad_s", "rad/s", "shaft speed relative to the housing"),
        inp("terminal_source_voltage_V", "V", "load's Thevenin voltage v_th (v = v_th + R_th*i)"),
        inp(
            "terminal_resistance_ohm",
            "Ohm",
            "load's Thevenin resistance R_th = dv/di (interface Jacobian)",
        ),
        out(
            "shaft_torque_Nm",
            "N.m",
            "torque the shaft exerts against its drive",
            ("shaft_speed_rad_s",),
        ),
        out(
            "shaft_damping_Nms_per_rad",
            "N.m.s/rad",
            "d(torque)/d(speed), quasi-static (interface Jacobian)",
            ("shaft_speed_rad_s", "terminal_resistance_ohm"),
        ),
        out("shaft_inertia_kgm2", "kg.m2", "rotor inertia the driving shaft carries"),
        out("terminal_current_A", "A", "armature current out of the + terminal"),
        out(
            "terminal_voltage_V",
            "V",
            "terminal voltage v_th + R_th*i",
            ("terminal_source_voltage_V", "terminal_resistance_ohm"),
        ),
        out("emf_V", "V", "back-EMF kE*w", ("shaft_speed_rad_s",)),
        out(
            "source_resistance_ohm",
            "Ohm",
            "R_G: with emf_V the source's Thevenin pair seen by a "
            "nonlinear load (interface Jacobian -dv/di)",
        ),
        energy("port", "shaft", "mechanical work received at the shaft"),
        energy(
            "port", "terminal", "electrical energy received at the terminals (negative: delivered)"
        ),
        energy("loss", "copper", "armature copper loss R_G*i^2"),
        energy("loss", "friction", "Coulomb and viscous friction loss"),
        energy("loss", "conversion", "(kT - kE)*w*i: zero for a consistent parameter set"),
        energy("stored", "magnetic", "armature inductance energy L*i^2/2"),
    )
    kernel = Kernel(_outputs, _advance, Staged(2, _stage, _staged_outputs, _staged_advance))
    state_names = (
        "i",
        "E_shaft",
        "E_terminal",
        "E_copper",
        "E_friction",
        "E_conversion",
        "v_th_last",
        "R_th_last",
        "i_point_last",
    )

    def validate_parameters(self):
        self.require_positive(
            "emf_constant_Vs_per_rad",
            "torque_constant_Nm_per_A",
            "resistance_ohm",
            "inductance_H",
            "friction_smoothing_rad_s",
        )

    def kernel_initial_state(self):
        return [self.params["initial_current_A"], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf, 0.0]


# -- the load's torque law on the shaft bond (cosim.components.shaft_law) ---------------------
# ShaftLawGenerator's layout: u = (the three above, the pendulum's stage integrals INTEGRALS,
# the rectifier's lines LINE_NAMES); y = (the 13 above, the law LAW_INPUTS, what it booked of
# the terminal TERMINAL_INTEGRALS); x = (the nine above, the INTEGRALS at its last advance)
_U_LAW = 3
_U_LINES = _U_LAW + len(INTEGRALS)
_Y_LAW = 13
_Y_BOOKED = _Y_LAW + len(LAW_INPUTS)
_X_SEEN = 9
_LAW_CONSTANTS = (KE, KT, RG, TC, WS, B)  # the law's first entries (shaft_law.L_KE ...)
_TERMINAL_SEEN = (1, 5, 6)  # the INTEGRALS it passes on: terminal work, charge and i^2 on


@njit(cache=True)
def _law_outputs_tail(p, x, u, y):
    """The law's outputs (y[_Y_LAW:]): the constants, the load's lines, what was booked."""
    for j in range(len(_LAW_CONSTANTS)):
        y[_Y_LAW + j] = p[_LAW_CONSTANTS[j]]
    for j in range(len(LINE_NAMES)):
        y[_Y_LAW + len(_LAW_CONSTANTS) + j] = u[_U_LINES + j]
    for j in range(len(_TERMINAL_SEEN)):
        y[_Y_BOOKED + j] = x[_X_SEEN + _TERMINAL_SEEN[j]]


@njit(cache=True)
def _law_books(x, u, books):
    """The ledger ``books`` (E_shaft, E_terminal, E_friction, E_copper, E_conversion before
    the step) plus the pendulum's stage integrals since the last advance, not the held
    speed's (ShaftLawGenerator's docstring)."""
    x[E_SHAFT] = books[0] + (u[_U_LAW] - x[_X_SEEN])
    x[E_TERMINAL] = books[1] - (u[_U_LAW + 1] - x[_X_SEEN + 1])
    x[E_FRICTION] = books[2] + (u[_U_LAW + 2] - x[_X_SEEN + 2])
    x[E_COPPER] = books[3] + (u[_U_LAW + 3] - x[_X_SEEN + 3])
    x[E_CONVERSION] = books[4] + (u[_U_LAW + 4] - x[_X_SEEN + 4])
    for j in range(len(INTEGRALS)):
        x[_X_SEEN + j] = u[_U_LAW + j]


@njit(cache=True)
def _law_outputs(p, x, u, y):
    _outputs(p, x, u, y)
    _law_outputs_tail(p, x, u, y)


@njit(cache=True)
def _law_advance(p, x, u, t, h):
    """The armature's current (its outputs) and the load's last line as :func:`_advance`; the
    ledger from the pendulum's stage integrals (:func:`_law_books`)."""
    books = (x[E_SHAFT], x[E_TERMINAL], x[E_FRICTION], x[E_COPPER], x[E_CONVERSION])
    _advance(p, x, u, t, h)
    _law_books(x, u, books)


@njit(cache=True)
def _law_staged_outputs(p, x, u, w, y):
    _outputs_at(p, x, u, w[0], w[1], y)
    _law_outputs_tail(p, x, u, y)


@njit(cache=True)
def _law_staged_advance(p, x, u, w, t, h):
    books = (x[E_SHAFT], x[E_TERMINAL], x[E_FRICTION], x[E_COPPER], x[E_CONVERSION])
    _advance_at(p, x, u, w[0], t, h)
    _law_books(x, u, books)


class ShaftLawGenerator(DCGenerator):
    """:class:`DCGenerator` that composes the load's torque law for the driving shaft
    (``[coupling] shaft_law = true`` runs it in place of a DCGenerator; design:
    docs/design_notes/load_torque_law.md).

    It outputs its constants kE, kT, R_G, T_c, w_s, b and passes on the rectifier's lines
    (v_k [V], R_k [Ohm]) as the law (``shaft_law_*``, :data:`.shaft_law.LAW_INPUTS`), which the
    pendulum evaluates at its stages.  It books its ledger from the pendulum's stage integrals
    (cumulative inputs :data:`.shaft_law.INTEGRALS`), their change since its last advance::

        E_shaft += dW_shaft,  E_terminal -= dW_terminal,  E_friction += dW_friction,
        E_copper += dW_copper,  E_conversion += dW_conversion                     [J]

    so the shaft bond closes exactly and its own ledger to rounding (the law's rates sum to
    tau*w at every stage), one step late (the last step's energy shows as coupling error).  It
    passes what it booked of the terminals on to the rectifier (cumulative outputs
    :data:`.shaft_law.TERMINAL_INTEGRALS`: work [J], and the conducting line's charge [C] and
    i^2 [A^2 s]).  The armature's current is still stepped as :class:`DCGenerator`'s (its
    outputs); its magnetic energy L*i^2/2 is the stored term the quadrature leaves out."""

    shaft_law = "provides"
    exportable_as_fmu = False  # the standalone FMU's parity with the law is not tested
    variables = (
        *DCGenerator.variables,
        *(inp(name, unit, f"the pendulum's stage integral {name}") for name, unit in INTEGRALS),
        *(
            inp(name, unit, f"the load's line: {name}")
            for name, unit in zip(LINE_NAMES, LINE_UNITS)
        ),
        *(
            out(name, unit, f"the load's torque law: {name}", LINE_DEPENDS.get(name, ()))
            for name, unit in zip(LAW_INPUTS, LAW_UNITS, strict=True)
        ),
        *(
            out(name, unit, f"booked at the terminals since t0: {name}")
            for name, unit in TERMINAL_INTEGRALS
        ),
    )
    kernel = Kernel(
        _law_outputs, _law_advance, Staged(2, _stage, _law_staged_outputs, _law_staged_advance)
    )
    state_names = (*DCGenerator.state_names, *(f"{name}_seen" for name, _ in INTEGRALS))

    def kernel_initial_state(self):
        return [*super().kernel_initial_state(), *[0.0] * len(INTEGRALS)]
