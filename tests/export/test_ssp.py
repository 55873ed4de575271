"""SSP 1.0 export and import (cosim.export.ssp, ``export-ssp``, ``run system.ssp``):
the SSD follows the normative SSP 1.0 schemas, an SSP runs like its scenario, an SSD
written by hand (another tool's style) runs too, and broken archives are one-line errors."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import fmpy
import numpy as np
import pandas as pd
import pytest
import xmlschema
from conftest import short_toml
from pyssp_standard.standard import ModelicaStandard  # ships the normative SSP 1.0 XSDs

from cosim import scenario as scenarios
from cosim.cli import main
from cosim.errors import ConfigError
from cosim.export.ssp import NS, load_ssp, open_ssp
from cosim.run import run

DURATION = 0.2


@pytest.fixture(scope="session")
def short_scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    short_toml(path, DURATION)
    return path


@pytest.fixture(scope="session")
def ssp(short_scenario, tmp_path_factory):
    """``export-ssp`` of the short default scenario with FMI 2.0 FMUs, and its unpacked folder."""
    out = tmp_path_factory.mktemp("ssp") / "system.ssp"
    assert main(["export-ssp", str(short_scenario), "--fmi", "2", "--out", str(out)]) == 0
    unpacked = out.parent / "unpacked"
    zipfile.ZipFile(out).extractall(unpacked)
    return out, unpacked


@pytest.fixture(scope="session")
def in_process(short_scenario):
    return run(scenarios.load(str(short_scenario)))


def q(name):
    prefix, _, local = name.partition(":")
    return f"{{{NS[prefix]}}}{local}"


def test_ssd_follows_the_ssp_schemas(ssp):
    _, unpacked = ssp
    ssd = unpacked / "SystemStructure.ssd"
    xmlschema.validate(str(ssd), str(ModelicaStandard.schemas["ssd"]))
    ssv = xmlschema.XMLSchema10(str(ModelicaStandard.schemas["ssv"]))
    root = ET.parse(ssd).getroot()
    parameter_sets = list(root.iter(q("ssv:ParameterSet")))
    assert len(parameter_sets) == 4
    for pset in parameter_sets:  # inline, hence only laxly checked by the SSD schema
        ssv.validate(ET.tostring(pset, encoding="unicode"))
    text = ssd.read_text()
    for prefix in ("ssd:System ", "ssc:Real", "ssv:Parameter ", "osp:FixedStepAlgorithm"):
        assert f"<{prefix}" in text  # libcosim's loader reads these prefixes literally


def test_ssd_content(ssp, short_scenario):
    _, unpacked = ssp
    root = ET.parse(unpacked / "SystemStructure.ssd").getroot()
    components = {c.get("name"): c for c in root.iter(q("ssd:Component"))}
    assert list(components) == ["wheel", "pendulum", "generator", "load"]
    for _name, comp in components.items():
        md = fmpy.read_model_description(str(unpacked / comp.get("source")))
        assert md.fmiVersion == "2.0"
        kinds = {c.get("name"): c.get("kind") for c in comp.iter(q("ssd:Connector"))}
        assert kinds == {
            v.name: v.causality
            for v in md.modelVariables
            if v.causality in ("parameter", "input", "output")
        }
    # the generator's parameter set is expanded into values; the units are declared
    values = {
        p.get("name"): p.find(q("ssv:Real"))
        for p in components["generator"].iter(q("ssv:Parameter"))
    }
    datasheet = scenarios.resolve_class(
        "generator:DCGenerator", short_scenario.parent
    ).parameter_sets["datasheet"]
    assert float(values["resistance_ohm"].get("value")) == datasheet["resistance_ohm"]
    assert values["resistance_ohm"].get("unit") == "Ohm"
    ohm = [u for u in root.iter(q("ssc:Unit")) if u.get("name") == "Ohm"][0].find(q("ssc:BaseUnit"))
    assert {k: int(v) for k, v in ohm.attrib.items()} == {"kg": 1, "m": 2, "s": -3, "A": -2}
    connections = {
        (c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
        for c in root.iter(q("ssd:Connection"))
    }
    assert ("generator", "terminal_current_A", "load", "terminal_current_A") in connections
    assert (
        "load",
        "terminal_resistance_ohm",
        "generator",
        "terminal_resistance_ohm",
    ) in connections
    expanded = (
        scenarios.load(str(short_scenario)).build().connections
    )  # the 'a -> b' shorthand, expanded
    assert connections == {(*c.src, *c.dst) for c in expanded}
    step = root.find(f".//{q('osp:FixedStepAlgorithm')}")
    assert float(step.get("baseStepSize")) == 1e-3
    assert float(root.find(q("ssd:DefaultExperiment")).get("stopTime")) == DURATION


def test_ssp_round_trip_runs_like_the_scenario(ssp, in_process):
    with open_ssp(ssp[0]) as loaded:
        assert (loaded.duration_s, loaded.macro_step_s, loaded.algorithm) == (
            DURATION,
            1e-3,
            "gauss-seidel",
        )
        result = run(loaded)
    assert_same_run(result.series, in_process.series)
    np.testing.assert_allclose(
        result.metrics["harvested_electrical_J"],
        in_process.metrics["harvested_electrical_J"],
        rtol=1e-9,
    )


@pytest.mark.slow
def test_text_parameters_and_the_electrical_chain_round_trip(tmp_path):
    """The WLTC budget with the PMIC: the profile wheel's text parameter is an ssc:String
    connector with an ssv:String value, the named parameter sets are expanded; the SSD
    follows the schemas and the archive runs like the scenario, metrics included."""
    source = Path(__file__).resolve().parents[2] / "scenarios" / "wltc_budget_pmic.toml"
    short = tmp_path / "short.toml"
    short_toml(short, DURATION, f'[scenario]\nextends = "{source.as_posix()}"\n')
    out = tmp_path / "wltc.ssp"
    assert main(["export-ssp", str(short), "--out", str(out)]) == 0
    ssd = zipfile.ZipFile(out).read("SystemStructure.ssd").decode()
    xmlschema.validate(ssd, str(ModelicaStandard.schemas["ssd"]))
    root = ET.fromstring(ssd)
    profile = [p for p in root.iter(q("ssv:Parameter")) if p.get("name") == "profile"]
    assert len(profile) == 1 and profile[0].find(q("ssv:String")).get("value") == "wltc_class3b"
    with open_ssp(out) as loaded:
        result = run(loaded)
    reference = run(scenarios.load(str(short)))
    assert_same_run(result.series, reference.series)
    assert result.metrics.keys() == reference.metrics.keys()
    assert result.metrics["tpms_frames_due"] == reference.metrics["tpms_frames_due"]
    np.testing.assert_allclose(
        result.metrics["harvested_electrical_J"],
        reference.metrics["harvested_electrical_J"],
        rtol=1e-9,
    )


def assert_same_run(series, reference, rtol=1e-9):
    common = [c for c in series.columns if c in reference.columns]
    assert len(common) >= 6
    for c in common:
        assert np.max(np.abs(series[c] - reference[c])) <= rtol * np.max(np.abs(reference[c])), c


@pytest.mark.slow
def test_cli_runs_an_ssp(ssp, in_process, tmp_path):
    assert main(["run", str(ssp[0]), "--out", str(tmp_path / "out")]) == 0
    assert_same_run(
        pd.read_csv(tmp_path / "out" / "timeseries.csv", index_col=0), in_process.series
    )


# -- an SSD in another tool's style -------------------------------------------------
FOREIGN_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<SystemStructureDescription xmlns="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:c="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="handmade">
  <System name="root">
    <Elements>
{components}
    </Elements>
    <Connections>
{connections}
    </Connections>
  </System>
  <DefaultExperiment startTime="0" stopTime="{stop}"/>
</SystemStructureDescription>
"""
FOREIGN_SSV = """<?xml version="1.0" encoding="UTF-8"?>
<v:ParameterSet xmlns:v="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
                version="1.0" name="p">
  <v:Parameters>{parameters}</v:Parameters>
</v:ParameterSet>
"""


