"""Third-party FMUs: the FMI project's Reference FMUs (tests/data/reference-fmus, FMI 2.0 and
3.0, x86_64 Linux), run through cosim from a scenario file and compared with the results the
FMI project publishes (``reference/<Model>_out.csv``) and with FMPy's own ``simulate_fmu``."""

from __future__ import annotations

import gc
import importlib.util
import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import REFERENCE_FMUS, needs_reference_binaries, reference_fmu

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402

from cosim.errors import ConfigError, StopRequested  # noqa: E402
from cosim.fmi import FMUBlock  # noqa: E402
from cosim.run import run  # noqa: E402
from cosim.scenario import load as load_scenario  # noqa: E402

DATA = REFERENCE_FMUS
fmu = reference_fmu
pytestmark = needs_reference_binaries


def write_scenario(
    folder: Path,
    model: str,
    version: int,
    step_s: float,
    duration_s: float,
    extra: str = "",
    record: tuple[str, ...] | None = None,
) -> str:
    """A scenario file running one Reference FMU alone (its name: the model's, lower case)."""
    name = model.lower()
    lines = [
        "[scenario]",
        f'name = "{name}_fmi{version}"',
        f"duration_s = {duration_s!r}",
        f"macro_step_s = {step_s!r}",
        "connections = []",
    ]
    if record is not None:
        lines.append(f"record = {json.dumps([f'{name}.{r}' for r in record])}")
    lines += ["", f"[components.{name}]", f'type = "{fmu(model, version)}"', extra]
    path = folder / f"{name}_fmi{version}.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True
    )


# -- early termination ---------------------------------------------------------------
@pytest.mark.parametrize("version", (2, 3))
def test_stair_stops_by_request_as_fmpy_does(version, tmp_path):
    """Stair counts up every second and asks to terminate when the counter reaches 10 (in the
    step from 8.8 s to 9 s at the default 0.2 s step): the run ends there, results kept."""
    scenario = load_scenario(
        write_scenario(tmp_path, "Stair", version, 0.2, 10.0, record=("counter",))
    )
    result = run(scenario)
    expected = fmpy.simulate_fmu(str(fmu("Stair", version)), step_size=0.2, output_interval=0.2)
    assert result.stopped_by == {
        "component": "stair",
        "time_s": pytest.approx(expected["time"][-1]),
        "reason": result.stopped_by["reason"],
    }
    assert "terminat" in result.stopped_by["reason"]
    assert result.series.index[-1] == pytest.approx(9.0)
    np.testing.assert_allclose(result.series.index, expected["time"], atol=1e-12)
    np.testing.assert_array_equal(result.series["stair.counter"], expected["counter"])
    published = pd.read_csv(DATA / "reference" / "Stair_out.csv")
    np.testing.assert_array_equal(result.series["stair.counter"], published["counter"])
    assert result.summary()["stopped_by"]["time_s"] == pytest.approx(9.0)


@pytest.mark.slow
def test_stair_stop_through_the_cli(tmp_path):
    out = tmp_path / "out"
    done = cli(
        "run", write_scenario(tmp_path, "Stair", 2, 0.2, 10.0, record=("counter",)), "--out", out
    )
    assert done.returncode == 0, done.stderr
    assert "stopped early by stair at t = 9 s" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped_by"]["component"] == "stair"
    assert summary["simulated_time_s"] == pytest.approx(9.0)
    assert pd.read_csv(out / "timeseries.csv")["stair.counter"].iloc[-1] == 10


