"""Active (synchronous) full-bridge rectifier: four comparator-driven MOSFETs, SI.

Each switch is an ideal diode with on- and off-resistance and a comparator
offset (see :class:`.bridge.Switch`)::

    I = u/R_off                              for u <= V_on
    I = V_on/R_off + (u - V_on)/R_on         for u >  V_on        [A, V]

The comparators and gate drivers run from the storage and draw the quiescent
current I_q from it (booked as ``E_loss_quiescent_J``).  They need the storage
at V_dc >= V_min: below, the switches stay off and the bridge conducts through
the MOSFETs' body diodes (Shockley, I_b*(exp(u/(n_b*kT/q)) - 1), behind R_on,
shunted by 1/R_off) and draws no quiescent current.  The mode is chosen from
the storage's Thevenin voltage input of the step.  The bridge's equations,
operating point and tangent are in :mod:`.bridge`; with R_on -> 0,
R_off -> inf, V_on = 0 and I_q = 0 it is the ideal rectifier.

Parameter sources (all EST, class of low-power active rectifiers for energy
harvesting): R_on = 1 ohm (small-signal MOSFET pair), R_off = 10 Mohm,
V_on = 5 mV comparator offset, I_q = 1 uA for four comparators, V_min = 0.5 V,
body diode I_b = 1e-10 A with n_b = 1.3 (about 0.55 V at 1 mA).

Kernel layout: p = the seven parameters in declaration order, then the body
diode's n_b*kT/q [V] at 25 degC and its linear limit t_lin
(:func:`.bridge.junction_limit`); x as :class:`.bridge.BridgeRectifier`;
u = (e, R_s, v_dc, R_dc); y = the outputs in declaration order.

With ``[coupling] shaft_law = true`` a scenario runs :class:`ShaftLawActiveRectifier`
instead: it declares its characteristic as its off and on lines ``|v| = v_k + R_k*|i|`` [V]
(:func:`active_bridge_lines`, exact for the switches) and books the generator's stage
integrals (its docstring: the equations, [J]).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...block import energy, inp, out, param
from ...kernel import Kernel, Staged
from ...provenance import est
from ..shaft_law import LINE_NAMES, LINE_UNITS, TERMINAL_INTEGRALS, tangent_line
from .bridge import (
    DIODE,
    RECTIFIER_PORTS,
    STAGE_SIZE,
    SWITCH,
    BridgeRectifier,
    Diode,
    Switch,
    _elementwise,
    emission_voltage,
    junction_limit,
    rectifier_advance,
    rectifier_outputs,
    rectifier_point,
    staged_advance,
    store_point,
    stored_point,
)

BODY_DIODE_TEMPERATURE_C = 25.0
CLASS = "low-power active rectifiers for energy harvesting"
R_ON, R_OFF, V_ON, I_Q, V_MIN, I_B, N_B, BODY_EMISSION, BODY_LIMIT = range(9)


@njit(cache=True)
def _switch(p):
    return (SWITCH, p[R_ON], p[R_OFF], p[V_ON], 0.0)


@njit(cache=True)
def _body_diode(p):
    return (DIODE, p[I_B], p[BODY_EMISSION], p[R_ON], 1 / p[R_OFF])


@njit(cache=True)
def _mode(p, u):
    """(element, its junction limit, quiescent current [A]): the switches when the storage's
    Thevenin voltage reaches V_min, else the body diodes (no quiescent draw)."""
    if u[2] >= p[V_MIN]:
        return _switch(p), 0.0, p[I_Q]
    return _body_diode(p), p[BODY_LIMIT], 0.0


@njit(cache=True)
def _outputs(p, x, u, y):
    element, t_lin, i_q = _mode(p, u)
    rectifier_outputs(rectifier_point(element, t_lin, i_q, u[0], u[1], u[2], u[3]), i_q, x, y)
    y[9] = x[3]  # E_loss_quiescent_J


@njit(cache=True)
def _advance(p, x, u, t, h):
    element, t_lin, i_q = _mode(p, u)
    rectifier_advance(rectifier_point(element, t_lin, i_q, u[0], u[1], u[2], u[3]), i_q, x, h)


@njit(cache=True)
def _stage(p, u, w):
    """The staged kernel's w (:func:`.bridge.store_point`): _outputs' and _advance's point."""
    element, t_lin, i_q = _mode(p, u)
    store_point(rectifier_point(element, t_lin, i_q, u[0], u[1], u[2], u[3]), i_q, w)


