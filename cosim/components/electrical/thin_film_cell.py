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
integral of OCV dq (:func:`cell_energy`, trapezoids of the piecewise-linear
OCV), so the ledger's residual is second order in the step's charge (the OCV
change within a step).  Storage interface: as the capacitor (:mod:`.capacitor`),
with v the buffer voltage.

Kernel layout (:mod:`cosim.kernel`): p = the parameters in declaration order
(Q [A h], V_chg, V_cut, R_int, C_b, ESR_b, G_b, SoC0); x = the storage state
(v, i_dc, i_load, E_dc, E_supply, E_esr, E_leakage) then (q [C], E_internal);
u = (i_dc, i_load); y = the outputs in declaration order.

Parameter sources: 50 uAh, 3.8 V nominal, 4.1 V charge, 3.0 V cut-off, ~1 mF
buffer (DS/SEC, EnerChip CBC050); R_int = 1.5 kohm (EST: "high internal
resistance", DS); the OCV shape (a LiCoO2-like plateau about 3.85 V), ESR_b,
G_b and the initial SoC are EST.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...block import energy, out, param
from ...kernel import Kernel
from ...provenance import ds, est, sec
from .capacitor import (
    E_LEAKAGE,
    N_PORT_OUTPUTS,
    STORAGE_LEDGER,
    STORAGE_PORTS,
    STORAGE_STATE,
    Storage,
    V,
    book_ports,
    elementwise,
    linear_step,
    port_outputs,
)

CBC050 = "EnerChip CBC050 datasheet"
OCV_SOC = np.array([0.0, 0.02, 0.1, 0.5, 0.9, 0.98, 1.0])
OCV_SHAPE = np.array(
    [0.0, 0.545, 0.682, 0.773, 0.864, 0.955, 1.0]
)  # (OCV - V_cut)/(V_chg - V_cut), EST
SECONDS_PER_HOUR = 3600.0

CAP_AH, V_CHG, V_CUT, R_INT, C_B, ESR_B, G_B, SOC0 = range(8)
Q, E_INTERNAL = len(STORAGE_STATE), len(STORAGE_STATE) + 1


@njit(cache=True)
def ocv_shape(soc):
    """shape(SoC), linear between the knots and held beyond them (np.interp's arithmetic)."""
    n = len(OCV_SOC)
    if math.isnan(soc):
        return soc
    if soc < OCV_SOC[0]:
        return OCV_SHAPE[0]
    if soc > OCV_SOC[n - 1]:
        return OCV_SHAPE[n - 1]
    j = 0
    while j < n - 1 and OCV_SOC[j + 1] <= soc:
        j += 1
    if j == n - 1 or OCV_SOC[j] == soc:
        return OCV_SHAPE[j]
    slope = (OCV_SHAPE[j + 1] - OCV_SHAPE[j]) / (OCV_SOC[j + 1] - OCV_SOC[j])
    return slope * (soc - OCV_SOC[j]) + OCV_SHAPE[j]


@njit(cache=True)
def ocv(v_cut, v_chg, soc):
    """Open-circuit voltage [V] at the state of charge ``soc`` (held beyond [0, 1])."""
    return v_cut + (v_chg - v_cut) * ocv_shape(soc)


@njit(cache=True)
def cell_energy(v_cut, v_chg, capacity_c, soc):
    """Integral of OCV dq from SoC 0 to ``soc`` [J] for a capacity ``capacity_c`` [C]
    (exact for the piecewise-linear OCV; beyond [0, 1] continued with the end voltages)."""
    n = len(OCV_SOC)
    inside = min(max(soc, 0.0), 1.0)
    k = 0
    while k < n - 2 and OCV_SOC[k + 1] <= inside:
        k += 1
    cumulative = 0.0
    for j in range(k):
        left, right = ocv(v_cut, v_chg, OCV_SOC[j]), ocv(v_cut, v_chg, OCV_SOC[j + 1])
        cumulative += 0.5 * (right + left) * (OCV_SOC[j + 1] - OCV_SOC[j])
    partial = cumulative + 0.5 * (ocv(v_cut, v_chg, OCV_SOC[k]) + ocv(v_cut, v_chg, inside)) * (
        inside - OCV_SOC[k]
    )
    beyond = 0.0
    if soc > 1:
        beyond = (soc - 1) * ocv(v_cut, v_chg, OCV_SOC[n - 1])
    elif soc < 0:
        beyond = soc * ocv(v_cut, v_chg, OCV_SOC[0])
    return capacity_c * (partial + beyond)


@njit(cache=True)
def _outputs(p, x, u, y):
    capacity_c = p[CAP_AH] * SECONDS_PER_HOUR
    soc = x[Q] / capacity_c
    port_outputs(p[ESR_B], x, y)
    y[N_PORT_OUTPUTS] = soc  # state_of_charge
    y[N_PORT_OUTPUTS + 1] = x[E_INTERNAL]  # E_loss_internal_J
    y[N_PORT_OUTPUTS + 2] = cell_energy(p[V_CUT], p[V_CHG], capacity_c, soc)  # E_stored_cell_J
    y[N_PORT_OUTPUTS + 3] = 0.5 * p[C_B] * x[V] ** 2  # E_stored_buffer_J


@njit(cache=True)
def _advance(p, x, u, t, h):
    v = x[V]
    soc = x[Q] / (p[CAP_AH] * SECONDS_PER_HOUR)
    v_oc = ocv(p[V_CUT], p[V_CHG], soc)
    blocked = (soc >= 1 and v >= v_oc) or (soc <= 0 and v <= v_oc)
    g_cell = 0.0 if blocked else 1 / p[R_INT]
    g_leak = p[G_B]
    i_net = u[0] - u[1]
    w1, int_w, int_w2 = linear_step(v - v_oc, i_net - g_leak * v_oc, g_leak + g_cell, p[C_B], h)
    book_ports(p[ESR_B], x, u, int_w + v_oc * h, h)
    x[E_LEAKAGE] += g_leak * (int_w2 + 2 * v_oc * int_w + v_oc * v_oc * h)
    x[E_INTERNAL] += g_cell * int_w2
    x[Q] += g_cell * int_w
    x[V] = w1 + v_oc


class ThinFilmCell(Storage):
    """Thin-film lithium cell behind a buffer capacitor (see module docstring)."""

    variables = (
        param("capacity_Ah", 50e-6, "A.h", "cell capacity Q", source=ds(f"{CBC050}: 50 uAh")),
        param(
            "charge_voltage_V",
            4.1,
            "V",
            "OCV at full charge, constant-voltage charge end",
            source=ds(f"{CBC050}: 4.1 V charge voltage"),
        ),
        param(
            "cutoff_voltage_V",
            3.0,
            "V",
            "OCV at the discharge cut-off",
            source=ds(f"{CBC050}: 3.0 V cut-off"),
        ),
        param(
            "internal_resistance_ohm",
            1500.0,
            "Ohm",
            "cell internal resistance R_int",
            source=est(1e3, 5e3, f"{CBC050}: 'high internal resistance'; rises cold and aged"),
        ),
        param(
            "buffer_capacitance_F",
            1e-3,
            "F",
            "buffer capacitor C_b",
            source=sec(f"{CBC050} and its application notes: ~1 mF buffer for pulse loads"),
        ),
        param(
            "buffer_esr_ohm",
            0.1,
            "Ohm",
            "buffer ESR_b",
            source=est(0.01, 1.0, "tantalum or polymer 1 mF buffer"),
        ),
        param(
            "buffer_leakage_conductance_S",
            0.0,
            "S",
            "buffer leakage G_b",
            source=est(0.0, 1e-6, "0: ideal; a 1 mF tantalum's typical leakage"),
        ),
        param("initial_state_of_charge", 0.5, "1", "SoC at t0; the buffer starts at the OCV"),
        *STORAGE_PORTS,
        *STORAGE_LEDGER,
        out("state_of_charge", "1", "cell state of charge q/Q"),
        energy("loss", "internal", "cell internal resistance loss"),
        energy("stored", "cell", "cell energy, integral of OCV dq"),
        energy("stored", "buffer", "buffer capacitor energy C_b*v^2/2"),
    )
    kernel = Kernel(_outputs, _advance)
    state_names = (*STORAGE_STATE, "q", "E_internal")

    def validate_parameters(self):
        self.require_positive("capacity_Ah", "internal_resistance_ohm", "buffer_capacitance_F")
        self.require_non_negative("buffer_esr_ohm", "buffer_leakage_conductance_S")

    def esr(self):
        return self.params["buffer_esr_ohm"]

    def capacity_C(self):
        return self.params["capacity_Ah"] * SECONDS_PER_HOUR

    def ocv(self, soc):
        """Open-circuit voltage [V] at the state of charge ``soc`` (clamped to [0, 1])."""
        p = self.params
        return elementwise(ocv, p["cutoff_voltage_V"], p["charge_voltage_V"], soc)

    def cell_energy(self, soc):
        """Integral of OCV dq from SoC 0 to ``soc`` [J] (exact for the piecewise-linear OCV;
        beyond [0, 1] continued with the end voltages)."""
        p = self.params
        return elementwise(
            cell_energy, p["cutoff_voltage_V"], p["charge_voltage_V"], self.capacity_C(), soc
        )

    def kernel_initial_state(self):
        soc = self.params["initial_state_of_charge"]
        return [*self.storage_initial_state(self.ocv(soc)), soc * self.capacity_C(), 0.0]
