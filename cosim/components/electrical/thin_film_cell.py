"""Thin-film rechargeable lithium cell (EnerChip CBC050 class) with its buffer capacitor, SI.

The cell's high internal resistance cannot feed an RF burst, so it sits behind
a buffer capacitor C_b at the terminals (as its datasheet requires)::

    C_b dv/dt = i_dc - i_load - G_b*v - i_c          buffer voltage v     [V]
    i_c       = (v - OCV(q))/R_int                   cell current          [A]
    dq/dt     = i_c,   SoC = q/Q                     cell charge q         [C]
    v_T       = v + ESR_b*(i_dc - i_load)            terminal voltage      [V]
    OCV(SoC)  = V_cut + (V_chg - V_cut)*shape(SoC)   open-circuit voltage  [V]

Cut-offs, decided at each step's start: the cell accepts no charge once
SoC >= 1 (OCV = V_chg, the 4.1 V constant-voltage end of charge) and gives none
once SoC <= 0 (OCV = V_cut, the 3.0 V discharge cut-off); the buffer stays
connected.  Over a step OCV is held, so the equation in w = v - OCV is linear
and integrated exactly (:func:`.capacitor.linear_step`, with the exact
integrals of w and w^2 for the ledger); the cell's stored energy is the exact
integral of OCV dq, so the ledger's residual is second order in the step's
charge (the OCV change within a step).  Storage interface: as the capacitor
(:mod:`.capacitor`), with v the buffer voltage.

Parameter sources: 50 uAh, 3.8 V nominal, 4.1 V charge, 3.0 V cut-off, ~1 mF
buffer (DS/SEC, EnerChip CBC050); R_int = 1.5 kohm (EST: "high internal
resistance", DS); the OCV shape (a LiCoO2-like plateau about 3.85 V), ESR_b,
G_b and the initial SoC are EST.
"""
from __future__ import annotations

import numpy as np

from ...block import energy, out, param
from .capacitor import STORAGE_LEDGER, STORAGE_PORTS, Storage, linear_step

OCV_SOC = np.array([0.0, 0.02, 0.1, 0.5, 0.9, 0.98, 1.0])
OCV_SHAPE = np.array([0.0, 0.545, 0.682, 0.773, 0.864, 0.955, 1.0])  # (OCV - V_cut)/(V_chg - V_cut), EST


class ThinFilmCell(Storage):
    """Thin-film lithium cell behind a buffer capacitor (see module docstring)."""

    variables = (
        param("capacity_Ah", 50e-6, "A.h", "cell capacity Q (DS: 50 uAh)"),
        param("charge_voltage_V", 4.1, "V", "OCV at full charge, constant-voltage charge end (DS)"),
        param("cutoff_voltage_V", 3.0, "V", "OCV at the discharge cut-off (DS)"),
        param("internal_resistance_ohm", 1500.0, "Ohm", "cell internal resistance R_int (EST)"),
        param("buffer_capacitance_F", 1e-3, "F", "buffer capacitor C_b (DS/SEC: ~1 mF)"),
        param("buffer_esr_ohm", 0.1, "Ohm", "buffer ESR_b (EST)"),
        param("buffer_leakage_conductance_S", 0.0, "S", "buffer leakage G_b (EST)"),
        param("initial_state_of_charge", 0.5, "1", "SoC at t0; the buffer starts at the OCV (EST)"),
        *STORAGE_PORTS, *STORAGE_LEDGER,
        out("state_of_charge", "1", "cell state of charge q/Q"),
        energy("loss", "internal", "cell internal resistance loss"),
        energy("stored", "cell", "cell energy, integral of OCV dq"),
        energy("stored", "buffer", "buffer capacitor energy C_b*v^2/2"),
    )

    def validate_parameters(self):
        self.require_positive("capacity_Ah", "internal_resistance_ohm", "buffer_capacitance_F")
        self.require_non_negative("buffer_esr_ohm", "buffer_leakage_conductance_S")

    def esr(self):
        return self.params["buffer_esr_ohm"]

    def capacity_C(self):
        return self.params["capacity_Ah"] * 3600.0

    def ocv(self, soc):
        """Open-circuit voltage [V] at the state of charge ``soc`` (clamped to [0, 1])."""
        p = self.params
        return p["cutoff_voltage_V"] + (p["charge_voltage_V"] - p["cutoff_voltage_V"]) * np.interp(
            soc, OCV_SOC, OCV_SHAPE)

    def cell_energy(self, soc):
        """Integral of OCV dq from SoC 0 to ``soc`` [J] (exact for the piecewise-linear OCV;
        beyond [0, 1] continued with the end voltages)."""
        knots = self.ocv(OCV_SOC)
        cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (knots[1:] + knots[:-1]) * np.diff(OCV_SOC))])
        inside = np.clip(soc, 0.0, 1.0)
        k = np.clip(np.searchsorted(OCV_SOC, inside, side="right") - 1, 0, len(OCV_SOC) - 2)
        partial = cumulative[k] + 0.5 * (knots[k] + self.ocv(inside)) * (inside - OCV_SOC[k])
        beyond = np.where(soc > 1, (soc - 1) * knots[-1], np.where(soc < 0, soc * knots[0], 0.0))
        return self.capacity_C() * (partial + beyond)

    def initial_state(self):
        soc = self.params["initial_state_of_charge"]
        return {**self.storage_state(self.ocv(soc)), "q": soc * self.capacity_C(), "E_internal": 0.0 * soc}

    def outputs(self):
        s, soc = self.state, self.state["q"] / self.capacity_C()
        return {**self.port_outputs(), "state_of_charge": soc, "E_loss_internal_J": s["E_internal"],
                "E_stored_cell_J": self.cell_energy(soc),
                "E_stored_buffer_J": 0.5 * self.params["buffer_capacitance_F"] * s["v"] ** 2}

    def advance(self, t, h):
        p, s = self.params, self.state
        soc = s["q"] / self.capacity_C()
        ocv = self.ocv(soc)
        blocked = ((soc >= 1) & (s["v"] >= ocv)) | ((soc <= 0) & (s["v"] <= ocv))
        g_cell = np.where(blocked, 0.0, 1 / p["internal_resistance_ohm"])
        g_leak = p["buffer_leakage_conductance_S"]
        i_net = self.inputs["dc_current_A"] - self.inputs["supply_current_A"]
        w1, int_w, int_w2 = linear_step(s["v"] - ocv, i_net - g_leak * ocv, g_leak + g_cell,
                                        p["buffer_capacitance_F"], h)
        self.book_ports(int_w + ocv * h, h)
        s["E_leakage"] = s["E_leakage"] + g_leak * (int_w2 + 2 * ocv * int_w + ocv * ocv * h)
        s["E_internal"] = s["E_internal"] + g_cell * int_w2
        s["q"] = s["q"] + g_cell * int_w
        s["v"] = w1 + ocv
