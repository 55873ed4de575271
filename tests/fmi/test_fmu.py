"""FMU export (cosim.export.fmu) and FMU import (cosim.fmi.FMUBlock), FMI 3.0 and 2.0."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
import zipfile

import numpy as np
import pandas as pd
import pytest
from fmu_blocks import waveform

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

from cosim.block import Capability  # noqa: E402
from cosim.errors import ConfigError, SimulationError  # noqa: E402
from cosim.export.fmu import COMPONENTS, si_unit  # noqa: E402
from cosim.fmi import FMUBlock, load_fmu  # noqa: E402

VERSIONS = (3, 2)
H = 1e-3
N_STEPS = 200


# ExplodingBlock (tests/fmu_blocks.py) and the session's FMUs: the fixture ``fmus`` of conftest.py


# -- input sequences (a varying shaft speed and voltage / current) ------------


def input_sequence(block_class):
    names = [v.name for v in block_class.variables if v.causality == "input"]
    return lambda t: {n: np.asarray(waveform(n, i, t)) for i, n in enumerate(names)}


INPUTS = {key: input_sequence(COMPONENTS[key]) for key in ("generator", "load")}
load_inputs = INPUTS["load"]
CASES = [(key, v) for key in ("generator", "load") for v in VERSIONS]
IDS = [f"{key}-fmi{v}" for key, v in CASES]


def pair(fmus, key, v):
    """(FMUBlock, in-process Block) of the same component."""
    return load_fmu(fmus[key, v], key), COMPONENTS[key](key)


def run(block, inputs, n=N_STEPS, params=None, t0=0.0, retune=None):
    """Outputs before every step and after the last, with inputs set just before reading."""
    if params:
        block.set_parameters(params)
    block.set_inputs(inputs(t0))
    block.initialize(t0)
    rows = []
    for k in range(n):
        t = t0 + k * H
        if retune and k == n // 2:
            block.set_parameters(retune)
        block.set_inputs(inputs(t))
        rows.append(block.get_outputs())
        block.do_step(t, H)
    rows.append(block.get_outputs())
    return rows


def assert_rows_equal(fmu_rows, block_rows):
    assert len(fmu_rows) == len(block_rows)
    for k, (a, b) in enumerate(zip(fmu_rows, block_rows)):
        assert a.keys() == b.keys()
        for name in a:
            assert a[name].shape == ()
            np.testing.assert_allclose(
                a[name], b[name], rtol=1e-12, atol=0, err_msg=f"{name} at row {k}"
            )


# -- modelDescription ----------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("key", ["generator", "load", "wheel"])
@pytest.mark.parametrize("v", VERSIONS)
def test_fmu_validates(fmus, key, v):
    assert validate_fmu(str(fmus[key, v])) == []


@pytest.mark.parametrize("key,v", CASES, ids=IDS)
def test_variables_match_block(fmus, key, v):
    fb, block = pair(fmus, key, v)
    assert fb.name == key and fb.batch_shape == ()
    for causality in ("parameter", "input", "output"):
        assert fb.names(causality) == block.names(causality)
    for name in block.names("parameter") + block.names("input") + block.names("output"):
        assert fb.variable(name) == block.variable(
            name
        )  # causality, variability, unit, start, description, deps
    assert fb.output_dependencies() == block.output_dependencies()
    assert fb.ledger_names() == block.ledger_names() and fb.ledger_names()
    md = fmpy.read_model_description(str(fmus[key, v]))
    assert {u.name for u in md.unitDefinitions} >= {var.unit for var in block.variables} - {"1"}
    assert md.coSimulation.canGetAndSetFMUstate
    assert fb.capabilities == {Capability.STATE, Capability.UNIT_DEFINITIONS, Capability.WRITE_LOG}
    assert (float(md.defaultExperiment.startTime), float(md.defaultExperiment.stepSize)) == (
        0.0,
        1e-3,
    )


def test_units_are_si():
    factor, offset, exps = si_unit("km/h")
    assert factor == pytest.approx(1 / 3.6) and offset == 0 and exps == {"m": 1, "s": -1}
    assert si_unit("V.s/rad")[2] == {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1}
    assert si_unit("N.m.s/rad")[2] == {"kg": 1, "m": 2, "s": -1, "rad": -1}
    assert si_unit("1/s")[2] == {"s": -1} and si_unit("1")[2] == {}
    assert si_unit("furlong") is None


def _rewritten(source, target, edit):
    """A copy of the FMU ``source`` at ``target`` with ``edit`` applied to its modelDescription
    text."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            zout.writestr(
                item,
                edit(data.decode()).encode() if item.filename == "modelDescription.xml" else data,
            )
    return target


