"""The load's torque law on the shaft bond: a PROTOTYPE (issue 25), design in
docs/design_notes/load_torque_law.md.

A full bridge's characteristic |v|(|i|) seen from the generator's terminals is concave (its
conductance only grows with the voltage), so it is the minimum of its tangent lines
v_k + R_k*|i|.  Against the generator's source kE*|w| behind R_G the quasi-static armature
current is then the largest of the lines' currents, in closed form::

    |i|(w) = max(0, max_k (kE*|w| - v_k)/(R_G + R_k))                       [A]
    tau(w) = T_c*tanh(w/w_s) + b*w + kT*sign(w)*|i|(w)                      [N m]
    P_terminal(w) = v_k*|i| + R_k*i^2 = (kE*|w| - R_G*|i|)*|i|  (k the active line)  [W]

The law is data: a tuple of ``LAW_SIZE`` floats (layout below), the generator's constants and
the rectifier's two lines (off: its tangent at zero current; on: its tangent where it conducts;
both exact for the active bridge's switches), which the driving pendulum evaluates at every RK4
stage of its sub-steps instead of the held torque and damping of the step's start.

The prototype blocks (underscored: not shipped blocks, no FMU export) wire it for the
``wltc_budget`` chain: :class:`_LawGenerator` outputs its constants, :class:`_LawRectifier` its
lines, :class:`_LawDoublePendulum` takes both and integrates the split of its shaft power along
its stages (:func:`law_rates`: outputs ``law_terminal_work_J`` ... , :data:`BOOKED`), from which
the generator books its ledger: the shaft bond closes exactly and the generator's ledger to
rounding.  Not done: the rectifier and the storage still book at the held operating point, so
the terminal bond shows the difference (4.5 % of the WLTC harvest at 2 ms); the design says how
they would book from the same integrals.
"""

from __future__ import annotations

import math

from numba import njit

from ..block import inp, out
from ..kernel import Kernel, Staged
from .electrical.active_rectifier import (
    ActiveRectifier,
    _advance,
    _mode,
    _outputs,
    _stage,
    _staged_outputs,
)
from .electrical.bridge import STAGE_SIZE, rectifier_point, staged_advance
from .generator import (
    E_CONVERSION,
    E_COPPER,
    E_FRICTION,
    E_SHAFT,
    E_TERMINAL,
    KE,
    KT,
    RG,
    TC,
    WS,
    B,
    DCGenerator,
)
from .generator import _advance as _generator_advance
from .generator import _outputs as _generator_outputs
from .pendulum.double import DoublePendulum

# the law's layout: the generator's constants, then the load's lines (v_k [V], R_k [Ohm])
L_KE, L_KT, L_RG, L_TC, L_WS, L_B, L_V0, L_R0, L_V1, L_R1 = range(10)
LAW_SIZE = 10
LAW_INPUTS = (
    "law_emf_constant_Vs_per_rad",
    "law_torque_constant_Nm_per_A",
    "law_source_resistance_ohm",
    "law_friction_torque_Nm",
    "law_friction_smoothing_rad_s",
    "law_viscous_friction_Nms_per_rad",
    "law_line0_voltage_V",
    "law_line0_resistance_ohm",
    "law_line1_voltage_V",
    "law_line1_resistance_ohm",
)
LAW_UNITS = ("V.s/rad", "N.m/A", "Ohm", "N.m", "rad/s", "N.m.s/rad", "V", "Ohm", "V", "Ohm")
# the EMF above the storage's voltage [V] at which the rectifier's on line is read: any
# conducting point of the switches' piecewise-linear characteristic gives the same line
ON_LINE_EMF_MARGIN_V = 10.0
OFF_LINE_EMF_V = 1e-3  # the EMF [V] at which the off line (the tangent at i ~ 0) is read


