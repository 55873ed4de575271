"""Steady states (cosim.regime, cosim.steady): the settled part of a run found against signals
of known settling time, the bench measured at steady state, runs continued until settled (equal
to one straight run), sweeps carrying the flag, the up-and-down sweep carrying its state."""

import dataclasses
import json
import math

import numpy as np
import pandas as pd
import pytest

from cosim import regime, scenario, steady, sweep
from cosim.cli import main
from cosim.components.wheel.bench import RPM
from cosim.errors import ConfigError
from cosim.run import run

pytestmark = pytest.mark.slow  # steady-state sweeps up and down

BENCH = "scenarios/bench_constant_simple_uncalibrated.toml"  # the machinery, not the fit
VOLTAGE = "generator.terminal_voltage_V"


@pytest.fixture(scope="module")
def bench():
    return scenario.load(BENCH)


@pytest.fixture(scope="module")
def at_629(bench):
    return run(bench, {"wheel.speed_rpm": 629.0})


# -- synthetic signals of known settling time ----------------------------------------------------
PERIOD, A, B, TAU = 1.0, 0.03, 3.0, 2.0  # forcing period [s], final and initial amplitude [V], [s]


def decaying(duration_s=40.0, h=1e-3):
    """v = (A + B exp(-t / tau)) sin(2 pi t / T) with the disk turning once per T."""
    t = np.arange(0.0, duration_s + h / 2, h)
    omega = 2 * np.pi / PERIOD
    v = (A + B * np.exp(-t / TAU)) * np.sin(omega * t)
    return pd.DataFrame({"pendulum.wheel_angle_rad": omega * t, VOLTAGE: v}, index=t)


def known_settling_time(tolerance):
    """The period's peak-to-peak is 2 A + 2 B exp(-t_mid / tau) (its extremes a quarter period
    either side of its middle); the rule's band on it is tolerance x A (the final magnitude):
    the excess 2 B exp(-t / tau) falls below it at t* = tau ln(2 B / (tolerance A))."""
    return TAU * math.log(2 * B / (tolerance * A))


def decimated(series, every):
    """The rows every ``every`` steps with the min/max envelopes of their intervals, as a
    recording keeps them."""
    keep = np.r_[0, np.arange(every, len(series), every)]
    groups = np.searchsorted(keep, np.arange(len(series)), side="left")
    low, high = series.groupby(groups).min(), series.groupby(groups).max()
    rows = series.iloc[keep]
    return rows, low.set_axis(rows.index), high.set_axis(rows.index)


@pytest.mark.parametrize("tolerance", [0.02, 0.05, 0.1])
def test_an_exponential_decay_settles_where_its_closed_form_says(tolerance):
    signal = decaying()
    found = regime.settling(signal, signal, signal, {"settle_tolerance": tolerance})
    assert found.settled and found.note == ""
    assert found.settling_time_s == pytest.approx(known_settling_time(tolerance), abs=PERIOD)
    assert found.period_s == pytest.approx(PERIOD, rel=1e-6)


def test_a_decimated_recording_settles_alike_through_its_envelopes():
    """50 rows per period, each with the extremes of its interval: the per-period peak-to-peak
    is the full-rate one, the settling time the same within a period."""
    rows, low, high = decimated(decaying(), 20)
    found = regime.settling(rows, low, high, {})
    assert found.settled
    assert found.settling_time_s == pytest.approx(known_settling_time(0.05), abs=PERIOD)


def test_a_period_doubled_response_settles_on_periods_of_two_turns():
    """v = sin(W t) + 0.3 sin(W t / 2): its turns alternate (the subharmonic's sign flips),
    every second turn repeats; with a decay on top it settles where the decay's closed form
    says (the half-amplitude subharmonic widens the peak-to-peak band's reference only)."""
    t = np.arange(0.0, 60.0, 1e-3)
    omega = 2 * np.pi / PERIOD
    v = (A + B * np.exp(-t / TAU)) * np.sin(omega * t) + 0.3 * A * np.sin(omega * t / 2)
    signal = pd.DataFrame({"pendulum.wheel_angle_rad": omega * t, VOLTAGE: v}, index=t)
    found = regime.settling(signal, signal, signal, {})
    assert found.settled and found.turns == 2
    magnitude = np.abs(v[t > 40]).max()  # the rule's scale: the final largest |v|
    expected = TAU * math.log(2 * B / (0.05 * magnitude))
    assert found.settling_time_s == pytest.approx(expected, abs=2 * PERIOD)


def test_too_coarse_a_recording_is_not_judged():
    rows, low, high = decimated(decaying(), 100)  # 10 rows per period
    found = regime.settling(rows, low, high, {})
    assert not found.settled and "record finer" in found.note


