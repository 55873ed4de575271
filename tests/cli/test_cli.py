"""The command line: outputs of a short run, option handling, exit codes."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from conftest import DEFAULT_TOML as DEFAULT
from conftest import short_toml

from cosim.cli import main
from cosim.output import write_manifest

BLOWUP_PY = '''
import numpy as np
from cosim.block import Block, out


class BlowUp(Block):
    """y = exp(100 t): passes the master's divergence limit (1e9) at t = 0.207 s."""

    variables = (out("y", "1", "exp(100 t)"),)

    def outputs(self):
        return {"y": np.exp(100.0 * self.time)}

    def advance(self, t, h):
        pass
'''

BLOWUP_TOML = """
[scenario]
name = "blowup"
duration_s = 0.5
macro_step_s = 0.01

[components.blow]
type = "blowup.py:BlowUp"
"""


def short_scenario(folder, duration="0.2", **replace):
    return short_toml(folder / "short.toml", duration, **replace)


pytestmark = pytest.mark.usefixtures(
    "in_tmp"
)  # a default ./results folder would land in the test's tmp folder


def run_cli(*args):
    return main(["run", *map(str, args)])


def load(out):
    return json.loads((out / "summary.json").read_text()), pd.read_csv(
        out / "timeseries.csv", index_col="time_s"
    )


def trapezoid_rms(t, y):
    return math.sqrt(float(np.sum((y[1:] ** 2 + y[:-1] ** 2) / 2 * np.diff(t))) / (t[-1] - t[0]))


# -- a successful run ---------------------------------------------------------------


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("default")
    out = folder / "out"
    assert run_cli(short_scenario(folder), "--out", out) == 0
    return folder, out


@pytest.mark.slow
def test_outputs_and_no_leftovers(default_run):
    folder, out = default_run
    assert sorted(p.name for p in out.iterdir()) == [
        ".cosim-results.json",
        "report.html",
        "summary.json",
        "timeseries.csv",
        "transducer_and_voltage.png",
    ]
    assert sorted(p.name for p in folder.iterdir()) == [
        "out",
        "short.toml",
    ]  # no temporary folder left


def test_summary_keys_and_run_description(default_run):
    summary, series = load(default_run[1])
    for key in (
        "scenario",
        "algorithm",
        "macro_step_s",
        "simulated_time_s",
        "steps",
        "wall_time_s",
        "energy_J",
        "energy_balance",
        "metrics",
    ):
        assert key in summary, key
    assert summary["scenario"] == "thesis_transient"
    assert summary["algorithm"] == "gauss-seidel"
    assert summary["macro_step_s"] == 1e-3
    assert summary["steps"] == 200
    assert summary["simulated_time_s"] == pytest.approx(0.2, abs=1e-12)
    assert summary["wall_time_s"] > 0
    assert (
        series.index[0] == 0.0
        and series.index[-1] == pytest.approx(0.2, abs=1e-12)
        and len(series) == 201
    )


def test_summary_energy_terms_and_balance(default_run):
    summary, _ = load(default_run[1])
    energy = summary["energy_J"]
    assert {"wheel", "pendulum", "generator", "load"} >= {k.split(".")[0] for k in energy}
    for key in (
        "pendulum.E_in_drive_J",
        "pendulum.E_port_shaft_J",
        "generator.E_port_shaft_J",
        "generator.E_port_terminal_J",
        "generator.E_loss_copper_J",
        "load.E_delivered_load_J",
        "load.E_port_terminal_J",
        "pendulum.E_stored_kinetic_J",
        "generator.E_stored_magnetic_J",
    ):
        assert isinstance(energy[key], float), key
    b = summary["energy_balance"]
    assert b["input_J"] == pytest.approx(
        sum(v for k, v in energy.items() if "E_in_" in k), rel=1e-12
    )
    losses = sum(v for k, v in energy.items() if "E_loss_" in k)
    stored = sum(v for k, v in energy.items() if "E_stored_" in k)
    delivered = sum(v for k, v in energy.items() if "E_delivered_" in k)
    assert b["residual_J"] == pytest.approx(
        b["input_J"] - losses - stored - delivered, rel=1e-9, abs=1e-15
    )
    assert b["relative_residual"] == pytest.approx(b["residual_J"] / b["input_J"], rel=1e-12)
    # the residual is the coupling's error, not the blocks'
    assert abs(b["residual_J"] - b["coupling_J"]) < 1e-12
    assert b["coupling_J"] == pytest.approx(
        -(energy["generator.E_port_shaft_J"] + energy["pendulum.E_port_shaft_J"])
        - (energy["generator.E_port_terminal_J"] + energy["load.E_port_terminal_J"]),
        rel=1e-9,
    )


def test_summary_metrics_match_the_time_series(default_run):
    summary, series = load(default_run[1])
    m = summary["metrics"]
    assert set(m) == {
        "transducer_speed_rms_rad_s",
        "generator_terminal_voltage_rms_V",
        "generator_terminal_voltage_pp_V",
        "harvested_electrical_J",
        "mean_harvested_power_W",
        "distance_km",
        "harvested_energy_per_km_J",
    }
    assert m["harvested_energy_per_km_J"] == pytest.approx(
        m["harvested_electrical_J"] / m["distance_km"], rel=1e-12
    )
    assert m["harvested_electrical_J"] == -summary["energy_J"]["generator.E_port_terminal_J"]
    assert m["harvested_electrical_J"] > 0
    assert m["mean_harvested_power_W"] == pytest.approx(
        m["harvested_electrical_J"] / 0.2, rel=1e-12
    )
    t = series.index.to_numpy()
    v = series["generator.terminal_voltage_V"].to_numpy()
    w = series["pendulum.shaft_speed_rad_s"].to_numpy()
    assert m["generator_terminal_voltage_rms_V"] == pytest.approx(trapezoid_rms(t, v), rel=1e-9)
    assert m["generator_terminal_voltage_pp_V"] == pytest.approx(v.max() - v.min(), rel=1e-9)
    assert m["transducer_speed_rms_rad_s"] == pytest.approx(trapezoid_rms(t, w), rel=1e-9)
    # the load is 59 ohm: Ohm's law in the recorded terminal quantities
    i = series["generator.terminal_current_A"].to_numpy()
    np.testing.assert_allclose(v, 59.0 * i, rtol=1e-9, atol=0)


@pytest.mark.slow
def test_set_overrides_a_parameter(tmp_path):
    out = tmp_path / "out200"
    assert run_cli(short_scenario(tmp_path), "--out", out, "--set", "load.resistance_ohm=200") == 0
    _, series = load(out)
    v, i = (
        series["generator.terminal_voltage_V"].to_numpy(),
        series["generator.terminal_current_A"].to_numpy(),
    )
    nonzero = np.abs(i) > 1e-9
    assert nonzero.sum() > 150
    np.testing.assert_allclose(v[nonzero] / i[nonzero], 200.0, rtol=1e-9)


@pytest.mark.slow
def test_step_and_algorithm_options(tmp_path):
    out = tmp_path / "jac"
    assert (
        run_cli(short_scenario(tmp_path), "--out", out, "--step", "5e-4", "--algorithm", "jacobi")
        == 0
    )
    summary, series = load(out)
    assert summary["algorithm"] == "jacobi"
    assert summary["macro_step_s"] == 5e-4
    assert summary["steps"] == 400 and len(series) == 401
    np.testing.assert_allclose(np.diff(series.index.to_numpy()), 5e-4, rtol=1e-9)


@pytest.mark.slow
def test_existing_results_folder_is_replaced_a_users_folder_is_not(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    assert (
        run_cli(short_scenario(tmp_path, duration="0.01"), "--out", out) == 2
    )  # not cosim's: kept
    assert (out / "stale.txt").read_text() == "old"
    (out / ".cosim-results.json").write_text('{"files": ["stale.txt"]}')  # a name, no hash
    assert run_cli(short_scenario(tmp_path, duration="0.01"), "--out", out) == 2
    assert (out / "stale.txt").read_text() == "old"
    write_manifest(out)  # as if an earlier run wrote it: every file with its hash
    assert run_cli(short_scenario(tmp_path, duration="0.01"), "--out", out) == 0
    assert not (out / "stale.txt").exists() and (out / "summary.json").is_file()


# -- user errors: exit 2, one line, nothing written ------------------------------------


def _user_error_cases(tmp_path):
    short = short_scenario(tmp_path)
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[scenario\nname = 1\n")
    no_head = tmp_path / "nohead.toml"
    no_head.write_text(DEFAULT.replace("[scenario]", "[scenaria]"))
    negative = tmp_path / "negative.toml"
    short_toml(negative, "-1.0")
    infinite = tmp_path / "infinite.toml"
    short_toml(infinite, "inf")
    return {
        "missing file": ([tmp_path / "nope.toml"], r"nope\.toml: scenario file not found"),
        "unknown built-in": (
            ["no_such_scenario"],
            r"no scenario file or built-in scenario named 'no_such_scenario'",
        ),
        "invalid TOML": ([bad_toml], r"bad\.toml: not valid TOML"),
        "missing [scenario]": ([no_head], r"missing table \[scenario\]"),
        "negative duration": (
            [negative],
            r"\[scenario\] duration_s must be a (finite )?number > 0, got -1\.0",
        ),
        "infinite duration": (
            [infinite],
            r"\[scenario\] duration_s must be a finite number > 0, got inf",
        ),
        "unknown component": (
            [short, "--set", "nocomp.x=1"],
            r"--set nocomp\.x: unknown component 'nocomp'",
        ),
        "unknown parameter": (
            [short, "--set", "load.resistence_ohm=1"],
            r"component 'load' has no parameter 'resistence_ohm'; valid: resistance_ohm",
        ),
        "non-numeric": (
            [short, "--set", "load.resistance_ohm=abc"],
            r"value 'abc' is not a number",
        ),
        "not finite": ([short, "--set", "load.resistance_ohm=nan"], r"value 'nan' is not a number"),
        "no component": ([short, "--set", "resistance_ohm=5"], r"expected COMPONENT\.PARAM=VALUE"),
        "negative resistance": (
            [short, "--set", "load.resistance_ohm=-5"],
            r"load\.resistance_ohm must be >= 0",
        ),
        "bad step": ([short, "--step", "0"], r"--step must be > 0 s"),
        "step not dividing": (
            [short, "--step", "0.03"],
            r"duration 0\.2 s is not a multiple of the macro step 0\.03 s",
        ),
    }


USER_ERRORS = [
    "missing file",
    "unknown built-in",
    "invalid TOML",
    "missing [scenario]",
    "negative duration",
    "infinite duration",
    "unknown component",
    "unknown parameter",
    "non-numeric",
    "not finite",
    "no component",
    "negative resistance",
    "bad step",
    "step not dividing",
]


@pytest.mark.parametrize("case", USER_ERRORS)
def test_user_errors_exit_2_with_one_line(tmp_path, capsys, case):
    args, message = _user_error_cases(tmp_path)[case]
    before = set(tmp_path.iterdir())
    out = tmp_path / "out"
    assert run_cli(*args, "--out", out) == 2
    err = capsys.readouterr().err
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("tpms-cosim: error: ")
    assert re.search(message, err), err
    assert set(tmp_path.iterdir()) == before  # no output folder, no temporary folder


# -- simulation failures: exit 3 ----------------------------------------------------------


def blowup_scenario(folder):
    (folder / "blowup.py").write_text(BLOWUP_PY)
    path = folder / "blowup.toml"
    path.write_text(BLOWUP_TOML)
    return path


def test_divergence_exits_3_in_process(tmp_path, capsys):
    scen = blowup_scenario(tmp_path)
    before = set(tmp_path.iterdir())
    assert run_cli(scen, "--out", tmp_path / "out") == 3
    err = capsys.readouterr().err
    match = re.fullmatch(
        r"tpms-cosim: simulation failed: blow\.y diverged beyond 1e\+09 at t = 0\.21 s "
        r"\(value (\S+)\)\n",
        err,
    )
    assert match, err
    assert float(match[1]) == pytest.approx(math.exp(21.0), rel=1e-12)  # exp(100 t) at t = 0.21 s
    assert set(tmp_path.iterdir()) == before


@pytest.mark.slow
def test_divergence_exits_3_as_a_subprocess(tmp_path):
    scen = blowup_scenario(tmp_path)
    before = set(tmp_path.iterdir())
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(scen), "--out", str(tmp_path / "out")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 3
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith(
        "tpms-cosim: simulation failed: blow.y diverged"
    )
    assert set(tmp_path.iterdir()) == before
    assert not (tmp_path / "results").exists()


@pytest.mark.slow
def test_user_error_exits_2_as_a_subprocess(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(tmp_path / "missing.toml")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert (
        proc.stderr == f"tpms-cosim: error: {tmp_path / 'missing.toml'}: scenario file not found\n"
    )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_progress_bar_only_on_a_terminal(tmp_path, capsys, monkeypatch):
    """A long run shows a tqdm bar on stderr when stderr is a terminal; logs get none."""
    scenario = tmp_path / "short.toml"
    short_toml(scenario, 0.2)
    assert main(["run", str(scenario), "--out", str(tmp_path / "a")]) == 0
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert main(["run", str(scenario), "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "thesis_transient" in err and "step" in err


@pytest.mark.slow
def test_set_override_is_reported_as_command_line(tmp_path):
    """The parameter table and summary.json name the command line as the override's origin,
    not the parameter set the value replaced."""
    out = tmp_path / "out99"
    assert (
        run_cli(short_scenario(tmp_path), "--out", out, "--set", "generator.resistance_ohm=99") == 0
    )
    summary, _ = load(out)
    rows = {(r["component"], r["parameter"]): r for r in summary["parameters"]}
    row = rows["generator", "resistance_ohm"]
    assert row["value"] == 99.0 and row["description_and_source"].endswith("; command line")
    untouched = rows["generator", "inductance_H"]["description_and_source"]
    assert "command line" not in untouched
    html = (out / "report.html").read_text()
    assert "command line" in html and "override (--set" not in html


@pytest.mark.slow
def test_set_takes_the_words_a_scenario_file_takes(tmp_path):
    """--set load.resistance_ohm=short is the scenario file's "short": no current reaches the
    load, and the harvest shows as 0, not -0."""
    out = tmp_path / "short"
    assert (
        run_cli(short_scenario(tmp_path), "--out", out, "--set", "load.resistance_ohm=short") == 0
    )
    summary, series = load(out)
    np.testing.assert_array_equal(series["generator.terminal_voltage_V"].to_numpy(), 0.0)
    assert "-0 " not in (out / "report.html").read_text()


@pytest.mark.slow
def test_output_into_a_closed_pipe_is_not_a_traceback():
    """``tpms-cosim profile ... | head -1``: the reader leaves, cosim exits quietly."""
    shell = f"{sys.executable} -m cosim profile wltc_class3b | head -1"
    done = subprocess.run(
        ["bash", "-c", f"set -o pipefail; {shell}"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("cycle wltc_class3b") and "Traceback" not in done.stderr
