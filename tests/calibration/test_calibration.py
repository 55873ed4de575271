"""Calibration against the bench (cosim/calibration, docs/calibration.md).

* the shipped tables read through the one reader, with their source and floor;
* the hanging start of the half-sine conditions is the pendulum's equilibrium at rest;
* identifiability: the fit recovers a pivot radius it was given, from data the model made with it,
  from one table and from two tables fitted jointly on their own scenarios;
* the calibrated bench scenarios stay in the band docs/calibration.md states for both tables;
* user errors of ``tpms-cosim calibrate`` are one line, exit 2, nothing written.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim import scenario
from cosim.calibration import Dataset, FreeParameter, bench_table, calibrate, calibrate_tables
from cosim.calibration.data import hanging_alpha0_rad
from cosim.cli import main
from cosim.errors import ConfigError
from cosim.run import run_batch, value_origin
from cosim.uncertainty import estimated_parameters

pytestmark = pytest.mark.slow  # fits the bench calibration

ROOT = Path(__file__).resolve().parents[2]
SIMPLE = ROOT / "scenarios" / "bench_constant_simple.toml"
UNCALIBRATED = ROOT / "scenarios" / "bench_constant_simple_uncalibrated.toml"
HALF_SINE = ROOT / "scenarios" / "bench_halfsine_double.toml"
TRUE_RADIUS_M = 0.20  # the pivot radius the synthetic data is made with (the bench: 0.19 m)


def test_the_shipped_tables_cite_their_source_and_mark_the_floor():
    simple, double = bench_table("simple_constant_speed"), bench_table("double_halfsine")
    assert "Table 3.5" in simple.source and "Table 3.8" in double.source
    assert list(simple.frame["speed_rpm"]) == [30, 69.5, 105.5, 243, 366, 498, 629]
    # the 5.8-9.6 mV readings from 243 rpm on are upper bounds, the others values
    assert simple.censored() == [False, False, False, True, True, True, True]
    assert double.censored() == [False] * 4
    assert simple.regimes() == ["SV", "SV", "SR", "SR", "SR", "SR", "SR"]
    # ΔV is V_max - V_min as printed (to the table's rounding)
    frame = simple.frame
    assert np.allclose(frame.v_out_max_V - frame.v_out_min_V, frame.delta_v_out_V, atol=6e-5)


def test_the_half_sine_start_is_the_hanging_equilibrium():
    """With the disk held at each of Table 3.8's angles, the pendulum set by the table's
    condition does not move: alpha0 = -pi/2 - theta is hanging (equilibrium), whereas the
    old fixed alpha0 = -pi/2 is not at theta = pi/2."""
    sc = scenario.load(str(HALF_SINE))
    table = bench_table("double_halfsine")
    held = [{**c, "wheel.speed_rpm": 0.0} for c in table.conditions()]
    held.append({**held[1], "pendulum.alpha0_rad": -math.pi / 2})  # theta = pi/2, not hanging
    angles = ["pendulum.joint_angle_rad", "pendulum.beta_rad"]
    results = run_batch(sc, held, record=angles)
    swings = [float(np.ptp(r.series[angles].iloc[:2000].to_numpy(), axis=0).max()) for r in results]
    assert max(swings[:4]) < 1e-9, swings
    assert swings[4] > 0.5, swings  # released from horizontal: it swings
    assert hanging_alpha0_rad(math.pi) == pytest.approx(-1.5 * math.pi)


@pytest.fixture(scope="module")
def synthetic_table(tmp_path_factory):
    """Three SR rows of Table 3.5's conditions as the model gives them with TRUE_RADIUS_M,
    times fixed factors of +-5 % (measurement-like scatter).  SR rows: their swing is set by
    the geometry (amplitude ~ g / (Omega^2 (R - I/(m l)))), and their regime is robust; the
    SV -> SR switch near 69.5 rpm moves with the damping from one run to the next."""
    sc = scenario.load(str(UNCALIBRATED))  # no friction: the SR swings do not stick
    rpm = [105.5, 243.0, 366.0]
    results = run_batch(
        sc, [{"wheel.speed_rpm": v, "pendulum.pivot_radius_m": TRUE_RADIUS_M} for v in rpm]
    )
    scatter = [1.05, 0.95, 1.03]
    lines = ["drive_voltage_V,speed_rpm,v_out_max_V,v_out_min_V,delta_v_out_V,regime"]
    for v, r, k in zip(rpm, results, scatter):
        pp = r.metrics["generator_terminal_voltage_pp_V"] * k
        lines.append(f"0,{v},{pp / 2},{-pp / 2},{pp},{r.metrics['pendulum_regime']}")
    path = tmp_path_factory.mktemp("synthetic") / "synthetic.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_the_fit_recovers_a_radius_from_data_the_model_made(synthetic_table):
    table = bench_table(str(synthetic_table))
    assert table.name == "simple_constant_speed"  # read as Table 3.5's kind
    key = "pendulum.pivot_radius_m"
    free = [FreeParameter(key, 0.15, 0.25)]
    fit = calibrate(scenario.load(str(UNCALIBRATED)), table, free, grid_points=3, max_evaluations=8)
    low, high = fit.intervals[key]
    assert fit.values[key] == pytest.approx(TRUE_RADIUS_M, rel=0.03)
    assert low < TRUE_RADIUS_M < high and fit.pinned(key)
    assert fit.regime_mismatches == 0
    assert fit.rms_log_residual < 0.06  # the +-5 % scatter, not more


SECOND_DAMPING = "pendulum.second_damping_Nms_per_rad"  # the double pendulum's elbow only


@pytest.fixture(scope="module")
def synthetic_half_sine(tmp_path_factory):
    """Two rows of Table 3.8's conditions (theta = 0, pi) as the double bench under the
    half-sine drive gives them with TRUE_RADIUS_M and an elbow damping the simple pendulum
    does not have, times +-4 %."""
    sc = scenario.load(str(HALF_SINE))
    conditions = bench_table("double_halfsine").conditions()[::2]
    truth = {"pendulum.pivot_radius_m": TRUE_RADIUS_M, SECOND_DAMPING: 2e-6}
    results = run_batch(sc, [{**truth, **c} for c in conditions])
    lines = ["initial_disk_angle_rad,v_out_max_V,v_out_min_V,delta_v_out_V,v_out_rms_V"]
    for c, r, k in zip(conditions, results, [1.04, 0.96]):
        rms = r.metrics["generator_terminal_voltage_rms_V"] * k
        lines.append(f"{c['wheel.initial_angle_rad']},1,-1,2,{rms}")
    path = tmp_path_factory.mktemp("synthetic") / "half_sine.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_joint_fit_recovers_a_shared_radius_from_two_tables(synthetic_table, synthetic_half_sine):
    """Table 3.5's kind on the simple bench and Table 3.8's on the double bench share the
    pivot radius; the elbow damping (fixed) exists on the double only and is applied there."""
    key = "pendulum.pivot_radius_m"
    data = [
        Dataset(scenario.load(str(UNCALIBRATED)), bench_table(str(synthetic_table))),
        Dataset(scenario.load(str(HALF_SINE)), bench_table(str(synthetic_half_sine))),
    ]
    fit = calibrate_tables(
        data,
        [FreeParameter(key, 0.15, 0.25)],
        grid_points=3,
        max_evaluations=8,
        fixed={SECOND_DAMPING: 2e-6},
    )
    assert list(fit.rows["table"]) == ["simple_constant_speed"] * 3 + ["double_halfsine"] * 2
    low, high = fit.intervals[key]
    assert fit.values[key] == pytest.approx(TRUE_RADIUS_M, rel=0.03)
    assert low < TRUE_RADIUS_M < high and fit.pinned(key)
    assert fit.rms_log_residual < 0.06  # the +-5 % scatter, not more
    assert all(f"{d.table.source} on {d.scenario.name}" in fit.reference() for d in data)


# The band docs/calibration.md states for the calibrated bench scenarios (model / measured):
# Table 3.5's readings above its floor, and Table 3.8 (both fitted jointly).  The joint fit
# reaches 0.29-1.64 and 0.43-0.72: the targets (2x, 30 %) are not met at 30 rpm nor on
# Table 3.8.
BAND_TABLE_3_5 = (0.2, 2.0)
BAND_TABLE_3_8 = (0.45, 0.95)  # the calibration reaches 0.52-0.88 (docs/calibration.md)


def model_over_measured(path: Path, name: str) -> tuple[np.ndarray, list[bool], np.ndarray]:
    table = bench_table(name)
    results = run_batch(scenario.load(str(path)), table.conditions())
    model = np.array([r.metrics[table.metric] for r in results])
    measured = table.frame[table.measured].to_numpy()
    regimes = table.regimes() or []  # Table 3.8 gives none
    same = [r.metrics["pendulum_regime"] == g for r, g in zip(results, regimes)]
    return model / measured, same, model


def test_the_calibrated_bench_stays_in_the_stated_band():
    table = bench_table("simple_constant_speed")
    ratio, same_regime, model = model_over_measured(SIMPLE, "simple_constant_speed")
    censored = np.array(table.censored())
    assert all(same_regime), same_regime  # the measured regime at every speed
    assert np.all((BAND_TABLE_3_5[0] < ratio[~censored]) & (ratio[~censored] < BAND_TABLE_3_5[1]))
    assert np.all(model[censored] <= table.floor_V), model  # inside the acquisition floor
    ratio, _, _ = model_over_measured(HALF_SINE, "double_halfsine")
    print("Table 3.8 model / measured", ratio)
    assert np.all((BAND_TABLE_3_8[0] < ratio) & (ratio < BAND_TABLE_3_8[1])), ratio


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--data", "simple_constant_speed", "--free", "pendulum.damping"], "LOW:HIGH"),
        (
            ["--data", "simple_constant_speed", "--free", "pendulum.damping_Nms_per_rad=1:0"],
            "LOW < HIGH",
        ),
        (["--data", "table_3_9", "--free", "pendulum.damping_Nms_per_rad=0:1"], "table_3_9"),
        (["--data", "simple_constant_speed", "--free", "pendulum.nope=0:1"], "pendulum.nope"),
        (["--data", "simple_constant_speed", "--free", "wheel.speed_rpm=0:1"], "test condition"),
        (
            ["--data", "double_halfsine=", "--free", "pendulum.damping_Nms_per_rad=0:1"],
            "TABLE=SCENARIO",
        ),
        (
            [
                "--data",
                "double_halfsine=nowhere.toml",
                "--free",
                "pendulum.damping_Nms_per_rad=0:1",
            ],
            "nowhere.toml",
        ),
        (
            [
                *("--data", "simple_constant_speed", "--data", "simple_constant_speed"),
                *("--free", "pendulum.damping_Nms_per_rad=0:1"),
            ],
            "named twice",
        ),
        (
            [
                *("--data", "simple_constant_speed", "--free", f"{SECOND_DAMPING}=0:1"),
            ],
            SECOND_DAMPING,
        ),
    ],
)
def test_calibrate_refuses_bad_input_in_one_line(argv, expected, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["calibrate", str(SIMPLE), *argv, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and expected in err and len(err.splitlines()) == 1, err
    assert not out.exists()


def test_a_user_table_with_a_bad_cell_is_named(tmp_path):
    path = tmp_path / "mine.csv"
    path.write_text(
        "drive_voltage_V,speed_rpm,v_out_max_V,v_out_min_V,delta_v_out_V,regime\n"
        "0.5,30,0.05,-0.03,abc,SV\n"
    )
    with pytest.raises(ConfigError, match=r"mine.csv: row 2, delta_v_out_V = 'abc'"):
        bench_table(str(path))


def test_a_calibrated_value_shows_its_cal_source_and_is_sampled_by_uncertainty():
    sc = scenario.load(str(SIMPLE))
    system = sc.build()
    where = value_origin(
        system.components["pendulum"],
        sc.components["pendulum"],
        "bearing_friction_radius_m",
        False,
        "",
    )
    assert where.startswith("CAL ") and "Table 3.5" in where
    sampled = {p.key: p for p in estimated_parameters(system, sc)}
    low, high = (
        sampled["pendulum.bearing_friction_radius_m"].low,
        sampled["pendulum.bearing_friction_radius_m"].high,
    )
    assert low < sc.components["pendulum"]["parameters"]["bearing_friction_radius_m"] < high
