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

The prototype blocks that wire it into the ``wltc_budget`` chain are in
:mod:`.shaft_law_proto`.
"""

from __future__ import annotations

import math

from numba import njit

from .electrical.active_rectifier import _mode
from .electrical.bridge import rectifier_point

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
