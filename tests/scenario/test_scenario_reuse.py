"""Scenario files that extend and include others (cosim/scenario.py, README "Scenario files").

The shipped scenarios were rewritten on shared bases; ``data/scenarios_loaded_before_reuse.json``
is every one of them as loaded *before* that rewrite (commit 869aed7, taken from the full
copies), and each must still load to exactly that Scenario, components in the same order (the
Gauss-Seidel order follows it).  A deliberate change to a shipped scenario updates the snapshot
in the same commit.  The merge rule, the paths a file writes and the errors are checked on small
files written here.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
import tomllib
from pathlib import Path

import pytest

from cosim import scenario
from cosim.errors import ConfigError
from cosim.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
BEFORE = json.loads((ROOT / "tests" / "data" / "scenarios_loaded_before_reuse.json").read_text())
BUILTIN = Path(str(importlib.resources.files("cosim.scenarios")))
FRONT_END = ("wheel", "pendulum", "generator")


def fields(sc: Scenario) -> dict:
    """The Scenario's fields but the file it came from, as the snapshot stores them."""
    return {k: v for k, v in dataclasses.asdict(sc).items() if k != "source"}


@pytest.mark.parametrize("ref", sorted(BEFORE))
def test_every_shipped_scenario_loads_as_it_did_before_reuse(ref):
    sc = scenario.load(ref if ref.startswith("builtin:") else str(ROOT / ref))
    got = json.loads(json.dumps(fields(sc)))  # tuples as lists, as in the snapshot
    expected = BEFORE[ref]
    defaults = {f.name: f.default for f in dataclasses.fields(Scenario)}
    for key in got:  # a field added after the snapshot must keep its default
        assert got[key] == expected.get(key, defaults[key]), (ref, key)
    assert list(got["components"]) == list(expected["components"]), ref
    for name, spec in got["components"].items():
        assert list(spec.get("parameters", {})) == list(
            expected["components"][name].get("parameters", {})
        ), (ref, name)


def shipped_files() -> list[Path]:
    return sorted(
        [*(ROOT / "scenarios").rglob("*.toml"), *BUILTIN.glob("*.toml")], key=lambda p: str(p)
    )


def test_the_front_end_tables_are_written_once():
    """No wheel, pendulum or generator table appears twice in the shipped files."""
    seen: dict[str, Path] = {}
    for path in shipped_files():
        for name, spec in tomllib.loads(path.read_text()).get("components", {}).items():
            if name in FRONT_END:
                key = f"{name}: {json.dumps(spec, sort_keys=True)}"
                assert key not in seen, f"{path} repeats {seen.get(key)}'s {key}"
                seen[key] = path


def test_the_default_scenario_has_one_copy():
    pointer = ROOT / "scenarios" / "thesis_transient.toml"
    assert tomllib.loads(pointer.read_text()) == {
        "scenario": {"extends": "builtin:thesis_transient"}
    }
    assert fields(scenario.load(str(pointer))) == fields(scenario.load(None))
    for path in (ROOT / "scenarios").glob("thesis_transient_*.toml"):
        assert tomllib.loads(path.read_text())["scenario"]["extends"] == "builtin:thesis_transient"
    assert scenario.load("builtin:thesis_transient").source == scenario.load(None).source


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


BASE = """
[scenario]
name = "base"
description = "the base"
duration_s = 1.0
macro_step_s = 1e-3
connections = ["a -> b", "b -> a"]
record = ["a.x"]

[coupling]
iterate = [["a", "b"]]
tolerance = 1e-9

[components.a]
type = "generator:DCGenerator"
parameter_set = "datasheet"
parameters = { resistance_ohm = 60.0, inductance_H = 1e-3 }
inputs = { shaft_speed_rad_s = 1.0 }

[components.b]
type = "electrical.resistor:Resistor"
parameters = { resistance_ohm = 59.0 }

[components.c]
type = "electrical.resistor:Resistor"
"""


