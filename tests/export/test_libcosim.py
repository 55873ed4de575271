"""This package's Jacobi master against an independent one: libcosim (libcosimpy) runs
the SSP that ``export-ssp --fmi 2`` writes, with libcosim's own SSP loader.

libcosim's fixed-step algorithm is Jacobi: every FMU steps from t to t + h with the
inputs transferred after the previous step, then the outputs are transferred.  It
does not refresh direct-feedthrough outputs after a step: an output that depends on
an input is read as the FMU left it, with the input held over the step, whereas
cosim's master sets the new inputs and reads such outputs again, so that the values
at t + h are consistent (docs/coupling.md).  Hence:

* where no *connected* output changes with its inputs (the generator without
  friction: torque kT*i, damping kE*kT/(R_G + R_th) with R_th the resistor's R),
  the two masters compute the same coupling and their trajectories agree to
  round-off, and an unconnected feedthrough output (emf_V, the load's voltage_V) is
  libcosim's one step late;
* with the generator's friction, the torque handed to the pendulum is evaluated at
  the shaft speed of the step before: a first-order difference that halves with h;
  the same holds for an electrical chain (active rectifier, supercapacitor, TPMS
  node), whose rectifier places its tangent with the generator's emf of the step
  before (its ``[coupling] iterate`` group is not used: libcosim does not iterate).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import short_toml
from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

from cosim import scenario as scenarios
from cosim.export.ssp import open_ssp, write_ssp
from cosim.master import Master

pytestmark = pytest.mark.slow  # the libcosim runs

ELECTRICAL = Path(__file__).resolve().parents[2] / "scenarios" / "chain_active_supercap_tpms.toml"
DURATION = 0.2
H = 1e-3
NS = 1_000_000_000  # libcosim's time unit: nanoseconds per second


def run_libcosim(ssp, step_s: float, duration_s: float) -> tuple[pd.DataFrame, float]:
    """Every FMU output after each macro step, by libcosim's fixed-step (Jacobi) algorithm
    loaded from the SSP, and the wall time of loading and simulating [s]."""
    log_output_level(CosimLogLevel.ERROR)
    n_steps = round(duration_s / step_s)
    start = time.perf_counter()
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=round(step_s * NS))
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 1)
    execution.add_observer(observer)
    outputs = {
        f"{info.name.decode()}.{v.name.decode()}": (info.index, v.reference)
        for info in execution.slave_infos()
        for v in execution.slave_variables(info.index)
        if CosimVariableCausality(v.causality) == CosimVariableCausality.OUTPUT
    }
    for index, reference in outputs.values():
        observer.start_time_series(index, reference, CosimVariableType.REAL)
    if not execution.simulate_until(round(n_steps * step_s * NS)):
        raise RuntimeError(f"libcosim failed: {execution.status()}")
    wall = time.perf_counter() - start
    columns, times = {}, None
    for name, (index, reference) in outputs.items():  # from step 1: libcosimpy drops step-0 samples
        times, _, values = observer.time_series_real_samples(
            index, reference, from_step=1, sample_count=n_steps
        )
        columns[name] = values
    return pd.DataFrame(columns, index=pd.Index(np.array(times) / NS, name="time_s")), wall


def run_jacobi(ssp, step_s: float, duration_s: float, record) -> tuple[pd.DataFrame, float, dict]:
    """The same SSP by this package's Jacobi master: the recorded outputs after each step,
    the wall time of loading and simulating [s] and the outputs' direct dependencies."""
    start = time.perf_counter()
    with open_ssp(ssp) as scenario:
        system = scenario.build()
        series = Master(system, step_s, "jacobi").run(duration_s, record=list(record))
        deps = {
            f"{n}.{o}": d
            for n, c in system.components.items()
            for o, d in c.output_dependencies().items()
        }
    return series.iloc[1:], time.perf_counter() - start, deps


def largest_relative_difference(a: pd.DataFrame, b: pd.DataFrame) -> pd.Series:
    """Per column: max |a - b| over the run relative to max |b| (0 where b is identically 0)."""
    scale = b.abs().max().replace(0.0, 1.0)
    return (
        pd.Series(np.abs(a.to_numpy() - b[a.columns].to_numpy()).max(axis=0), index=a.columns)
        / scale[a.columns]
    )


def chain_ssp(folder, generator_parameters=None):
    """The default chain (DURATION s) as an FMI 2.0 SSP, optionally with other generator
    parameters."""
    source = folder / "short.toml"
    short_toml(source, DURATION)
    scenario = scenarios.load(str(source))
    if generator_parameters:
        scenario.components["generator"]["parameters"] = generator_parameters
    return write_ssp(scenario, folder / "system.ssp", fmi_version=2)


@pytest.fixture(scope="module")
def default_ssp(tmp_path_factory):
    return chain_ssp(tmp_path_factory.mktemp("default"))


@pytest.fixture(scope="module")
def electrical_ssp(tmp_path_factory):
    scenario = dataclasses.replace(scenarios.load(str(ELECTRICAL)), duration_s=DURATION)
    return write_ssp(scenario, tmp_path_factory.mktemp("electrical") / "system.ssp", fmi_version=2)


@pytest.fixture(scope="module")
def frictionless_ssp(tmp_path_factory):
    return chain_ssp(
        tmp_path_factory.mktemp("frictionless"),
        {"friction_torque_Nm": 0.0, "viscous_friction_Nms_per_rad": 0.0},
    )


def compare(ssp, step_s):
    theirs, _ = run_libcosim(ssp, step_s, DURATION)
    ours, _, deps = run_jacobi(ssp, step_s, DURATION, theirs.columns)
    np.testing.assert_allclose(theirs.index, ours.index, rtol=1e-12)
    state_only = [c for c in theirs.columns if not deps[c]]
    return theirs, ours, state_only, [c for c in theirs.columns if deps[c]]


def test_same_coupling_same_trajectories(frictionless_ssp):
    theirs, ours, state_only, feedthrough = compare(frictionless_ssp, H)
    assert len(theirs) == round(DURATION / H) and len(state_only) >= 15
    assert theirs["pendulum.shaft_speed_rad_s"].abs().max() > 1.0  # the pendulum swings
    difference = largest_relative_difference(theirs[state_only], ours)
    assert difference.max() < 1e-12, difference.sort_values().tail(3)
    # an output fed through from an input that changes is libcosim's one step late
    for name in ("generator.emf_V", "load.voltage_V"):
        assert name in feedthrough
        late = largest_relative_difference(
            theirs[[name]].iloc[1:].reset_index(drop=True),
            ours[[name]].iloc[:-1].reset_index(drop=True),
        )
        assert late.max() < 1e-12 < largest_relative_difference(theirs[[name]], ours)[name]


@pytest.mark.parametrize("ssp", ["default_ssp", "electrical_ssp"])
def test_chain_differs_at_first_order(ssp, request):
    """With friction (and a rectifier) the two masters differ by O(h): the difference halves
    with h."""
    gaps = []
    for step in (H, H / 2):
        theirs, ours, state_only, _ = compare(request.getfixturevalue(ssp), step)
        gaps.append(largest_relative_difference(theirs[state_only], ours).max())
    assert 1e-4 < gaps[0] < 2e-2
    assert 1.7 < gaps[0] / gaps[1] < 2.3, gaps