@njit(cache=True)
def _staged_outputs(p, x, u, w, y):
    point, i_q = stored_point(w)
    rectifier_outputs(point, i_q, x, y)
    y[9] = x[3]  # E_loss_quiescent_J


class ActiveRectifier(BridgeRectifier):
    """MOSFET full bridge with comparators (see module docstring)."""

    # [coupling] shaft_law runs this variant instead (below)
    shaft_law_variant = "electrical.active_rectifier:ShaftLawActiveRectifier"

    variables = (
        param(
            "on_resistance_ohm",
            1.0,
            "Ohm",
            "switch on-resistance R_on",
            source=est(0.3, 5.0, f"{CLASS}: small-signal MOSFET pairs"),
        ),
        param(
            "off_resistance_ohm",
            1e7,
            "Ohm",
            "switch off-resistance R_off",
            source=est(1e6, 1e8, f"{CLASS}: off-state leakage"),
        ),
        param(
            "threshold_V",
            5e-3,
            "V",
            "comparator offset V_on",
            source=est(1e-3, 20e-3, f"{CLASS}: comparator offset"),
        ),
        param(
            "quiescent_current_A",
            1e-6,
            "A",
            "controller draw from the storage I_q",
            source=est(0.1e-6, 2e-6, f"{CLASS}: four comparators and gate drivers"),
        ),
        param(
            "min_supply_V",
            0.5,
            "V",
            "storage voltage the comparators need V_min",
            source=est(0.3, 1.0, f"{CLASS}: sub-volt comparators"),
        ),
        param(
            "body_saturation_current_A",
            1e-10,
            "A",
            "body diode saturation current I_b",
            source=est(1e-11, 1e-9, "small-signal MOSFET body diode, ~0.55 V at 1 mA"),
        ),
        param(
            "body_ideality",
            1.3,
            "1",
            "body diode emission coefficient n_b",
            source=est(1.1, 1.6, "small-signal MOSFET body diode"),
        ),
        *RECTIFIER_PORTS,
        energy(
            "loss",
            "switches",
            "conduction and off-state loss of the four switches (or body diodes)",
        ),
        energy("loss", "quiescent", "controller supply drawn from the storage, I_q*V_dc"),
    )
    kernel = Kernel(_outputs, _advance, Staged(STAGE_SIZE, _stage, _staged_outputs, staged_advance))

    def validate_parameters(self):
        self.require_positive(
            "on_resistance_ohm", "off_resistance_ohm", "body_saturation_current_A", "body_ideality"
        )
        self.require_non_negative("threshold_V", "quiescent_current_A", "min_supply_V")

    def kernel_parameters(self):
        values = super().kernel_parameters()
        emission = emission_voltage(self.params["body_ideality"], BODY_DIODE_TEMPERATURE_C)
        limit = _elementwise(
            lambda i_b, a, r_on, r_off: (junction_limit((DIODE, i_b, a, r_on, 1 / r_off)),),
            values[I_B],
            emission,
            values[R_ON],
            values[R_OFF],
        )[0]
        return [*values, emission, limit]

    def active(self):
        """True where the storage can supply the comparators [bool array]."""
        return np.asarray(self.inputs["dc_source_voltage_V"] >= self.params["min_supply_V"])

    def element(self):
        """The switch, or below the minimum supply the body diode (every variant of a
        batch in the same mode)."""
        p = [self.p[..., k] for k in range(BODY_EMISSION + 1)]
        active = self.active()
        if np.all(active):
            return Switch(p[R_ON], p[R_OFF], p[V_ON])
        if not np.any(active):
            return Diode(p[I_B], p[BODY_EMISSION], p[R_ON], 1 / p[R_OFF])
        raise ValueError(
            f"{self.name}: the variants are in different modes; take element() per variant"
        )