def test_a_beating_response_never_settles_and_says_so():
    t = np.arange(0.0, 40.0, 1e-3)
    v = np.sin(2 * np.pi * t) * (1 + 0.5 * np.sin(2 * np.pi * t / 7.3))
    signal = pd.DataFrame({"pendulum.wheel_angle_rad": 2 * np.pi * t, VOLTAGE: v}, index=t)
    figures = regime.window_metrics(signal, signal, signal, {"start_s": 1.0})
    assert figures["settled"] is False and figures["settling_time_s"] is None
    assert "still changes by more than 0.05 over the last 10" in figures["steady_state_note"]
    assert figures["generator_terminal_voltage_pp_V"] == pytest.approx(np.ptp(v[t >= 1.0]))
    assert "never settled" in regime.unsettled_warning(figures)
    short = regime.settling(signal.loc[:5.5], signal, signal, {})
    assert not short.settled and "turned 5 whole times" in short.note


# -- the bench at steady state -------------------------------------------------------------------
def test_629_rpm_is_measured_after_its_start_up_transient(at_629):
    """The free radial mode excited at start-up decays over ~13 s: the fixed window from 6 s
    saw 0.30 V peak-to-peak, the settled cycles about 0.03 V.  (The decay time is 2 I_A / c:
    it was ~9.5 s before the bench's shaft line and tip position raised I_A by 38 %.)"""
    m, v = at_629.metrics, at_629.series[VOLTAGE]
    assert np.ptp(v.loc[6.0:]) > 0.25  # what the fixed window reported
    assert m["settled"] and m["pendulum_regime"] == "SR"
    assert 11.0 < m["settling_time_s"] < 14.5
    assert m["generator_terminal_voltage_pp_V"] < 0.05
    assert m["generator_terminal_voltage_pp_V"] == pytest.approx(
        np.ptp(v.loc[m["settling_time_s"] :])
    )
    last_second = np.ptp(v.loc[v.index[-1] - 1.0 :])
    assert m["generator_terminal_voltage_pp_V"] == pytest.approx(last_second, rel=0.1)
    assert m["startup_generator_terminal_voltage_pp_V"] == pytest.approx(
        np.ptp(v.loc[: m["settling_time_s"]])
    )
    assert m["forcing_period_s"] == pytest.approx(60 / 629, rel=1e-3)
    assert m["settled_periods"] >= 10


def test_the_settled_power_is_the_mean_of_voltage_times_current(at_629):
    part = at_629.series.loc[at_629.metrics["settling_time_s"] :]
    power = part[VOLTAGE] * part["generator.terminal_current_A"]
    t = part.index.to_numpy()
    expected = np.trapezoid(power, t) / (t[-1] - t[0])
    assert at_629.metrics["settled_harvested_power_W"] == pytest.approx(expected, rel=1e-9)
    assert expected == pytest.approx(part[VOLTAGE].pow(2).mean() / 59.0, rel=2e-2)  # V^2 / R


def test_a_continued_run_is_one_straight_run(bench):
    """25 rpm has not settled in 12 s (five turns): continued 12 + 12 + 24 s from its final
    states, it equals a 48 s run, ledger and all."""
    continued = run(bench, {"wheel.speed_rpm": 25.0})
    assert continued.series.index[-1] == pytest.approx(48.0)
    assert continued.steps == 48_000 and continued.metrics["settled"]
    straight = run(dataclasses.replace(bench, duration_s=48.0), {"wheel.speed_rpm": 25.0})
    assert not straight.series.index.duplicated().any()
    pd.testing.assert_frame_equal(continued.series, straight.series, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        continued.ledger["energy_J"], straight.ledger["energy_J"], rtol=1e-9, atol=1e-15
    )
    for key in ("harvested_electrical_J", "settling_time_s", "generator_terminal_voltage_pp_V"):
        assert continued.metrics[key] == pytest.approx(straight.metrics[key], rel=1e-9)
    assert abs(continued.balance.relative_residual) < 1e-3