@pytest.mark.parametrize("v", VERSIONS)
def test_exported_fmu_names_its_block_class(fmus, v, tmp_path):
    """The tool annotation names the class, whose metrics the FMU block then borrows;
    without it (another tool's FMU, or a class outside cosim) there are none."""
    from cosim.components.electrical.capacitor import Capacitor

    path = fmus["capacitor", v]  # built once per session (conftest.py)
    annotated = FMUBlock(path, "storage")
    assert annotated.metric_variables == ("voltage_V",)
    series = pd.DataFrame({"voltage_V": [0.5, 1.25]}, index=[0.0, 1.0])
    assert annotated.metrics(series) == {"storage_final_voltage_V": 1.25}
    outsider = _rewritten(
        path,
        tmp_path / "outsider.fmu",
        lambda text: text.replace(f'class="{Capacitor.__module__}:', 'class="os:'),
    )
    for path in (fmus["exploding", v], outsider):  # ExplodingBlock lives in tests, not cosim
        fb = FMUBlock(path, "x")
        assert fb.metric_variables == () and fb.metrics(series) == {}


def test_missing_dependencies_mean_all_inputs(fmus, tmp_path):
    """An FMU whose ModelStructure has no dependency information depends on all inputs."""
    source = fmus["generator", 3]

    def strip(text):
        for attr in ("dependencies", "dependenciesKind"):
            text = re.sub(rf' {attr}="[^"]*"', "", text)
        return text.replace('canGetAndSetFMUState="true"', 'canGetAndSetFMUState="false"')

    fb = FMUBlock(_rewritten(source, tmp_path / source.name, strip), "gen")
    inputs = tuple(fb.names("input"))
    assert all(deps == inputs for deps in fb.output_dependencies().values())
    assert Capability.STATE not in fb.capabilities  # from canGetAndSetFMUState="false"
    fb.initialize(0.0)
    with pytest.raises(SimulationError, match="can't roll back"):
        fb.get_state()
    fb.terminate()


# -- stepping ------------------------------------------------------------------
@pytest.mark.parametrize("key,v", CASES, ids=IDS)
def test_steps_match_block(fmus, key, v):
    fb, block = pair(fmus, key, v)
    fmu_rows = run(fb, INPUTS[key])
    assert_rows_equal(fmu_rows, run(block, INPUTS[key]))
    assert fb.time == pytest.approx(N_STEPS * H)
    assert any(abs(float(fmu_rows[-1][n])) > 0 for n in fb.ledger_names())
    fb.terminate()


def _measured_generator():
    cls = COMPONENTS["generator"]
    params = {v.name for v in cls.variables if v.causality == "parameter"}
    return {k: x for k, x in cls.parameter_sets["measured"].items() if k in params}


PARAMETERS = {"generator": _measured_generator(), "load": {"resistance_ohm": 100.0}}


@pytest.mark.parametrize("key,v", CASES, ids=IDS)
def test_parameters_take_effect(fmus, key, v):
    fb, block = pair(fmus, key, v)
    default = run(COMPONENTS[key](key), INPUTS[key], n=50)
    fmu_rows = run(fb, INPUTS[key], n=50, params=PARAMETERS[key])
    assert_rows_equal(fmu_rows, run(block, INPUTS[key], n=50, params=PARAMETERS[key]))
    assert any(float(fmu_rows[-1][n]) != float(default[-1][n]) for n in fmu_rows[-1])
    fb.terminate()