# -- the load's torque law on the shaft bond (cosim.components.shaft_law) ---------------------
# the EMF above the storage's voltage [V] at which the on line is read: any conducting point
# of the switches' piecewise-linear characteristic gives the same line
ON_LINE_EMF_MARGIN_V = 10.0
OFF_LINE_EMF_V = 1e-3  # the EMF [V] at which the off line (the tangent at i ~ 0) is read
# ShaftLawActiveRectifier's layout: u = (e, R_s, v_dc, R_dc, then TERMINAL_INTEGRALS: the
# generator's cumulative terminal work, charge and i^2 on the conducting line); y = (the ten
# above, the lines LINE_NAMES); x = (the four above, the TERMINAL_INTEGRALS at its last
# advance, the mean current [A] of its last booking); w = (the stage's point and i_q, the
# lines, the (R_s, v_dc, R_dc) they were read at)
_U_BOOKED = 4
_Y_LINES = 10
_X_SEEN = 4
_X_MEAN = _X_SEEN + len(TERMINAL_INTEGRALS)
_W_LINES = STAGE_SIZE
_W_KEY = _W_LINES + len(LINE_NAMES)  # the (R_s, v_dc, R_dc) the lines were read at


@njit(cache=True)
def active_bridge_lines(p, u):
    """The active rectifier's off and on lines (v0, R0, v1, R1) [V, Ohm, V, Ohm] at its inputs
    u = (e, R_s, v_dc, R_dc): the tangents of its operating point at an EMF of OFF_LINE_EMF_V
    and of v_dc + ON_LINE_EMF_MARGIN_V, for the mode (switches or body diodes) its storage's
    voltage selects (exact for the switches; the body diodes' characteristic is curved)."""
    element, t_lin, i_q = _mode(p, u)
    off = rectifier_point(element, t_lin, i_q, OFF_LINE_EMF_V, u[1], u[2], u[3])
    on = rectifier_point(element, t_lin, i_q, u[2] + ON_LINE_EMF_MARGIN_V, u[1], u[2], u[3])
    v0, r0 = tangent_line(off)
    v1, r1 = tangent_line(on)
    return v0, r0, v1, r1


@njit(cache=True)
def _law_book(p, x, u, i_q, leak, h):
    """Book the ledger from the generator's terminal integrals since the last advance, and the
    elements' reverse current ``leak`` [A] (``i_dc - |i_ac|`` at the held point: -V_dc/R_off
    while off) over h [s] (the ShaftLawActiveRectifier docstring's equations)."""
    work = u[_U_BOOKED] - x[_X_SEEN]
    charge = u[_U_BOOKED + 1] - x[_X_SEEN + 1] + leak * h
    i_sq = u[_U_BOOKED + 2] - x[_X_SEEN + 2]
    v_dc, r_dc = u[2] - u[3] * i_q, u[3]
    delivered = v_dc * charge + r_dc * (i_sq + leak * (2.0 * charge - leak * h))
    drawn = i_q * (v_dc * h + r_dc * charge)
    x[0] = x[0] + work
    x[1] = x[1] - (delivered - drawn)
    x[2] = x[2] + (work - delivered)
    x[3] = x[3] + drawn
    for j in range(len(TERMINAL_INTEGRALS)):
        x[_X_SEEN + j] = u[_U_BOOKED + j]
    x[_X_MEAN] = charge / h


@njit(cache=True)
def _leak(point):
    """The elements' reverse current ``i_dc - |i_ac|`` [A] at a point
    (:func:`.bridge.bridge_point`): what the storage loses through the bridge besides the
    source's charge."""
    return point[3] - abs(point[0])


@njit(cache=True)
def _law_outputs(p, x, u, y):
    _outputs(p, x, u, y)
    y[4] = x[_X_MEAN] - _mode(p, u)[2]  # dc_current_A: the last booking's mean
    y[_Y_LINES], y[_Y_LINES + 1], y[_Y_LINES + 2], y[_Y_LINES + 3] = active_bridge_lines(p, u)


@njit(cache=True)
def _law_advance(p, x, u, t, h):
    element, t_lin, i_q = _mode(p, u)
    point = rectifier_point(element, t_lin, i_q, u[0], u[1], u[2], u[3])
    _law_book(p, x, u, i_q, _leak(point), h)