@njit(cache=True)
def law_current(law, w):
    """(|i| [A], the index of the active line) of the quasi-static armature current at shaft
    speed w [rad/s]: the largest of the lines' currents (module docstring)."""
    e = law[L_KE] * abs(w)
    i0 = (e - law[L_V0]) / (law[L_RG] + law[L_R0])
    i1 = (e - law[L_V1]) / (law[L_RG] + law[L_R1])
    if i1 > i0:
        return max(0.0, i1), 1
    return max(0.0, i0), 0


@njit(cache=True)
def law_rates(law, w):
    """At shaft speed w [rad/s]: the law's shaft torque [N m], and the powers [W] the shaft's
    power tau*w splits into: the terminals', friction's, the copper's (R_G*i^2) and the
    conversion's ((kT/kE - 1)*e*i), which sum to tau*w to rounding."""
    i, k = law_current(law, w)
    v_k, r_k = (law[L_V1], law[L_R1]) if k == 1 else (law[L_V0], law[L_R0])
    friction = law[L_TC] * math.tanh(w / law[L_WS]) + law[L_B] * w
    terminal = (v_k + r_k * i) * i
    copper = law[L_RG] * i * i
    conversion = (law[L_KT] / law[L_KE] - 1.0) * (terminal + copper)
    return friction + law[L_KT] * math.copysign(i, w), terminal, friction * w, copper, conversion


@njit(cache=True)
def tangent_line(point):
    """The line (v_th [V], R_th [Ohm]) of a rectifier's operating point
    (:func:`.electrical.bridge.bridge_point`: i_ac, v, R_th, ...)."""
    current, v, tangent = point[0], point[1], point[2]
    return v - tangent * current, tangent


@njit(cache=True)
def active_bridge_lines(p, u):
    """The active rectifier's off and on lines (v0, R0, v1, R1) at its inputs u = (e, R_s,
    v_dc, R_dc), for the mode (switches or body diodes) its storage's voltage selects."""
    element, t_lin, i_q = _mode(p, u)
    off = rectifier_point(element, t_lin, i_q, OFF_LINE_EMF_V, u[1], u[2], u[3])
    on = rectifier_point(element, t_lin, i_q, u[2] + ON_LINE_EMF_MARGIN_V, u[1], u[2], u[3])
    v0, r0 = tangent_line(off)
    v1, r1 = tangent_line(on)
    return v0, r0, v1, r1


# -- the prototype blocks ----------------------------------------------------------------------
_RECTIFIER_Y = 10  # the active rectifier's outputs before the lines (y[0:10])
_GENERATOR_Y = 13  # the generator's outputs before its constants (y[0:13])


@njit(cache=True)
def _rectifier_outputs(p, x, u, y):
    _outputs(p, x, u, y)
    y[_RECTIFIER_Y], y[_RECTIFIER_Y + 1], y[_RECTIFIER_Y + 2], y[_RECTIFIER_Y + 3] = (
        active_bridge_lines(p, u)
    )


@njit(cache=True)
def _rectifier_stage(p, u, w):
    """The active rectifier's stage (its point), then its lines: once per change of u."""
    _stage(p, u, w)
    w[STAGE_SIZE], w[STAGE_SIZE + 1], w[STAGE_SIZE + 2], w[STAGE_SIZE + 3] = active_bridge_lines(
        p, u
    )


@njit(cache=True)
def _rectifier_staged_outputs(p, x, u, w, y):
    _staged_outputs(p, x, u, w, y)
    for j in range(4):
        y[_RECTIFIER_Y + j] = w[STAGE_SIZE + j]


@njit(cache=True)
def _law_generator_outputs(p, x, u, y):
    _generator_outputs(p, x, u, y)
    for j, k in enumerate((KE, KT, RG, TC, WS, B)):
        y[_GENERATOR_Y + j] = p[k]


