"""The master's loop for a system of FMUs alone (``cosim.master._FMULoop``: each FMU's direct
FMI calls, :class:`cosim.fmi.SteppingPlan`) against the same master stepping the same FMUs
through the block protocol (``get_outputs`` / ``set_inputs`` / ``do_step``, the path every
other system takes): the Reference FMUs give the same rows, statistics, exact integers,
stop, final values and errors either way.  (Both against FMPy and the published results:
tests/fmi/test_reference_fmus.py.)"""

from __future__ import annotations

import contextlib
import gc
import warnings
import weakref
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import REFERENCE_FMUS, needs_reference_binaries, reference_fmu

pytest.importorskip("fmpy")

from cosim import master as master_module  # noqa: E402
from cosim.errors import SimulationError  # noqa: E402
from cosim.fmi import FMUBlock  # noqa: E402
from cosim.master import Master  # noqa: E402
from cosim.system import System  # noqa: E402

DATA = REFERENCE_FMUS
fmu = reference_fmu
pytestmark = needs_reference_binaries


@contextlib.contextmanager
def stepping(loop: bool):
    """Runs in the block that take the FMU loop (``loop``) or the block protocol; yields the
    list of whether each run took the loop."""
    build, taken = master_module._FMULoop.build, []

    def spy(master, keys):
        built = build(master, keys) if loop else None
        taken.append(built is not None)
        return built

    master_module._FMULoop.build = spy
    try:
        yield taken
    finally:
        master_module._FMULoop.build = build


def run_both(make_master, duration_s: float, record, every: int = 1):
    """(loop, block protocol): each a dict of what a run leaves; the loop must be taken."""
    results = []
    for loop in (True, False):
        master = make_master()
        with stepping(loop) as taken:
            series = master.run(duration_s, record=record, record_every=every)
        assert taken == [loop]
        results.append(
            {
                "series": series,
                "statistics": master.recordings[0].statistics,
                "minimum": master.recordings[0].minimum,
                "values": {k: np.asarray(v) for k, v in master.values.items()},
                "steps": master.steps,
                "time": master.time,
                "stopped_by": str(master.stopped_by),
                "inputs": {n: c.inputs for n, c in master.system.components.items()},
            }
        )
    return results


def assert_same(loop, protocol):
    pd.testing.assert_frame_equal(loop["series"], protocol["series"], check_exact=True)
    pd.testing.assert_frame_equal(loop["statistics"], protocol["statistics"], check_exact=True)
    pd.testing.assert_frame_equal(loop["minimum"], protocol["minimum"], check_exact=True)
    assert loop["values"].keys() == protocol["values"].keys()
    for key, value in protocol["values"].items():
        assert loop["values"][key].dtype == value.dtype, key
        np.testing.assert_array_equal(loop["values"][key], value)
    for what in ("steps", "time", "stopped_by", "inputs"):
        assert loop[what] == protocol[what], what


def alone(model: str, version: int, **master_options):
    def make():
        block = FMUBlock(fmu(model, version), "m")
        return Master(System({"m": block}, []), 0.01, **master_options)

    return make


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("model", ["Dahlquist", "VanDerPol", "BouncingBall", "Resource", "Stair"])
@pytest.mark.parametrize("every", (1, 7))
def test_reference_fmu_alone_same_as_through_the_block_protocol(model, version, every):
    """Outputs, float locals and parameters recorded (Resource's and Stair's integers exact,
    Stair stopping by request at t = 9 s), a row every step or every 7."""
    block = FMUBlock(fmu(model, version), "m")
    observed = [v for v in block.observables if block.float_exact(v)][:3]
    record = [f"m.{v}" for v in (*block.names("output"), *observed)]
    loop, protocol = run_both(alone(model, version), 12.0, record, every)
    assert_same(loop, protocol)
    integers = [f"m.{v}" for v in block.names("output") if v in block.exact]
    for column in integers:
        assert loop["series"][column].dtype == np.int64
    if model == "Stair":
        assert "at t = 9 s" in loop["stopped_by"] and loop["steps"] == 900


EXTREMES = {  # Feedthrough's inputs, held: its outputs give them back
    "Int32_input": -(2**31),
    "Int64_input": 2**63 - 1,
    "UInt64_input": 2**64 - 1,
    "UInt32_input": 2**32 - 1,
    "Boolean_input": True,
    "String_input": "héllo",
    "Binary_input": b"\x00\xff",
    "Float64_continuous_input": -0.1,
}


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("every", (1, 7))
def test_every_type_recorded_exactly_as_through_the_block_protocol(version, every):
    """Feedthrough's outputs of every type (64-bit integers and text read through the block
    protocol at each sample, the rest directly) and its inputs, unconnected, recorded."""

    def make():
        block = FMUBlock(fmu("Feedthrough", version), "m")
        block.set_inputs({k: v for k, v in EXTREMES.items() if k in block.names("input")})
        return Master(System({"m": block}, []), 0.01)

    block = make().system.components["m"]
    record = [f"m.{v}" for v in (*block.names("output"), *block.names("input"))]
    loop, protocol = run_both(make, 1.0, record, every)
    assert_same(loop, protocol)
    last = loop["series"].iloc[-1]
    for name, value in EXTREMES.items():
        if name in block.names("input"):
            output = name.replace("_input", "_output")
            expected = value.hex() if isinstance(value, bytes) else value
            assert last[f"m.{output}"] == expected and last[f"m.{name}"] == expected, name
    assert loop["series"]["m.Int64_output" if version == 3 else "m.Int32_output"].dtype == np.int64