@njit(cache=True)
def _law_stage(p, u, w):
    """The stage's point (:func:`_stage`), then the lines, only when the storage's pair or R_s
    changed (w[_W_KEY:] keeps those they were read at): once a step, where the iterated
    generator-rectifier group changes the EMF two or three times."""
    _stage(p, u, w)
    if w[_W_KEY] != u[1] or w[_W_KEY + 1] != u[2] or w[_W_KEY + 2] != u[3]:
        w[_W_LINES], w[_W_LINES + 1], w[_W_LINES + 2], w[_W_LINES + 3] = active_bridge_lines(p, u)
        w[_W_KEY], w[_W_KEY + 1], w[_W_KEY + 2] = u[1], u[2], u[3]


@njit(cache=True)
def _law_staged_outputs(p, x, u, w, y):
    _staged_outputs(p, x, u, w, y)
    y[4] = x[_X_MEAN] - w[5]  # dc_current_A: the last booking's mean (w[5] = i_q)
    for j in range(len(LINE_NAMES)):
        y[_Y_LINES + j] = w[_W_LINES + j]


@njit(cache=True)
def _law_staged_advance(p, x, u, w, t, h):
    _law_book(p, x, u, w[5], _leak(w), h)


class ShaftLawActiveRectifier(ActiveRectifier):
    """:class:`ActiveRectifier` that declares its characteristic as two lines for the load's
    torque law (``[coupling] shaft_law = true`` runs it in place of an ActiveRectifier;
    design: docs/design_notes/load_torque_law.md, :mod:`cosim.components.shaft_law`).

    Its outputs ``terminal_line{k}_*`` are the off line (k = 0: about (0, R_off)) and the on
    line (k = 1: about (v_dc + 2 V_on, 2 R_on + R_dc)), :func:`active_bridge_lines`.  It books
    its ledger from what the generator booked at the terminals since its last advance
    (cumulative inputs: work dW [J], charge dQ [C] and i^2 dS [A^2 s] on the conducting line),
    with the storage's pair (v_dc' = v_dc - R_dc*I_q, R_dc) of the step, on which the rail's
    voltage is v_dc' + R_dc*i_dc.  The dc current is the ac current plus the elements' reverse
    current ``i_r = i_dc - |i_ac|`` of the held point (-V_dc/R_off while the switches are off: the
    storage's leak through the bridge, 0.25 uA at 2.5 V), so the step's dc charge is
    dQ' = dQ + i_r*h and, with dS' = dS + i_r*(2 dQ' - i_r*h)::

        E_terminal += dW
        E_dc       -= v_dc'*dQ' + R_dc*dS' - I_q*(v_dc'*h + R_dc*dQ')
        E_loss     += dW - (v_dc'*dQ' + R_dc*dS')
        E_quiescent += I_q*(v_dc'*h + R_dc*dQ')                              [J]

    so the terminal bond closes exactly and its own ledger to rounding.  Its ``dc_current_A``
    is the booking's mean dQ'/h - I_q [A] (a state output: the storage's charge is the
    booked one).  Its other outputs are :class:`ActiveRectifier`'s, at the held point."""

    shaft_law = "lines"
    exportable_as_fmu = False  # the standalone FMU's parity with the law is not tested
    variables = (
        *ActiveRectifier.variables,
        *(
            inp(name, unit, f"booked by the generator at the terminals since t0: {name}")
            for name, unit in TERMINAL_INTEGRALS
        ),
        *(
            out(
                name,
                unit,
                f"the characteristic's line for the load's torque law: {name}",
                ("source_resistance_ohm", "dc_source_voltage_V", "dc_resistance_ohm"),
            )
            for name, unit in zip(LINE_NAMES, LINE_UNITS, strict=True)
        ),
    )
    kernel = Kernel(
        _law_outputs,
        _law_advance,
        Staged(_W_KEY + 3, _law_stage, _law_staged_outputs, _law_staged_advance),
    )
    state_names = (
        *ActiveRectifier.state_names,
        *(f"{name}_seen" for name, _ in TERMINAL_INTEGRALS),
        "i_dc_mean",
    )

    def kernel_initial_state(self):
        return [*super().kernel_initial_state(), *[0.0] * (len(TERMINAL_INTEGRALS) + 1)]