def foreign_ssp(ssp, folder, stop=DURATION):
    """The exported FMUs in a hand-written SSD: default namespace, FMUs under an escaped path,
    parameters from .ssv files with a prefix and other units, no step size but the FMUs'."""
    _, unpacked = ssp
    root = ET.parse(unpacked / "SystemStructure.ssd").getroot()
    components, connections = [], []
    stage = folder / "stage"
    (stage / "my models").mkdir(parents=True)
    for comp in root.iter(q("ssd:Component")):
        name = comp.get("name")
        shutil.copy(unpacked / comp.get("source"), stage / "my models" / f"{name}.fmu")
        parameters = []
        for p in comp.iter(q("ssv:Parameter")):
            real = p.find(q("ssv:Real"))
            value, unit = float(real.get("value")), real.get("unit")
            if unit == "km/h":
                value, unit = value / 3.6, "m/s"
            parameters.append(
                f'<v:Parameter name="{name}.{p.get("name")}"><v:Real value="{value!r}"'
                + (f' unit="{unit}"' if unit else "")
                + "/></v:Parameter>"
            )
        (stage / f"{name}.ssv").write_text(FOREIGN_SSV.format(parameters="".join(parameters)))
        components.append(
            f'<Component name="{name}" source="my%20models/{name}.fmu"><ParameterBindings>'
            f'<ParameterBinding source="{name}.ssv" prefix="{name}."/>'
            "</ParameterBindings></Component>"
        )
    for c in root.iter(q("ssd:Connection")):
        connections.append(
            "<Connection " + " ".join(f'{k}="{v}"' for k, v in c.attrib.items()) + "/>"
        )
    (stage / "SystemStructure.ssd").write_text(
        FOREIGN_SSD.format(
            components="\n".join(components), connections="\n".join(connections), stop=stop
        )
    )
    out = folder / "handmade.ssp"
    with zipfile.ZipFile(out, "w") as archive:
        for file in stage.rglob("*"):
            archive.write(file, file.relative_to(stage).as_posix())
    return out


