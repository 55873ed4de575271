"""A corpus of bad inputs, as a new user would give them: every one is refused with exit
code 2 and one line on stderr (no traceback), before anything is simulated, and leaves the
folder as it was -- nothing left behind, nothing pre-existing altered (file hashes).

Each case is a function that prepares its files in the test's folder (the current folder)
and returns ``(argv, expected part of the message)``.  The CLI runs in-process
(:func:`cosim.cli.main`); a handful of cases also run as a subprocess, to see the real
stderr and exit code.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import DEFAULT_TOML, ROOT, short_toml, tree_hashes

from cosim.cli import main

CASES = {}


def case(group, expected=None, *, xfail=None):
    """Register ``function(folder) -> argv`` (or ``(argv, expected)``) as the case
    ``group/function-name``; ``xfail``: the reason a known defect outside this file
    makes it fail (strict: the case must start passing once fixed)."""

    def register(function):
        CASES[f"{group}/{function.__name__}"] = (function, expected, xfail)
        return function

    return register


def scenario(folder: Path, name="s.toml", duration_s=0.05, **replace) -> str:
    """A short default scenario with ``old=new`` text replacements, written to ``folder/name``."""
    return str(short_toml(folder / name, duration_s, **replace))


def text_file(folder: Path, name: str, text: str | bytes) -> str:
    path = folder / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(path)


RUN = ["run"]
OUT = ["--out", "out"]


# -- scenario files -------------------------------------------------------------------------


@case("scenario", "not valid TOML")
def bad_toml(d):
    return [*RUN, text_file(d, "bad.toml", "[scenario\nname = 1\n"), *OUT]


@case("scenario", "not valid TOML")
def toml_duplicate_key(d):
    return [*RUN, scenario(d, **{'name = "thesis_transient"': 'name = "a"\nname = "b"'}), *OUT]


@case("scenario", "missing table [scenario]")
def no_scenario_table(d):
    return [*RUN, scenario(d, **{"[scenario]": "[scenaria]"}), *OUT]


@case("scenario", "unknown key(s) in [scenario]: durration_s")
def unknown_scenario_key(d):
    return [*RUN, scenario(d, **{"macro_step_s": "durration_s = 1.0\nmacro_step_s"}), *OUT]


@case("scenario", "unknown key(s) in [components.load]: paramters")
def unknown_component_key(d):
    return [
        *RUN,
        scenario(
            d, **{"parameters = { resistance_ohm = 59.0 }": "paramters = { resistance_ohm = 59.0 }"}
        ),
        *OUT,
    ]


@case("scenario", "duration_s must be a finite number > 0")
def duration_is_text(d):
    return [*RUN, scenario(d, duration_s='"long"'), *OUT]


@case("scenario", "macro_step_s must be a finite number > 0")
def negative_step(d):
    return [*RUN, scenario(d, **{"macro_step_s = 1e-3": "macro_step_s = -1e-3"}), *OUT]


@case("scenario", "not a multiple of the macro step")
def duration_not_a_multiple_of_the_step(d):
    return [*RUN, scenario(d, duration_s=0.0505), *OUT]


@case("scenario", "euler")
def unknown_algorithm(d):
    return [*RUN, scenario(d, **{'algorithm = "gauss-seidel"': 'algorithm = "euler"'}), *OUT]


@case("scenario", "turbo")
def unknown_engine(d):
    return [
        *RUN,
        scenario(
            d, **{'algorithm = "gauss-seidel"': 'algorithm = "gauss-seidel"\nengine = "turbo"'}
        ),
        *OUT,
    ]


@case("scenario", "needs a 'type'")
def component_without_type(d):
    return [*RUN, scenario(d, **{'type = "electrical.resistor:Resistor"\n': ""}), *OUT]


@case("scenario", "no module cosim.components.nosuch")
def unknown_component_module(d):
    return [*RUN, scenario(d, **{"electrical.resistor:Resistor": "nosuch:Resistor"}), *OUT]


@case("scenario", "has no class 'NoSuchClass'")
def unknown_component_class(d):
    return [
        *RUN,
        scenario(d, **{"electrical.resistor:Resistor": "electrical.resistor:NoSuchClass"}),
        *OUT,
    ]


@case("scenario", "must look like 'module:Class'")
def malformed_component_type(d):
    return [*RUN, scenario(d, **{"electrical.resistor:Resistor": "Resistor"}), *OUT]


@case("scenario", "[scenario] extends: base.toml not found")
def extends_a_missing_file(d):
    return [*RUN, text_file(d, "s.toml", '[scenario]\nextends = "base.toml"\n'), *OUT]


@case("scenario", "makes a cycle (a.toml -> b.toml -> a.toml)")
def include_cycle(d):
    text_file(d, "b.toml", '[scenario]\ninclude = ["a.toml"]\n')
    return [*RUN, text_file(d, "a.toml", '[scenario]\nextends = "b.toml"\n'), *OUT]


@case("scenario", "part.toml: components must be a table [components], got 3")
def include_of_the_wrong_shape(d):
    text_file(d, "part.toml", "components = 3\n")
    return [*RUN, scenario(d, **{"[scenario]": '[scenario]\ninclude = ["part.toml"]'}), *OUT]


@case("scenario", "not found")
def user_block_file_missing(d):
    return [*RUN, scenario(d, **{"electrical.resistor:Resistor": "my_load.py:MyLoad"}), *OUT]


@case("scenario", "importing")
def user_block_file_broken(d):
    text_file(d, "my_load.py", "this is not python(\n")
    return [*RUN, scenario(d, **{"electrical.resistor:Resistor": "my_load.py:MyLoad"}), *OUT]


@case("scenario", "unknown parameter_set 'nosuch'")
def unknown_parameter_set(d):
    return [*RUN, scenario(d, **{'parameter_set = "datasheet"': 'parameter_set = "nosuch"'}), *OUT]


@case("scenario", "has no parameter 'resistence_ohm'")
def unknown_parameter(d):
    return [*RUN, scenario(d, **{"{ resistance_ohm = 59.0 }": "{ resistence_ohm = 59.0 }"}), *OUT]


@case("scenario", "load.resistance_ohm must be a number")
def parameter_of_wrong_type(d):
    return [
        *RUN,
        scenario(d, **{"{ resistance_ohm = 59.0 }": '{ resistance_ohm = "fifty" }'}),
        *OUT,
    ]


@case("scenario", "pendulum.mass_kg must be > 0")
def negative_parameter(d):
    return [*RUN, scenario(d, **{"mass_kg = 0.01": "mass_kg = -0.01"}), *OUT]


@case("scenario", "must look like 'a.x -> b.y' or 'a -> b'")
def connection_without_arrow(d):
    return [*RUN, scenario(d, **{'"load -> generator",': '"load generator",'}), *OUT]


@case("scenario", "unknown component 'nosuch'")
def connection_to_unknown_component(d):
    return [
        *RUN,
        scenario(d, **{'"load -> generator",': '"load -> generator", "load -> nosuch",'}),
        *OUT,
    ]


@case("scenario", "nosuch_V")
def connection_of_unknown_variable(d):
    return [
        *RUN,
        scenario(
            d, **{'"load -> generator",': '"load -> generator", "generator.nosuch_V -> load.x",'}
        ),
        *OUT,
    ]


@case("scenario", "unit mismatch")
def connection_unit_mismatch(d):
    return [
        *RUN,
        scenario(
            d,
            **{
                '"generator -> load",': '"generator.shaft_torque_Nm -> load.terminal_voltage_V",'
                ' "generator.terminal_current_A -> load.terminal_current_A",'
            },
        ),
        *OUT,
    ]


@case("scenario", "connected twice")
def duplicate_connection(d):
    return [
        *RUN,
        scenario(d, **{'"generator -> load",': '"generator -> load", "generator -> load",'}),
        *OUT,
    ]


@case("scenario", "connects two outputs")
def output_to_output(d):
    return [
        *RUN,
        scenario(
            d,
            **{'"load -> generator",': '"load -> generator", "generator.emf_V -> load.voltage_V",'},
        ),
        *OUT,
    ]


@case("scenario", "not connected")
def dropped_connection(d):
    return [*RUN, scenario(d, **{'"load -> generator",': ""}), *OUT]


@case("scenario", "[analysis] start_s must be below end_s")
def analysis_window_reversed(d):
    return [
        *RUN,
        scenario(
            d,
            **{
                "[components.wheel]": "[analysis]\nstart_s = 0.04\nend_s = 0.01\n\n"
                "[components.wheel]"
            },
        ),
        *OUT,
    ]


@case("scenario", "is a folder; expected a scenario file")
def scenario_is_a_folder(d):
    (d / "folder.toml").mkdir()
    (d / "folder.toml" / "keep.txt").write_text("mine")
    return [*RUN, "folder.toml", *OUT]


@case("scenario", "cannot read scenario")
def scenario_not_utf8(d):
    return [
        *RUN,
        text_file(d, "latin.toml", DEFAULT_TOML.replace("Thesis", "Th\xe8se").encode("latin-1")),
        *OUT,
    ]


@case("scenario", "scenario file not found")
def scenario_missing(d):
    return [*RUN, str(d / "missing.toml"), *OUT]


# -- --set and numeric options -----------------------------------------------------------------


@case("--set", "--set nocomp.x: unknown component 'nocomp'")
def set_unknown_component(d):
    return [*RUN, scenario(d), "--set", "nocomp.x=1", *OUT]


@case("--set", "has no parameter 'resistence_ohm'")
def set_unknown_parameter(d):
    return [*RUN, scenario(d), "--set", "load.resistence_ohm=1", *OUT]


@case("--set", "value 'abc' is not a number")
def set_not_a_number(d):
    return [*RUN, scenario(d), "--set", "load.resistance_ohm=abc", *OUT]


@case("--set", "value 'nan' is not a number")
def set_nan(d):
    return [*RUN, scenario(d), "--set", "load.resistance_ohm=nan", *OUT]


@case("--set", "load.resistance_ohm must be >= 0")
def set_negative_resistance(d):
    return [*RUN, scenario(d), "--set", "load.resistance_ohm=-5", *OUT]


@case("--set", "mass_kg")
def set_negative_mass(d):
    return [*RUN, scenario(d), "--set", "pendulum.mass_kg=-1", *OUT]


@case("--set", "expected COMPONENT.PARAM=VALUE")
def set_without_equals(d):
    return [*RUN, scenario(d), "--set", "load.resistance_ohm", *OUT]


@case("--set", "--step must be > 0 s")
def step_zero(d):
    return [*RUN, scenario(d), "--step", "0", *OUT]


@case("--set", "--step")
def step_nan(d):
    return [*RUN, scenario(d), "--step", "nan", *OUT]


@case("--set", "--record-interval must be > 0 s")
def record_interval_negative(d):
    return [*RUN, scenario(d), "--record-interval", "-1", *OUT]


@case("--set", "--as-fmu 'nosuch': unknown component(s) nosuch")
def as_fmu_unknown_component(d):
    return [*RUN, scenario(d), "--as-fmu", "nosuch", *OUT]


# -- traces and profiles -------------------------------------------------------------------------


@case("trace", "no such trace file and no standard cycle")
def trace_missing(d):
    return ["profile", str(d / "missing.gpx")]


@case("trace", "empty file")
def trace_empty(d):
    return ["profile", text_file(d, "empty.csv", "")]


@case("trace", "no speed column and no latitude/longitude columns")
def csv_without_speed(d):
    return ["profile", text_file(d, "t.csv", "time_s,altitude_m\n0,100\n1,101\n2,102\n")]


@case("trace", "CSV header without data rows")
def csv_header_only(d):
    return ["profile", text_file(d, "h.csv", "time_s,speed_kmh\n")]


@case("trace", "not a well-formed GPX file")
def gpx_garbage(d):
    return ["profile", text_file(d, "g.gpx", "<gpx><trk><trkseg><trkpt lat='1' lon='2'><time>")]


@case("trace", "GPX file without track or route points")
def gpx_without_points(d):
    return ["profile", text_file(d, "e.gpx", "<?xml version='1.0'?><gpx version='1.1'></gpx>")]


@case("trace", "no valid RMC or GGA fix")
def nmea_garbage(d):
    return ["profile", text_file(d, "n.nmea", "$GPRMC,garbage\n$GPGGA,,,,\n$GPRMC,1,2,3\n")]


@case("trace", "not valid JSON")
def json_garbage(d):
    return ["profile", text_file(d, "j.json", '[{"lat": 1, "lon": 2,')]


@case("trace", "neither a list of points nor a GeoJSON FeatureCollection")
def json_wrong_shape(d):
    return ["profile", text_file(d, "o.json", '{"speed": 3}')]


@case("trace", "binary file")
def trace_binary(d):
    return ["profile", text_file(d, "b.csv", bytes(range(256)) * 4)]


@case("trace", "--clean")
def clean_unknown_parameter(d):
    return ["profile", "wltc_class3b", "--clean", "nosuch=1"]


@case("trace", "no such trace file and no standard cycle")
def run_profile_missing(d):
    return [*RUN, scenario(d), "--profile", str(d / "missing.gpx"), *OUT]


@case("trace", "empty file")
def budget_profile_empty(d):
    return ["budget", scenario(d), "--profile", text_file(d, "empty.gpx", ""), *OUT]


@case("trace", "park")
def budget_park_not_a_number(d):
    return ["budget", scenario(d), "--profile", "park:abc", *OUT]


@case("trace", "beyond what a car does")
def trace_faster_than_a_car(d):
    rows = "".join(f"{i},{120 + i % 3}\n" for i in range(30))  # m/s given as km/h's numbers
    return ["profile", text_file(d, "fast.csv", "time,speed_m_s\n" + rows)]


@case("trace", "more than a minute in any unit")
def trace_time_steps_beyond_any_unit(d):
    rows = "".join(f"{i * 10**12},{36}\n" for i in range(30))
    return ["profile", text_file(d, "sparse.csv", "time,speed_kmh\n" + rows)]


# -- --out ---------------------------------------------------------------------------------------


def users_folder(d):
    (d / "mydata").mkdir()
    (d / "mydata" / "measurements.csv").write_text("t,v\n0,1\n")
    return "mydata"


@case("--out", "not a cosim results folder")
def out_foreign_folder(d):
    return [*RUN, scenario(d), "--out", users_folder(d)]


@case("--out", "is the current folder or holds it")
def out_current_folder(d):
    return [*RUN, scenario(d), "--out", "."]


@case("--out", "exists and is not a folder")
def out_is_a_file(d):
    return [*RUN, scenario(d), "--out", text_file(d, "notes.txt", "mine")]


@case("--out", "is not a folder")
def out_under_a_file(d):
    return [*RUN, scenario(d), "--out", text_file(d, "notes.txt", "mine") + "/sub"]


@case("--out", "not a cosim results folder")
def out_folder_a_user_added_to(d):
    (d / "res").mkdir()
    (d / "res" / ".cosim-results.json").write_text(
        '{"written_by": "cosim", "files": ["summary.json"]}'
    )
    (d / "res" / "summary.json").write_text("{}")
    (d / "res" / "my_analysis.py").write_text("print('mine')")
    return [*RUN, scenario(d), "--out", "res"]


@case("--out", "not a cosim results folder")
def sweep_out_foreign_folder(d):
    return [
        "sweep",
        scenario(d),
        "--vary",
        "load.resistance_ohm=10,20",
        "--jobs",
        "1",
        "--out",
        users_folder(d),
    ]


@case("--out", "exists and is not a folder")
def budget_out_is_a_file(d):
    return [
        "budget",
        scenario(d),
        "--profile",
        "park:1",
        "--out",
        text_file(d, "notes.txt", "mine"),
    ]


@case("--out", "not written by cosim")
def report_out_users_file(d):
    (d / "run").mkdir()
    return ["report", "run", "--out", text_file(d, "notes.html", "<html>mine</html>")]


@case("--out", "not written by cosim")
def profile_plot_users_file(d):
    return ["profile", "wltc_class3b", "--plot", text_file(d, "speed.png", b"\x89PNG mine")]


@case("--out", "must end in .ssp")
def export_ssp_wrong_suffix(d):
    return ["export-ssp", scenario(d), "--out", "system.zip"]


@case("--out", "not written by cosim")
def report_out_users_file_mentioning_cosim(d):
    (d / "run").mkdir()
    page = "<html><title>tpms-cosim results</title></html>"
    return ["report", "run", "--out", text_file(d, "notes.html", page)]


@case("--out", "not written by cosim")
def export_ssp_over_a_users_archive(d):
    return ["export-ssp", scenario(d), "--out", text_file(d, "notes.ssp", "mine")]


@case("--out", "exists and is not a regular file")
def export_ssp_over_a_folder(d):
    (d / "system.ssp").mkdir()
    return ["export-ssp", scenario(d), "--out", "system.ssp"]


@case("--out", "not written by cosim")
def export_fmu_over_a_users_file(d):
    (d / "fmus" / "fmi3").mkdir(parents=True)
    text_file(d, "fmus/fmi3/Resistor.fmu", "mine")
    return ["export-fmu", "load", "--out", "fmus"]


@case("--out", "is not a folder")
def export_fmu_into_a_file(d):
    return ["export-fmu", "load", "--out", text_file(d, "notes.txt", "mine")]


# -- sweep specifications --------------------------------------------------------------------------


def sweep(d, *vary, extra=()):
    return [
        "sweep",
        scenario(d),
        *[a for v in vary for a in ("--vary", v)],
        "--jobs",
        "1",
        *extra,
        *OUT,
    ]


@case("sweep", "expected COMPONENT.PARAM=VALUES")
def vary_without_equals(d):
    return sweep(d, "load.resistance_ohm")


@case("sweep", "expected COMPONENT.PARAM=VALUES")
def vary_without_component(d):
    return sweep(d, "resistance_ohm=1,2")


@case("sweep", "expected V1,V2,... or START:STOP:N")
def vary_empty_list(d):
    return sweep(d, "load.resistance_ohm=")


@case("sweep", "expected V1,V2,... or START:STOP:N")
def vary_empty_item(d):
    return sweep(d, "load.resistance_ohm=10,,20")


@case("sweep", "N a whole number >= 1")
def vary_range_of_zero_points(d):
    return sweep(d, "load.resistance_ohm=10:20:0")


@case("sweep", "N a whole number >= 1")
def vary_range_of_negative_points(d):
    return sweep(d, "load.resistance_ohm=10:20:-3")


@case("sweep", "N a whole number >= 1")
def vary_range_of_fractional_points(d):
    return sweep(d, "load.resistance_ohm=10:20:2.5")


@case("sweep", "expected V1,V2,... or START:STOP:N")
def vary_range_of_two_parts(d):
    return sweep(d, "load.resistance_ohm=10:20")


@case("sweep", "values must be finite")
def vary_infinite(d):
    return sweep(d, "load.resistance_ohm=10,inf")


@case("sweep", "--vary nosuch.x: unknown component 'nosuch'")
def vary_unknown_component(d):
    return sweep(d, "nosuch.x=1,2")


@case("sweep", "--vary load.nope: component 'load' has no parameter 'nope'")
def vary_unknown_parameter(d):
    return sweep(d, "load.nope=1,2")


@case("sweep", "--vary load.resistance_ohm given twice")
def vary_twice(d):
    return sweep(d, "load.resistance_ohm=1,2", "load.resistance_ohm=3")


def road_scenario(d) -> str:
    """A short scenario with an ISO 8608 road (a text parameter, ``road.road_class``)."""
    return str(
        short_toml(d / "road.toml", 0.05, source=ROOT / "scenarios" / "road_transient_c.toml")
    )


@case("sweep", "road.road_class takes a word, not a number")
def vary_a_text_parameter(d):
    return ["sweep", road_scenario(d), "--vary", "road.road_class=A,C", "--jobs", "1", *OUT]


@case("sweep", "--vary given 2 times")
def steady_state_vary_twice(d):
    return [
        "steady-state",
        scenario(d),
        "--vary",
        "wheel.speed_rpm=100,200",
        "--vary",
        "load.resistance_ohm=10,20",
        *OUT,
    ]


@case("sweep", "--metric harvested_J: not a column of the sweep")
def sweep_metric_typo(d):
    return sweep(d, "load.resistance_ohm=1,2", extra=("--metric", "harvested_J"))


@case("sweep", "--scheduler 'bogus': not a Dask scheduler address")
def sweep_scheduler_malformed(d):
    return sweep(d, "load.resistance_ohm=1,2", extra=("--scheduler", "bogus"))


@case("sweep", "no point of the --vary bounds satisfies it")
def optimize_constraint_nothing_satisfies(d):
    return [
        "optimize",
        scenario(d),
        "--vary",
        "load.resistance_ohm=20:200",
        "--objective",
        "harvested_electrical_J",
        "--constraint",
        "load.resistance_ohm <= 10",
        *OUT,
    ]


@case("sweep", "--set nocomp.x: unknown component 'nocomp'")
def sweep_set_unknown_component(d):
    return sweep(d, "load.resistance_ohm=1,2", extra=("--set", "nocomp.x=1"))


@case("sweep", "--jobs must be >= 1")
def sweep_zero_jobs(d):
    return ["sweep", scenario(d), "--vary", "load.resistance_ohm=1,2", "--jobs", "0", *OUT]


@case("sweep", "--batch must be >= 1")
def sweep_zero_batch(d):
    return sweep(d, "load.resistance_ohm=1,2", extra=("--batch", "0"))


@case("sweep", "is not a partial sweep of cosim's")
def sweep_partial_path_is_a_users_file(d):
    text_file(d, "out.partial.jsonl", '{"mine": true}\n')
    return sweep(d, "load.resistance_ohm=1,2", extra=("--resume",))


@case("sweep", "written by another sweep")
def sweep_resume_of_another_sweep(d):
    header = {
        "format": "cosim-sweep-partial/1",
        "sweep": {"scenario": "other", "vary": {}, "fixed": {}},
    }
    text_file(d, "out.partial.jsonl", json.dumps(header) + "\n")
    return sweep(d, "load.resistance_ohm=1,2", extra=("--resume",))


@case("sweep", "add --resume")
def sweep_partial_exists_without_resume(d):
    header = {
        "format": "cosim-sweep-partial/1",
        "sweep": {"scenario": "other", "vary": {}, "fixed": {}},
    }
    text_file(d, "out.partial.jsonl", json.dumps(header) + "\n")
    return sweep(d, "load.resistance_ohm=1,2")


# -- limits: sizes more likely a typo than intent, refused unless --force --------------------


@case("limits", "--park-step must be a finite number > 0 s, got 0.0")
def budget_park_step_zero(d):
    return ["budget", scenario(d), "--profile", "park:10", "--park-step", "0", *OUT]


@case("limits", "--park-step must be a finite number > 0 s, got nan")
def budget_park_step_nan(d):
    return ["budget", scenario(d), "--profile", "park:10", "--park-step", "nan", *OUT]


@case("limits", "--profile park:1e12 is 1e+12 s, more than the limit")
def budget_parked_for_31700_years(d):
    return ["budget", scenario(d), "--profile", "park:1e12", *OUT]


@case("limits", "the sweep's grid is 1e+06 points, more than the limit")
def sweep_grid_of_a_million_points(d):
    return sweep(d, "load.resistance_ohm=1:2:1000", "wheel.cruise_speed_kmh=1:2:1000")


@case("limits", "the steady-state sweep is 2e+06 points")
def steady_state_of_a_million_speeds(d):
    return ["steady-state", scenario(d), "--vary", "wheel.cruise_speed_kmh=1:2:1000000", *OUT]


@case("limits", "the run is 1e+12 macro steps")
def run_for_a_billion_seconds(d):
    return [*RUN, scenario(d), "--duration", "1e9", *OUT]


@case("limits", "--uncertainty is 1e+06 points, more than the limit of 2000")
def uncertainty_of_a_million_points(d):
    return [*RUN, scenario(d), "--uncertainty", "1000000", *OUT]


# -- FMUs ------------------------------------------------------------------------------------------


@case("fmu", "cannot read the modelDescription")
def fmu_not_a_zip(d):
    text_file(d, "load.fmu", "not a zip archive")
    return [*RUN, scenario(d, **{"electrical.resistor:Resistor": "load.fmu"}), *OUT]


@case("fmu", "cannot read the modelDescription")
def fmu_without_model_description(d):
    with zipfile.ZipFile(d / "load.fmu", "w") as archive:
        archive.writestr("resources/readme.txt", "no modelDescription.xml here")
    return [*RUN, scenario(d, **{"electrical.resistor:Resistor": "load.fmu"}), *OUT]


@case("fmu", "cannot read the modelDescription")
def fmu_with_garbage_model_description(d):
    with zipfile.ZipFile(d / "load.fmu", "w") as archive:
        archive.writestr("modelDescription.xml", "<fmiModelDescription")
    return [*RUN, scenario(d, **{"electrical.resistor:Resistor": "load.fmu"}), *OUT]


@case("fmu", "does not exist")
def fmu_missing(d):
    return [*RUN, scenario(d, **{"electrical.resistor:Resistor": "missing.fmu"}), *OUT]


@case("fmu", "unknown component(s) nope")
def export_fmu_unknown_component(d):
    return ["export-fmu", "nope", "--out", "fmus"]


# -- report ----------------------------------------------------------------------------------------


def summary_folder(d, name, content):
    (d / name).mkdir()
    (d / name / "summary.json").write_text(content)
    return name


@case("report", "expected key 'metrics'")
def report_summary_without_metrics(d):
    return [
        "report",
        summary_folder(
            d,
            "run",
            json.dumps(
                {"scenario": "x", "energy_balance": {"input_J": 1.0, "relative_residual": 0.0}}
            ),
        ),
        "--out",
        "cmp.html",
    ]


@case("report", "not valid JSON")
def report_summary_not_json(d):
    return ["report", summary_folder(d, "run", "{not json"), "--out", "cmp.html"]


@case("report", "expected a JSON object")
def report_summary_a_list(d):
    return ["report", summary_folder(d, "run", "[1, 2]"), "--out", "cmp.html"]


@case("report", "expected energy_balance.input_J")
def report_summary_without_input(d):
    return [
        "report",
        summary_folder(
            d, "run", json.dumps({"scenario": "x", "energy_balance": {}, "metrics": {}})
        ),
        "--out",
        "cmp.html",
    ]


@case("report", "neither a run folder (summary.json) nor a sweep folder (sweep.csv)")
def report_folder_without_results(d):
    users_folder(d)
    return ["report", "mydata", "--out", "cmp.html"]


@case("report", "no such folder")
def report_missing_folder(d):
    return ["report", "nosuch", "--out", "cmp.html"]


@case("report", "expected columns status, error, wall_time_s; missing status, error")
def report_sweep_without_columns(d):
    (d / "sw").mkdir()
    (d / "sw" / "sweep.csv").write_text("load.resistance_ohm,wall_time_s\n10,0.1\n")
    return ["report", "sw", "--out", "cmp.html"]


@case("report", "not a readable CSV table")
def report_sweep_empty_csv(d):
    (d / "sw").mkdir()
    (d / "sw" / "sweep.csv").write_text("")
    return ["report", "sw", "--out", "cmp.html"]


# -- the corpus ------------------------------------------------------------------------------------


def _params():
    for name, (_function, _expected, xfail) in CASES.items():
        marks = [pytest.mark.xfail(strict=True, reason=xfail)] if xfail else []
        yield pytest.param(name, id=name, marks=marks)


def test_the_corpus_is_large_enough():
    groups = {name.partition("/")[0] for name in CASES}
    assert len(CASES) >= 40 and groups == {
        "scenario",
        "--set",
        "trace",
        "--out",
        "sweep",
        "fmu",
        "report",
        "limits",
    }


@pytest.mark.parametrize("name", list(_params()))
def test_bad_input_is_one_line_exit_2_and_touches_nothing(name, in_tmp, capsys):
    function, expected, _ = CASES[name]
    argv = [str(a) for a in function(in_tmp)]
    before = tree_hashes(in_tmp)
    capsys.readouterr()
    code = main(argv)
    captured = capsys.readouterr()
    err = captured.err
    assert code == 2, (code, err)
    assert "Traceback" not in err and err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("tpms-cosim: error: "), err
    assert expected in err, err
    assert tree_hashes(in_tmp) == before  # nothing left behind, nothing altered


SUBPROCESS = [
    "scenario/bad_toml",
    "--set/set_nan",
    "trace/gpx_garbage",
    "--out/out_current_folder",
    "sweep/vary_unknown_component",
    "fmu/fmu_not_a_zip",
    "report/report_summary_without_metrics",
]


@pytest.mark.slow
@pytest.mark.parametrize("name", SUBPROCESS)
def test_bad_input_as_a_subprocess(name, in_tmp):
    function, expected, _ = CASES[name]
    argv = [str(a) for a in function(in_tmp)]
    before = tree_hashes(in_tmp)
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", *argv],
        cwd=in_tmp,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert (
        "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1 and expected in proc.stderr
    ), proc.stderr
    assert tree_hashes(in_tmp) == before


# -- a text parameter on every command that simulates -------------------------------------


@pytest.mark.slow
def test_a_road_class_set_on_a_sweep_reaches_every_point(in_tmp):
    """On a smooth road (``--set road.road_class=smooth``) the road scenario is the thesis
    transient: a batched sweep of both gives the same harvested energy, and no hub shaking."""
    import pandas as pd

    grid = ["--vary", "load.resistance_ohm=10,20", "--jobs", "1", "--batch", "2"]
    road = ["sweep", road_scenario(in_tmp), *grid, "--set", "road.road_class=smooth"]
    assert main([*road, "--out", "road"]) == 0
    assert main(["sweep", scenario(in_tmp), *grid, "--out", "flat"]) == 0
    road, flat = pd.read_csv("road/sweep.csv"), pd.read_csv("flat/sweep.csv")
    assert (road["road_hub_accel_rms_m_s2"] == 0).all()
    assert (road["harvested_electrical_J"] == flat["harvested_electrical_J"]).all()


@pytest.mark.slow
def test_a_road_class_set_on_an_uncertainty_study_reaches_every_point(in_tmp):
    """On a smooth road the sampled quarter-car parameters cannot matter: every point
    harvests exactly what the nominal run does (on class C, the default, they differ)."""
    import pandas as pd

    argv = ["run", road_scenario(in_tmp), "--set", "road.road_class=smooth", "--uncertainty", "3"]
    assert main([*argv, "--out", "u"]) == 0
    points = pd.read_csv("u/uncertainty.csv")["harvested_electrical_J"]
    nominal = json.loads(Path("u/summary.json").read_text())["metrics"]["harvested_electrical_J"]
    assert points.nunique() == 1 and points[0] == pytest.approx(nominal, rel=1e-12)


# -- time stamps in other units than seconds ------------------------------------------------

DRIVE_KMH, DRIVE_S, RAMP_S = 36.0, 120, 20  # 10 m/s with 20 s ramps: 1000 m in 120 s


def drive_speed_kmh(t_s: float) -> float:
    return DRIVE_KMH * min(1.0, t_s / RAMP_S, (DRIVE_S - t_s) / RAMP_S)


@pytest.mark.parametrize(
    "stamp, rate_hz, unit, start",
    [
        (
            lambda t: 1_735_000_000_000 + round(1000 * t),
            1,
            "epoch milliseconds",
            "2024-12-24T00:26:40",
        ),
        (lambda t: round(1000 * t), 10, "milliseconds", None),
        (lambda t: round(1e6 * t), 1, "microseconds", None),
        (lambda t: 1_735_000_000 + t, 1, "epoch seconds", "2024-12-24T00:26:40"),
    ],
    ids=["epoch-ms", "ms", "us", "epoch-s"],
)
def test_time_stamps_are_read_in_the_unit_their_spacing_says(
    in_tmp, capsys, stamp, rate_hz, unit, start
):
    """A 2-minute drive of 1 km, with its time column in ms, us or epoch units, is read as
    2 minutes and 1 km (the closed form of the trapezoid), with one note saying how."""
    samples = [i / rate_hz for i in range(DRIVE_S * rate_hz + 1)]
    rows = "".join(f"{stamp(t)},{drive_speed_kmh(t):.6f}\n" for t in samples)
    text_file(in_tmp, "drive.csv", "timestamp,speed_kmh\n" + rows)
    before = tree_hashes(in_tmp)
    capsys.readouterr()
    assert main(["profile", "drive.csv", "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["duration_s"] == pytest.approx(DRIVE_S)
    assert summary["distance_km"] == pytest.approx(1.0, rel=1e-3)
    assert summary["stops"] == 0
    assert (summary["start_utc"] or "").startswith(start or "") and bool(
        summary["start_utc"]
    ) == bool(start)
    assert (
        captured.err.count("\n") == 1
        and f"read as {unit} (samples {1 / rate_hz:g} s apart" in captured.err
    )
    assert tree_hashes(in_tmp) == before


def test_a_steady_state_where_nothing_harvests_is_written_not_a_traceback(in_tmp, capsys):
    """At 0 rpm nothing swings and nothing is harvested: the plot has nothing to show on
    a log axis, and the table says so (it was a matplotlib error after the whole sweep)."""
    import pandas as pd

    bench = str(ROOT / "scenarios" / "bench_constant_simple.toml")
    argv = ["steady-state", bench, "--vary", "wheel.speed_rpm=0", "--max-time", "12"]
    assert main([*argv, "--out", "st"]) == 0
    table = pd.read_csv("st/steady_state.csv")
    assert (table["settled_harvested_power_W"].fillna(0) < 1e-12).all()
    assert Path("st/steady_state.png").read_bytes()[:4] == b"\x89PNG"


def test_an_unreachable_scheduler_is_a_timeout_with_exit_3(in_tmp, capsys, monkeypatch):
    import socket

    import cosim.sweep

    monkeypatch.setattr(cosim.sweep, "SCHEDULER_TIMEOUT_S", 2.0)
    with socket.socket() as closed:  # a port that nothing listens on
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]
    argv = sweep(
        in_tmp, "load.resistance_ohm=1,2", extra=("--scheduler", f"tcp://127.0.0.1:{port}")
    )
    before = tree_hashes(in_tmp)
    capsys.readouterr()
    assert main(argv) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no Dask scheduler answered within 2 s" in err, err
    assert tree_hashes(in_tmp) == before


def test_an_ssp_archive_that_would_unpack_too_much_is_refused_unpacked(in_tmp, capsys, monkeypatch):
    """A zip bomb: its members' declared sizes are checked before anything is unpacked
    (it put 1 GB into the temporary folder from a 1 MB archive)."""
    import tempfile

    import cosim.export.ssp

    monkeypatch.setattr(cosim.export.ssp, "MAX_UNPACKED_BYTES", 2**20)
    scratch = in_tmp / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    with zipfile.ZipFile("bomb.ssp", "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", "<x/>")
        archive.writestr("resources/zeros.bin", bytes(4 * 2**20))
    before = tree_hashes(in_tmp)
    capsys.readouterr()
    assert main(["run", "bomb.ssp", *OUT]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "would unpack to 4 MiB in 2 files" in err, err
    assert tree_hashes(in_tmp) == before  # nothing unpacked, not even in the temporary folder
