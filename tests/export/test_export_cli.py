"""``tpms-cosim export-fmu`` and ``run --as-fmu``: exported FMUs validate, run alone
with fmpy.simulate_fmu like their blocks, and an all-FMU run equals the in-process run."""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pandas as pd
import pytest
from conftest import short_toml
from fmpy.validation import validate_fmu

from cosim import scenario
from cosim.cli import main
from cosim.export.as_fmus import with_fmus
from cosim.export.fmu import COMPONENTS
from cosim.fmi import FMUBlock
from cosim.run import run

pytestmark = pytest.mark.slow  # builds every block as an FMU, twice

VERSIONS = (3, 2)
H = 1e-3
N_STEPS = 60


@pytest.fixture(scope="session")
def exported(tmp_path_factory):
    """``export-fmu --all`` (FMI 3.0) and ``export-fmu --all --fmi 2``, once:
    {(name, version): path}."""
    out = tmp_path_factory.mktemp("export")
    assert main(["export-fmu", "--all", "--out", str(out)]) == 0
    assert main(["export-fmu", "--all", "--fmi", "2", "--out", str(out)]) == 0
    return {
        (name, v): out / f"fmi{v}" / f"{cls.__name__}.fmu"
        for name, cls in COMPONENTS.items()
        for v in VERSIONS
    }


@pytest.mark.parametrize("v", VERSIONS)
def test_export_all_builds_valid_fmus(exported, v):
    for name in COMPONENTS:
        path = exported[name, v]
        assert validate_fmu(str(path)) == [], name
        md = fmpy.read_model_description(str(path))
        assert md.fmiVersion.startswith(f"{v}.") and md.coSimulation is not None


def test_the_catalogue_is_every_shipped_block():
    """``--all`` exports every block of cosim.components (found, not listed) but the table
    source, whose variables come from its file, and the load's torque law's variants, whose
    standalone FMUs are not tested yet; every short name names a shipped block."""
    from cosim.components.electrical.active_rectifier import ShaftLawActiveRectifier
    from cosim.components.generator import ShaftLawGenerator
    from cosim.components.pendulum.double import ShaftLawDoublePendulum
    from cosim.components.source.table import TableSource
    from cosim.export.fmu import SHORT_NAMES, shipped_blocks

    shipped = shipped_blocks()
    assert set(SHORT_NAMES) <= set(shipped)
    law = {ShaftLawActiveRectifier, ShaftLawGenerator, ShaftLawDoublePendulum}
    assert set(COMPONENTS.values()) == set(shipped.values()) - {TableSource, *law}
    for kind in (
        "road.quarter_car:QuarterCarRoad",
        "transmission.gear:GearTrain",
        "transmission.freewheel:FreewheelSpring",
        "pendulum.elastic:ElasticSimplePendulum",
    ):
        assert COMPONENTS[SHORT_NAMES[kind]] is shipped[kind]
    assert "pendulum.base:RimPendulum" not in shipped  # a base class, no variables of its own


