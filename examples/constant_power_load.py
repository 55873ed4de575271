"""A user block: a load drawing constant power from the storage (a sensor behind
an ideal DC/DC converter), for ``type = "../examples/constant_power_load.py:ConstantPowerLoad"``.

It plugs into the storage's load port like the TPMS node, without any change
to the package: it reads the storage's Thevenin pair (v = v_src - R_src*i) and
answers the current it drew.  Each step it draws, while the supply under load
stays at or above ``min_voltage_V``, the current that gives it P::

    P = v*i = (v_src - R_src*i)*i  ->  i = 2 P / (v_src + sqrt(v_src^2 - 4 R_src P))   [A]

(no solution when v_src^2 < 4 R_src P: the converter drops out and draws
nothing).  Decided from the pair at the step's start, the current is constant
over the step, so the energy it books, v*i*h, is exact for that step.
Defaults (EST): 20 uW, the order of a TPMS node's mean draw; 1.8 V drop-out.
"""

import numpy as np

from cosim.block import Block, energy, inp, out, param


class ConstantPowerLoad(Block):
    """Constant-power load on a storage's supply port (see module docstring)."""

    variables = (
        param("power_W", 20e-6, "W", "power drawn P (EST: a TPMS node's mean draw)"),
        param("min_voltage_V", 1.8, "V", "converter drop-out voltage (EST)"),
        inp("supply_source_voltage_V", "V", "storage Thevenin voltage v_src"),
        inp("supply_resistance_ohm", "Ohm", "storage Thevenin resistance R_src"),
        out("supply_current_A", "A", "current drawn over the last step"),
        energy("port", "supply", "energy received from the storage"),
        energy("delivered", "load", "energy used by the load"),
    )

    def initial_state(self):
        return {"i": 0.0, "E": 0.0}

    def outputs(self):
        return {
            "supply_current_A": self.state["i"],
            "E_port_supply_J": self.state["E"],
            "E_delivered_load_J": self.state["E"],
        }

    def advance(self, t, h):
        p, v_src, r = (
            self.params["power_W"],
            self.inputs["supply_source_voltage_V"],
            self.inputs["supply_resistance_ohm"],
        )
        disc = v_src * v_src - 4 * r * p
        current = np.where(disc >= 0, 2 * p / (v_src + np.sqrt(np.maximum(disc, 0.0))), 0.0)
        current = np.where(v_src - r * current >= self.params["min_voltage_V"], current, 0.0)
        self.state["i"] = current
        self.state["E"] = self.state["E"] + (v_src - r * current) * current * h
