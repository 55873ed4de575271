"""Optional capabilities (cosim.block.Capability): declared by the components, checked when a
system is built, and what the run asks of a component follows the declaration."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cosim.block import Block, Capability, inp, out, param
from cosim.errors import ConfigError
from cosim.kernel import KernelBlock
from cosim.master import Master
from cosim.plan import make_plan
from cosim.run import step_checks
from cosim.system import System


class Ramp(Block):
    """y = rate * t, exactly at the step's end (the state is the time integral of rate)."""

    variables = (param("rate", 2.0, "1/s", "slope"), out("y", "1", "rate * t"))

    def initial_state(self):
        return {"y": 0.0}

    def outputs(self):
        return {"y": self.state["y"]}

    def advance(self, t, h):
        self.state["y"] = self.state["y"] + self.params["rate"] * h


class Follower(Block):
    """z = u: direct feedthrough, no state."""

    variables = (inp("u", "1", "input"), out("z", "1", "u", depends_on=("u",)))

    def outputs(self):
        return {"z": self.inputs["u"]}

    def advance(self, t, h):
        pass


class CheckedRamp(Ramp):
    """Declares and implements step_check and check_horizon: the run asks it."""

    capabilities = Ramp.capabilities | {Capability.STEP_CHECK, Capability.CHECK_HORIZON}

    def __init__(self, name):
        super().__init__(name)
        self.horizons = []

    def step_check(self, statistics, macro_step_s):
        return {"block": self.name, "h_s": macro_step_s, "y_max": float(statistics.loc["y", "max"])}

    def check_horizon(self, t_end_s):
        self.horizons.append(t_end_s)


class ClaimsWithoutMethod(Ramp):
    capabilities = Ramp.capabilities | {Capability.RATING_CHECK}


class MethodWithoutClaim(Ramp):
    def step_check(self, statistics, macro_step_s):
        return {"never": "asked"}


class ClaimsKernel(Ramp):
    capabilities = Ramp.capabilities | {Capability.KERNEL}


class NoRollback(Ramp):
    capabilities = Ramp.capabilities - {Capability.STATE}


class DefinesUnits(Ramp):
    unit_definitions = {"mV": None}


class Scalar(Ramp):
    capabilities = Ramp.capabilities - {Capability.BATCH}


def test_a_block_declares_state_and_batch_and_a_kernel_block_its_kernel():
    assert Block.capabilities == {Capability.STATE, Capability.BATCH}
    assert KernelBlock.capabilities == Block.capabilities | {Capability.KERNEL}


@pytest.mark.parametrize(
    "cls,message",
    [
        (ClaimsWithoutMethod, "'r' .*declares capability RATING_CHECK but has no rating_check()"),
        (MethodWithoutClaim, "'r' .*step_check\\(\\) method but does not declare .*STEP_CHECK"),
        (ClaimsKernel, "'r' .*declares capability KERNEL but has no kernel_for()"),
        (DefinesUnits, "'r' .*has unit_definitions but does not declare .*UNIT_DEFINITIONS"),
    ],
)
def test_a_claim_and_its_method_go_together_when_the_system_is_built(cls, message):
    with pytest.raises(ConfigError, match=message):
        System({"r": cls("r")}, [])


def test_a_batch_needs_the_batch_capability():
    System({"r": Ramp("r", batch_shape=(2,))}, [])
    with pytest.raises(ConfigError, match="'r' .*batch \\(2,\\) but does not declare .*BATCH"):
        System({"r": Scalar("r", batch_shape=(2,))}, [])


def test_an_iterated_group_needs_every_member_to_roll_back():
    system = System({"r": NoRollback("r"), "f": Follower("f")}, ["r.y -> f.u"])
    make_plan(system)  # not iterated: nothing rolls back
    with pytest.raises(ConfigError, match="component 'r' cannot roll a step back"):
        make_plan(system, iterate=[["r", "f"]])


def test_what_a_block_declares_the_run_asks_and_only_that():
    system = System({"c": CheckedRamp("c"), "r": Ramp("r")}, [])
    master = Master(system, 0.25)
    master.run(1.0, record=["c.y", "r.y"])
    assert system.components["c"].horizons == [1.0]
    statistics = pd.DataFrame({"max": [2.0, 2.0]}, index=["c.y", "r.y"])
    assert step_checks(system, statistics, 0.25) == [{"block": "c", "h_s": 0.25, "y_max": 2.0}]
    np.testing.assert_allclose(master.recordings[0].series["c.y"].iloc[-1], 2.0 * 1.0)
