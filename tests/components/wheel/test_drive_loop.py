"""The drive loop and the profile wheel: design figures against closed-form frequency
analysis, responses against closed forms and independent linear simulation, and the
wheel's kinematic consistency, state rollback, metrics and command-line use."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize
import scipy.signal

from cosim import scenario as scenarios
from cosim.cli import main
from cosim.components.wheel.drive_loop import DriverSpec, Vehicle, design, simulate
from cosim.components.wheel.profile import ProfileDrive
from cosim.components.wheel.vehicle import AnalyticVehicleDrive
from cosim.errors import ConfigError

KMH = 3.6
FRICTIONLESS = Vehicle(
    drag_coefficient=0.0, rolling_resistance=0.0
)  # plant exactly 1/((tau s + 1) m s)
FEEDBACK_ONLY = DriverSpec(feedforward=False)


def loop_response(vehicle, driver, w):
    """L(jw) and T(jw) of the continuous design, from the formulas (not python-control)."""
    m, tau = vehicle.mass_kg, vehicle.actuator_time_constant_s
    b = (
        vehicle.air_density_kg_m3
        * vehicle.drag_coefficient
        * vehicle.frontal_area_m2
        * driver.design_speed_kmh
        / KMH
    )
    ti = driver.integral_ratio / driver.crossover_rad_s
    s = 1j * w
    shape = (1 + 1 / (ti * s)) / ((tau * s + 1) * (m * s + b))
    kp = 1 / abs(
        (1 + 1 / (ti * 1j * driver.crossover_rad_s))
        / ((tau * 1j * driver.crossover_rad_s + 1) * (m * 1j * driver.crossover_rad_s + b))
    )
    loop = kp * shape
    return loop, loop / (1 + loop), kp


@pytest.mark.parametrize(
    "vehicle, driver",
    [
        (Vehicle(), DriverSpec()),
        (
            Vehicle(mass_kg=1800, actuator_time_constant_s=0.4),
            DriverSpec(crossover_rad_s=0.6, integral_ratio=6),
        ),
    ],
)
def test_design_figures_match_the_closed_form_loop(vehicle, driver):
    figures = design(vehicle, driver).figures
    gain = lambda w: abs(loop_response(vehicle, driver, w)[0]) - 1
    wc = scipy.optimize.brentq(gain, 1e-3, 1e2)
    loop, _, kp = loop_response(vehicle, driver, wc)
    closed = lambda w: (
        abs(loop_response(vehicle, driver, w)[1]) - 10 ** (-3 / 20)
    )  # -3 dB (T(0) = 1)
    bandwidth = scipy.optimize.brentq(closed, 1e-2, 1e2)
    assert figures["crossover_rad_s"] == pytest.approx(driver.crossover_rad_s, rel=1e-6)
    assert wc == pytest.approx(driver.crossover_rad_s, rel=1e-9)
    assert figures["kp_N_per_m_s"] == pytest.approx(kp, rel=1e-9)
    assert figures["phase_margin_deg"] == pytest.approx(
        180 + math.degrees(np.angle(loop)), abs=1e-3
    )
    assert figures["bandwidth_rad_s"] == pytest.approx(bandwidth, rel=1e-5)
    assert figures["gain_margin_db"] is None  # the phase tends to -180 deg only as w -> inf


def test_discrete_loop_loses_the_zoh_half_step_of_phase():
    """Sampling with a zero-order hold acts as a delay of h/2: phase loss w_c h / 2."""
    for h in (0.02, 0.05, 0.1):
        f = design(Vehicle(), DriverSpec(loop_step_s=h)).figures
        loss = f["phase_margin_deg"] - f["discrete_phase_margin_deg"]
        assert loss == pytest.approx(math.degrees(f["crossover_rad_s"] * h / 2), rel=0.1)
        assert f["discrete_gain_margin_db"] > 20


def closed_loop(loop):
    """T(s) of the frictionless loop, from its gains:
    L = (kp s + ki) / (s^2 (tau m s + m)), T = (kp s + ki) / (tau m s^3 + m s^2 + kp s + ki)."""
    m, tau = FRICTIONLESS.mass_kg, FRICTIONLESS.actuator_time_constant_s
    return scipy.signal.lti(
        [loop.kp_N_per_m_s, loop.ki_N_per_m], [tau * m, m, loop.kp_N_per_m_s, loop.ki_N_per_m]
    )


def test_small_step_matches_an_independent_discrete_closed_loop():
    """No saturation, no drag: the loop is linear.  Rebuilt here with scipy: plant
    [v, F] ZOH-sampled (cont2discrete), PI u_k = kp e_k + ki z_k, z_k+1 = z_k + h e_k."""
    loop = design(FRICTIONLESS, FEEDBACK_ONLY)
    m, tau, h = FRICTIONLESS.mass_kg, FRICTIONLESS.actuator_time_constant_s, loop.driver.loop_step_s
    kp, ki = loop.kp_N_per_m_s, loop.ki_N_per_m
    ad, bd, *_ = scipy.signal.cont2discrete(
        (
            np.array([[0, 1 / m], [0, -1 / tau]]),
            np.array([[0], [1 / tau]]),
            np.eye(2),
            np.zeros((2, 1)),
        ),
        h,
        method="zoh",
    )
    c = np.array([[1.0, 0.0]])
    a_cl = np.block([[ad - bd @ (kp * c), bd * ki], [-h * c, np.ones((1, 1))]])
    b_cl = np.vstack([bd * kp, [[h]]])
    t = np.arange(0, 40.0, 1.0)
    v0, dv = 10.0, 0.5
    response = simulate(loop, t, np.where(t < 2, v0, v0 + dv))
    _, expected, _ = scipy.signal.dlsim(
        (a_cl, b_cl, np.array([[1.0, 0, 0]]), np.zeros((1, 1)), h),
        response.reference_m_s,
        x0=[v0, 0.0, 0.0],
    )
    np.testing.assert_allclose(response.speed_m_s, expected[:, 0], atol=1e-5 * dv)
    assert abs(response.speed_m_s[-1] - v0 - dv) < 1e-3 * dv


def test_saturated_launch_follows_the_force_limit_and_anti_windup_limits_overshoot():
    """Full throttle from rest: F -> F_max with the lag tau, so
    v = a_max (t - tau (1 - exp(-t/tau)))."""
    target, opens = 30.0, 1.05  # the reference jumps to the target within one loop step
    t, reference = [0.0, 1.0, opens, 60.0], [0.0, 0.0, target, target]
    with_aw = simulate(design(FRICTIONLESS, FEEDBACK_ONLY), t, reference)
    without = simulate(
        design(FRICTIONLESS, dataclasses.replace(FEEDBACK_ONLY, anti_windup=False)), t, reference
    )
    a_max, tau = FRICTIONLESS.max_accel_m_s2, FRICTIONLESS.actuator_time_constant_s
    ts = with_aw.time_s - opens
    saturated = (ts > 0) & (with_aw.speed_m_s < 0.8 * target)
    closed_form = a_max * (ts - tau * (1 - np.exp(-ts / tau)))
    np.testing.assert_allclose(
        with_aw.speed_m_s[saturated], closed_form[saturated], rtol=1e-3, atol=0.05
    )
    # the linear loop overshoots a step by this fraction; a wound-up integrator adds to it
    _, step = scipy.signal.step(
        closed_loop(design(FRICTIONLESS, FEEDBACK_ONLY)), T=np.linspace(0, 40, 4001)
    )
    linear = step.max() - 1
    overshoot = lambda r: (r.speed_m_s.max() - target) / target
    assert overshoot(with_aw) < linear
    assert overshoot(without) > 3 * linear


def test_cruise_needs_the_road_load_and_integral_action_removes_the_error():
    vehicle = Vehicle(road_grade_rad=0.03)
    v = 100 / KMH
    response = simulate(design(vehicle, FEEDBACK_ONLY), [0, 10, 200], [80 / KMH, v, v])
    mg = vehicle.mass_kg * vehicle.gravity_m_s2
    road = (
        mg * math.sin(0.03)
        + mg * vehicle.rolling_resistance * math.cos(0.03)
        + 0.5
        * vehicle.air_density_kg_m3
        * vehicle.drag_coefficient
        * vehicle.frontal_area_m2
        * v**2
    )
    assert response.force_N[-1] == pytest.approx(road, rel=1e-4)
    assert abs(response.speed_m_s[-1] - v) < 1e-4


def test_braking_to_rest_never_reverses():
    t = np.arange(0, 40.0, 1.0)
    vehicle = Vehicle()
    response = simulate(design(vehicle), t, np.where(t < 5, 20.0, 0.0))
    road_at_20 = (
        0.5
        * vehicle.air_density_kg_m3
        * vehicle.drag_coefficient
        * vehicle.frontal_area_m2
        * 20.0**2
        + vehicle.mass_kg * vehicle.gravity_m_s2 * vehicle.rolling_resistance
    )
    assert response.speed_m_s.min() >= 0.0
    assert (
        response.accel_m_s2.min() >= -vehicle.max_decel_m_s2 - road_at_20 / vehicle.mass_kg - 1e-9
    )
    assert response.accel_m_s2.min() < -vehicle.max_decel_m_s2 + 0.5  # the brakes did saturate
    at_rest = response.time_s > 15
    assert np.all(response.speed_m_s[at_rest] == 0) and np.all(response.accel_m_s2[at_rest] == 0)


@pytest.mark.parametrize("field, value", [("mass_kg", 0), ("actuator_time_constant_s", -1)])
def test_vehicle_parameters_are_validated(field, value):
    with pytest.raises(ConfigError, match=field):
        Vehicle(**{field: value})


# -- the profile wheel ------------------------------------------------------------------------


def wheel(profile="us06", **parameters):
    block = ProfileDrive("wheel", {"profile": profile, **parameters})
    block.initialize()
    return block


def sample(block, t_end, h=1e-3):
    rows = [block.get_outputs()]
    for k in range(int(round(t_end / h))):
        block.do_step(k * h, h)
        rows.append(block.get_outputs())
    return {n: np.array([float(r[n]) for r in rows]) for n in rows[0]}, np.arange(len(rows)) * h


def test_profile_wheel_has_the_analytic_wheels_outputs():
    analytic = set(AnalyticVehicleDrive("w").names("output"))
    assert analytic <= set(ProfileDrive("w").names("output"))
    assert set(wheel().get_outputs()) == set(ProfileDrive("w").names("output"))


def test_the_stored_response_is_the_computed_one(tmp_path, monkeypatch):
    """The drive loop's response kept in the cache folder: a new process reads back, bit for
    bit, what the design and the simulation give (without running them); a damaged file is
    computed again, and other parameters are another file."""
    from cosim.components.wheel import profile
    from cosim.profiles import load_profile

    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    trace, driver = load_profile("us06"), DriverSpec()
    response = simulate(design(Vehicle(), driver), trace.time_s, trace.speed_m_s)
    expected = profile.hermite_table(response, driver.loop_step_s)

    def new_process(**parameters):  # nothing cached in this process
        profile._kinematics.cache_clear()
        return wheel(**parameters).kinematics

    def check(kinematics):
        assert kinematics.table.tobytes() == expected.tobytes()
        assert kinematics.end_s == response.time_s[-1] - response.time_s[0]

    check(new_process())  # computed and stored
    [stored] = tmp_path.glob("drive_response_*.npz")
    with monkeypatch.context() as m:
        m.setattr(profile, "simulate", None)  # read back: the loop is not simulated again
        check(new_process())
    stored.write_bytes(b"not a zip")
    check(new_process())
    new_process(mass_kg=1500.0)
    assert len(list(tmp_path.glob("drive_response_*.npz"))) == 2
    profile._kinematics.cache_clear()  # the other tests' wheels from the user's cache again


def test_profile_wheel_kinematics_are_consistent():
    """theta = theta0 - x/R0 with x the integral of the hub speed; accel = d(speed)/dt."""
    r0, theta0, h = 0.3, 0.7, 1e-3
    out, t = sample(wheel(rolling_radius_m=r0, initial_angle_rad=theta0), 40.0, h)
    v, a = out["hub_velocity_x_m_s"], out["hub_accel_x_m_s2"]
    x = np.concatenate([[0], np.cumsum((v[1:] + v[:-1]) / 2 * h)])  # trapezoid, error O(h^2)
    np.testing.assert_allclose(out["wheel_angle_rad"], theta0 - x / r0, atol=1e-6)
    np.testing.assert_allclose(out["wheel_speed_rad_s"], -v / r0, rtol=1e-12)
    np.testing.assert_allclose(out["wheel_accel_rad_s2"], -a / r0, rtol=1e-12)
    np.testing.assert_allclose(np.gradient(v, h)[1:-1], a[1:-1], atol=1e-2)
    np.testing.assert_allclose(out["vehicle_speed_kmh"], v * KMH, rtol=1e-12)
    np.testing.assert_allclose(out["distance_m"], x, atol=1e-6)
    assert np.all(out["hub_velocity_y_m_s"] == 0) and np.all(out["hub_accel_y_m_s2"] == 0)


@pytest.mark.slow
def test_profile_wheel_acceleration_is_smooth_on_a_gps_trace():
    """No differentiation noise: the jerk stays within what the force lag allows,
    (a_drive + a_brake) / tau, while the raw GPS speed differentiates to far more."""
    data = Path(__file__).resolve().parents[2] / "data" / "barefoot_munich_excerpt.json"
    out, t = sample(wheel(str(data)), 100.0, 1e-3)
    jerk = np.diff(out["hub_accel_x_m_s2"]) / 1e-3
    vehicle = Vehicle()
    assert (
        np.abs(jerk).max()
        < 1.2 * (vehicle.max_accel_m_s2 + vehicle.max_decel_m_s2) / vehicle.actuator_time_constant_s
    )
    assert np.abs(out["hub_accel_x_m_s2"]).max() <= vehicle.max_decel_m_s2


def test_profile_wheel_state_rolls_back():
    block = wheel()
    for k in range(30000):  # to 30 s: us06 is moving
        block.do_step(k * 1e-3, 1e-3)
    snapshot = block.get_state()
    before = block.get_outputs()
    for k in range(30000, 30500):
        block.do_step(k * 1e-3, 1e-3)
    assert block.get_outputs()["vehicle_speed_kmh"] != before["vehicle_speed_kmh"]
    block.set_state(snapshot)
    assert block.get_outputs() == before


def test_profile_wheel_stops_at_the_profiles_end():
    block = wheel()
    end = block.kinematics.end_s
    block.do_step(end - 0.5, 0.5)
    with pytest.raises(ConfigError, match="ends at 600"):
        block.do_step(end, 1e-3)


def test_profile_wheel_needs_a_profile_and_one_value_per_batch():
    with pytest.raises(ConfigError, match="no profile"):
        ProfileDrive("wheel").initialize()
    batch = ProfileDrive(
        "wheel", {"profile": "us06", "mass_kg": np.array([1000.0, 1500.0])}, batch_shape=(2,)
    )
    with pytest.raises(ConfigError, match="one value"):
        batch.initialize()


def test_profile_wheel_metrics_over_a_cycle():
    import pandas as pd

    out, t = sample(wheel("us06"), 600.0, 1e-2)
    series = pd.DataFrame(out, index=pd.Index(t, name="time_s"))
    metrics = ProfileDrive("w", {"profile": "us06"}).metrics(series)
    rows = np.loadtxt(
        Path(__file__).resolve().parents[3] / "cosim/data/cycles/us06.csv",
        delimiter=",",
        skiprows=1,
    )
    assert metrics["profile_duration_s"] == pytest.approx(rows[-1, 0])
    assert metrics["profile_distance_km"] == pytest.approx(rows[:, 1].sum() / KMH / 1000, rel=1e-6)
    assert metrics["vehicle_distance_km"] == pytest.approx(metrics["profile_distance_km"], rel=1e-3)
    error = out["vehicle_speed_kmh"] - out["reference_speed_kmh"]
    rms = math.sqrt(np.trapezoid(error**2, t) / t[-1])
    assert metrics["speed_tracking_rms_kmh"] == pytest.approx(rms, rel=1e-9)
    assert 0 < rms < 2.0


# -- scenario and command line ----------------------------------------------------------------


@pytest.fixture
def short_profile(tmp_path):
    path = tmp_path / "short.csv"
    path.write_text("time_s,speed_kmh\n0,7.2\n1,7.2\n2,7.2\n2.5,7.2\n")
    return path


def test_with_profile_replaces_the_wheel_and_rounds_the_duration(short_profile):
    base = scenarios.load(None)
    scenario = base.with_profile(str(short_profile))
    assert scenario.components["wheel"]["type"] == "wheel.profile:ProfileDrive"
    assert (
        scenario.components["wheel"]["parameters"]["rolling_radius_m"]
        == base.components["wheel"]["parameters"]["rolling_radius_m"]
    )
    assert {k: v for k, v in scenario.components.items() if k != "wheel"} == {
        k: v for k, v in base.components.items() if k != "wheel"
    }
    # the cleaned profile ends at 2 s (1 Hz grid at or before 2.5 s), a whole number of macro steps
    assert scenario.duration_s == pytest.approx(2.0)
    coarse = dataclasses.replace(base, macro_step_s=0.3).with_profile(str(short_profile))
    assert coarse.duration_s == pytest.approx(1.8)


@pytest.mark.slow
def test_run_with_profile_writes_the_profile_metrics(short_profile, tmp_path):
    out = tmp_path / "out"
    assert main(["run", "--profile", str(short_profile), "--out", str(out), "--step", "0.002"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["simulated_time_s"] == pytest.approx(2.0)
    metrics = summary["metrics"]
    # the reference: 7.2 km/h = 2 m/s for 2 s
    assert metrics["profile_distance_km"] == pytest.approx(0.004, rel=1e-6)
    assert metrics["profile_duration_s"] == pytest.approx(2.0)
    assert 0 <= metrics["speed_tracking_rms_kmh"] < 1.0


def test_wltc_budget_scenario_is_wired():
    scenario = scenarios.load(
        str(Path(__file__).resolve().parents[3] / "scenarios" / "wltc_budget.toml")
    )
    system = scenario.build()
    assert system.components["wheel"].profile == "wltc_class3b"
    assert scenario.duration_s == 1800.0


def test_profile_is_a_text_parameter(tmp_path):
    with pytest.raises(ConfigError, match=r"w\.profile is text .*got 3\.0"):
        ProfileDrive("w", {"profile": 3.0})
    with pytest.raises(ConfigError, match="no parameter 'nope'; valid: .*profile"):
        ProfileDrive("w", {"nope": 1.0})
    from cosim.export.fmu import build_fmu
    from cosim.fmi import FMUBlock

    fmu = FMUBlock(build_fmu(ProfileDrive, tmp_path), "w")
    assert (
        fmu.text == {"profile": "", "profile_options": ""}
        and "cycle" in fmu.text_parameters["profile"]
    )
    fmu.set_parameters({"profile": "us06"})
    fmu.initialize(0.0)
    assert fmu.text == {"profile": "us06", "profile_options": ""}
    with pytest.raises(ConfigError, match="fixed parameter"):
        fmu.set_parameters({"profile": "wltc_class3b"})
    fmu.terminate()
