"""Standalone FMUs (cosim.export.standalone): a kernel block's compiled kernel behind a C FMI 3.0
layer, no Python inside; checked by FMPy (validation, its own stepping), by the FMI project's
C host fmusim in an empty environment, and by cosim's master on the default chain."""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from cosim.errors import ConfigError  # noqa: E402
from cosim.export.as_fmus import with_fmus  # noqa: E402
from cosim.export.fmu import COMPONENTS  # noqa: E402
from cosim.export.standalone import (  # noqa: E402
    LIBM,
    build_standalone_fmu,
    runtime_dependencies,
    standalone_block,
)
from cosim.run import run  # noqa: E402
from cosim.scenario import load  # noqa: E402

pytestmark = pytest.mark.slow  # it builds every block's FMU twice (FMI 3.0 and 2.0)
ROOT = Path(__file__).resolve().parents[2]
# what a standalone FMU may take from the system: the C library's allocation, strings and
# formatting, libm, and the toolchain's weak hooks
LIBC = {"calloc", "malloc", "free", "strcmp", "strdup", "vsnprintf", "memcpy", "memset"}
WEAK = {"_ITM_deregisterTMCloneTable", "_ITM_registerTMCloneTable", "__cxa_finalize",
        "__gmon_start__"}  # fmt: skip
SYSTEM_LIBRARIES = ("linux-vdso.so", "libc.so", "libm.so", "ld-linux")


@pytest.fixture(scope="module")
def default_run():
    return run(load("thesis_transient"))


@pytest.fixture(scope="module")
def chain_fmus(tmp_path_factory):
    """The default scenario with every component a standalone FMU (parameters baked)."""
    return with_fmus(
        load("thesis_transient"), "all", tmp_path_factory.mktemp("chain"), standalone=True
    )