def test_stop_with_rows_at_an_interval(tmp_path):
    """Rows every 3 steps: the stopping step is still the last row, the statistics cover the
    9 s run, not the 10 s asked for."""
    scenario = load_scenario(write_scenario(tmp_path, "Stair", 3, 0.2, 10.0, record=("counter",)))
    scenario.record_interval_s = 0.6
    result = run(scenario)
    assert list(np.round(result.series.index, 9))[-2:] == [8.4, 9.0]
    assert result.series["stair.counter"].iloc[-1] == 10
    stats = result.recording.statistics.loc["stair.counter"]
    every_step = fmpy.simulate_fmu(str(fmu("Stair", 3)), step_size=0.2, output_interval=0.2)
    mean = np.trapezoid(every_step["counter"], every_step["time"]) / 9.0
    assert stats["mean"] == pytest.approx(mean, rel=1e-12)


def test_block_raises_stop_request_and_may_go_on_being_read():
    block = FMUBlock(fmu("Stair", 2), "stair")
    block.initialize(0.0)
    with pytest.raises(StopRequested) as stop:
        for k in range(100):
            block.do_step(k * 0.2, 0.2)
    assert (k, stop.value.time_s) == (44, pytest.approx(9.0))
    assert block.get_outputs()["counter"] == 10
    block.terminate()


# -- every variable recordable ---------------------------------------------------------------
def rewritten(model: str, version: int, folder: Path, edit, name: str = "") -> Path:
    """A copy of a Reference FMU whose modelDescription.xml is ``edit(text)``."""
    out = folder / (name or f"{model}_fmi{version}_edited.fmu")
    with zipfile.ZipFile(fmu(model, version)) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            dst.writestr(item, data)
    return out


def without_outputs(text: str) -> str:
    """Dahlquist with its output x turned into a local and the ModelStructure's outputs gone."""
    text = text.replace('causality="output"', 'causality="local"')
    text = re.sub(r"<Outputs>.*?</Outputs>", "", text, flags=re.S)
    return re.sub(r"<Output [^>]*/>", "", text)


@pytest.mark.parametrize("version", (2, 3))
def test_locals_and_parameters_are_recordable(version, tmp_path):
    """Dahlquist: x' = -k x; its local der(x) and its parameter k are recorded by name."""
    path = write_scenario(
        tmp_path, "Dahlquist", version, 0.1, 2.0, "parameters = { k = 0.5 }", ("x", "der(x)", "k")
    )
    series = run(load_scenario(path)).series
    np.testing.assert_array_equal(series["dahlquist.k"], 0.5)
    np.testing.assert_allclose(series["dahlquist.der(x)"], -0.5 * series["dahlquist.x"], rtol=1e-15)
    assert series["dahlquist.x"].iloc[-1] < series["dahlquist.x"].iloc[0] == 1.0