# the pendulum's law inputs before they are connected: no friction, an open circuit
_LAW_START = {"law_friction_smoothing_rad_s": 1.0, "law_line0_resistance_ohm": math.inf}
# the pendulum's integrals the generator books from (cumulative [J]), in the order of its books
# E_SHAFT, E_TERMINAL (delivered: subtracted), E_FRICTION, E_COPPER, E_CONVERSION
BOOKED = (
    "law_shaft_work_J",
    "law_terminal_work_J",
    "law_friction_work_J",
    "law_copper_J",
    "law_conversion_J",
)
_U_BOOKED = 3  # u of the generator: speed, v_th, R_th, then BOOKED
_X_SEEN = 9  # x of the generator: its own, then the BOOKED inputs at its last advance
_LINE_DEPENDS = ("source_resistance_ohm", "dc_source_voltage_V", "dc_resistance_ohm")


@njit(cache=True)
def _law_generator_advance(p, x, u, t, h):
    """The armature's current and the load's last line as before; the ledger booked from the
    pendulum's stage integrals since the last step, not at the held speed."""
    books = (x[E_SHAFT], x[E_TERMINAL], x[E_FRICTION], x[E_COPPER], x[E_CONVERSION])
    _generator_advance(p, x, u, t, h)
    delta = [u[_U_BOOKED + j] - x[_X_SEEN + j] for j in range(len(BOOKED))]
    x[E_SHAFT] = books[0] + delta[0]
    x[E_TERMINAL] = books[1] - delta[1]
    x[E_FRICTION] = books[2] + delta[2]
    x[E_COPPER] = books[3] + delta[3]
    x[E_CONVERSION] = books[4] + delta[4]
    for j in range(len(BOOKED)):
        x[_X_SEEN + j] = u[_U_BOOKED + j]


class _LawRectifier(ActiveRectifier):
    """PROTOTYPE: the active rectifier, also outputting its off and on lines (the law's)."""

    variables = (
        *ActiveRectifier.variables,
        *(
            out(name, unit, f"load line for the shaft law: {name}", _LINE_DEPENDS)
            for name, unit in zip(LAW_INPUTS[6:], LAW_UNITS[6:], strict=True)
        ),
    )
    kernel = Kernel(
        _rectifier_outputs,
        _advance,
        Staged(STAGE_SIZE + 4, _rectifier_stage, _rectifier_staged_outputs, staged_advance),
    )


class _LawGenerator(DCGenerator):
    """PROTOTYPE: the DC generator, also outputting its constants (the law's), and booking its
    ledger from the driving pendulum's stage integrals (inputs ``BOOKED``)."""

    variables = (
        *DCGenerator.variables,
        *(inp(name, "J", f"the shaft law's integral {name}") for name in BOOKED),
        *(
            out(name, unit, f"generator constant for the shaft law: {name}")
            for name, unit in zip(LAW_INPUTS[:6], LAW_UNITS[:6], strict=True)
        ),
    )
    kernel = Kernel(_law_generator_outputs, _law_generator_advance)
    state_names = (*DCGenerator.state_names, *(f"{name}_seen" for name in BOOKED))

    def kernel_initial_state(self):
        return [*super().kernel_initial_state(), *[0.0] * len(BOOKED)]


class _LawDoublePendulum(DoublePendulum):
    """PROTOTYPE: the double pendulum, its RK4 stages evaluating the shaft law (inputs
    ``law_*``) and integrating the split of its shaft power (outputs :data:`BOOKED` [J])."""

    shaft_law = True
    variables = (
        *DoublePendulum.variables,
        *(
            inp(name, unit, f"shaft law: {name}", start=_LAW_START.get(name, 0.0))
            for name, unit in zip(LAW_INPUTS, LAW_UNITS, strict=True)
        ),
        *(out(name, "J", f"the shaft law's {name} integrated along the stages") for name in BOOKED),
    )

    def kernel_initial_state(self):
        return [*super().kernel_initial_state(), *[0.0] * (len(BOOKED) - 1)]


_LawDoublePendulum.state_names = (
    *_LawDoublePendulum.state_names,
    *(f"E_{name.removesuffix('_J')}" for name in BOOKED[1:]),
)
