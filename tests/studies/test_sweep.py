"""Sweeps on Dask: grid, rows (failed runs included), local and existing clusters, the CLI."""

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import short_toml, shortened

from cosim import scenario as scenarios
from cosim import sweep
from cosim.cli import main
from cosim.errors import ConfigError

pytestmark = pytest.mark.slow  # sweeps, on Dask clusters too

SCENARIO = "scenarios/thesis_transient_simple.toml"


def short(duration=0.2):
    return shortened(SCENARIO, duration)


def test_ranges_and_lists_are_parsed():
    vary = sweep.parse_vary(["wheel.speed_rpm=25:630:60", "pendulum.damping_Nms_per_rad=0.01,0.5"])
    assert len(vary["wheel.speed_rpm"]) == 60
    assert vary["wheel.speed_rpm"][0] == 25 and vary["wheel.speed_rpm"][-1] == 630
    assert np.allclose(np.diff(vary["wheel.speed_rpm"]), 605 / 59)
    assert vary["pendulum.damping_Nms_per_rad"] == [0.01, 0.5]


@pytest.mark.parametrize(
    "item",
    [
        "speed=1,2",
        "wheel.speed_rpm=1:2",
        "wheel.speed_rpm=1:2:2.5",
        "wheel.speed_rpm=a",
        "wheel.speed_rpm=1,nan",
    ],
)
def test_bad_vary_is_a_config_error(item):
    with pytest.raises(ConfigError):
        sweep.parse_vary([item])


def test_grid_is_the_cartesian_product():
    points = sweep.grid({"a.x": [1.0, 2.0, 3.0], "b.y": [10.0, 20.0]})
    assert len(points) == 6
    assert {(p["a.x"], p["b.y"]) for p in points} == {
        (a, b) for a in (1.0, 2.0, 3.0) for b in (10.0, 20.0)
    }


def test_a_failed_run_is_a_row_with_its_error():
    row = sweep.run_one(short(), {"pendulum.damping_Nms_per_rad": -1.0})
    assert row["status"] == "failed" and "damping_Nms_per_rad must be >= 0" in row["error"]
    good = sweep.run_one(short(), {"pendulum.damping_Nms_per_rad": 0.05})
    assert good["status"] == "ok" and good["transducer_speed_rms_rad_s"] > 0
    assert good["residual_J"] == pytest.approx(
        good["input_J"] - good["losses_J"] - good["stored_change_J"] - good["delivered_J"]
    )


def test_sweep_on_a_local_cluster_matches_single_runs():
    vary = {"pendulum.damping_Nms_per_rad": [0.01, -1.0, 0.2]}
    table = sweep.run_sweep(short(), vary, jobs=2, progress=False)
    assert list(table["pendulum.damping_Nms_per_rad"]) == [0.01, -1.0, 0.2]
    assert list(table["status"]) == ["ok", "failed", "ok"]
    alone = sweep.run_one(short(), {"pendulum.damping_Nms_per_rad": 0.2})
    assert table.loc[2, "transducer_speed_rms_rad_s"] == alone["transducer_speed_rms_rad_s"]


def test_sweep_on_an_existing_scheduler():
    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        table = sweep.run_sweep(
            short(),
            {"pendulum.alpha0_rad": [0.0, 1.0]},
            scheduler=cluster.scheduler_address,
            progress=False,
        )
        assert cluster.scheduler_address  # the cluster outlives the sweep's client
    assert list(table["status"]) == ["ok", "ok"]