def library_of(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    return next((folder / "binaries").glob("*/*.so"))


def kernel_blocks():
    """Every shipped kernel block as a default instance, or from a scenario where it needs a
    file (a profile drive's trace, a table source's CSV: baked into the FMU)."""
    classes = COMPONENTS  # every shipped block (cosim/components is scanned)
    blocks = {n: standalone_block(n, c) for n, c in classes.items() if n != "profile_wheel"}
    wltc = load(str(ROOT / "scenarios" / "wltc_budget.toml")).build()
    blocks["profile_wheel"] = wltc.components["wheel"]
    table = load(str(ROOT / "tests" / "data" / "reference-fmus" / "feedthrough_table.toml"))
    blocks["table_source"] = table.build().components["inputs"]
    return blocks


@pytest.fixture(scope="module")
def every_fmu(tmp_path_factory):
    """(name, FMI version) -> (the block, its standalone FMU), for every kernel block."""
    folder = tmp_path_factory.mktemp("every")
    return {
        (name, version): (block, build_standalone_fmu(block, folder / f"fmi{version}", name,
                                                      fmi_version=version))
        for (name, block), version in itertools.product(kernel_blocks().items(), (3, 2))
    }  # fmt: skip


def test_every_kernel_block_builds_valid_and_without_python(every_fmu, tmp_path):
    """Every shipped kernel block, FMI 3.0 and 2.0: FMPy's validation finds nothing, and the
    binary needs libc and libm only (ldd, nm)."""
    with pytest.raises(ConfigError, match="no profile.*--scenario"):
        standalone_block("profile_wheel", COMPONENTS["profile_wheel"])
    for (name, version), (_, fmu) in every_fmu.items():
        assert validate_fmu(str(fmu)) == [], fmu.name
        unpacked = library_of(fmu, tmp_path / f"{name}{version}")
        libraries, undefined = runtime_dependencies(unpacked)
        assert not any("python" in lib for lib in libraries), (fmu.name, libraries)
        assert all(Path(lib).name.startswith(SYSTEM_LIBRARIES) for lib in libraries), libraries
        names = {s.split("@")[0] for s in undefined}
        assert names <= LIBC | LIBM | WEAK, (fmu.name, names - LIBC - LIBM - WEAK)


def test_all_standalone_default_chain_reproduces_the_in_process_run(default_run, chain_fmus):
    """cosim's master on the default chain made only of standalone FMUs: the harvest to 1e-6
    (it is bit for bit: the same kernels, the same plan), every series both record to 1e-9 (an
    FMU records its outputs only: no pendulum wheel angle)."""
    assert all(spec["type"].endswith(".fmu") for spec in chain_fmus.components.values())
    theirs = run(chain_fmus)
    ours = default_run.metrics["harvested_electrical_J"]
    assert theirs.metrics["harvested_electrical_J"] == pytest.approx(ours, rel=1e-6, abs=0)
    common = [c for c in default_run.series.columns if c in theirs.series]
    assert {"generator.terminal_voltage_V", "pendulum.shaft_speed_rad_s"} <= set(common)
    for column in common:
        a, b = default_run.series[column].to_numpy(), theirs.series[column].to_numpy()
        scale = max(np.max(np.abs(a)), 1e-300)
        assert np.max(np.abs(a - b)) <= 1e-9 * scale, column


def generator_inputs(default_run) -> pd.DataFrame:
    """The generator's inputs over the default scenario: its shaft speed, into 59 ohm."""
    speed = default_run.series["pendulum.shaft_speed_rad_s"]
    return pd.DataFrame(
        {
            "shaft_speed_rad_s": speed.to_numpy(),
            "terminal_source_voltage_V": 0.0,
            "terminal_resistance_ohm": 59.0,
        },
        index=speed.index,
    )


def in_process(block, inputs: pd.DataFrame) -> np.ndarray:
    """Outputs of the in-process block at each row, fed that row's inputs, then stepped."""
    block.initialize(0.0)
    times, rows = inputs.index.to_numpy(), []
    for k, t in enumerate(times):
        block.set_inputs(inputs.iloc[k].to_dict())
        rows.append(list(block.outputs().values()))
        if k + 1 < len(times):
            block.advance(t, times[k + 1] - t)
    return np.array(rows)


def assert_same(theirs: np.ndarray, ours: np.ndarray, names) -> None:
    """1e-9 of each column's largest magnitude; a column that is only round-off (a pendulum
    hanging still: 1e-18 rad/s) to 1e-15 absolute."""
    for j, name in enumerate(names):
        scale = max(np.max(np.abs(ours[:, j])), 1e-6)
        assert np.max(np.abs(theirs[:, j] - ours[:, j])) <= 1e-9 * scale, name


def fmpy_run(fmu: Path, inputs: pd.DataFrame, folder: Path, rollback_at: int | None = None):
    """FMPy's own stepping of ``fmu`` (FMI 3.0 or 2.0): at each row set its inputs, read every
    output, step to the next row; at row ``rollback_at`` take the FMU state, step 0.5 s on and
    set the state back (the rollback must be exact).  Returns (output names, rows)."""
    description = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in description.modelVariables}
    outputs = [v.name for v in description.modelVariables if v.causality == "output"]
    three = description.fmiVersion.startswith("3")
    slave = (FMU3Slave if three else FMU2Slave)(
        guid=description.guid,
        unzipDirectory=extract(str(fmu), unzipdir=folder),
        modelIdentifier=description.coSimulation.modelIdentifier,
    )
    slave.instantiate()
    if three:
        slave.enterInitializationMode(startTime=0.0)
        get, set_, get_state, set_state, free_state = (
            slave.getFloat64, slave.setFloat64, slave.getFMUState, slave.setFMUState,
            slave.freeFMUState,
        )  # fmt: skip
    else:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        get, set_, get_state, set_state, free_state = (
            slave.getReal, slave.setReal, slave.getFMUstate, slave.setFMUstate,
            slave.freeFMUstate,
        )  # fmt: skip
    slave.exitInitializationMode()
    times, rows = inputs.index.to_numpy(), []
    for k, t in enumerate(times):
        if len(inputs.columns):
            set_([vr[n] for n in inputs.columns], list(inputs.iloc[k]))
        rows.append(get([vr[n] for n in outputs]))
        if k == rollback_at:
            saved = get_state()
            slave.doStep(t, 0.5)
            set_state(saved)
            free_state(saved)
        if k + 1 < len(times):
            slave.doStep(t, times[k + 1] - t)
    slave.terminate()
    slave.freeInstance()
    return outputs, np.array(rows)


