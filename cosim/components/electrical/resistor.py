"""Resistive load: Ohm's law, v = R*i  [V = Ohm * A].

The load is the generator's downstream: it takes the current ``terminal_current_A``
flowing into it and answers its Thevenin equivalent v = v_th + R_th*i, here
exactly (0, R), which the generator uses to integrate its stiff armature
implicitly (see ``generator.py`` and docs/coupling.md).
The energy it absorbs is the harvest delivered to the end load.
"""
from __future__ import annotations

from ...block import Block, energy, inp, out, param


class Resistor(Block):
    """Ohmic load R [Ohm]; dissipation integrated with the held input current."""

    variables = (
        param("resistance_ohm", 59.0, "Ohm", "load resistance (thesis bench optimum, 59 ohm)", "tunable"),
        inp("terminal_current_A", "A", "current flowing into the load"),
        out("voltage_V", "V", "voltage across the load", ("terminal_current_A",)),
        out("terminal_source_voltage_V", "V", "Thevenin voltage v_th (0 for a resistor)"),
        out("terminal_resistance_ohm", "Ohm", "Thevenin resistance R_th = dv/di = R"),
        energy("port", "terminal", "electrical energy received at the terminals"),
        energy("delivered", "load", "energy dissipated in the load resistor"),
    )

    def validate_parameters(self):
        self.require_positive("resistance_ohm")

    def initial_state(self):
        return {"E": 0.0}

    def outputs(self):
        r, i = self.params["resistance_ohm"], self.inputs["terminal_current_A"]
        return {"voltage_V": r * i, "terminal_source_voltage_V": 0 * r, "terminal_resistance_ohm": r + 0 * i,
                "E_port_terminal_J": self.state["E"], "E_delivered_load_J": self.state["E"]}

    def advance(self, t, h):
        r, i = self.params["resistance_ohm"], self.inputs["terminal_current_A"]
        self.state["E"] = self.state["E"] + r * i * i * h