@pytest.mark.parametrize("version", (2, 3))
def test_a_stop_without_recording(version):
    loop, protocol = run_both(alone("Stair", version), 12.0, [])
    assert_same(loop, protocol)
    times = loop["series"].index
    assert loop["steps"] == 900 and len(times) == 901 and times[-1] == 9.0  # rows to the stop


def chain(version: int, algorithm: str):
    """VanDerPol's x0 into Feedthrough a's Float64 input, a's output into b's, and
    VanDerPol's x1 into b's discrete input through a factor and an offset."""

    def make():
        blocks = {
            "d": FMUBlock(fmu("VanDerPol", version), "d"),
            "a": FMUBlock(fmu("Feedthrough", version), "a"),
            "b": FMUBlock(fmu("Feedthrough", version), "b"),
        }
        system = System(
            blocks,
            [
                "d.x0 -> a.Float64_continuous_input",
                "a.Float64_continuous_output -> b.Float64_continuous_input",
                "d.x1 -> b.Float64_discrete_input",
            ],
        )
        # as cosim.units would give from unit definitions (e.g. degC -> degF)
        system.conversions[("b", "Float64_discrete_input")] = (1.8, 32.0)
        return Master(system, 0.01, algorithm)

    return make


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("algorithm", ("jacobi", "gauss-seidel"))
def test_connected_fmus_with_a_conversion_same_as_through_the_block_protocol(version, algorithm):
    record = [
        "a.Float64_continuous_input",  # connected: from its source
        "b.Float64_discrete_input",  # connected, converted: in its own unit
        "a.Float64_discrete_input",  # unconnected: its start value
        "b.Float64_continuous_output",
        "b.Float64_discrete_output",
        "d.x1",
    ]
    loop, protocol = run_both(chain(version, algorithm), 3.0, record, every=3)
    assert_same(loop, protocol)
    series = loop["series"]
    np.testing.assert_allclose(
        series["b.Float64_discrete_input"], series["d.x1"] * 1.8 + 32.0, rtol=1e-15
    )


def test_divergence_is_named_as_through_the_block_protocol():
    """Dahlquist with k = -100 (x' = 100 x from x = 1, explicit Euler of its own 0.1 s step:
    x = 11 ** (t / 0.1 s)) passes the divergence limit 1e9 at t = 0.9 s, x = 11 ** 9."""

    def make():
        block = FMUBlock(fmu("Dahlquist", 3), "m")
        block.set_parameters({"k": -100.0})
        return Master(System({"m": block}, []), 0.001)

    messages = []
    for loop in (True, False):
        with stepping(loop) as taken, pytest.raises(SimulationError) as failed:
            make().run(1.0, record=["m.x"])
        assert taken == [loop]
        messages.append(str(failed.value))
    assert messages[0] == messages[1]
    assert messages[0] == f"m.x diverged beyond 1e+09 at t = 0.9 s (value {float(11**9)})"


@pytest.mark.parametrize("version", (2, 3))
def test_a_failed_step_names_fmu_time_and_status(version):
    """A doStep from the wrong time (the FMU is at 0.01 s) is refused by the FMU."""
    block = FMUBlock(fmu("Dahlquist", version), "m")
    block.initialize(0.0)
    block.do_step(0.0, 0.01)
    with pytest.raises(SimulationError) as failed:
        block.do_step(0.0, 0.01)
    message = str(failed.value)
    assert (
        f"FMU 'm' (Dahlquist.fmu): doStep failed at t=0.0 (h=0.01): fmi{version}DoStep" in message
    )
    assert "status 3 (error)" in message
    block.terminate()


def test_a_block_is_freed_when_unreferenced():
    """Its stepping plan and readers hold it weakly: an initialized FMI 2.0 block (whose
    logging is routed by weak reference), stepped and run, goes, and terminates its instance,
    without the garbage collector."""
    with warnings.catch_warnings():
        block = FMUBlock(fmu("VanDerPol", 2), "m")
    block.initialize(0.0)
    block.do_step(0.0, 0.01)
    block.get_outputs()  # its readers, kept by the plan
    Master(System({"m": block}, []), 0.01).run(0.05, record=["m.x0", "m.mu"])
    gone = weakref.ref(block)
    del block
    assert gone() is None


@pytest.mark.parametrize("version", (2, 3))
def test_the_log_file_survives_its_copy_and_goes_with_the_block(version, tmp_path):
    """write_log copies the log by its path: the descriptor stays the block's (a copy through
    it closed it, and the block's own close later closed whichever file had the number)."""
    block = FMUBlock(fmu("Feedthrough", version), "ft", logging=True)
    block.initialize(0.0)
    path = Path(block._log_path)
    block.do_step(0.0, 0.5)
    block._logged(3, b"first")
    assert "first" in block.write_log(tmp_path).read_text()
    block._logged(3, b"second")  # still writable
    assert "second" in block.write_log(tmp_path).read_text()
    del block
    gc.collect()
    assert not path.exists()  # the temporary file goes with the block