def test_fmpy_steps_it_like_the_in_process_block(default_run, chain_fmus, tmp_path):
    """FMPy's own FMI 3.0 stepping of the generator FMU over the default run's inputs, with a
    rollback (get/set FMU state) in the middle, against the in-process block: 1e-9."""
    fmu = Path(chain_fmus.components["generator"]["type"])
    inputs = generator_inputs(default_run).iloc[:4001]
    outputs, rows = fmpy_run(fmu, inputs, tmp_path / "x", rollback_at=2000)
    assert COMPONENTS["generator"]("g").names("output") == outputs
    assert_same(rows, in_process(COMPONENTS["generator"]("g"), inputs), outputs)


def fmusim() -> Path | None:
    """The FMI project's C host: $COSIM_FMUSIM (.ci/run builds it), else built here."""
    if os.environ.get("COSIM_FMUSIM"):
        return Path(os.environ["COSIM_FMUSIM"])
    script = ROOT.parent / "shared" / "tools" / "build-fmusim.sh"
    if not script.is_file():
        return None
    out = Path(os.environ.get("TMPDIR", "/tmp")) / f"cosim-fmusim-{os.getuid()}"
    if not (out / "fmusim").is_file():
        subprocess.run(["bash", str(script), str(out)], check=True, capture_output=True)
    return out / "fmusim"


def run_fmusim(fmu: Path, inputs: pd.DataFrame, stop_s: float, folder: Path) -> pd.DataFrame:
    """fmusim's run of ``fmu`` fed ``inputs`` (a table by time), with no environment at all (no
    PATH to a Python, no LD_LIBRARY_PATH): its outputs every 1 ms."""
    host = fmusim()
    if host is None:
        if os.environ.get("COSIM_REQUIRE_FMUSIM"):
            pytest.fail("COSIM_REQUIRE_FMUSIM is set but fmusim is not available")
        pytest.skip("fmusim not available (../shared/tools/build-fmusim.sh)")
    folder.mkdir(parents=True, exist_ok=True)
    bare = folder / "bin"  # fmusim removes its unpacked FMU with rm: the only program given
    bare.mkdir(exist_ok=True)
    if not (bare / "rm").exists():
        os.symlink(shutil.which("rm"), bare / "rm")
    command = [str(host), "--interface-type", "cs", "--output-interval", "0.001",
               "--stop-time", repr(stop_s), "--output-file", "out.csv"]  # fmt: skip
    if len(inputs.columns):
        inputs.rename_axis("time").to_csv(folder / "in.csv")
        command += ["--input-file", "in.csv"]
    subprocess.run(
        ["env", "-i", f"PATH={bare}", *command, str(fmu)], cwd=folder, check=True,
        capture_output=True,
    )  # fmt: skip
    return pd.read_csv(folder / "out.csv", index_col=0)


def assert_state_outputs_match(theirs: pd.DataFrame, block, inputs: pd.DataFrame, label="") -> None:
    """fmusim records after each step, with the inputs of its start: its row k + 1 is the state
    the in-process block reaches after k + 1 steps; compared on the state-only outputs."""
    ours = in_process(block, inputs)
    outputs = block.names("output")
    state_only = [n for n in outputs if not block.variable(n).depends_on]
    picked = [outputs.index(n) for n in state_only]
    assert list(theirs.columns) == outputs and len(theirs) == len(inputs)
    assert_same(
        theirs[state_only].to_numpy()[1:], ours[1:, picked], [f"{label} {n}" for n in state_only]
    )


def test_fmusim_runs_it_in_an_empty_environment(default_run, chain_fmus, tmp_path):
    """fmusim (C, independent of FMPy and cosim) runs the generator FMU over the default
    run's inputs; its outputs match the in-process block to 1e-9."""
    fmu = Path(chain_fmus.components["generator"]["type"])
    inputs = generator_inputs(default_run).iloc[:2001]
    theirs = run_fmusim(fmu, inputs, 2.0, tmp_path)
    assert_state_outputs_match(theirs, COMPONENTS["generator"]("g"), inputs)