def test_tables_merge_key_by_key_and_other_values_are_replaced(tmp_path):
    write(tmp_path, "parts/base.toml", BASE)
    child = write(
        tmp_path,
        "child.toml",
        """
[scenario]
extends = "parts/base.toml"
duration_s = 2.0
connections = ["a -> b"]

[coupling]
tolerance = 1e-6

[components.a]
parameters = { resistance_ohm = 70.0 }
inputs = { shaft_speed_rad_s = 2.0 }
""",
    )
    sc = scenario.load(str(child))
    assert sc.name == "child"  # never inherited: it names the results folder
    assert sc.description == "the base"
    assert (sc.duration_s, sc.macro_step_s) == (2.0, 1e-3)
    assert sc.connections == ["a -> b"] and sc.record == ["a.x"]  # lists replaced whole
    assert sc.coupling == {"iterate": [["a", "b"]], "tolerance": 1e-6}
    assert sc.components["a"] == {
        "type": "generator:DCGenerator",
        "parameter_set": "datasheet",
        "parameters": {"resistance_ohm": 70.0, "inductance_H": 1e-3},
        "inputs": {"shaft_speed_rad_s": 2.0},
    }
    assert sc.components["b"] == {
        "type": "electrical.resistor:Resistor",
        "parameters": {"resistance_ohm": 59.0},
    }


def test_a_component_with_a_type_replaces_the_base_s_table_in_its_place(tmp_path):
    write(tmp_path, "base.toml", BASE)
    child = write(
        tmp_path,
        "child.toml",
        """
[scenario]
extends = "base.toml"
remove = ["components.c", "coupling.tolerance"]

[components.a]
type = "electrical.resistor:Resistor"
parameters = { resistance_ohm = 1.0 }

[components.d]
type = "electrical.resistor:Resistor"
""",
    )
    sc = scenario.load(str(child))
    assert list(sc.components) == ["a", "b", "d"]
    assert sc.components["a"] == {
        "type": "electrical.resistor:Resistor",
        "parameters": {"resistance_ohm": 1.0},
    }
    assert sc.coupling == {"iterate": [["a", "b"]]}


def test_includes_merge_in_order_after_the_base_and_before_the_file(tmp_path):
    write(tmp_path, "base.toml", BASE)
    write(tmp_path, "p1.toml", "[scenario]\nduration_s = 3.0\nmacro_step_s = 1e-2\n")
    write(tmp_path, "p2.toml", "[scenario]\nduration_s = 4.0\n[analysis]\nstart_s = 1.0\n")
    child = write(
        tmp_path,
        "child.toml",
        '[scenario]\nextends = "base.toml"\ninclude = ["p1.toml", "p2.toml"]\nmacro_step_s = 0.5\n',
    )
    sc = scenario.load(str(child))
    assert (sc.duration_s, sc.macro_step_s, sc.analysis) == (4.0, 0.5, {"start_s": 1.0})


def test_a_builtin_can_be_extended_from_anywhere(tmp_path):
    child = write(
        tmp_path,
        "deep/er/mine.toml",
        '[scenario]\nextends = "builtin:thesis_transient"\n'
        "[components.load]\nparameters = { resistance_ohm = 200.0 }\n",
    )
    default, sc = scenario.load(None), scenario.load(str(child))
    assert sc.name == "mine" and sc.source == str(child)
    assert sc.components["load"]["parameters"] == {"resistance_ohm": 200.0}
    sc.components["load"] = default.components["load"]
    assert {**fields(sc), "name": default.name} == fields(default)


USER_BLOCK = '''
from cosim.block import Block, out, param


class Constant(Block):
    """A constant output y (the value of its parameter)."""

    variables = (param("value", 1.0, "1", "the output"), out("y", "1", "the value"))

    def outputs(self):
        return {"y": self.params["value"]}

    def advance(self, t, h):
        pass
'''