def test_a_run_that_never_settles_says_so_in_a_warning_and_the_summary(tmp_path, capsys):
    """75 rpm is aperiodic (AP): continued to 24 s it is still not settled."""
    out = tmp_path / "ap"
    code = main(
        [
            "run",
            BENCH,
            "--set",
            "wheel.speed_rpm=75",
            "--until-settled",
            "24",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    assert "WARNING: the run never settled" in capsys.readouterr().err
    figures = json.loads((out / "summary.json").read_text())["metrics"]
    assert figures["settled"] is False and figures["settling_time_s"] is None
    assert figures["pendulum_regime"] == "AP" and figures["steady_state_note"]
    assert json.loads((out / "summary.json").read_text())["simulated_time_s"] == 24.0


def test_sweep_rows_carry_the_settled_flag_and_time(bench):
    short = dataclasses.replace(bench, analysis={**bench.analysis, "until_settled_max_s": 24.0})
    settled = sweep.run_one(short, {"wheel.speed_rpm": 629.0})
    assert settled["settled"] is True and settled["settling_time_s"] == pytest.approx(12.9, abs=0.4)
    assert settled["startup_generator_terminal_voltage_pp_V"] > 2.0
    unsettled = sweep.run_one(short, {"wheel.speed_rpm": 75.0})
    assert unsettled["settled"] is False and math.isnan(unsettled["settling_time_s"])


def test_analysis_keys_are_checked(tmp_path, bench):
    path = tmp_path / "s.toml"
    path.write_text(open(BENCH).read().replace("settle_periods = 10", "settle_periods = 2.5"))
    with pytest.raises(ConfigError, match="settle_periods must be a whole number"):
        scenario.load(str(path))
    windowed = dataclasses.replace(bench, analysis={**bench.analysis, "end_s": 10.0})
    with pytest.raises(ConfigError, match="end_s"):
        run(windowed, {"wheel.speed_rpm": 25.0})


# -- the up-and-down sweep -----------------------------------------------------------------------
def test_the_down_sweep_starts_from_the_up_sweeps_last_state(bench):
    kept = {}
    table = steady.sweep(
        bench, [150.0, 300.0], keep=lambda d, i, result: kept.__setitem__((d, i), result)
    )
    assert list(zip(table["direction"], table["wheel.speed_rpm"])) == [
        ("up", 150.0),
        ("up", 300.0),
        ("down", 150.0),
    ]
    up_last, down_first = kept[("up", 1)].series, kept[("down", 2)].series
    assert down_first.index[0] == up_last.index[-1] == table["start_s"].iloc[2]
    pendulum = [c for c in up_last.columns if c.startswith("pendulum.")]
    pd.testing.assert_series_equal(
        down_first[pendulum].iloc[0], up_last[pendulum].iloc[-1], check_names=False
    )
    for (_, index), result in kept.items():
        speed = result.series["wheel.wheel_speed_rad_s"].iloc[-1]
        assert speed == pytest.approx(table["wheel.speed_rpm"].iloc[index] * RPM, rel=1e-6)
    assert table["settled"].all()
    up, down = table.iloc[0], table.iloc[2]  # one branch at 150 rpm: the same steady state
    for key in ("pendulum_alpha_amplitude_rad", "settled_harvested_power_W"):
        assert down[key] == pytest.approx(up[key], rel=0.02), key


def test_a_parameter_the_state_does_not_hold_is_refused():
    with pytest.raises(ConfigError, match="keeps no parameter"):
        steady.with_parameter({"wheel": (0.0, {}, {}, {"speed_rpm": 1.0})}, "wheel.nope", 2.0)


def test_the_steady_state_command_writes_its_table_and_plot(tmp_path, capsys):
    out = tmp_path / "steady"
    args = ["steady-state", BENCH, "--vary", "wheel.speed_rpm=150,300", "--out", str(out)]
    assert main(args) == 0
    table = pd.read_csv(out / "steady_state.csv")
    assert list(table["direction"]) == ["up", "up", "down"]
    assert table["settled"].all() and (table["pendulum_alpha_amplitude_rad"] > 0).all()
    assert b"cosim" in (out / "steady_state.png").read_bytes()[:4096]
    assert "WARNING" not in capsys.readouterr().err
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main([*args[:-1], str(foreign)]) == 2
    assert "not a cosim results folder" in capsys.readouterr().err


def test_the_report_says_whether_and_when_the_run_settled():
    from cosim.budget.html import _steady_state

    settled = {
        "settled": True,
        "settling_time_s": 9.529,
        "settled_periods": 25,
        "forcing_period_s": 0.0954,
        "startup_generator_terminal_voltage_pp_V": 2.66,
    }
    text = "".join(_steady_state(settled))
    assert "Settled from 9.529 s on (25 settled forcing periods of 95.4 ms)" in text
    assert "2.66 V peak to peak" in text
    unsettled = "".join(_steady_state({"settled": False, "steady_state_note": "aperiodic"}))
    assert "WARNING: the run did not settle" in unsettled and "aperiodic" in unsettled
    assert _steady_state({"harvested_electrical_J": 1.0}) == []  # no [analysis]: nothing said
