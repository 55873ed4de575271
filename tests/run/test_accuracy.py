"""The accuracy guard: a run whose own checks say it is inaccurate says so, and exit 0 means
the numbers can be trusted (the cases of the trustworthy-runs issue)."""

from __future__ import annotations

import dataclasses
import json
import math

import pandas as pd
import pytest
from conftest import DEFAULT_TOML

from cosim import scenario
from cosim.accuracy import FAIL_RELATIVE_RESIDUAL, WARN_RELATIVE_RESIDUAL
from cosim.cli import main
from cosim.components.pendulum.simple import SimplePendulum
from cosim.run import run

DEFAULT = "scenarios/thesis_transient.toml"


def cli(capsys, tmp_path, *args):
    code = main(["run", DEFAULT, "--out", str(tmp_path / "out"), *args])
    return code, capsys.readouterr().err


def test_a_diverging_coarse_run_fails_instead_of_reporting_kilojoules(tmp_path, capsys):
    """--step 0.02 with 20 ms pendulum sub-steps at 400 km/h: it reported 6.8 kJ and exit 0."""
    code, err = cli(
        capsys,
        tmp_path,
        "--duration",
        "3",
        "--step",
        "0.02",
        "--set",
        "pendulum.max_substep_s=0.02",
        "--set",
        "wheel.cruise_speed_kmh=400",
        "--set",
        "wheel.accel_rate_per_s=5",
    )
    assert (
        code == 3
        and "INACCURATE, results not written" in err
        and len(err.strip().splitlines()) == 1
    )
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_weak_jacobi_coupling_fails_and_can_be_accepted(tmp_path, capsys):
    args = (
        "--duration",
        "5",
        "--algorithm",
        "jacobi",
        "--step",
        "0.01",
        "--set",
        "wheel.cruise_speed_kmh=150",
    )
    code, err = cli(capsys, tmp_path, *args)
    assert code == 3 and "energy residual" in err
    code, err = cli(capsys, tmp_path, *args, "--accept-inaccurate")
    assert code == 0 and "WARNING" in err and "INACCURATE (accepted)" in err
    accuracy = json.loads((tmp_path / "out" / "summary.json").read_text())["accuracy"]
    assert (
        accuracy["status"] == "fail" and abs(accuracy["relative_residual"]) > FAIL_RELATIVE_RESIDUAL
    )


@pytest.mark.slow
def test_a_coarse_step_warns_from_its_error_estimate_once_saying_by_how_much(tmp_path, capsys):
    """400 km/h at the default 1 ms step: the figures are ~2 % off (the harvest converges to
    6.02 mJ: 6.22 at 2 ms, 6.14 at 1 ms, 6.09 at 0.5, 6.06 at 0.25, 6.04 at 0.125, 6.03 at
    0.0625 ms) while the ledger closes to 0.25 %.  Over 2, 1, 0.5 ms the harvest converges
    at order 0.42, below half the coupling's: the checked estimate says it is not reliable,
    once, with the remedy."""
    code, err = cli(capsys, tmp_path, "--duration", "8", "--set", "wheel.cruise_speed_kmh=400")
    assert code == 0
    warnings = [line for line in err.splitlines() if "WARNING" in line]
    assert len(warnings) == 1
    assert "error estimate NOT RELIABLE: harvested_electrical_J is 0.00622" in warnings[0]
    assert "the tolerance 0.01; try a step of 0.00025 s or smaller" in warnings[0]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    accuracy, found = summary["accuracy"], summary["error_estimate"]
    assert accuracy["status"] == "warn" and accuracy["error_estimate"] == found
    assert math.isnan(found["relative_error"]) and found["coarse_step_s"] == 2e-3
    assert found["check_step_s"] == 5e-4
    harvest = summary["metrics"]["harvested_electrical_J"]
    assert (harvest - 6.02e-3) / 6.02e-3 > 0.01  # the warning is right: off by more than 1 %
    assert (
        abs(accuracy["relative_residual"]) < WARN_RELATIVE_RESIDUAL
    )  # the ledger alone would not have told
    # the pendulum's unresolved-mode figure is kept, no longer a warning of its own
    assert accuracy["step_checks"][0]["component"] == "pendulum"


@pytest.mark.slow
def test_the_default_run_is_accurate_and_its_check_is_the_closed_form(tmp_path, capsys):
    code, err = cli(capsys, tmp_path)
    assert code == 0 and "WARNING" not in err
    accuracy = json.loads((tmp_path / "out" / "summary.json").read_text())["accuracy"]
    assert (
        accuracy["status"] == "ok" and abs(accuracy["relative_residual"]) < WARN_RELATIVE_RESIDUAL
    )
    # simple pendulum with its rotor J at wheel speed W, rim axis down:
    # (m r^2 + J) w^2 = m r (R W^2 + g)
    block = scenario.load(DEFAULT).build().components["pendulum"]
    block.set_inputs({"shaft_inertia_kgm2": 1.18e-7})
    block.initialize()
    p = {k: float(v) for k, v in block.params.items()}
    for speed in (0.0, 43.8, 350.0):
        m, r, big_r, g = p["mass_kg"], p["length_m"], p["pivot_radius_m"], p["gravity_m_s2"]
        expected = math.sqrt(m * r * (big_r * speed**2 + g) / (m * r * r + 1.18e-7))
        assert block.fastest_mode_rad_s(speed) == pytest.approx(expected, rel=1e-6)
    assert isinstance(block, SimplePendulum)


