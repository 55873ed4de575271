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
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...block import energy, param
from ...kernel import Kernel, Staged
from ...provenance import est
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
