"""Blocks the FMU tests export (a module of tests/, not of cosim: its FMU names a class outside
cosim)."""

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