def test_export_errors_are_one_line(capsys, tmp_path):
    assert main(["export-fmu", "--out", str(tmp_path)]) == 2
    assert main(["export-fmu", "nope", "--out", str(tmp_path)]) == 2
    assert main(["export-fmu", "--all", "wheel", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and "unknown component(s) nope; valid: " in err[1]
    assert not any(tmp_path.iterdir())  # nothing built


def test_export_block_types_as_a_scenario_spells_them(capsys, tmp_path, monkeypatch):
    """A shipped block by its type, and a user's block from its file, become valid FMUs."""
    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    assert (
        main(
            [
                "export-fmu",
                "electrical.pmic:HarvestingPMIC",
                "examples/constant_power_load.py:ConstantPowerLoad",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    for cls in ("HarvestingPMIC", "ConstantPowerLoad"):
        assert validate_fmu(str(tmp_path / "fmi3" / f"{cls}.fmu")) == [], cls
    capsys.readouterr()
    assert main(["export-fmu", "electrical.nope:X", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no module cosim.components.electrical.nope" in err
    assert not (tmp_path / "bad").exists()


# -- each FMU alone, with fmpy.simulate_fmu, against its block ---------------------
def signal(name: str, i: int, t):
    """A smooth, physically plausible input signal for the input ``name`` (the i-th)."""
    if name == "shaft_inertia_kgm2":
        return 1.18e-7 + 0 * t
    if "damping" in name:
        return 6.4e-6 * (1 + 0.5 * np.sin(2 * np.pi * 2 * t))
    if "torque" in name:
        return 2e-4 * np.sin(2 * np.pi * 3 * t)
    if "speed" in name:
        return 150 * np.sin(2 * np.pi * 5 * t) + 20
    if "resistance" in name:
        return 59 + 10 * np.cos(2 * np.pi * t)
    if "current" in name:
        return (
            0.01 * (i + 1) * np.sin(2 * np.pi * 7 * t) + 0.002
        )  # two currents of a store must differ
    if name == "wheel_angle_rad":
        return -20 * t * t
    return 0.3 * (i + 1) * np.sin(2 * np.pi * (i + 1) * t)


START = {"profile_wheel": {"profile": "us06"}}  # a block that needs a (text) parameter to run


# Outputs formed as a difference of nearly equal quantities, compared in the units of what
# they are formed from, at the same 1e-9 of its size: the road's slope is
# 12 / h^3 ((z_u'(t) + z_u'(t + h)) h / 2 - (z_u(t + h) - z_u(t))), so slope h^2 / 12 is a
# difference of two speeds.  FMPy's inputs at its accumulated times differ from the
# reference's in the last bits, which the quotient's 12 / h^2 lifts to 5e-8 of the slope.
DIFFERENCE_QUOTIENTS = {"hub_accel_y_slope_m_s3": ("hub_velocity_y_m_s", H**2 / 12)}


def block_reference(cls, times, start):
    """The block driven like fmpy.simulate_fmu drives an FMU: inputs set at each
    communication point, outputs sampled after each step."""
    block = cls("ref", start)
    inputs = block.names("input")

    def at(t):
        return {n: np.asarray(float(signal(n, i, t))) for i, n in enumerate(inputs)}

    block.set_inputs(at(times[0]))
    block.initialize(times[0])
    rows = [block.get_outputs()]
    for t in times[:-1]:
        block.set_inputs(at(t))
        block.do_step(t, H)
        rows.append(block.get_outputs())
    return pd.DataFrame([{k: float(v) for k, v in r.items()} for r in rows])


@pytest.mark.parametrize("v", VERSIONS)
@pytest.mark.parametrize("name", sorted(COMPONENTS))
def test_fmu_alone_matches_block(exported, name, v):
    cls = COMPONENTS[name]
    times = np.arange(N_STEPS + 1) * H
    inputs = [n for n in cls(name).names("input")]
    signals = None
    if inputs:
        signals = np.zeros(len(times), dtype=[("time", float)] + [(n, float) for n in inputs])
        signals["time"] = times
        for i, n in enumerate(inputs):
            signals[n] = signal(n, i, times)
    outputs = cls(name).names("output")
    result = fmpy.simulate_fmu(
        str(exported[name, v]),
        stop_time=times[-1],
        step_size=H,
        output_interval=H,
        input=signals,
        output=outputs,
        start_values=START.get(name, {}),
    )
    np.testing.assert_allclose(result["time"], times, rtol=0, atol=1e-12)
    reference = block_reference(cls, times, START.get(name, {}))
    for n in outputs:
        if n in DIFFERENCE_QUOTIENTS:
            of, scale = DIFFERENCE_QUOTIENTS[n]
            np.testing.assert_allclose(
                result[n] * scale,
                reference[n] * scale,
                rtol=0,
                atol=1e-9 * np.max(np.abs(reference[of])),
                err_msg=f"{name}.{n}",
            )
            continue
        np.testing.assert_allclose(
            result[n], reference[n], rtol=1e-9, atol=1e-300, err_msg=f"{name}.{n}"
        )
    assert any(np.ptp(result[n]) > 0 for n in outputs)  # the run did something


# -- the whole chain as FMUs, through the CLI --------------------------------------
def test_all_fmu_run_equals_in_process(tmp_path):
    """``run --as-fmu all`` and the in-process run of the default chain (0.3 s) agree to 1e-9."""
    scenario = tmp_path / "short.toml"
    short_toml(scenario, 0.3)
    assert main(["run", str(scenario), "--out", str(tmp_path / "blocks")]) == 0
    assert main(["run", str(scenario), "--as-fmu", "all", "--out", str(tmp_path / "fmus")]) == 0
    blocks = pd.read_csv(tmp_path / "blocks" / "timeseries.csv", index_col=0)
    fmus = pd.read_csv(tmp_path / "fmus" / "timeseries.csv", index_col=0)
    common = [c for c in fmus.columns if c in blocks.columns]
    assert {
        "pendulum.shaft_speed_rad_s",
        "generator.terminal_current_A",
        "wheel.wheel_speed_rad_s",
    } <= set(common)
    for c in common:
        scale = np.max(np.abs(blocks[c]))
        assert np.max(np.abs(fmus[c] - blocks[c])) <= 1e-9 * scale, c
    summary = [
        pd.read_json(tmp_path / k / "summary.json", typ="series") for k in ("blocks", "fmus")
    ]
    energy = [pd.Series(s["energy_J"]) for s in summary]
    assert len(energy[1]) == len(energy[0]) > 5
    np.testing.assert_allclose(energy[1][energy[0].index], energy[0], rtol=1e-9, atol=1e-300)


def test_as_fmu_some_and_errors(tmp_path, capsys):
    scenario = tmp_path / "short.toml"
    short_toml(scenario, 0.05)
    assert (
        main(["run", str(scenario), "--as-fmu", "generator,load", "--out", str(tmp_path / "mixed")])
        == 0
    )
    assert main(["run", str(scenario), "--out", str(tmp_path / "blocks")]) == 0
    mixed = pd.read_csv(tmp_path / "mixed" / "timeseries.csv", index_col=0)
    blocks = pd.read_csv(tmp_path / "blocks" / "timeseries.csv", index_col=0)
    pd.testing.assert_frame_equal(mixed, blocks[mixed.columns], rtol=1e-9)
    capsys.readouterr()
    assert (
        main(["run", str(scenario), "--as-fmu", "generator,nope", "--out", str(tmp_path / "bad")])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown component(s) nope" in err
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize(
    "name", ["chain_pmic_supercap_tpms", "chain_active_supercap_user", "wltc_budget"]
)
def test_all_fmu_chain_runs_and_reports_like_the_blocks(tmp_path, name):
    """Every component of the electrical chains as an FMU: a user's block from its file,
    the profile wheel with its text parameter (String) and the storage and TPMS node, whose
    classes the FMUs name, so the summary has the same metrics (0.2 s)."""
    chain = scenario.load(str(Path(__file__).resolve().parents[2] / "scenarios" / f"{name}.toml"))
    chain.duration_s = 0.2
    blocks, fmus = (run(sc) for sc in (chain, with_fmus(chain, "all", tmp_path)))
    assert all(isinstance(c, FMUBlock) for c in fmus.system.components.values())
    assert fmus.metrics.keys() == blocks.metrics.keys() and len(blocks.metrics) >= 8
    for key, value in blocks.metrics.items():
        assert fmus.metrics[key] == (
            value if value is None else pytest.approx(value, rel=1e-9, abs=1e-300)
        ), key
    assert list(fmus.series.columns) == list(blocks.series.columns)
    scale = blocks.series.abs().max().replace(0.0, 1.0)
    assert ((fmus.series - blocks.series).abs().max() <= 1e-9 * scale).all()
    assert fmus.parameters == blocks.parameters  # values as set, text too, with their sources