@pytest.mark.parametrize("v", VERSIONS)
def test_tunable_parameter_after_initialize(fmus, v):
    fb, block = pair(fmus, "load", v)
    retune = {"resistance_ohm": 20.0}
    assert_rows_equal(
        run(fb, load_inputs, n=50, retune=retune), run(block, load_inputs, n=50, retune=retune)
    )
    assert float(fb.get_outputs(["terminal_resistance_ohm"])["terminal_resistance_ohm"]) == 20.0
    fgen = load_fmu(fmus["generator", v], "gen")
    fgen.initialize(0.0)
    with pytest.raises(ConfigError, match="fixed parameter"):
        fgen.set_parameters({"resistance_ohm": 10.0})
    fgen.terminate()
    fb.terminate()


@pytest.mark.parametrize("key,v", CASES, ids=IDS)
def test_direct_feedthrough_sees_new_input(fmus, key, v):
    """An output that depends directly on an input reflects a freshly set input at once."""
    fb, block = pair(fmus, key, v)
    feedthrough = {o: deps for o, deps in block.output_dependencies().items() if deps}
    assert feedthrough, f"{key} declares no direct feedthrough"
    for b in (fb, block):
        b.set_inputs(INPUTS[key](0.0))
        b.initialize(0.0)
        b.do_step(0.0, H)
    changed = []
    for k, (output, deps) in enumerate(feedthrough.items()):
        before = float(fb.get_outputs([output])[output])
        for b in (fb, block):
            b.set_inputs({deps[0]: (k + 2) * float(INPUTS[key](0.0)[deps[0]]) + 1.0})
        after = fb.get_outputs([output])[output]  # no step in between
        changed.append(float(after) != before)
        np.testing.assert_allclose(after, block.get_outputs([output])[output], rtol=1e-12, atol=0)
    assert any(changed)
    fb.terminate()


@pytest.mark.parametrize("key,v", CASES, ids=IDS)
def test_rollback(fmus, key, v):
    fb, block = pair(fmus, key, v)
    inputs = INPUTS[key]
    run(fb, inputs, n=50)
    run(block, inputs, n=50)
    t = 50 * H
    at_snapshot = fb.get_outputs()
    snapshots = fb.get_state(), block.get_state()

    def two_steps(b):
        b.set_inputs(inputs(t))
        b.do_step(t, H)
        b.set_inputs(inputs(t + H))
        b.do_step(t + H, H)
        return b.get_outputs()

    first = two_steps(fb)
    for _ in range(2):  # a snapshot can be restored more than once
        fb.set_state(snapshots[0])
        assert fb.time == pytest.approx(t)
        assert_rows_equal([fb.get_outputs()], [at_snapshot])
        assert_rows_equal([two_steps(fb)], [first])
    block.set_state(snapshots[1])
    assert_rows_equal([first], [two_steps(block)])
    fb.terminate()
    with pytest.raises(SimulationError):
        fb.set_state(snapshots[0])


@pytest.mark.parametrize("v", VERSIONS)
def test_two_instances_are_independent(fmus, v):
    a, b = load_fmu(fmus["load", v], "a"), load_fmu(fmus["load", v], "b")
    ref_a, ref_b = COMPONENTS["load"]("a"), COMPONENTS["load"]("b")
    for fb, ref, r in ((a, ref_a, 10.0), (b, ref_b, 200.0)):
        for x in (fb, ref):
            x.set_parameters({"resistance_ohm": r})
            x.set_inputs(load_inputs(0.0))
            x.initialize(0.0)
    for k in range(20):  # interleaved
        for fb, ref in ((a, ref_a), (b, ref_b)):
            for x in (fb, ref):
                x.set_inputs(load_inputs(k * H))
                x.do_step(k * H, H)
            assert_rows_equal([fb.get_outputs()], [ref.get_outputs()])
    assert float(a.get_outputs()["E_delivered_load_J"]) != float(
        b.get_outputs()["E_delivered_load_J"]
    )
    a.terminate()
    b.terminate()