@pytest.mark.slow
@pytest.mark.parametrize("version", (2, 3))
def test_fmu_without_outputs_records_its_locals_by_default(version, tmp_path):
    """No outputs, no ``record``: the CLI's timeseries.csv holds the FMU's locals, equal to
    FMPy's run of the original FMU (whose x is an output)."""
    edited = rewritten("Dahlquist", version, tmp_path, without_outputs)
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        '[scenario]\nname = "d"\nduration_s = 10.0\nmacro_step_s = 0.1\nconnections = []\n'
        f'[components.dahlquist]\ntype = "{edited}"\n'
    )
    done = cli("run", scenario, "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(tmp_path / "out" / "timeseries.csv", index_col=0)
    assert list(table.columns) == ["dahlquist.x", "dahlquist.der(x)"]
    expected = fmpy.simulate_fmu(str(fmu("Dahlquist", version)), step_size=0.1, output=["x"])
    np.testing.assert_allclose(table.index, expected["time"], atol=1e-12)
    np.testing.assert_allclose(table["dahlquist.x"], expected["x"], rtol=1e-12)


@pytest.mark.slow
def test_third_party_fmu_records_its_outputs_by_default(tmp_path):
    done = cli("run", write_scenario(tmp_path, "VanDerPol", 3, 0.1, 2.0), "--out", tmp_path / "o")
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(tmp_path / "o" / "timeseries.csv", index_col=0)
    assert list(table.columns) == ["vanderpol.x0", "vanderpol.x1"]


@pytest.mark.slow
def test_unknown_recorded_name_is_a_config_error(tmp_path):
    done = cli("run", write_scenario(tmp_path, "Dahlquist", 3, 0.1, 1.0, record=("nope",)))
    assert done.returncode == 2
    assert "nope" in done.stderr and "der(x)" in done.stderr and "Traceback" not in done.stderr


# -- logging -----------------------------------------------------------------------------------
def test_logging_is_off_unless_asked(monkeypatch):
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    asked = []
    for cls in (FMU2Slave, FMU3Slave):
        original = cls.instantiate

        def spy(self, *args, _original=original, **kwargs):
            asked.append(kwargs.get("loggingOn"))
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(cls, "instantiate", spy)
    for version in (2, 3):
        for logging in (False, True):
            block = FMUBlock(fmu("Dahlquist", version), "d", logging=logging)
            block.initialize(0.0)
            block.terminate()
    assert asked == [False, True, False, True]


@pytest.mark.parametrize("version", (2, 3))
def test_log_messages_go_to_the_log_file(version, tmp_path):
    """An FMU's message (here Feedthrough's error on a call out of order) goes to
    ``write_log``'s file with its time and status."""
    block = FMUBlock(fmu("Feedthrough", version), "ft", logging=True)
    block.initialize(0.0)
    block.do_step(0.0, 0.5)
    with pytest.raises(FMICallException):  # a call out of order: the FMU logs an error
        block._fmu.enterInitializationMode()
    log = block.write_log(tmp_path)
    text = log.read_text()
    assert log.name == "ft.log" and "t=0.5 s [error]" in text, text
    quiet = FMUBlock(fmu("Feedthrough", version), "ft")
    quiet.initialize(0.0)
    assert quiet.write_log(tmp_path / "nothing") is None


@pytest.mark.slow
def test_scenario_logging_writes_a_log_file_in_the_results(tmp_path):
    for logging, expected in (("logging = true", True), ("", False)):
        out = tmp_path / f"out{expected}"
        done = cli(
            "run", write_scenario(tmp_path, "BouncingBall", 3, 0.01, 1.0, logging), "--out", out
        )
        assert done.returncode == 0, done.stderr
        assert (out / "bouncingball.log").exists() is expected


@pytest.mark.slow
def test_fmu_options_are_checked(tmp_path):
    done = cli("run", write_scenario(tmp_path, "Dahlquist", 3, 0.1, 1.0, "logging = 1"))
    assert done.returncode == 2 and "logging must be true or false, got 1" in done.stderr


# -- load-time checks --------------------------------------------------------------------------
def moved_binaries(model: str, version: int, folder: Path) -> Path:
    """A copy of a Reference FMU with its binaries for another platform only."""
    out = folder / f"{model}_fmi{version}_elsewhere.fmu"
    with zipfile.ZipFile(fmu(model, version)) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            name = item.filename.replace("x86_64-linux", "aarch64-linux")
            name = name.replace("linux64", "darwin64")
            dst.writestr(name, src.read(item))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("version", (2, 3))
def test_platform_is_checked_at_load(version, tmp_path):
    moved = moved_binaries("Dahlquist", version, tmp_path)
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        '[scenario]\nname = "d"\nduration_s = 1.0\nmacro_step_s = 0.1\nconnections = []\n'
        f'[components.d]\ntype = "{moved}"\n'
    )
    done = cli("run", scenario, "--out", tmp_path / "out")
    assert done.returncode == 2, done.stderr
    here, there = ("linux64", "darwin64") if version == 2 else ("x86_64-linux", "aarch64-linux")
    assert f"no binary for this platform ({here}); it has: {there}, sources" in done.stderr
    assert not (tmp_path / "out").exists()


def parameter_made_continuous(text: str) -> str:
    """A rule broken as older exporters do: a parameter of variability continuous."""
    return re.sub(r'(name="k"[^>]*)variability="fixed"', r'\1variability="continuous"', text)