def test_cli_writes_the_table_and_the_plot(tmp_path, capsys):
    path = tmp_path / "s.toml"
    short_toml(path, 0.2, Path(SCENARIO))
    out = tmp_path / "out"
    code = main(
        [
            "sweep",
            str(path),
            "--vary",
            "pendulum.alpha0_rad=0:3:3",
            "--set",
            "pendulum.damping_Nms_per_rad=0.05",
            "--jobs",
            "1",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    table = pd.read_csv(out / "sweep.csv")
    assert len(table) == 3 and set(table["status"]) == {"ok"}
    assert (out / "transducer_speed_rms_rad_s_vs_pendulum.alpha0_rad.png").stat().st_size > 1000
    assert "3 runs, 0 failed" in capsys.readouterr().out


def test_cli_rejects_an_unknown_parameter_before_starting(tmp_path):
    assert (
        main(["sweep", SCENARIO, "--vary", "pendulum.nope=1,2", "--out", str(tmp_path / "o")]) == 2
    )
    assert not (tmp_path / "o").exists()


def test_cli_names_vary_not_set_in_its_messages(tmp_path, capsys):
    for vary, expected in (
        ("nosuch.x=1,2", "--vary nosuch.x: unknown component 'nosuch'"),
        ("load.nope=1,2", "--vary load.nope: component 'load' has no parameter 'nope'"),
    ):
        assert (
            main(["sweep", "thesis_transient", "--vary", vary, "--out", str(tmp_path / "o")]) == 2
        )
        err = capsys.readouterr().err
        assert expected in err and "--set" not in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


# -- every point failed: exit 3, the rows and a count of the reasons ----------------------------


def test_cli_exits_3_when_every_point_failed(tmp_path, capsys):
    path = short_toml(tmp_path / "s.toml", 0.05, Path(SCENARIO))
    out = tmp_path / "out"
    code = main(
        [
            "sweep",
            str(path),
            "--vary",
            "pendulum.damping_Nms_per_rad=-1,-2,-3",
            "--vary",
            "pendulum.mass_kg=0,1",
            "--jobs",
            "1",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3, err
    assert "Traceback" not in err
    lines = err.splitlines()
    assert (
        lines[0].startswith("tpms-cosim: simulation failed: all 6 sweep points failed")
        and "sweep.csv" in lines[0]
    )
    counts = [
        int(line.split()[1]) for line in lines[1:]
    ]  # "tpms-cosim:   N point(s): reason", one per reason
    assert counts == [3, 3], err  # mass 0, and a negative damping (its values aside)
    reasons = "\n".join(lines[1:])
    assert "mass_kg must be > 0" in reasons and "damping_Nms_per_rad must be >= 0" in reasons
    table = pd.read_csv(out / "sweep.csv")  # the user's diagnosis: every row with its error
    assert (
        len(table) == 6
        and set(table["status"]) == {"failed"}
        and table["error"].str.len().min() > 10
    )
    assert sorted(p.name for p in out.iterdir()) == [".cosim-results.json", "sweep.csv"]  # no plot
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.toml"]  # no partial rows left


def test_failure_reasons_are_counted_numbers_aside():
    table = pd.DataFrame(
        {
            "status": ["failed", "ok", "failed", "inaccurate"],
            "error": [
                "ConfigError: x must be >= 0, got -1.0",
                "",
                "ConfigError: x must be >= 0, got -2.5",
                "InaccurateError: residual 7 %",
            ],
        }
    )
    assert sweep.failure_reasons(table) == [
        (2, "ConfigError: x must be >= 0, got -1.0"),
        (1, "InaccurateError: residual 7 %"),
    ]


# -- rows kept as they finish, --resume ------------------------------------------------------------


def test_resume_runs_only_the_missing_points(tmp_path, capsys):
    """A sweep killed after two points (the second row's line cut short by the kill):
    --resume keeps the finished row as it was (its wall time shows it was not run again),
    runs the others once, and the table equals a sweep run in one go."""
    path = short_toml(tmp_path / "s.toml", 0.05, Path(SCENARIO))
    out = tmp_path / "out"
    vary_args = ["--vary", "pendulum.alpha0_rad=0:3:4"]
    sc = scenarios.load(str(path))
    vary = sweep.parse_vary(["pendulum.alpha0_rad=0:3:4"])
    points = sweep.grid(vary)
    partial_file = sweep.partial_path(out)
    partial = sweep.PartialRows.start(
        partial_file, sweep.sweep_fingerprint(sc, vary, {}, None), resume=False
    )
    done = sweep.run_one(sc, points[1])
    partial.append({1: done})
    partial.append({3: sweep.run_one(sc, points[3])})
    partial.close()
    text = partial_file.read_text()
    partial_file.write_text(text[: len(text) - 40])  # killed while writing point 3's line
    before = partial_file.read_text()

    assert (
        main(["sweep", str(path), *vary_args, "--jobs", "1", "--out", str(out)]) == 2
    )  # not without --resume
    assert "add --resume" in capsys.readouterr().err and partial_file.read_text() == before
    assert main(["sweep", str(path), *vary_args, "--jobs", "1", "--out", str(out), "--resume"]) == 0
    assert "resuming" in capsys.readouterr().err
    table = pd.read_csv(out / "sweep.csv")
    assert list(table["pendulum.alpha0_rad"]) == [
        p["pendulum.alpha0_rad"] for p in points
    ]  # each once, grid order
    assert set(table["status"]) == {"ok"}
    assert table.loc[1, "wall_time_s"] == pytest.approx(
        done["wall_time_s"], rel=1e-12
    )  # kept, not run again
    assert not partial_file.exists()  # complete: the rows are in sweep.csv

    fresh = tmp_path / "fresh"
    assert main(["sweep", str(path), *vary_args, "--jobs", "1", "--out", str(fresh)]) == 0
    again = pd.read_csv(fresh / "sweep.csv")
    pd.testing.assert_frame_equal(
        table.drop(columns="wall_time_s"), again.drop(columns="wall_time_s")
    )


def test_rows_are_written_as_they_finish(tmp_path):
    """The partial file holds one line per finished point, in finishing order, each
    point once, and reads back to the same rows (a killed sweep keeps them)."""
    sc = short(0.05)
    vary = {"pendulum.damping_Nms_per_rad": [0.01, -1.0, 0.2]}
    partial = sweep.PartialRows.start(
        tmp_path / "o.partial.jsonl", sweep.sweep_fingerprint(sc, vary, {}, None), resume=False
    )
    table = sweep.run_sweep(sc, vary, jobs=1, progress=False, partial=partial)
    partial.close()
    lines = (tmp_path / "o.partial.jsonl").read_text().splitlines()
    assert len(lines) == 4 and json.loads(lines[0])["format"] == sweep.PARTIAL_FORMAT
    header, rows, _ = sweep.PartialRows._read(tmp_path / "o.partial.jsonl")
    assert sorted(rows) == [0, 1, 2]
    pd.testing.assert_frame_equal(pd.DataFrame([rows[i] for i in range(3)]), table)
    # resuming a complete partial runs nothing and gives the same table
    resumed = sweep.PartialRows.start(
        tmp_path / "o.partial.jsonl", sweep.sweep_fingerprint(sc, vary, {}, None), resume=True
    )
    pd.testing.assert_frame_equal(
        sweep.run_sweep(sc, vary, jobs=1, progress=False, partial=resumed), table
    )


# -- a worker killed mid-sweep ---------------------------------------------------------------------

KILLER_PY = '''
import os
from pathlib import Path

from cosim.block import Block, out, param


class Killer(Block):
    """Reports its grid point; the first attempt at point ``kill_at`` kills its worker
    process (os._exit) and leaves a marker file, so that Dask's retry runs it normally."""

    variables = (
        param("point", 0.0, "1", "grid point"),
        param("kill_at", -1.0, "1", "point that kills"),
        out("y", "1", "the grid point"),
    )
    text_parameters = {"marker": "file whose absence makes point kill_at kill its process"}

    def outputs(self):
        return {"y": self.params["point"] + 0.0}

    def advance(self, t, h):
        marker = Path(self.text["marker"])
        if float(self.params["point"]) == float(self.params["kill_at"]) and not marker.exists():
            marker.write_text(str(os.getpid()))
            os._exit(1)
'''


def test_a_worker_killed_mid_sweep_loses_no_rows_and_duplicates_none(tmp_path):
    (tmp_path / "killer.py").write_text(KILLER_PY)
    marker = tmp_path / "killed.pid"
    path = short_toml(
        tmp_path / "s.toml",
        0.05,
        Path(SCENARIO),
        **{
            "[components.pendulum]": f'[components.killer]\ntype = "killer.py:Killer"\n'
            f'parameters = {{ kill_at = 2.0, marker = "{marker}" }}\n\n[components.pendulum]'
        },
    )
    sc = scenarios.load(str(path))
    vary = {
        "killer.point": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
        "pendulum.damping_Nms_per_rad": [0.0, 0.05],
    }
    partial = sweep.PartialRows.start(
        tmp_path / "o.partial.jsonl", sweep.sweep_fingerprint(sc, vary, {}, None), resume=False
    )
    table = sweep.run_sweep(sc, vary, jobs=2, progress=False, partial=partial)
    partial.close()
    assert marker.exists() and int(marker.read_text()) != os.getpid()  # a worker process did die
    points = sweep.grid(vary)
    assert len(table) == len(points) and set(table["status"]) == {"ok"}, table["error"]
    assert [tuple(p.values()) for p in points] == list(
        zip(table["killer.point"], table["pendulum.damping_Nms_per_rad"])
    )
    lines = (tmp_path / "o.partial.jsonl").read_text().splitlines()[1:]
    assert sorted(json.loads(line)["point"] for line in lines) == list(
        range(len(points))
    )  # each exactly once
    for i in (
        0,
        4,
        5,
        11,
    ):  # the killed point (kill_at = 2) and others: the values of a run on its own
        alone = sweep.run_one(sc, points[i])
        for key, value in alone.items():
            if (
                key != "wall_time_s"
            ):  # sums of ledger terms may differ in their last bit between processes
                assert table.loc[i, key] == (
                    pytest.approx(value, rel=1e-12, abs=1e-300)
                    if isinstance(value, float)
                    else value
                ), (i, key)