@pytest.mark.parametrize("v", VERSIONS)
def test_start_time(fmus, v):
    """A run from t0 != 0 matches the block (FMI 3.0: from the first step on, see
    cosim.export.fmu)."""
    fb, block = load_fmu(fmus["wheel", v], "wheel"), COMPONENTS["wheel"]("wheel")
    t0 = 0.5
    for b in (fb, block):
        b.initialize(t0)
    if v == 2:
        assert_rows_equal([fb.get_outputs()], [block.get_outputs()])
    for k in range(3):
        fb.do_step(t0 + k * H, H)
        block.do_step(t0 + k * H, H)
        assert_rows_equal([fb.get_outputs()], [block.get_outputs()])
    fb.terminate()


# -- errors --------------------------------------------------------------------
@pytest.mark.parametrize("v", VERSIONS)
def test_unknown_variable(fmus, v):
    fb = load_fmu(fmus["generator", v], "gen")
    with pytest.raises(ConfigError, match=r"'gen'.*no variable 'nope'.*valid: .*shaft_speed_rad_s"):
        fb.variable("nope")
    with pytest.raises(ConfigError, match="nope"):
        fb.set_parameters({"nope": 1.0})
    with pytest.raises(ConfigError, match="not an input"):
        fb.set_inputs({"emf_V": 1.0})
    fb.initialize(0.0)
    with pytest.raises(ConfigError, match="nope"):
        fb.get_outputs(["nope"])
    fb.terminate()


@pytest.mark.parametrize("v", VERSIONS)
def test_failed_step_is_simulation_error(fmus, v):
    fb = load_fmu(fmus["exploding", v], "boom")
    fb.initialize(0.0)
    fb.do_step(0.0, H)
    fb.set_inputs({"u": 2.0})
    with pytest.raises(SimulationError, match=r"'boom'.*t=0\.001.*u = 2\.0 > 1"):
        fb.do_step(H, H)
    fb.terminate()
    with pytest.raises(SimulationError, match="before initialize"):
        fb.do_step(0.0, H)


@pytest.mark.parametrize("v", VERSIONS)
def test_bad_parameter_fails_initialize(fmus, v):
    fb = load_fmu(fmus["load", v], "load")
    fb.set_parameters({"resistance_ohm": -1.0})
    with pytest.raises(ConfigError, match="must be >= 0"):
        fb.initialize(0.0)


# -- the FMU alone ---------------------------------------------------------------
@pytest.mark.slow
def test_wheel_fmu_alone_matches_closed_form(fmus, tmp_path):
    """fmpy.simulate_fmu in a fresh Python where only the FMU's bundled cosim is importable."""
    script = tmp_path / "simulate.py"
    script.write_text(
        textwrap.dedent("""
        import json, sys
        import fmpy
        out = {}
        for path in sys.argv[1:]:
            r = fmpy.simulate_fmu(path, stop_time=2.0, output_interval=0.01,
                                  output=["wheel_angle_rad", "vehicle_speed_kmh"],
                                  start_values={"cruise_speed_kmh": 60.0})
            out[path] = {k: r[k].tolist() for k in ("time", "wheel_angle_rad", "vehicle_speed_kmh")}
        out["cosim"] = sys.modules["cosim"].__file__
        out["modules"] = sorted(m for m in sys.modules if m.startswith("cosim."))
        print(json.dumps(out))
    """)
    )
    paths = [str(fmus["wheel", v]) for v in VERSIONS]
    env = {k: x for k, x in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [sys.executable, str(script), *paths],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "resources" in result["cosim"]  # the bundled copy, not the project's
    assert "cosim.components.wheel.vehicle" in result["modules"]
    assert "cosim.components.generator" not in result["modules"]  # the slave imports only its block
    v0, k, r0 = 60.0 / 3.6, 0.25, 0.31725
    for path in paths:
        t = np.array(result[path]["time"])
        assert t[-1] == pytest.approx(2.0) and len(t) == 201
        x0 = v0 / k * (np.exp(-k * t) + k * t - 1)
        np.testing.assert_allclose(result[path]["wheel_angle_rad"], -x0 / r0, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(
            result[path]["vehicle_speed_kmh"], 60.0 * (1 - np.exp(-k * t)), rtol=1e-9, atol=1e-12
        )
