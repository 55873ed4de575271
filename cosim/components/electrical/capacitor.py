"""Capacitor storage with series resistance (ESR) and a leakage conductance, SI.

    C dv/dt = i_dc - i_load - G*v                 capacitor voltage v      [V]
    v_T     = v + ESR*(i_dc - i_load)             terminal voltage          [V]

``i_dc`` [A] comes from the charger (rectifier, PMIC), ``i_load`` [A] goes to
the load (TPMS node or a user block); both are held over a step, and the
linear equation is integrated exactly (exponential), with exact integrals of v
and v^2 for the ledger: ESR loss ESR*(i_dc - i_load)^2, leakage G*v^2, stored
energy C*v^2/2, so the block's own balance closes to rounding.

Storage interface (shared with the supercapacitor and the thin-film cell)
-------------------------------------------------------------------------
Each port sees the storage as a Thevenin pair taken from the state at the end
of the last step (the currents it was integrated with included), so no output
depends directly on an input and any load can be wired without an algebraic
loop; in an ``[coupling] iterate`` group the pairs are consistent at each step's end::

    charger (port ``dc``):     v_T = dc_source_voltage_V + dc_resistance_ohm*i_dc
                               (v - ESR*i_load, ESR)
    load (port ``supply``):    v_T = supply_source_voltage_V - supply_resistance_ohm*i_load
                               (v + ESR*i_dc, ESR)

Defaults: 1 mF, no ESR, no leakage, an ideal buffer capacitor (EST).
"""
from __future__ import annotations

import numpy as np

from ...block import Block, energy, inp, out, param
from .arrays import ValueState, value, where

STORAGE_PORTS = (
    inp("dc_current_A", "A", "current from the charger into the storage"),
    inp("supply_current_A", "A", "current the load draws (its mean over the step)"),
    out("dc_source_voltage_V", "V", "Thevenin voltage seen by the charger (v_T = v_th + R*i_dc)"),
    out("dc_resistance_ohm", "Ohm", "Thevenin resistance seen by the charger"),
    out("supply_source_voltage_V", "V", "Thevenin voltage seen by the load (v_T = v_th - R*i_load)"),
    out("supply_resistance_ohm", "Ohm", "Thevenin resistance seen by the load"),
    out("voltage_V", "V", "terminal voltage over the last step"),
    energy("port", "dc", "energy received from the charger"),
    energy("port", "supply", "energy received from the load (negative: delivered to it)"),
)


SERIES_BELOW = 1e-2  # below this x the phi functions use their Taylor series
_PHI2 = (1 / 2, -1 / 6, 1 / 24, -1 / 120, 1 / 720, -1 / 5040)           # sum (-x)^k/(k+2)!
_PSI = (1 / 3, -1 / 4, 7 / 60, -1 / 24, 31 / 2520, -1 / 320)             # sum (-x)^k (2^(k+2)-2)/(k+3)!


def _series(coefficients, x):
    total = 0.0 * x
    for c in reversed(coefficients):
        total = total * x + c
    return total


def _phi1(x):
    """(1 - exp(-x))/x, 1 at x = 0."""
    return where(x > 1e-8, -np.expm1(-x) / where(x > 1e-8, x, 1.0), 1 - x / 2)


def _phi2(x):
    """(x - 1 + exp(-x))/x^2, 1/2 at x = 0."""
    big = x > SERIES_BELOW
    return where(big, (x + np.expm1(-x)) / where(big, x, 1.0) ** 2, _series(_PHI2, x))


def _psi(x):
    """(1 - 2*phi1(x) + phi1(2x))/x^2, 1/3 at x = 0."""
    big = x > SERIES_BELOW
    return where(big, (1 - 2 * _phi1(x) + _phi1(2 * x)) / where(big, x, 1.0) ** 2, _series(_PSI, x))


def linear_step(v0, current, conductance, capacitance, h):
    """Exact step of C dv/dt = j - G v with j held [A], G >= 0 [S], C [F], h [s].

    Returns (v(h) [V], integral of v [V s], integral of v^2 [V^2 s])."""
    x = conductance * h / capacitance
    jh = current * h / capacitance
    p1 = _phi1(x)
    v1 = v0 * np.exp(-x) + jh * p1
    int_v = h * (v0 * p1 + jh * _phi2(x))
    int_v2 = h * (v0 * v0 * _phi1(2 * x) + v0 * jh * p1 * p1 + jh * jh * _psi(x))
    return v1, int_v, int_v2