def test_foreign_ssd_runs_like_the_scenario(ssp, in_process, tmp_path):
    with open_ssp(foreign_ssp(ssp, tmp_path)) as loaded:
        assert (
            loaded.name == "handmade" and loaded.macro_step_s == 1e-3
        )  # the FMUs' DefaultExperiment
        assert loaded.components["wheel"]["parameters"]["cruise_speed_kmh"] == pytest.approx(
            50.0, rel=1e-15
        )
        result = run(loaded)
    assert_same_run(result.series, in_process.series)


# -- broken archives -----------------------------------------------------------------
def rewrite(ssp, folder, edit=str, drop=(), ssd_text=None):
    """A copy of the exported SSP with its SSD edited (``edit(text) -> text``) or members
    dropped."""
    out = folder / "broken.ssp"
    with zipfile.ZipFile(ssp[0]) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd":
                data = (ssd_text if ssd_text is not None else edit(data.decode())).encode()
            zout.writestr(item, data)
    return out


BROKEN = {
    "no SSD": (dict(drop=("SystemStructure.ssd",)), "no SystemStructure.ssd in the archive"),
    "bad XML": (dict(ssd_text="<ssd:System"), "SystemStructure.ssd: not well-formed XML"),
    "other root": (dict(ssd_text="<a/>"), "root element is 'a'"),
    "unknown component": (
        dict(edit=lambda t: t.replace('endElement="load"', 'endElement="lod"', 1)),
        "unknown component 'lod'",
    ),
    "unknown connector": (
        dict(
            edit=lambda t: t.replace('endConnector="terminal_current_A"', 'endConnector="i_A"', 1)
        ),
        "no variable 'i_A'",
    ),
    "missing FMU": (
        dict(drop=("resources/load.fmu",)),
        "component 'load': source 'resources/load.fmu' is not in",
    ),
    "FMU outside": (
        dict(
            edit=lambda t: t.replace('source="resources/load.fmu"', 'source="file:///etc/load.fmu"')
        ),
        "source 'file:///etc/load.fmu' points outside the archive",
    ),
    "unknown parameter": (
        dict(edit=lambda t: t.replace('name="resistance_ohm"', 'name="resistance"')),
        "has no variable 'resistance'",
    ),
    "bad value": (
        dict(edit=lambda t: t.replace('value="59.0"', 'value="fifty-nine"')),
        "parameter 'resistance_ohm': value 'fifty-nine' is not a number",
    ),
    "wrong unit": (
        dict(edit=lambda t: t.replace('value="59.0" unit="Ohm"', 'value="59.0" unit="V"')),
        "unit 'V' cannot be converted to the FMU's 'Ohm'",
    ),
    "transformation": (
        dict(
            edit=lambda t: t.replace(
                'endConnector="terminal_current_A" />',
                'endConnector="terminal_current_A">'
                '<ssc:LinearTransformation factor="2"/></ssd:Connection>',
                1,
            )
        ),
        "LinearTransformation is not supported",
    ),
    "no step": (
        dict(edit=lambda t: t.replace("baseStepSize", "x").replace('stepSize="0.001"', "")),
        None,
    ),  # falls back on the FMUs' DefaultExperiment: loads
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_ssp_is_a_config_error(ssp, tmp_path, case):
    change, message = BROKEN[case]
    broken = rewrite(ssp, tmp_path, **change)
    if message is None:
        assert load_ssp(broken, tmp_path / "x").macro_step_s == 1e-3
        return
    with pytest.raises(ConfigError) as info:
        load_ssp(broken, tmp_path / "x")
    text = str(info.value)
    assert message in text and str(broken) in text and "\n" not in text


def test_corrupt_fmu_and_cli_exit_code(ssp, tmp_path, capsys):
    broken = tmp_path / "corrupt.ssp"
    with zipfile.ZipFile(ssp[0]) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            zout.writestr(
                item, b"not a zip" if item.filename == "resources/generator.fmu" else zin.read(item)
            )
    assert main(["run", str(broken), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        len(err.splitlines()) == 1 and "component 'generator'" in err and "modelDescription" in err
    )
    assert not (tmp_path / "out").exists()
    (tmp_path / "garbage.ssp").write_text("garbage")
    assert main(["run", str(tmp_path / "garbage.ssp")]) == 2
    assert "not a readable SSP archive" in capsys.readouterr().err


def test_export_ssp_errors_leave_no_file(tmp_path, capsys):
    assert (
        main(["export-ssp", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "a.ssp")]) == 2
    )
    assert main(["export-ssp", "thesis_transient", "--out", str(tmp_path / "a.zip")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "scenario file not found" in err[0] and "must end in .ssp" in err[1]
    assert list(tmp_path.iterdir()) == []
