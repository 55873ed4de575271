"""The load's torque law on the shaft bond (issue 25; design in
docs/design_notes/load_torque_law.md; opt-in: ``[coupling] shaft_law = true``).

A full bridge's characteristic ``|v|(|i|)`` seen from the generator's terminals is concave (its
conductance only grows with the voltage), so it is the minimum of its tangent lines
``v_k + R_k*|i|``.  Against the generator's source ``kE*|w|`` behind R_G the quasi-static armature
current is then the largest of the lines' currents, in closed form::

    |i|(w) = max(0, max_k (kE*|w| - v_k)/(R_G + R_k))                       [A]
    tau(w) = T_c*tanh(w/w_s) + b*w + kT*sign(w)*|i|(w)                      [N m]
    P_terminal(w) = v_k*|i| + R_k*i^2 = (kE*|w| - R_G*|i|)*|i|  (k the active line)  [W]

The law is data: a tuple of ``LAW_SIZE`` floats (layout below), the generator's constants and
the rectifier's two lines (off: its tangent at zero current; on: its tangent where it conducts;
both exact for the active bridge's switches), which the driving pendulum evaluates at every
stage of its sub-steps instead of the held torque and damping of the step's start.  Along the
same stages it integrates the split of the shaft power (:func:`law_rates`: terminal, friction,
copper and conversion powers [W]) and the charge [C] and i^2 [A^2 s] on the conducting line,
from which the generator, the rectifier and the storage book their ledgers (one step late).

The blocks that carry it declare it (class attribute ``shaft_law``; :mod:`cosim.scenario`
reads it): :class:`.generator.ShaftLawGenerator`,
:class:`.electrical.active_rectifier.ShaftLawActiveRectifier`,
:class:`.pendulum.double.ShaftLawDoublePendulum`.  This module imports no block (the
pendulum's generated code imports it).
"""

from __future__ import annotations

import math

from numba import njit

# the law's layout: the generator's constants, then the load's lines (v_k [V], R_k [Ohm])
L_KE, L_KT, L_RG, L_TC, L_WS, L_B, L_V0, L_R0, L_V1, L_R1 = range(10)
LAW_SIZE = 10
TANH_ROUNDS_TO_ONE = 20.0  # beyond, tanh is +-1 in double precision (1 - tanh(20) = 8e-18)
LAW_INPUTS = (  # the pendulum's inputs (the generator's outputs), in the law's layout
    "shaft_law_emf_constant_Vs_per_rad",
    "shaft_law_torque_constant_Nm_per_A",
    "shaft_law_source_resistance_ohm",
    "shaft_law_friction_torque_Nm",
    "shaft_law_friction_smoothing_rad_s",
    "shaft_law_viscous_friction_Nms_per_rad",
    "shaft_law_line0_voltage_V",
    "shaft_law_line0_resistance_ohm",
    "shaft_law_line1_voltage_V",
    "shaft_law_line1_resistance_ohm",
)
LAW_UNITS = ("V.s/rad", "N.m/A", "Ohm", "N.m", "rad/s", "N.m.s/rad", "V", "Ohm", "V", "Ohm")
# the rectifier's lines (its outputs, the generator's inputs), as LAW_INPUTS[6:]
LINE_NAMES = (
    "terminal_line0_voltage_V",
    "terminal_line0_resistance_ohm",
    "terminal_line1_voltage_V",
    "terminal_line1_resistance_ohm",
)
LINE_UNITS = LAW_UNITS[6:]
# the pendulum's stage integrals (cumulative outputs; the generator's inputs): the names after
# the shaft's work are those of :func:`law_rates`' rates, in order
INTEGRALS = (
    ("shaft_law_shaft_work_J", "J"),
    ("shaft_law_terminal_work_J", "J"),
    ("shaft_law_friction_work_J", "J"),
    ("shaft_law_copper_J", "J"),
    ("shaft_law_conversion_J", "J"),
    ("shaft_law_charge_on_C", "C"),
    ("shaft_law_i2_on_A2s", "A2.s"),
)
# what the generator passes on to the rectifier (cumulative, as booked: its outputs)
TERMINAL_INTEGRALS = (
    ("terminal_law_work_J", "J"),
    ("terminal_law_charge_on_C", "C"),
    ("terminal_law_i2_on_A2s", "A2.s"),
)


@njit(cache=True)
def law_current(law, w):
    """(``|i|`` [A], the index of the active line) of the quasi-static armature current at shaft
    speed w [rad/s]: the largest of the lines' currents (module docstring)."""
    e = law[L_KE] * abs(w)
    i0 = (e - law[L_V0]) / (law[L_RG] + law[L_R0])
    i1 = (e - law[L_V1]) / (law[L_RG] + law[L_R1])
    if i1 > i0:
        return max(0.0, i1), 1
    return max(0.0, i0), 0


@njit(cache=True)
def friction_sign(w, w_s):
    """tanh(w/w_s) (w_s > 0 [rad/s]; the law's friction, at every stage) to within 2^-52
    absolute, as (1 - t)/(1 + t) with t = exp(-2|w/w_s|): one exp, a third of libm's tanh's
    cost (the pendulum's stages mostly run at |w| < 20 w_s), the friction torque off by at
    most 2^-52 T_c.  Beyond ``|w|`` = TANH_ROUNDS_TO_ONE*w_s it is +-1 (to which tanh and the
    quotient round) without the division and the exp."""
    if abs(w) > TANH_ROUNDS_TO_ONE * w_s:
        return math.copysign(1.0, w)
    t = math.exp(-2.0 * abs(w / w_s))
    return math.copysign((1.0 - t) / (1.0 + t), w)


@njit(cache=True)
def law_rates(law, w):
    """At shaft speed w [rad/s]: the law's shaft torque [N m]; the powers [W] the shaft's
    power tau*w splits into: the terminals', friction's, the copper's (R_G*i^2) and the
    conversion's ((kT/kE - 1)*e*i), which sum to tau*w to rounding; and on the conducting
    line (1) the current ``|i|`` [A] and i^2 [A^2] (0 on the off line)."""
    i, k = law_current(law, w)
    v_k, r_k = (law[L_V1], law[L_R1]) if k == 1 else (law[L_V0], law[L_R0])
    friction = law[L_TC] * friction_sign(w, law[L_WS]) + law[L_B] * w
    terminal = (v_k + r_k * i) * i
    copper = law[L_RG] * i * i
    conversion = (law[L_KT] / law[L_KE] - 1.0) * (terminal + copper)
    on = float(k)
    return (
        friction + law[L_KT] * math.copysign(i, w),
        terminal,
        friction * w,
        copper,
        conversion,
        on * i,
        on * i * i,
    )


@njit(cache=True)
def law_max_slope(law):
    """The law's largest slope d(tau)/dw [N m s/rad]: the electrical damping on the line of
    the smallest loop resistance plus the friction's largest slope (at w = 0), an upper bound
    for the pendulum's stiffness dispatch across the bridge's kink."""
    loop = min(law[L_RG] + law[L_R0], law[L_RG] + law[L_R1])
    return law[L_KE] * law[L_KT] / loop + law[L_TC] / law[L_WS] + law[L_B]


@njit(cache=True)
def tangent_line(point):
    """The line (v_th [V], R_th [Ohm]) of a rectifier's operating point
    (:func:`.electrical.bridge.bridge_point`: i_ac, v, R_th, ...)."""
    current, v, tangent = point[0], point[1], point[2]
    return v - tangent * current, tangent
