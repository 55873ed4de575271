"""Sweeps on Dask: grid, rows (failed runs included), local and existing clusters, the CLI."""
import numpy as np
import pandas as pd
import pytest

from cosim import scenario, sweep
from cosim.cli import main
from cosim.errors import ConfigError

SCENARIO = "scenarios/thesis_transient_simple.toml"


def short(duration=0.2):
    sc = scenario.load(SCENARIO)
    sc.duration_s = duration
    return sc


def test_ranges_and_lists_are_parsed():
    vary = sweep.parse_vary(["wheel.speed_rpm=25:630:60", "pendulum.damping_Nms_per_rad=0.01,0.5"])
    assert len(vary["wheel.speed_rpm"]) == 60
    assert vary["wheel.speed_rpm"][0] == 25 and vary["wheel.speed_rpm"][-1] == 630
    assert np.allclose(np.diff(vary["wheel.speed_rpm"]), 605 / 59)
    assert vary["pendulum.damping_Nms_per_rad"] == [0.01, 0.5]


@pytest.mark.parametrize("item", ["speed=1,2", "wheel.speed_rpm=1:2", "wheel.speed_rpm=1:2:2.5", "wheel.speed_rpm=a",
                                  "wheel.speed_rpm=1,nan"])
def test_bad_vary_is_a_config_error(item):
    with pytest.raises(ConfigError):
        sweep.parse_vary([item])


def test_grid_is_the_cartesian_product():
    points = sweep.grid({"a.x": [1.0, 2.0, 3.0], "b.y": [10.0, 20.0]})
    assert len(points) == 6
    assert {(p["a.x"], p["b.y"]) for p in points} == {(a, b) for a in (1.0, 2.0, 3.0) for b in (10.0, 20.0)}


def test_a_failed_run_is_a_row_with_its_error():
    row = sweep.run_one(short(), {"pendulum.damping_Nms_per_rad": -1.0})
    assert row["status"] == "failed" and "damping_Nms_per_rad must be >= 0" in row["error"]
    good = sweep.run_one(short(), {"pendulum.damping_Nms_per_rad": 0.05})
    assert good["status"] == "ok" and good["transducer_speed_rms_rad_s"] > 0
    assert good["residual_J"] == pytest.approx(good["input_J"] - good["losses_J"] - good["stored_change_J"]
                                               - good["delivered_J"])


def test_sweep_on_a_local_cluster_matches_single_runs():
    vary = {"pendulum.damping_Nms_per_rad": [0.01, -1.0, 0.2]}
    table = sweep.run_sweep(short(), vary, jobs=2, progress=False)
    assert list(table["pendulum.damping_Nms_per_rad"]) == [0.01, -1.0, 0.2]
    assert list(table["status"]) == ["ok", "failed", "ok"]
    alone = sweep.run_one(short(), {"pendulum.damping_Nms_per_rad": 0.2})
    assert table.loc[2, "transducer_speed_rms_rad_s"] == alone["transducer_speed_rms_rad_s"]


def test_sweep_on_an_existing_scheduler():
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster:
        table = sweep.run_sweep(short(), {"pendulum.alpha0_rad": [0.0, 1.0]}, scheduler=cluster.scheduler_address,
                                progress=False)
        assert cluster.scheduler_address  # the cluster outlives the sweep's client
    assert list(table["status"]) == ["ok", "ok"]


def test_cli_writes_the_table_and_the_plot(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(open(SCENARIO).read().replace("duration_s = 20.0", "duration_s = 0.2"))
    out = tmp_path / "out"
    code = main(["sweep", str(path), "--vary", "pendulum.alpha0_rad=0:3:3", "--set", "pendulum.damping_Nms_per_rad=0.05",
                 "--jobs", "1", "--out", str(out)])
    assert code == 0
    table = pd.read_csv(out / "sweep.csv")
    assert len(table) == 3 and set(table["status"]) == {"ok"}
    assert (out / "transducer_speed_rms_rad_s_vs_pendulum.alpha0_rad.png").stat().st_size > 1000
    assert "3 runs, 0 failed" in capsys.readouterr().out


def test_cli_rejects_an_unknown_parameter_before_starting(tmp_path):
    assert main(["sweep", SCENARIO, "--vary", "pendulum.nope=1,2", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()