STORAGE_LEDGER = (
    energy("loss", "esr", "ESR loss"),
    energy("loss", "leakage", "leakage loss G*v^2"),
)


class Storage(ValueState, Block):
    """Base of the storage blocks: the two ports' Thevenin pairs from the state
    (``v``: voltage behind the ESR, ``i_dc``, ``i_load``: the last step's currents)
    and their energies.  A subclass integrates ``v`` and calls :meth:`book_ports`."""

    metric_variables = ("voltage_V",)

    def esr(self):
        raise NotImplementedError

    def storage_state(self, v0):
        z = 0.0 * v0
        return {"v": v0, "i_dc": z, "i_load": z, "E_dc": z, "E_supply": z, "E_esr": z, "E_leakage": z}

    def port_outputs(self):
        s, esr = self.state, self.esr()
        return {"dc_source_voltage_V": s["v"] - esr * s["i_load"], "dc_resistance_ohm": esr + 0 * s["v"],
                "supply_source_voltage_V": s["v"] + esr * s["i_dc"], "supply_resistance_ohm": esr + 0 * s["v"],
                "voltage_V": s["v"] + esr * (s["i_dc"] - s["i_load"]),
                "E_port_dc_J": s["E_dc"], "E_port_supply_J": s["E_supply"], "E_loss_esr_J": s["E_esr"],
                "E_loss_leakage_J": s["E_leakage"]}

    def book_ports(self, int_v, h):
        """Book the step's port and ESR energies; ``int_v`` is the integral of v [V s]."""
        s, esr = self.state, self.esr()
        i_dc, i_load = value(self.inputs["dc_current_A"]), value(self.inputs["supply_current_A"])
        i_net = i_dc - i_load
        terminal = int_v + esr * i_net * h        # integral of v_T [V s]
        s["E_dc"] = s["E_dc"] + i_dc * terminal
        s["E_supply"] = s["E_supply"] - i_load * terminal
        s["E_esr"] = s["E_esr"] + esr * i_net * i_net * h
        s.update(i_dc=i_dc, i_load=i_load)

    @staticmethod
    def metrics(series):
        return {"storage_final_voltage_V": float(series["voltage_V"].iloc[-1])} if "voltage_V" in series else {}


class Capacitor(Storage):
    """Capacitor with ESR and leakage (see module docstring)."""

    variables = (
        param("capacitance_F", 1e-3, "F", "capacitance C (EST: 1 mF buffer)"),
        param("esr_ohm", 0.0, "Ohm", "equivalent series resistance ESR"),
        param("leakage_conductance_S", 0.0, "S", "leakage conductance G (leakage current / voltage)"),
        param("initial_voltage_V", 0.0, "V", "capacitor voltage at t0"),
        *STORAGE_PORTS, *STORAGE_LEDGER,
        energy("stored", "electric", "electric energy C*v^2/2"),
    )

    def validate_parameters(self):
        self.require_positive("capacitance_F")
        self.require_non_negative("esr_ohm", "leakage_conductance_S")

    # the temperature-dependent parts of a supercapacitor override these three
    def capacitance(self):
        return self.params["capacitance_F"]

    def esr(self):
        return self.params["esr_ohm"]

    def leakage_conductance(self):
        return self.params["leakage_conductance_S"]

    def initial_state(self):
        return self.storage_state(self.params["initial_voltage_V"])

    def outputs(self):
        return {**self.port_outputs(), "E_stored_electric_J": 0.5 * self.capacitance() * self.state["v"] ** 2}

    def advance(self, t, h):
        s, g = self.state, value(self.leakage_conductance())
        i_net = value(self.inputs["dc_current_A"]) - value(self.inputs["supply_current_A"])
        v1, int_v, int_v2 = linear_step(value(s["v"]), i_net, g, value(self.capacitance()), h)
        self.book_ports(int_v, h)
        s["E_leakage"] = s["E_leakage"] + g * int_v2
        s["v"] = v1