@pytest.mark.slow
@pytest.mark.parametrize("version", (2, 3))
def test_invalid_model_description_runs_when_asked(version, tmp_path):
    broken = rewritten("Dahlquist", version, tmp_path, parameter_made_continuous)
    for validate in ("", "validate = false"):
        scenario = tmp_path / "s.toml"
        scenario.write_text(
            '[scenario]\nname = "d"\nduration_s = 1.0\nmacro_step_s = 0.1\nconnections = []\n'
            f'[components.d]\ntype = "{broken}"\n{validate}\n'
        )
        done = cli("run", scenario, "--out", tmp_path / f"out{bool(validate)}")
        rule = 'causality="parameter" and variability="continuous" in variable "k"'
        assert rule in done.stderr
        if validate:
            assert done.returncode == 0 and "run with validate = false" in done.stderr
            table = pd.read_csv(tmp_path / "outTrue" / "timeseries.csv", index_col=0)
            expected = fmpy.simulate_fmu(
                str(fmu("Dahlquist", version)), step_size=0.1, stop_time=1.0
            )
            np.testing.assert_allclose(table["d.x"], expected["x"], rtol=1e-12)
        else:
            assert done.returncode == 2 and "validate = false" in done.stderr


# -- types -------------------------------------------------------------------------------------
EXTREMES = {  # Feedthrough input -> a value at the edge of its type
    3: {
        "Int8_input": -(2**7),
        "UInt8_input": 2**8 - 1,
        "Int16_input": 2**15 - 1,
        "UInt16_input": 2**16 - 1,
        "Int32_input": -(2**31),
        "UInt32_input": 2**32 - 1,
        "Int64_input": -(2**63),
        "UInt64_input": 2**64 - 1,
        "Enumeration_input": 2,
        "Boolean_input": 1.0,
        "String_input": "héllo, wörld",
        "Binary_input": b"\x00\xff\x10",
        "Float64_continuous_input": 1.0 / 3.0,
    },
    2: {
        "Int32_input": -(2**31),
        "Enumeration_input": 2,
        "Boolean_input": 1.0,
        "String_input": "héllo, wörld",
        "Float64_continuous_input": 1.0 / 3.0,
    },
}
NEAR_2_53 = 2**53 + 1  # not a float64


@pytest.mark.parametrize("version", (2, 3))
def test_feedthrough_types_round_trip_exactly(version):
    block = FMUBlock(fmu("Feedthrough", version), "ft")
    block.initialize(0.0)
    block.set_inputs(EXTREMES[version])
    block.do_step(0.0, 0.1)
    outputs = block.get_outputs()
    for name, value in EXTREMES[version].items():
        got = outputs[name.replace("_input", "_output")]
        assert got == value and type(np.asarray(got).item()) is type(np.asarray(value).item())
    if version == 3:
        block.set_inputs({"Int64_input": NEAR_2_53, "UInt64_input": NEAR_2_53 + 2})
        assert block.get_outputs(["Int64_output"])["Int64_output"] == NEAR_2_53
        assert block.get_outputs(["UInt64_output"])["UInt64_output"].dtype == np.uint64
    block.terminate()


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        (
            "UInt8_input",
            256,
            r"ft.UInt8_input = 256 is outside the range of its type UInt8 \(0..255\)",
        ),
        ("Int64_input", 2**63, r"Int64_input = 9223372036854775808 is outside"),
        ("UInt64_input", -1, r"UInt64_input = -1 is outside"),
        ("String_input", 3.0, r"ft.String_input is a String: it takes str, got 3.0"),
        ("Int32_input", "3", r"ft.Int32_input is a Int32: it takes a number"),
    ],
)
def test_values_out_of_their_type_are_refused(name, value, message):
    block = FMUBlock(fmu("Feedthrough", 3), "ft")
    with pytest.raises(ConfigError, match=message):
        block.set_inputs({name: value})


