"""The test bench: speed loop design, bench drive, regime classification."""

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from cosim import regime, scenario
from cosim.components.wheel import speed_loop
from cosim.components.wheel.bench import RPM, BenchDrive
from cosim.errors import ConfigError
from cosim.run import run

J, B, LAG, WC = 0.09, 0.01, 0.01, 20.0


def open_loop(w):
    """Hand-written L(jw) = C(jw) P(jw) of the PI loop on the motor + disk."""
    s = 1j * w
    kp, ti = J * WC, 4 / WC
    return kp * (1 + 1 / (ti * s)) / ((J * s + B) * (LAG * s + 1))


def test_speed_loop_margins_and_bandwidth_match_the_hand_computation():
    loop = speed_loop.design(J, B, LAG, WC)
    crossover = brentq(lambda w: abs(open_loop(w)) - 1, 1, 1e3)
    assert loop.crossover_rad_s == pytest.approx(crossover, rel=1e-4)
    assert loop.phase_margin_deg == pytest.approx(
        180 + np.degrees(np.angle(open_loop(crossover))), abs=0.05
    )
    assert loop.gain_margin == np.inf  # the phase never reaches -180 deg
    bandwidth = brentq(
        lambda w: abs(open_loop(w) / (1 + open_loop(w))) - 1 / np.sqrt(2), crossover, 1e3
    )
    assert loop.bandwidth_rad_s == pytest.approx(
        bandwidth, rel=5e-3
    )  # control.bandwidth is grid-limited


def continuous_loop(command, t_end):
    """Plant and PI integrated as one ODE (solve_ivp): states theta, w, tau, integral of the
    error."""
    kp, ki = J * WC, J * WC * WC / 4

    def rhs(t, y):
        theta, w, tau, integral = y
        error = command(t) - w
        return [w, (tau - B * w) / J, (kp * error + ki * integral - tau) / LAG, error]

    return solve_ivp(
        rhs, (0, t_end), [0, 0, 0, 0], rtol=1e-9, atol=1e-12, dense_output=True, max_step=1e-2
    )


def drive(**params):
    d = BenchDrive(
        "wheel",
        {
            "disk_inertia_kgm2": J,
            "friction_Nms_per_rad": B,
            "drive_lag_s": LAG,
            "crossover_rad_s": WC,
            **params,
        },
    )
    d.initialize(0.0)
    return d


def run_drive(d, h, n):
    rows = []
    for _ in range(n):
        d.do_step(d.time, h)
        rows.append({k: float(v) for k, v in d.get_outputs().items()} | {"t": d.time})
    return pd.DataFrame(rows)


def test_discrete_loop_follows_the_continuous_design_on_the_half_sine():
    d = drive(speed_rpm=418.0, half_sine_s=3.0)
    out = run_drive(d, 1e-2, 500)
    reference = continuous_loop(d.command, 5.0)
    peak = 418 * RPM
    assert np.max(np.abs(out["wheel_speed_rad_s"] - reference.sol(out["t"])[1])) < 2e-3 * peak
    assert (
        out["speed_command_rpm"].iloc[-1] == 0
        and abs(out["wheel_speed_rad_s"].iloc[-1]) < 1e-6 * peak
    )


def test_bench_drive_outputs_are_consistent_kinematics():
    d = drive(speed_rpm=100.0, initial_angle_rad=1.0)
    out = run_drive(d, 1e-3, 3000)
    t, theta, w, acc = (
        out[c].to_numpy()
        for c in ("t", "wheel_angle_rad", "wheel_speed_rad_s", "wheel_accel_rad_s2")
    )
    assert theta[-1] - 1.0 == pytest.approx(np.trapezoid(np.r_[0, w], np.r_[0, t]), rel=1e-4)
    assert np.gradient(w, t)[100:-1] == pytest.approx(acc[100:-1], abs=0.05)
    assert w[-1] == pytest.approx(100 * RPM, rel=1e-6)  # integral action: no steady-state error
    assert not out[["hub_accel_x_m_s2", "hub_accel_y_m_s2"]].to_numpy().any()


def test_bench_drive_rejects_a_step_off_the_control_period():
    d = drive(control_period_s=1e-3)
    with pytest.raises(ConfigError, match="multiple"):
        d.do_step(0.0, 1.5e-3)


# -- regimes ---------------------------------------------------------------------------------
def synthetic(kind, turns=4, n=4000):
    theta = np.linspace(0, 2 * np.pi * turns, n)
    wobble = 0.3 * np.sin(7 * theta)
    if kind == "SV":
        return -theta - np.pi / 2 + wobble, theta
    if kind == "SR":
        return wobble, theta
    return np.where(
        theta < np.pi * turns, -theta, -np.pi * turns
    ) + wobble, theta  # hangs, then turns with it


@pytest.mark.parametrize("kind, slip", [("SV", 1.0), ("SR", 0.0), ("AP", 0.5)])
def test_regime_of_synthetic_motions(kind, slip):
    found = regime.classify(*synthetic(kind))
    assert found["pendulum_regime"] == kind
    assert found["pendulum_slip_ratio"] == pytest.approx(slip, abs=0.02)


@pytest.fixture(scope="module")
def bench_simple():
    sc = scenario.load("scenarios/bench_constant_simple.toml")
    sc.duration_s, sc.analysis = 3.0, {"start_s": 1.5}
    return sc


@pytest.mark.parametrize("rpm, expected", [(35.0, "SV"), (300.0, "SR")])
def test_simulated_bench_regimes(bench_simple, rpm, expected):
    result = run(bench_simple, {"wheel.speed_rpm": rpm})
    assert result.metrics["pendulum_regime"] == expected
    window = result.series.loc[1.5:, "generator.terminal_voltage_V"]
    assert result.metrics["generator_terminal_voltage_pp_V"] == pytest.approx(
        window.max() - window.min()
    )


def test_analysis_table_is_validated(tmp_path):
    text = open("scenarios/bench_constant_simple_uncalibrated.toml").read()
    for bad, message in (
        ("start_s = 6.0\nstop_s = 2.0", "unknown key"),
        ("start_s = -1.0", "start_s"),
        ("start_s = 6.0\nend_s = 3.0", "below end_s"),
    ):
        path = tmp_path / "s.toml"
        path.write_text(text.replace("start_s = 6.0", bad))
        with pytest.raises(ConfigError, match=message):
            scenario.load(str(path))
