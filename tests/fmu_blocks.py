"""Blocks the FMU tests export (a module of tests/, not of cosim: its FMU names a class outside
cosim), and the smooth signals they are fed."""

import numpy as np

from cosim.block import Block, inp, out
from cosim.errors import SimulationError


class ExplodingBlock(Block):
    """Test block whose step fails once its input exceeds 1."""

    variables = (inp("u", "1", "trigger"), out("y", "1", "echo of u", ("u",)))

    def outputs(self):
        return {"y": self.inputs["u"] + 0.0}

    def advance(self, t, h):
        if self.inputs["u"] > 1:
            raise SimulationError(f"u = {float(self.inputs['u'])} > 1")


def waveform(name, i, t):
    """A smooth test signal for the input ``name`` (the i-th input of its block)."""
    if "speed" in name:
        return 150 * np.sin(2 * np.pi * 5 * t) + 20  # rad/s
    if "voltage" in name:
        return 0.5 * np.sin(2 * np.pi * 3 * t)  # V
    if "resistance" in name:
        return 59 + 10 * np.cos(2 * np.pi * t)  # Ohm
    if "current" in name:
        return 0.01 * np.sin(2 * np.pi * 7 * t) + 0.002  # A
    return 0.1 * (i + 1) * np.sin(2 * np.pi * (i + 1) * t)