def feedthrough_scenario(folder: Path, version: int, chained: bool) -> str:
    """Feedthrough with its inputs at their types' extremes (TOML constants), and, chained,
    a second Feedthrough fed by the first's outputs, every type connected."""
    constants = {
        n: (v.hex() if isinstance(v, bytes) else v)
        for n, v in EXTREMES[version].items()
        if n != "Boolean_input"  # TOML true is not a number: set from a float below
    }
    constants["Boolean_input"] = 1
    table = ", ".join(f"{n} = {json.dumps(v, ensure_ascii=False)}" for n, v in constants.items())
    connections = [f'"a.{n.replace("_input", "_output")} -> b.{n}"' for n in EXTREMES[version]]
    outputs = [n.replace("_input", "_output") for n in EXTREMES[version]]
    last = "b" if chained else "a"
    text = f"""[scenario]
name = "ft"
duration_s = 0.3
macro_step_s = 0.1
connections = [{", ".join(connections) if chained else ""}]
record = {json.dumps([f"{last}.{n}" for n in outputs])}

[components.a]
type = "{fmu("Feedthrough", version)}"
inputs = {{ {table} }}
"""
    if chained:
        text += f'\n[components.b]\ntype = "{fmu("Feedthrough", version)}"\n'
    path = folder / f"ft{version}{chained}.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("chained", (False, True), ids=("alone", "chained"))
def test_feedthrough_types_exact_through_a_run(version, chained, tmp_path):
    """Integers up to 64 bits, Booleans, Strings and Binary through scenario constants,
    connections and the recording, exactly (Int32 at -2^31 is no divergence)."""
    series = run(load_scenario(feedthrough_scenario(tmp_path, version, chained))).series
    last = "b" if chained else "a"
    for name, value in EXTREMES[version].items():
        column = series[f"{last}.{name.replace('_input', '_output')}"]
        expected = value.hex() if isinstance(value, bytes) else value
        assert list(column) == [expected] * len(series), name
    if version == 3:
        assert series[f"{last}.UInt64_output"].dtype == np.uint64
        assert series[f"{last}.Int64_output"].dtype == np.int64


@pytest.mark.slow
def test_feedthrough_types_exact_in_the_cli_timeseries(tmp_path):
    done = cli("run", feedthrough_scenario(tmp_path, 3, True), "--out", tmp_path / "o")
    assert done.returncode == 0, done.stderr
    text = (tmp_path / "o" / "timeseries.csv").read_text(encoding="utf-8")
    table = pd.read_csv(tmp_path / "o" / "timeseries.csv", dtype=str)
    assert set(table["b.UInt64_output"]) == {str(2**64 - 1)}
    assert set(table["b.Int64_output"]) == {str(-(2**63))}
    assert set(table["b.String_output"]) == {"héllo, wörld"}
    assert set(table["b.Binary_output"]) == {"00ff10"}
    assert "e+" not in text


def test_arrays_are_refused_naming_them():
    with pytest.raises(ConfigError) as refused:
        FMUBlock(fmu("StateSpace", 3))
    for name in ("A is an array", "u is an array", "y is an array", "x is an array"):
        assert name in str(refused.value)


def test_clocks_fmu_is_refused_clearly(tmp_path):
    done = cli("run", write_scenario(tmp_path, "Clocks", 3, 0.1, 1.0))
    assert done.returncode == 2
    assert "Clocks.fmu does not support co-simulation" in done.stderr
    assert "scheduled execution" in done.stderr and "Traceback" not in done.stderr


def test_clocked_variables_are_refused_naming_them(tmp_path):
    """Clocks made to claim co-simulation: its clocks and clocked variables are named."""

    def claims_co_simulation(text: str) -> str:
        return text.replace("<ScheduledExecution", "<CoSimulation")

    edited = rewritten("Clocks", 3, tmp_path, claims_co_simulation)
    with pytest.raises(ConfigError, match=r"inClock1 is a clock or clocked \(Clock\)"):
        FMUBlock(edited, validate=False)


