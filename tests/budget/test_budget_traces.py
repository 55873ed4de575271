"""``tpms-cosim budget --profiles-from FOLDER``: one budget per trace and their distribution.

Each trace's row must be what a budget of that trace alone gives; the distribution's mean,
spread and extremes are the rows' own; the worst trace is the one with the longest brown-out,
then the lowest storage voltage."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "scenarios" / "wltc_budget.toml")
TRACES = ("barefoot_munich_excerpt.json", "gpxpy_around-visnjan-with-car.gpx")


@pytest.fixture(scope="module")
def traces_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("traces")
    folder = tmp / "gps"
    folder.mkdir()
    for name in TRACES:
        shutil.copy(ROOT / "tests" / "data" / name, folder / name)
    (folder / "notes.txt").write_text("not a trace: skipped by its suffix")
    out = tmp / "out"
    assert main(["budget", SCENARIO, "--profiles-from", str(folder), "--out", str(out)]) == 0
    return tmp, folder, out


@pytest.mark.slow
def test_each_row_is_the_budget_of_its_trace_alone(traces_run):
    tmp, folder, out = traces_run
    table = pd.read_csv(out / "traces.csv")
    assert list(table.trace) == sorted(TRACES)
    single = tmp / "single"
    trace = folder / TRACES[0]
    assert main(["budget", SCENARIO, "--profile", str(trace), "--out", str(single)]) == 0
    alone = json.loads((single / "budget.json").read_text())
    row = table.set_index("trace").loc[TRACES[0]]
    for key in ("harvested_electrical_J", "tpms_frames_sent", "storage_voltage_end_V"):
        assert row[key] == pytest.approx(alone[key], rel=1e-12), key


def test_distribution_and_worst_trace(traces_run):
    _, _, out = traces_run
    table = pd.read_csv(out / "traces.csv")
    summary = json.loads((out / "distribution.json").read_text())
    assert summary["traces"] == len(TRACES)
    energy = table.harvested_energy_per_km_J.to_numpy()
    figure = summary["figures"]["harvested_energy_per_km_J"]
    assert figure["mean"] == pytest.approx(energy.mean())
    assert figure["std"] == pytest.approx(np.std(energy, ddof=1))
    assert (figure["min"], figure["max"]) == pytest.approx((energy.min(), energy.max()))
    longest = table[table.tpms_brownout_s == table.tpms_brownout_s.max()]
    expected = longest.loc[longest.storage_voltage_min_V.idxmin(), "trace"]
    assert summary["worst_trace"] == expected
    assert (out / "traces.png").is_file()


def test_a_folder_without_traces_is_named(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    code = main(["budget", SCENARIO, "--profiles-from", str(tmp_path / "empty")])
    assert code == 2
    assert "no trace file" in capsys.readouterr().err
