"""Python blocks and a stepping helper the tests of several rooms share."""

import numpy as np

from cosim.block import Block, inp, out, param


class Integrator(Block):
    """x' = u with u held: x(t + h) = x(t) + h u exactly; y = x (no feedthrough)."""

    variables = (param("x0", 0.0, "1", "initial value"), inp("u", "1", "rate"), out("y", "1", "x"))
    log: list | None = None

    def initial_state(self):
        return {"x": self.params["x0"]}

    def outputs(self):
        return {"y": self.state["x"]}

    def advance(self, t, h):
        if self.log is not None:
            self.log.append(self.name)
        self.state["x"] = self.state["x"] + h * self.inputs["u"]


def step_block(block, inputs, h, n):
    block.set_inputs({k: np.asarray(v, dtype=float) for k, v in inputs.items()})
    for _k in range(n):
        block.do_step(block.time, h)
    return block.get_outputs()