# -- units by meaning --------------------------------------------------------------------------
UNIT_DEFINITIONS = """<UnitDefinitions>
    <Unit name="rpm"><BaseUnit rad="1" s="-1" factor="0.10471975511965977"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="degC"><BaseUnit K="1" offset="273.15"/></Unit>
    <Unit name="degF">
      <BaseUnit K="1" factor="0.5555555555555556" offset="255.3722222222222"/>
    </Unit>
  </UnitDefinitions>
  """


def with_units(output_unit: str, input_unit: str, defined: bool = True):
    """An edit of Feedthrough: Float64_continuous_output in ``output_unit``,
    Float64_continuous_input in ``input_unit``, with (or without) FMI unit definitions."""

    def edit(text: str) -> str:
        if defined:
            text = text.replace("<TypeDefinitions>", UNIT_DEFINITIONS + "<TypeDefinitions>", 1)
        for name, unit in (("output", output_unit), ("input", input_unit)):
            if not unit:
                continue
            # FMI 3.0: the attribute of <Float64 name=...>; FMI 2.0: of the <Real> that follows
            text = re.sub(
                rf'(<Float64 name="Float64_continuous_{name}")',
                rf'\1 unit="{unit}"',
                text,
            )
            text = re.sub(
                rf'(name="Float64_continuous_{name}"[^>]*>\s*<Real)',
                rf'\1 unit="{unit}"',
                text,
            )
        return text

    return edit


def unit_chain(tmp_path: Path, version: int, src_unit: str, dst_unit: str, defined=(True, True)):
    """Feedthrough ``a`` (its Float64 output in ``src_unit``) feeding Feedthrough ``b`` (its
    Float64 input in ``dst_unit``); a's input is 600 (in a's input unit, none)."""
    a = rewritten("Feedthrough", version, tmp_path, with_units(src_unit, "", defined[0]))
    b = rewritten("Feedthrough", version, tmp_path, with_units("", dst_unit, defined[1]), "b.fmu")
    path = tmp_path / "units.toml"
    path.write_text(
        '[scenario]\nname = "u"\nduration_s = 0.2\nmacro_step_s = 0.1\n'
        'connections = ["a.Float64_continuous_output -> b.Float64_continuous_input"]\n'
        'record = ["b.Float64_continuous_output"]\n'
        f'[components.a]\ntype = "{a}"\ninputs = {{ Float64_continuous_input = 600.0 }}\n'
        f"{'' if defined[0] else 'validate = false'}\n"  # FMI: a unit must have a definition
        f'[components.b]\ntype = "{b}"\n'
        f"{'' if defined[1] else 'validate = false'}\n"
    )
    return str(path)


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize(
    ("src", "dst", "expected", "defined"),
    [
        ("rpm", "rad/s", 600 * 2 * np.pi / 60, (True, True)),  # both FMI definitions
        pytest.param(
            "rpm",
            "rad/s",
            600 * 2 * np.pi / 60,
            (True, False),  # b's read by Pint
            marks=pytest.mark.skipif(not importlib.util.find_spec("pint"), reason="no Pint"),
        ),
        ("rad/s", "rpm", 600 * 60 / (2 * np.pi), (True, True)),
        ("degC", "degF", 600 * 9 / 5 + 32, (True, True)),  # factor and offset
        ("-", "1", 600.0, (False, False)),  # dimensionless, spelled two ways
        ("", "-", 600.0, (False, False)),
    ],
)
@pytest.mark.filterwarnings("ignore:FMU .* run with validate = false")
def test_compatible_units_convert(version, src, dst, expected, defined, tmp_path):
    series = run(load_scenario(unit_chain(tmp_path, version, src, dst, defined))).series
    np.testing.assert_allclose(series["b.Float64_continuous_output"], expected, rtol=1e-14)


