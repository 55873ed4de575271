"""Review of the FMU loop (cosim.master._FMULoop) against the block protocol: cases
tests/fmi/test_fmu_loop.py does not cover."""

from __future__ import annotations

import gc
import math
import weakref

import numpy as np
import pandas as pd
import pytest
from conftest import needs_reference_binaries, reference_fmu
from test_fmu_loop import assert_same, run_both, stepping

pytest.importorskip("fmpy")

from cosim.errors import SimulationError  # noqa: E402
from cosim.fmi import FMUBlock  # noqa: E402
from cosim.master import Master  # noqa: E402
from cosim.system import System  # noqa: E402

pytestmark = needs_reference_binaries


def stair_into_feedthrough(version: int, algorithm: str):
    def make():
        blocks = {
            "s": FMUBlock(reference_fmu("Stair", version), "s"),
            "f": FMUBlock(reference_fmu("Feedthrough", version), "f"),
        }
        counter = next(iter(blocks["s"].names("output")))
        system = System(blocks, [f"s.{counter} -> f.Float64_continuous_input"])
        return Master(system, 0.01, algorithm)

    return make


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("algorithm", ("jacobi", "gauss-seidel"))
def test_stop_of_one_of_two_and_an_integer_into_a_float(version, algorithm):
    """Stair's integer counter into Feedthrough's Float64 input: Stair stops at 9 s, the other
    FMU finishes that step; rows every 7 steps (900 is not a multiple)."""
    make = stair_into_feedthrough(version, algorithm)
    counter = next(iter(make().system.components["s"].names("output")))
    record = [f"s.{counter}", "f.Float64_continuous_input", "f.Float64_continuous_output"]
    loop, protocol = run_both(make, 12.0, record, every=7)
    assert_same(loop, protocol)


@pytest.mark.parametrize("version", (2, 3))
def test_a_negative_zero_recorded_as_it_is(version):
    """Feedthrough given -0.0 gives it back: recorded with its sign (the loop recorded every
    column as x * 1.0 + 0.0, which is +0.0), as through the block protocol."""

    def make():
        block = FMUBlock(reference_fmu("Feedthrough", version), "m")
        block.set_inputs({"Float64_continuous_input": -0.0})
        return Master(System({"m": block}, []), 0.01)

    record = ["m.Float64_continuous_output", "m.Float64_continuous_input"]
    loop, protocol = run_both(make, 0.05, record)
    assert_same(loop, protocol)
    for column in record:
        assert np.signbit(protocol["series"][column]).all()
        assert np.signbit(loop["series"][column]).all(), column


@pytest.mark.parametrize("version", (2, 3))
def test_from_a_later_start_time(version):
    """run(t0=2.5): the loop's clock t0 + k h, as the master's."""

    def make():
        block = FMUBlock(reference_fmu("VanDerPol", version), "m")
        return Master(System({"m": block}, []), 0.01)

    loops = []
    for loop in (True, False):
        master = make()
        with stepping(loop) as taken:
            series = master.run(1.0, record=["m.x0", "m.x1"], record_every=3, t0=2.5)
        assert taken == [loop]
        loops.append((series, master.time, master.steps))
    pd.testing.assert_frame_equal(loops[0][0], loops[1][0], check_exact=True)
    assert loops[0][1:] == loops[1][1:]


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("algorithm", ("jacobi", "gauss-seidel"))
def test_an_overflowing_conversion_names_its_input_and_step(version, algorithm):
    """Dahlquist with k = -1 (x = 1.1 ** (t / 0.1 s), explicit Euler of its own 0.1 s step)
    into Feedthrough through a factor 1e308: x = 1.1 ** 7 > 1.8 overflows it, in the step
    from 0.6 s, at f's input.  Through the block protocol the refresh after the step told
    0.7 s (Jacobi) and named d (Gauss-Seidel, the last block read)."""

    def make():
        blocks = {
            "d": FMUBlock(reference_fmu("Dahlquist", version), "d"),
            "f": FMUBlock(reference_fmu("Feedthrough", version), "f"),
        }
        blocks["d"].set_parameters({"k": -1.0})
        system = System(blocks, ["d.x -> f.Float64_continuous_input"])
        system.conversions[("f", "Float64_continuous_input")] = (1e308, 0.0)
        limits = {"f.Float64_continuous_output": math.inf}
        return Master(system, 0.1, algorithm, limits=limits)

    for loop in (True, False):
        with stepping(loop) as taken, pytest.raises(SimulationError) as failed:
            make().run(1.0, record=["f.Float64_continuous_input"])
        assert taken == [loop]
        assert str(failed.value) == (
            "f: FloatingPointError (overflow encountered in multiply) in the step from t = 0.6 s"
        )


def test_an_fmi3_block_is_freed_when_unreferenced():
    """As test_fmu_loop's FMI 2.0 case: an FMI 3.0 block run and stepped, its 64-bit and text
    outputs read, goes without the garbage collector (FMPy kept its log callback, a bound
    method of the block: a cycle only the collector broke), and its log still reaches it."""
    block = FMUBlock(reference_fmu("Feedthrough", 3), "m", logging=True)
    record = ["m.Float64_continuous_output", "m.Int64_output", "m.String_output"]
    Master(System({"m": block}, []), 0.01).run(0.05, record=record)
    block.do_step(0.05, 0.01)
    with pytest.raises(SimulationError, match="doStep failed"):
        block.do_step(0.0, 0.01)  # the wrong time: the FMU logs an error
    assert block._errors_logged >= 1
    gone = weakref.ref(block)
    enabled = gc.isenabled()
    gc.disable()
    try:
        del block
        assert gone() is None
    finally:
        if enabled:
            gc.enable()