def test_fmusim_and_fmpy_run_every_block(every_fmu, tmp_path):
    """fmusim and FMPy (with a rollback in the middle) run every standalone FMU, FMI 3.0 and
    2.0, for 0.1 s, as the in-process block does (1e-9).  The speeds, voltages, resistances
    and currents are fed the smooth signals of tests/fmi/test_fmu.py, an inertia the generator's
    rotor; every other input keeps its start value (a torque or damping signal of that size
    would throw a 10 g pendulum about without bound)."""
    from fmu_blocks import waveform

    times = np.round(np.arange(101) * 1e-3, 12)
    driven = ("speed", "voltage", "resistance", "current")
    for (name, version), (block, fmu) in every_fmu.items():
        columns = {
            n: waveform(n, i, times)
            if any(d in n for d in driven)
            else np.full(len(times), 1.18e-7 if "inertia" in n else float(block.inputs[n]))
            for i, n in enumerate(block.names("input"))
        }
        inputs = pd.DataFrame(columns, index=times)
        label = f"{name} FMI {version}"
        theirs = run_fmusim(fmu, inputs, 0.1, tmp_path / f"{name}{version}")
        assert np.isfinite(theirs.to_numpy()).all(), name
        assert_state_outputs_match(theirs, block, inputs, label)
        # FMPy sets the inputs before it reads: every output, the fed-through ones too
        outputs, rows = fmpy_run(fmu, inputs, tmp_path / f"fmpy_{name}{version}", rollback_at=50)
        assert outputs == block.names("output")
        assert_same(rows, in_process(block, inputs), [f"{label} {n}" for n in outputs])


def test_a_failing_step_is_an_fmi_error(chain_fmus):
    """A NaN in the state (from a NaN input) makes doStep return an error: cosim stops with one
    that names the component, it never records the NaN."""
    from cosim.errors import SimulationError

    block = chain_fmus.build().components["generator"]
    block.initialize(0.0)
    block.set_inputs(
        {"shaft_speed_rad_s": float("nan"), "terminal_source_voltage_V": 0.0,
         "terminal_resistance_ohm": 59.0}
    )  # fmt: skip
    with pytest.raises(SimulationError, match="generator"):
        block.do_step(0.0, 1e-3)


def test_no_kernel_means_a_one_line_refusal():
    with pytest.raises(ConfigError, match="no kernel"):
        standalone_block("plain", type("Plain", (), {}))


def test_libcosim_runs_the_all_standalone_chain(tmp_path):
    """libcosim (C++, its own SSP loader and Jacobi algorithm) on the default chain as an SSP of
    FMI 2.0 standalone FMUs only, against cosim's in-process Jacobi run of the same scenario.
    Without the generator's friction no connected output depends on a changing input, so the
    two algorithms compute the same coupling (tests/export/test_libcosim.py): the harvest to 1e-6,
    every state-only output to 1e-12."""
    from conftest import short_toml
    from test_libcosim import DURATION, H, largest_relative_difference, run_libcosim

    from cosim import scenario as scenarios
    from cosim.export.ssp import write_ssp
    from cosim.master import Master

    source = tmp_path / "short.toml"
    short_toml(source, DURATION)
    scenario = scenarios.load(str(source))
    scenario.components["generator"]["parameters"] = {
        "friction_torque_Nm": 0.0, "viscous_friction_Nms_per_rad": 0.0,
    }  # fmt: skip
    ssp = write_ssp(scenario, tmp_path / "system.ssp", fmi_version=2, standalone=True)
    theirs, _ = run_libcosim(ssp, H, DURATION)
    system = scenario.build()
    ours = Master(system, H, "jacobi").run(DURATION, record=list(theirs.columns)).iloc[1:]
    harvest = "load.E_delivered_load_J"
    assert harvest in theirs and ours[harvest].abs().iloc[-1] > 0
    assert theirs[harvest].iloc[-1] == pytest.approx(ours[harvest].iloc[-1], rel=1e-6, abs=0)
    deps = {f"{n}.{o}": d for n, c in system.components.items()
            for o, d in c.output_dependencies().items()}  # fmt: skip
    state_only = [c for c in theirs.columns if not deps[c]]
    assert len(state_only) >= 15
    assert largest_relative_difference(theirs[state_only], ours).max() < 1e-12