@pytest.mark.parametrize("version", (2, 3))
def test_a_converted_input_is_recorded_in_its_own_unit(version, tmp_path):
    """Recording b's input shows what b was given (rad/s), not its source's rpm."""
    sc = load_scenario(unit_chain(tmp_path, version, "rpm", "rad/s"))
    sc.record = [*sc.record, "b.Float64_continuous_input"]
    series = run(sc).series
    np.testing.assert_allclose(series["b.Float64_continuous_input"], 20 * np.pi, rtol=1e-14)


@pytest.mark.parametrize("version", (2, 3))
def test_incompatible_units_name_both_definitions(version, tmp_path):
    with pytest.raises(ConfigError) as refused:
        load_scenario(unit_chain(tmp_path, version, "rpm", "V")).build()
    message = str(refused.value)
    assert "unit mismatch, 'rpm' -> 'V': not compatible" in message
    assert "'rpm' = 0.10472 s-1 (unit definition of Feedthrough_fmi" in message
    assert "'V' = 1 kg.m2.s-3.A-1 (unit definition of b.fmu)" in message


def test_native_blocks_still_connect_in_one_unit():
    from cosim.units import conversion

    with pytest.raises(ConfigError, match="conversion applies between an FMU and another"):
        conversion("g.x -> l.y", "km/h", "m/s", {}, {}, may_convert=False)
    assert conversion("g.x -> l.y", "1", "-", {}, {}, may_convert=False) is None
    with pytest.raises(ConfigError, match="'flurbs' has no unit definition"):
        conversion("g.x -> l.y", "m/s", "flurbs", {}, {}, may_convert=True)


# -- every co-simulation Reference FMU against the published results and FMPy -------------------
def experiment(model: str, version: int) -> tuple[float, float]:
    """(step, stop) [s]: the model's DefaultExperiment; Feedthrough and Resource give no step
    (the published files' spacing), Roberts runs to 1e8 s by default (1 s at 0.01 s here)."""
    if model == "Roberts":
        return 0.01, 1.0
    default = fmpy.read_model_description(str(fmu(model, version))).defaultExperiment
    step = {"Feedthrough": 0.1, "Resource": 1.0}.get(model, default.stepSize)
    return float(step), float(default.stopTime)


CO_SIMULATION = [
    (model, version)
    for version in (2, 3)
    for model in ("BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Stair", "VanDerPol")
    + (("Roberts",) if version == 3 else ())
]
# at the same steps cosim and FMPy make the same FMI calls: the same numbers, except
# Roberts, whose internal fixed-step solver (1e-3 s) sees FMPy's step as the difference of
# two communication points (0.07 - 0.06 != 0.01) and cosim's as 0.01: 4e-8 at most
FMPY_TOLERANCE = {"Roberts": 1e-7}


def on_common_times(ours: pd.DataFrame, theirs: pd.DataFrame):
    """Rows of both at the times both have (the first of a time repeated at an event)."""
    theirs = theirs[~theirs.index.duplicated(keep="first")]
    a, b = np.round(ours.index.to_numpy(float), 9), np.round(theirs.index.to_numpy(float), 9)
    common, ia, ib = np.intersect1d(a, b, return_indices=True)
    return common, ours.iloc[ia], theirs.iloc[ib]


def assert_same(ours: pd.Series, theirs: pd.Series, atol: float, what: str) -> None:
    """Numbers within ``atol``; text equal; a Boolean as cosim holds it, 0.0 / 1.0."""
    if theirs.dtype == bool:
        theirs = theirs.astype(float)
    if ours.dtype == object or theirs.dtype == object:
        normal = [str(x).lower() for x in theirs]
        assert [str(x).lower() for x in ours] == normal, what
    else:
        np.testing.assert_allclose(ours.to_numpy(float), theirs.to_numpy(float), rtol=0, atol=atol)