def simple_pendulum_mode_rad_s(block, speed):
    """(m r^2 + J) w^2 = m r (R W^2 + g): the simple pendulum with its rotor J at wheel
    speed W, rim axis down."""
    p = {k: float(v) for k, v in block.params.items()}
    m, r, big_r, g = p["mass_kg"], p["length_m"], p["pivot_radius_m"], p["gravity_m_s2"]
    inertia = float(block.inputs["shaft_inertia_kgm2"])
    return math.sqrt(m * r * (big_r * speed**2 + g) / (m * r * r + inertia))


def test_the_kept_fastest_mode_follows_every_change_of_parameters_inputs_and_speed():
    """The mode is kept per class and values (a run's fixed cost): a changed parameter,
    input or speed is never answered with a kept one, back and forth."""
    block = scenario.load(DEFAULT).build().components["pendulum"]
    block.initialize()
    changes = [
        ({}, {"shaft_inertia_kgm2": 1.18e-7}),
        ({"length_m": 0.02}, {}),
        ({"mass_kg": 0.02}, {}),
        ({}, {"shaft_inertia_kgm2": 3e-7}),
        ({"length_m": 0.011, "mass_kg": 0.0105}, {"shaft_inertia_kgm2": 1.18e-7}),
    ]
    for parameters, inputs in changes * 2:
        block.set_parameters(parameters)
        block.set_inputs(inputs)
        for speed in (43.8, 350.0, 43.8):
            expected = simple_pendulum_mode_rad_s(block, speed)
            assert block.fastest_mode_rad_s(speed) == pytest.approx(expected, rel=1e-6)


def test_runs_in_one_process_check_their_own_pendulum_not_a_kept_one():
    """A parameter changed between two runs of one structure in one process: each run's step
    check is its own pendulum's closed-form mode at its own largest wheel speed."""
    default = scenario.load(DEFAULT)
    short = dataclasses.replace(default, duration_s=0.05)
    for length in (0.0125, 0.02, 0.0125):
        result = run(short, {"pendulum.length_m": length}, engine="compiled")
        block = result.system.components["pendulum"]
        assert float(block.params["length_m"]) == length
        low, high = result.recording.statistics.loc["pendulum.wheel_speed_rad_s", ["min", "max"]]
        mode = simple_pendulum_mode_rad_s(block, max(abs(low), abs(high)))
        (check,) = result.step_checks
        assert check["period_s"] == pytest.approx(2 * math.pi / mode, rel=1e-6)


def test_a_budget_with_an_inaccurate_phase_fails_unless_accepted(tmp_path, capsys):
    text = DEFAULT_TOML.replace('algorithm = "gauss-seidel"', 'algorithm = "jacobi"')
    text = text.replace("macro_step_s = 1e-3", "macro_step_s = 1e-2")
    text = text.replace(
        "damping_Nms_per_rad = 0.0 }", "damping_Nms_per_rad = 0.0, max_substep_s = 0.01 }"
    )
    assert (
        "jacobi" in text and "1e-2" in text and "max_substep_s = 0.01" in text
    )  # residual -10.7 % over US06
    (tmp_path / "coarse.toml").write_text(text)
    args = [
        "budget",
        str(tmp_path / "coarse.toml"),
        "--profile",
        "us06",
        "--out",
        str(tmp_path / "b"),
    ]
    assert main(args) == 3
    err = capsys.readouterr().err.strip()
    assert "budget phase 0 (us06) is INACCURATE" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "b").exists()
    assert main([*args, "--accept-inaccurate"]) == 0
    assert "WARNING: budget phase 0 (us06)" in capsys.readouterr().err
    phases = pd.read_csv(tmp_path / "b" / "phases.csv")
    # the one phase fails, and by its ledger's residual (the step check only warns)
    assert list(phases["accuracy"]) == ["fail"] and list(phases["residual_status"]) == ["fail"]


CHAIN = "scenarios/chain_bridge_supercap_tpms.toml"


@pytest.mark.slow
@pytest.mark.parametrize("rated_V, warns", [(5.5, False), (2.45, True)])
def test_a_supercapacitor_above_its_rated_voltage_is_a_warning(tmp_path, capsys, rated_V, warns):
    """The chain's store starts at 2.5 V: rated 2.45 V, the run says it left the rating (exit
    0, a warning naming the part and both voltages, in summary.json too); rated 5.5 V, not."""
    from cosim.run import run

    sc = scenario.load(CHAIN)
    result = run(dataclasses.replace(sc, duration_s=0.2), {"storage.rated_voltage_V": rated_V})
    highest = float(result.recording.statistics.loc["storage.voltage_V", "max"])
    assert highest == pytest.approx(2.5, abs=1e-3)
    assert bool(result.ratings) is warns
    if warns:
        assert result.accuracy.status == "warn"
        assert f"storage: charged to {highest:.3g} V, above its rated 2.45 V" in result.ratings[0]
    args = ["run", CHAIN, "--duration", "0.2", "--set", f"storage.rated_voltage_V={rated_V}"]
    assert main([*args, "--out", str(tmp_path / "o")]) == 0
    messages = json.loads((tmp_path / "o" / "summary.json").read_text())["accuracy"]["messages"]
    assert any("above its rated" in m for m in messages) is warns
    assert ("above its rated" in capsys.readouterr().err) is warns