def test_paths_in_an_included_file_are_relative_to_it(tmp_path, monkeypatch):
    """A user block, an FMU and a profile trace named in parts/ are found in parts/, from a
    scenario one folder up and a current folder elsewhere; the scenario's own user block
    stays relative to the scenario (Scenario.base_dir)."""
    write(tmp_path, "parts/part_block.py", USER_BLOCK.replace("Constant", "PartBlock"))
    write(tmp_path, "own_block.py", USER_BLOCK.replace("Constant", "OwnBlock"))
    write(tmp_path, "parts/trace.csv", "time_s,speed_kmh\n0,0\n2,40\n5,40\n6,0\n")
    write(
        tmp_path,
        "parts/front.toml",
        """
[components.wheel]
type = "wheel.profile:ProfileDrive"
parameters = { profile = "trace.csv" }

[components.x]
type = "part_block.py:PartBlock"

[components.f]
type = "models/thing.fmu"
""",
    )
    main = write(
        tmp_path,
        "main.toml",
        """
[scenario]
include = ["parts/front.toml"]
remove = ["components.f"]
duration_s = 1.0
macro_step_s = 1e-3

[components.y]
type = "own_block.py:OwnBlock"
""",
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    sc = scenario.load(str(main))
    parts = (tmp_path / "parts").resolve()
    assert sc.components["wheel"]["parameters"]["profile"] == str(parts / "trace.csv")
    assert sc.components["x"]["type"] == f"{parts / 'part_block.py'}:PartBlock"
    assert sc.components["y"]["type"] == "own_block.py:OwnBlock"
    system = sc.build()
    assert type(system.components["x"]).__name__ == "PartBlock"
    assert type(system.components["y"]).__name__ == "OwnBlock"
    wheel = system.components["wheel"]
    wheel.initialize()
    assert wheel.compute_kinematics().end_s == pytest.approx(6.0)  # the trace in parts/
    with_fmu = write(  # loaded, not built: the FMU need not exist
        tmp_path, "with_fmu.toml", main.read_text().replace('remove = ["components.f"]', "")
    )
    loaded = scenario.load(str(with_fmu)).components["f"]["type"]
    assert loaded == str(parts / "models" / "thing.fmu")


def test_the_scenario_s_own_profile_trace_is_relative_to_it(tmp_path, monkeypatch):
    write(tmp_path, "runs/trace.csv", "time_s,speed_kmh\n0,0\n2,40\n")
    main = write(
        tmp_path,
        "runs/s.toml",
        "[scenario]\nduration_s = 1.0\nmacro_step_s = 1e-3\n[components.wheel]\n"
        'type = "wheel.profile:ProfileDrive"\nparameters = { profile = "trace.csv" }\n',
    )
    monkeypatch.chdir(tmp_path)  # where a trace.csv would have been looked for before
    profile = scenario.load(str(main)).components["wheel"]["parameters"]["profile"]
    assert profile == str((tmp_path / "runs" / "trace.csv").resolve())


def test_a_standard_cycle_is_not_a_path(tmp_path):
    path = write(
        tmp_path,
        "parts/w.toml",
        '[components.wheel]\ntype = "wheel.profile:ProfileDrive"\n'
        'parameters = { profile = "wltc_class3b" }\n',
    )
    main = write(
        tmp_path,
        "m.toml",
        f'[scenario]\ninclude = ["{path.as_posix()}"]\nduration_s = 1.0\nmacro_step_s = 1e-3\n',
    )
    assert scenario.load(str(main)).components["wheel"]["parameters"]["profile"] == "wltc_class3b"


A_INCLUDES_B = '[scenario]\ninclude = ["b.toml"]\n'
ERRORS = {  # case: (files, the file the message names, what it says)
    "missing base": (
        {"a.toml": '[scenario]\nextends = "nope.toml"\n'},
        "a.toml",
        "[scenario] extends: nope.toml not found",
    ),
    "missing part": (
        {"a.toml": '[scenario]\ninclude = ["parts/nope.toml"]\n'},
        "a.toml",
        "[scenario] include: parts/nope.toml not found",
    ),
    "unknown built-in": (
        {"a.toml": '[scenario]\nextends = "builtin:nope"\n'},
        "a.toml",
        "[scenario] extends: no built-in scenario named 'nope'; built-in: thesis_transient",
    ),
    "cycle": (
        {
            "a.toml": '[scenario]\nextends = "b.toml"\n',
            "b.toml": '[scenario]\ninclude = ["a.toml"]\n',
        },
        "b.toml",
        "[scenario] include = 'a.toml' makes a cycle (a.toml -> b.toml -> a.toml)",
    ),
    "extends itself": (
        {"a.toml": '[scenario]\nextends = "a.toml"\n'},
        "a.toml",
        "[scenario] extends = 'a.toml' makes a cycle (a.toml -> a.toml)",
    ),
    "include not a list": (
        {"a.toml": '[scenario]\ninclude = "b.toml"\n'},
        "a.toml",
        "[scenario] include must be a list of strings, got 'b.toml'",
    ),
    "extends not a name": (
        {"a.toml": "[scenario]\nextends = 3\n"},
        "a.toml",
        "[scenario] extends must be a file name, got 3",
    ),
    "part not tables": (
        {"a.toml": A_INCLUDES_B, "b.toml": "components = 3\n"},
        "b.toml",
        "components must be a table [components], got 3",
    ),
    "part's parameters not a table": (
        {"a.toml": A_INCLUDES_B, "b.toml": '[components.p]\ntype = "x:Y"\nparameters = 3\n'},
        "b.toml",
        "[components.p] parameters must be a table of name = value, got 3",
    ),
    "part's unknown table": (
        {"a.toml": A_INCLUDES_B, "b.toml": "[component.p]\n"},
        "b.toml",
        "unknown table [component]",
    ),
    "part's unknown key": (
        {"a.toml": A_INCLUDES_B, "b.toml": '[components.p]\ntype = "x:Y"\nparamters = {}\n'},
        "b.toml",
        "unknown key(s) in [components.p]: paramters",
    ),
    "table over a value": (
        {
            "a.toml": '[scenario]\nextends = "b.toml"\n[scenario.connections]\nx = 1\n',
            "b.toml": '[scenario]\nconnections = ["a -> b"]\n',
        },
        "a.toml",
        "scenario.connections is a table here but a value in what this file extends",
    ),
    "removed key missing": (
        {
            "a.toml": '[scenario]\nextends = "b.toml"\nremove = ["components.nope"]\n',
            "b.toml": "[components]\n",
        },
        "a.toml",
        "[scenario] remove: 'components.nope' is not in what this file extends",
    ),
}


@pytest.mark.parametrize("case", ERRORS)
def test_reuse_errors_name_the_file_and_the_key(tmp_path, case):
    files, named, message = ERRORS[case]
    for name, text in files.items():
        write(tmp_path, name, text)
    with pytest.raises(ConfigError) as error:
        scenario.load(str(tmp_path / "a.toml"))
    assert str(error.value).startswith(f"{tmp_path / named}: ")
    assert message in str(error.value)


def test_a_path_object_is_read_as_the_file_it_names(tmp_path, monkeypatch):
    """A ``Path`` loads as its file's str does, and is always a file: a missing one is the
    file's one-line error, even when named like a built-in (whose str form is the built-in)."""
    monkeypatch.chdir(tmp_path)
    mine = write(tmp_path, "mine.toml", BASE)
    assert scenario.load(mine) == scenario.load(str(mine))
    assert scenario.load("thesis_transient").name == "thesis_transient"
    for missing in ("thesis_transient", "nope.toml"):
        with pytest.raises(ConfigError, match=f"^{missing}: scenario file not found$"):
            scenario.load(Path(missing))