@pytest.mark.parametrize(("model", "version"), CO_SIMULATION, ids=lambda x: str(x))
def test_reference_fmu_matches_fmpy_and_the_published_results(model, version, tmp_path):
    step, stop = experiment(model, version)
    series = run(load_scenario(write_scenario(tmp_path, model, version, step, stop))).series
    ours = series.rename(columns=lambda c: c.split(".", 1)[1])
    md = FMUBlock(fmu(model, version)).model_description
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert list(ours.columns) == outputs  # a third-party FMU records its outputs by default

    result = fmpy.simulate_fmu(
        str(fmu(model, version)),
        start_time=0.0,
        stop_time=stop,
        step_size=step,
        output_interval=step,
        fmi_type="CoSimulation",
    )
    recorded = [n for n in outputs if n in result.dtype.names]  # FMPy records no text
    theirs = pd.DataFrame({n: result[n] for n in recorded}, index=result["time"])
    np.testing.assert_allclose(ours.index, theirs.index, rtol=0, atol=1e-9)
    for name in recorded:
        atol = FMPY_TOLERANCE.get(model, 1e-12)
        assert_same(ours[name], theirs[name], atol, f"{model} FMI {version} {name} vs FMPy")

    reference_file = DATA / "reference" / f"{model}_out.csv"
    reference = pd.read_csv(reference_file, index_col=0)
    own = [c for c in reference.columns if c in outputs]
    if model == "Roberts":  # the published file holds BouncingBall's h and v
        assert not own
        return
    assert own, f"{reference_file.name} has none of the outputs {outputs}"
    common, a, b = on_common_times(ours, reference)
    assert len(common) >= min(len(ours), len(reference.index.unique())) - 1
    for name in own:
        assert_same(a[name], b[name], 1e-12, f"{model} FMI {version} {name} vs published")


@pytest.mark.slow
def test_fmu_error_is_exit_3_naming_fmu_time_status_and_log(tmp_path):
    """Stair's counter (1, 2, 3 ... each second) drives Feedthrough's Enumeration input,
    whose legal values are 1 and 2: the counter's 3 of t = 2 s is refused as the input of
    Feedthrough's (Gauss-Seidel) step from 1.5 s."""
    scenario = tmp_path / "bad.toml"
    scenario.write_text(
        '[scenario]\nname = "bad"\nduration_s = 5.0\nmacro_step_s = 0.5\n'
        'connections = ["stair.counter -> ft.Enumeration_input"]\n'
        f'[components.stair]\ntype = "{fmu("Stair", 3)}"\n'
        f'[components.ft]\ntype = "{fmu("Feedthrough", 3)}"\n'
    )
    done = cli("run", scenario, "--out", tmp_path / "out")
    assert done.returncode == 3, done.stderr
    message = done.stderr
    assert "FMU 'ft'" in message and "t=1.5" in message
    assert "status 3 (error)" in message
    assert "3 is not a legal value for Enumeration_input" in message  # the FMU's own log
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("version", (2, 3))
def test_each_fmu_gets_its_own_log_messages(version):
    """FMPy's FMI 2.0 logger proxy is one for the process: cosim routes each message to the
    instance that sent it (the error of the first of two instances is the first's)."""
    first = FMUBlock(fmu("Feedthrough", version), "first")
    second = FMUBlock(fmu("Feedthrough", version), "second")
    first.initialize(0.0)
    second.initialize(0.0)
    with pytest.raises(FMICallException):
        first._fmu.enterInitializationMode()
    assert "EnterInitializationMode: Illegal call sequence" in first._log_text()
    assert not second._log_text()
    del second
    gc.collect()  # the second instance gone: the first still logs, to itself
    with pytest.raises(FMICallException):
        first._fmu.enterInitializationMode()
    assert len(first._log) == 2
