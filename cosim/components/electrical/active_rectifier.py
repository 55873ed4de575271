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
"""
from __future__ import annotations

import numpy as np

from ...block import energy, param
from .arrays import value
from .bridge import RECTIFIER_PORTS, BridgeRectifier, Diode, Switch, emission_voltage

BODY_DIODE_TEMPERATURE_C = 25.0


class ActiveRectifier(BridgeRectifier):
    """MOSFET full bridge with comparators (see module docstring)."""

    loss_mechanism = "switches"
    variables = (
        param("on_resistance_ohm", 1.0, "Ohm", "switch on-resistance R_on (EST)"),
        param("off_resistance_ohm", 1e7, "Ohm", "switch off-resistance R_off (EST)"),
        param("threshold_V", 5e-3, "V", "comparator offset V_on (EST)"),
        param("quiescent_current_A", 1e-6, "A", "controller draw from the storage I_q (EST)"),
        param("min_supply_V", 0.5, "V", "storage voltage the comparators need V_min (EST)"),
        param("body_saturation_current_A", 1e-10, "A", "body diode saturation current I_b (EST)"),
        param("body_ideality", 1.3, "1", "body diode emission coefficient n_b (EST)"),
        *RECTIFIER_PORTS,
        energy("loss", "switches", "conduction and off-state loss of the four switches (or body diodes)"),
        energy("loss", "quiescent", "controller supply drawn from the storage, I_q*V_dc"),
    )

    def validate_parameters(self):
        self.require_positive("on_resistance_ohm", "off_resistance_ohm", "body_saturation_current_A",
                              "body_ideality")
        self.require_non_negative("threshold_V", "quiescent_current_A", "min_supply_V")

    def active(self):
        """True where the storage can supply the comparators [bool array]."""
        return np.asarray(self.inputs["dc_source_voltage_V"] >= self.params["min_supply_V"])

    def _mode_key(self):
        return self.active().tobytes()

    def quiescent_current(self):
        return np.where(self.active(), self.params["quiescent_current_A"], 0.0)

    def element(self):
        p = {k: value(v) for k, v in self.params.items()}
        switch = Switch(p["on_resistance_ohm"], p["off_resistance_ohm"], p["threshold_V"])
        if np.all(self.active()):
            return switch
        body = Diode(p["body_saturation_current_A"],
                     emission_voltage(p["body_ideality"], BODY_DIODE_TEMPERATURE_C),
                     p["on_resistance_ohm"], 1 / p["off_resistance_ohm"])
        return body if not np.any(self.active()) else _Either(self.active(), switch, body)

    def _extra_ledger(self):
        return {"E_loss_quiescent_J": self.state["E_quiescent"]}


class _Either:
    """Element-wise choice between two elements (batched variants in different modes)."""

    def __init__(self, mask, first, second):
        self.mask, self.first, self.second = mask, first, second

    def current(self, u, extra_ohm=0.0):
        a, b = self.first.current(u, extra_ohm), self.second.current(u, extra_ohm)
        return tuple(np.where(self.mask, x, y) for x, y in zip(a, b))
