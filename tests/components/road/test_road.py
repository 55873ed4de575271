"""Road roughness (cosim/components/road/): ISO 8608 profiles and the quarter car.

The profile's Welch PSD against ISO 8608's G_d(n) = G_d(n0) (n / n0)^-2 and its variance
against the formula's integral; the quarter car's hub acceleration over a sinusoidal road
against the closed-form transfer function; a smooth road against no road at all."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

from cosim import scenario
from cosim.components.road import iso8608
from cosim.components.road.quarter_car import (
    SAMPLES,
    SPACING,
    QuarterCarRoad,
    _advance,
    _outputs,
    hub_accel_response,
    road_table,
    road_under_tyre,
)
from cosim.errors import ConfigError
from cosim.run import run, run_batch

ROOT = Path(__file__).resolve().parents[3]
SPACING_M, SAMPLES_N = 0.05, 2**16
BAND = (0.011, 2.83)  # cycles/m
PSD_TOLERANCE = 0.10  # Welch over 1/3-octave bands: ~60 averages a band at the low end
DEFAULT = QuarterCarRoad("road")
CAR = dict(
    ms=DEFAULT.single_value("sprung_mass_kg"),
    mu=DEFAULT.single_value("unsprung_mass_kg"),
    ks=DEFAULT.single_value("suspension_stiffness_N_m"),
    cs=DEFAULT.single_value("suspension_damping_Ns_m"),
    kt=DEFAULT.single_value("tyre_stiffness_N_m"),
    ct=DEFAULT.single_value("tyre_damping_Ns_m"),
)
CONTACT_M = DEFAULT.single_value("contact_length_m")
OUT = {name: k for k, name in enumerate(DEFAULT.names("output"))}


def closed_form_hub_transmissibility(f_hz, ms, mu, ks, cs, kt, ct):
    """z_u'' / z_r of the quarter car in contact at f [Hz], z_r the road under the tyre
    (module docstring of quarter_car.py, without the contact patch's filter)."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    body = ms * s**2 + cs * s + ks
    hub = mu * s**2 + (cs + ct) * s + ks + kt
    return s**2 * (kt + ct * s) * body / (body * hub - (cs * s + ks) ** 2)


def step_mean_response(f_hz, step_s):
    """The mean over the step [t - h, t] of exp(j 2 pi f t'), over exp(j 2 pi f t): what the
    block's hub acceleration, a step's mean, makes of a sinusoid sampled at t."""
    return np.sinc(f_hz * step_s) * np.exp(-1j * np.pi * f_hz * step_s)


def step_slope_response(f_hz, step_s):
    """The least-squares slope over the step [t - h, t] of exp(j 2 pi f t'), 12 / h^3 times
    the integral of exp(j 2 pi f t') (t' - t + h / 2), over exp(j 2 pi f t): with x = pi f h,
    6 j (sin x - x cos x) / (x^2 h) exp(-j x), j 2 pi f exp(-j x) as x -> 0."""
    x = np.pi * np.asarray(f_hz, dtype=float) * step_s
    return 6j * (np.sin(x) - x * np.cos(x)) / (x**2 * step_s) * np.exp(-1j * x)


def run_kernel(p, x, speed_m_s, seconds, step_s):
    """The block's outputs every ``step_s`` [s] at a steady ``speed_m_s``, kernel-level."""
    u, y = np.array([speed_m_s, 0.0]), np.empty(len(DEFAULT.names("output")))
    rows = []
    for k in range(round(seconds / step_s)):
        _outputs(p, x, u, y)
        rows.append(y.copy())
        _advance(p, x, u, k * step_s, step_s)
    _outputs(p, x, u, y)
    rows.append(y.copy())
    return np.array(rows)


def sine_road(f_hz, amplitude_m, speed_m_s, parameters=None):
    """(p, x) of a block on a sine road of ``amplitude_m`` whose wave passes at ``f_hz``,
    64 samples a wavelength."""
    block = QuarterCarRoad("road", {"road_class": "smooth", **(parameters or {})})
    block.initialize()
    p = block.p.copy()
    p[SPACING] = speed_m_s / f_hz / 64
    samples = int(p[SAMPLES])
    profile = amplitude_m * np.sin(2 * np.pi * np.arange(samples) / 64)
    p[SAMPLES:] = road_table(profile, p[SPACING])
    x = np.array(block.kernel_initial_state(), dtype=float)
    x[0] = x[2] = road_under_tyre(p, 0.0, 0.0)[0]
    return p, x


@pytest.mark.parametrize("road_class", ["A", "C", "H"])
def test_profile_psd_follows_iso_8608_over_the_band(road_class):
    z = iso8608.profile(road_class, SAMPLES_N, SPACING_M, BAND, seed=3)
    n, psd = signal.welch(z, fs=1 / SPACING_M, nperseg=4096, window="hann")
    expected = iso8608.displacement_psd_m3(n[1:], road_class)
    # third-octave bands from 0.05 to 2 cycles/m, inside the synthesised band by a margin
    edges = 0.05 * 2 ** (np.arange(0, 16.5) / 3)
    for low, high in zip(edges[:-1], edges[1:]):
        inside = (n[1:] >= low) & (n[1:] < high)
        ratio = psd[1:][inside].mean() / expected[inside].mean()
        assert abs(ratio - 1) < PSD_TOLERANCE, (road_class, low, ratio)


def test_profile_variance_is_the_integral_of_the_psd():
    z = iso8608.profile("C", SAMPLES_N, SPACING_M, BAND, seed=0)
    gd0, n0 = iso8608.reference_psd_m3("C"), iso8608.REFERENCE_FREQUENCY_CYCLES_PER_M
    variance = gd0 * n0**2 * (1 / BAND[0] - 1 / BAND[1])  # integral of G_d over the band
    n = np.arange(SAMPLES_N // 2 + 1) / (SAMPLES_N * SPACING_M)  # the synthesis grid
    in_band = (n >= BAND[0]) & (n <= BAND[1])
    grid_sum = iso8608.displacement_psd_m3(n[in_band], "C").sum() / (SAMPLES_N * SPACING_M)
    assert z.var() == pytest.approx(grid_sum, rel=1e-9)  # Parseval: every line as designed
    assert z.var() == pytest.approx(variance, rel=0.02)  # the grid's sum of a steep 1/n^2
    assert iso8608.reference_psd_m3("C") == pytest.approx(256e-6)
    assert iso8608.reference_psd_m3("h") == pytest.approx(262144e-6)


def test_profile_is_seeded():
    a, b, c = (iso8608.profile("B", 4096, 0.1, (0.05, 2.0), seed=s) for s in (1, 1, 2))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def sine_road_response(f_hz, speed_m_s=20.0, seconds=6.0, step_s=1e-3, output="hub_accel_y_m_s2"):
    """Amplitude and phase [rad] of the block's ``output`` on a 0.1 mm sine road, over the
    road's amplitude (small: the tyre stays on the road)."""
    amplitude = 1e-4
    p, x = sine_road(f_hz, amplitude, speed_m_s)
    y = run_kernel(p, x, speed_m_s, seconds, step_s)
    assert y[-1, OUT["lift_offs"]] == 0
    t = np.arange(len(y)) * step_s
    settled = t >= seconds - 2.0  # the body mode (1.27 Hz, 38 % damping) has decayed
    w = 2 * np.pi * f_hz
    basis = np.column_stack([np.sin(w * t[settled]), np.cos(w * t[settled])])
    (b_sin, b_cos), *_ = np.linalg.lstsq(basis, y[settled, OUT[output]] / amplitude, rcond=None)
    return math.hypot(b_sin, b_cos), math.atan2(b_cos, b_sin)


@pytest.mark.parametrize("f_hz", [1.0, 1.27, 5.0, 11.0, 25.0])
@pytest.mark.parametrize(
    ("output", "over_the_step"),
    [("hub_accel_y_m_s2", step_mean_response), ("hub_accel_y_slope_m_s3", step_slope_response)],
)
def test_hub_transmissibility_matches_the_closed_form(f_hz, output, over_the_step):
    """Within 0.2 % and 3 mrad: the car's response times the contact patch's mean over l_c,
    sinc(n l_c), the linear interpolation's sinc^2 at 64 samples a wavelength, and what the
    output makes of a sinusoid over the step that ends at the sample: its mean,
    sinc(f h) exp(-j pi f h), or its least-squares slope (:func:`step_slope_response`)."""
    step = 1e-3
    gain, phase = sine_road_response(f_hz, step_s=step, output=output)
    n = f_hz / 20.0
    expected = (
        closed_form_hub_transmissibility(f_hz, **CAR)
        * np.sinc(n * CONTACT_M)
        * np.sinc(1 / 64) ** 2
        * over_the_step(f_hz, step)
    )
    assert gain == pytest.approx(abs(expected), rel=2e-3)
    assert math.remainder(phase - np.angle(expected), 2 * math.pi) == pytest.approx(0, abs=3e-3)


def test_python_control_model_is_the_closed_form():
    block = QuarterCarRoad("road")
    f = np.array([0.3, 1.4, 12.7, 40.0])
    response = block.model()(2j * np.pi * f)  # (outputs, inputs (z_r, z_r'), frequencies)
    hub = response[0, 0] + 2j * np.pi * f * response[0, 1]
    np.testing.assert_allclose(hub, closed_form_hub_transmissibility(f, **CAR), rtol=1e-10)


def test_a_smooth_road_is_no_road():
    base = scenario.load("builtin:thesis_transient")
    rough = scenario.load(str(ROOT / "scenarios" / "road_transient_c.toml"))
    base, rough = (dataclasses.replace(sc, duration_s=3.0) for sc in (base, rough))
    smooth = run(rough, {"road.road_class": "smooth"})
    reference = run(base)
    shaken = run(rough)
    columns = [c for c in reference.series.columns if not c.startswith("wheel.")]
    np.testing.assert_array_equal(
        smooth.series[columns].to_numpy(), reference.series[columns].to_numpy()
    )
    assert shaken.metrics["road_hub_accel_rms_m_s2"] > 1.0
    assert smooth.metrics["road_hub_accel_rms_m_s2"] == 0.0
    assert shaken.metrics["harvested_electrical_J"] > reference.metrics["harvested_electrical_J"]
    assert abs(shaken.balance.relative_residual) < 5e-3


def test_a_bad_road_class_is_named():
    with pytest.raises(ConfigError, match=r"'road'.*road class 'Z'.*A, B, C"):
        QuarterCarRoad("road", {"road_class": "Z"}).initialize()


def test_a_batch_of_cars_equals_their_single_runs():
    rough = scenario.load(str(ROOT / "scenarios" / "road_transient_c.toml"))
    rough = dataclasses.replace(rough, duration_s=0.5)
    variants = [{"road.suspension_damping_Ns_m": c} for c in (800.0, 3000.0)]
    batch = run_batch(rough, variants)
    for variant, result in zip(variants, batch):
        single = run(rough, variant)
        column = "pendulum.shaft_speed_rad_s"
        np.testing.assert_allclose(result.series[column], single.series[column], rtol=1e-12)
    assert not np.allclose(batch[0].series[column], batch[1].series[column])


THIRD_OCTAVES_HZ = 1.0 * 2 ** (np.arange(0, 17) / 3)  # 1 to 40 Hz: body, wheel hop and above
HUB_PSD_TOLERANCE = 0.10  # Welch, 8.2 s segments over one period of the road, a band's mean


@pytest.mark.parametrize(("road_class", "speed_kmh"), [("A", 100.0), ("C", 50.0)])
def test_hub_acceleration_psd_is_the_closed_form(road_class, speed_kmh):
    """The simulated hub acceleration's PSD over one period of the road at a steady speed
    against |H(f)|^2 S_z(f), S_z(f) = G_d(f / v) / v (ISO 8608's closed form in time) and
    H the linearised car with the contact patch's sinc (quarter_car.hub_accel_response), times
    the linear interpolation's sinc^4 at the profile's spacing and the step mean's sinc^2:
    within 10 % in each third octave from 1 to 40 Hz, and the RMS over the synthesised band
    within 1 %."""
    v = speed_kmh / 3.6
    block = QuarterCarRoad("road", {"road_class": road_class})
    block.initialize()
    step = 1e-3
    y = run_kernel(block.p.copy(), np.array(block.kernel_initial_state()), v, 3276.8 / v, step)
    assert y[-1, OUT["lift_offs"]] == 0  # the linear model holds
    f, psd = signal.welch(y[:, OUT["hub_accel_y_m_s2"]], fs=1 / step, nperseg=8192)
    f, psd = f[1:], psd[1:]
    interpolation = np.sinc(f / v * block.single_value("sample_spacing_m")) ** 4
    expected = (
        np.abs(hub_accel_response(f, v, block)) ** 2
        * iso8608.temporal_psd_m2_per_hz(f, v, road_class)
        * interpolation
        * np.abs(step_mean_response(f, step)) ** 2
    )
    for low, high in zip(THIRD_OCTAVES_HZ[:-1], THIRD_OCTAVES_HZ[1:]):
        inside = (f >= low) & (f < high)
        ratio = psd[inside].sum() / expected[inside].sum()
        assert abs(ratio - 1) < HUB_PSD_TOLERANCE, (low, ratio)
    band = (f > BAND[0] * v) & (f < BAND[1] * v)
    rms = math.sqrt(np.trapezoid(expected[band], f[band]))
    assert y[:, OUT["hub_accel_y_m_s2"]].std() == pytest.approx(rms, rel=0.01)


def test_the_hub_acceleration_carries_the_hub_s_velocity_change_exactly():
    """Class D at 100 km/h, hundreds of lift-offs: the hub accelerations the pendulum takes as
    lines over its steps, mean a + slope b (t' - t - h / 2), add up to the hub's velocity
    change (the impulse per unit mass) and, integrated twice, z_u(t + h) - z_u(t) = z_u'(t) h
    + a h^2 / 2 - b h^3 / 12, to its displacement, to round-off; the velocity's and the
    displacement's swings and the slopes' share are not small against it."""
    block = QuarterCarRoad("road", {"road_class": "D"})
    block.initialize()
    step = 1e-3
    y = run_kernel(block.p.copy(), np.array(block.kernel_initial_state()), 100 / 3.6, 20.0, step)
    assert y[-1, OUT["lift_offs"]] > 30
    velocity = y[:, OUT["hub_velocity_y_m_s"]]
    impulse = np.cumsum(y[1:, OUT["hub_accel_y_m_s2"]] * step)
    np.testing.assert_allclose(impulse, velocity[1:] - velocity[0], rtol=0, atol=1e-12)
    assert np.abs(velocity).max() > 0.1
    hub = y[:, OUT["road_elevation_m"]] - y[:, OUT["tyre_deflection_m"]]
    slope_share = y[1:, OUT["hub_accel_y_slope_m_s3"]] * step**3 / 12
    moves = velocity[:-1] * step + y[1:, OUT["hub_accel_y_m_s2"]] * step**2 / 2 - slope_share
    np.testing.assert_allclose(np.cumsum(moves), hub[1:] - hub[0], rtol=0, atol=1e-12)
    assert np.abs(hub - hub[0]).max() > 0.01
    assert np.abs(np.cumsum(slope_share)).max() > 1e-6


def test_the_car_energy_ledger_closes_through_lift_offs():
    """Class D at 100 km/h for 60 s (hundreds of lift-offs): the road's work on the tyre
    equals the car's energy gain plus the suspension's and the tyre's losses to 1e-5 of the
    work (RK4 and the located switches), and every loss is non-negative."""
    block = QuarterCarRoad("road", {"road_class": "D"})
    block.initialize()
    y = run_kernel(block.p.copy(), np.array(block.kernel_initial_state()), 100 / 3.6, 60.0, 1e-3)
    assert y[-1, OUT["lift_offs"]] > 100
    assert y[-1, OUT["airborne_time_s"]] > 0.5
    energy = y[:, OUT["car_energy_J"]] - y[0, OUT["car_energy_J"]]
    losses = y[:, OUT["suspension_loss_J"]] + y[:, OUT["tyre_loss_J"]]
    residual = y[:, OUT["road_work_J"]] - energy - losses
    assert np.abs(residual).max() < 1e-5 * y[-1, OUT["road_work_J"]]
    assert np.all(np.diff(y[:, OUT["tyre_loss_J"]]) >= 0)
    assert np.all(np.diff(y[:, OUT["suspension_loss_J"]]) >= 0)
    airborne = y[:, OUT["tyre_in_contact"]] == 0
    assert np.all(y[airborne, OUT["tyre_load_ratio"]] == -1.0)
    assert y[:, OUT["tyre_load_ratio"]].min() >= -1.0


def reference_bouncing_car(p, x0, speed_m_s, seconds):
    """An independent integration of the unilateral quarter car (module docstring): scipy's
    DOP853 at rtol 1e-11 in each mode, lift-off and touch-down as its terminal events on
    the tyre's deflection.  (final (z_s, z_s', z_u, z_u'), airborne time [s], lift-offs)."""
    ms, mu, ks, cs, kt, ct = CAR.values()
    static = (ms + mu) * DEFAULT.single_value("gravity_m_s2")

    def rates(t, z, airborne):
        road, rate = road_under_tyre(p, speed_m_s * t, speed_m_s)
        suspension = ks * (z[2] - z[0]) + cs * (z[3] - z[1])
        force = 0.0 if airborne else max(static + kt * (road - z[2]) + ct * (rate - z[3]), 0.0)
        return [z[1], suspension / ms, z[3], (force - static - suspension) / mu]

    def deflection(t, z, airborne):
        return static + kt * (road_under_tyre(p, speed_m_s * t, speed_m_s)[0] - z[2])

    deflection.terminal = True
    t, z, airborne, airborne_time, lift_offs = 0.0, list(x0[:4]), False, 0.0, 0
    while t < seconds:
        deflection.direction = 1.0 if airborne else -1.0
        solution = solve_ivp(
            rates, (t, seconds), z, "DOP853", args=(airborne,), events=deflection,
            rtol=1e-11, atol=1e-13,
        )  # fmt: skip
        end = solution.t_events[0][0] if solution.status == 1 else seconds
        z = list(solution.y_events[0][0] if solution.status == 1 else solution.y[:, -1])
        airborne_time += end - t if airborne else 0.0
        if solution.status == 1:
            lift_offs += not airborne
            airborne = not airborne
        t = end
    return np.array(z), airborne_time, lift_offs


BOUNCING_ROAD = dict(f_hz=11.0, amplitude_m=0.02, speed_m_s=20.0)  # at the wheel hop


@pytest.fixture(scope="module")
def bouncing_reference():
    p, x = sine_road(**BOUNCING_ROAD)
    return reference_bouncing_car(p, x, BOUNCING_ROAD["speed_m_s"], 2.0)


@pytest.mark.slow
@pytest.mark.parametrize("step_s", [1e-3, 2.5e-4])
def test_lift_off_and_touch_down_are_located_inside_the_step(step_s, bouncing_reference):
    """A 20 mm sine road at the wheel hop (11 Hz at 20 m/s) throws the wheel off every
    cycle over 2 s: the same number of lift-offs as the event-located reference, the airborne
    time within 1 us of it over some 44 switches (unlocated, each would be off by up to
    a 0.5 ms sub-step), and the hub's final height within 1 um (RK4 on 0.5 ms sub-steps)."""
    p, x = sine_road(**BOUNCING_ROAD)
    y = run_kernel(p, x.copy(), BOUNCING_ROAD["speed_m_s"], 2.0, step_s)
    z, airborne_time, lift_offs = bouncing_reference
    assert lift_offs > 15
    assert y[-1, OUT["lift_offs"]] == lift_offs
    assert airborne_time > 0.5
    assert y[-1, OUT["airborne_time_s"]] == pytest.approx(airborne_time, abs=1e-6)
    hub = y[-1, OUT["road_elevation_m"]] - y[-1, OUT["tyre_deflection_m"]]
    assert hub == pytest.approx(z[2], abs=1e-6)


RANDOM_VIBRATION_TOLERANCE = 0.03  # one road period: the lines' cross terms shifted by 2 f_W remain


def random_vibration_scenario(road_class, kmh, seconds):
    """The thesis' simple pendulum (Table 2.1) and 16N78 into 59 ohm, frictionless and without
    gravity (so the road is its only forcing and the system is linear), at a steady speed
    reached with a 0.5 s time constant, on the road through the quarter car."""
    return scenario.parse(
        f"""
[scenario]
name = "road_random_vibration"
duration_s = {seconds!r}
macro_step_s = 1e-3
connections = [
  "wheel.wheel_angle_rad -> pendulum.wheel_angle_rad",
  "wheel.wheel_speed_rad_s -> pendulum.wheel_speed_rad_s",
  "wheel.wheel_accel_rad_s2 -> pendulum.wheel_accel_rad_s2",
  "wheel.hub_accel_x_m_s2 -> pendulum.hub_accel_x_m_s2",
  "wheel -> road", "road -> pendulum", "pendulum -> generator", "generator -> pendulum",
  "generator -> load", "load -> generator",
]
[components.wheel]
type = "wheel.vehicle:AnalyticVehicleDrive"
parameters = {{ cruise_speed_kmh = {kmh!r}, accel_rate_per_s = 2.0, rolling_radius_m = 0.31725 }}
[components.road]
type = "road.quarter_car:QuarterCarRoad"
parameters = {{ road_class = "{road_class}", seed = 0 }}
[components.pendulum]
type = "pendulum.simple:SimplePendulum"
parameters = {{ alpha0_rad = 0.0, gravity_m_s2 = 0.0 }}
[components.generator]
type = "generator:DCGenerator"
parameter_set = "datasheet"
parameters = {{ friction_torque_Nm = 0.0, viscous_friction_Nms_per_rad = 0.0 }}
[components.load]
type = "electrical.resistor:Resistor"
parameters = {{ resistance_ohm = 59.0 }}
""",
        "road random vibration",
    )


def closed_form_load_power(sc, speed_m_s):
    """Mean power [W] in the load by linear random vibration: the pendulum linearised about
    the radial position at W = v / R0, (m r^2 + J) q'' + m r R W^2 q + k_T i = -m r a_y cos(W t)
    (its equation, docstring of pendulum/simple.py, g = 0), the armature L i' + (R_G + R_L) i =
    k_E q'; the forcing's PSD (m r)^2 / 4 [S_a(f + f_W) + S_a(|f - f_W|)] (a_y modulated by
    the rim's turn, f_W = W / 2 pi) with S_a the hub's closed form |H|^2 S_z (interpolation
    included); P = R_L integral |i / F|^2 S_F df."""
    system = sc.build()
    pendulum, generator, road = (system.components[n] for n in ("pendulum", "generator", "road"))
    m, r = pendulum.single_value("mass_kg"), pendulum.single_value("length_m")
    radius = pendulum.single_value("pivot_radius_m")
    wheel = speed_m_s / 0.31725
    inertia = m * r**2 + generator.single_value("rotor_inertia_kgm2")
    k_e, k_t = (
        generator.single_value(n) for n in ("emf_constant_Vs_per_rad", "torque_constant_Nm_per_A")
    )
    load = system.components["load"].single_value("resistance_ohm")
    resistance = generator.single_value("resistance_ohm") + load
    f = np.linspace(1e-3, 250.0, 500_001)
    road_class = road.text["road_class"]

    def hub_psd(frequency):
        frequency = np.maximum(np.abs(frequency), 1e-9)
        band = (frequency >= BAND[0] * speed_m_s) & (frequency <= BAND[1] * speed_m_s)
        psd = (
            np.abs(hub_accel_response(frequency, speed_m_s, road)) ** 2
            * iso8608.temporal_psd_m2_per_hz(frequency, speed_m_s, road_class)
            * np.sinc(frequency / speed_m_s * road.single_value("sample_spacing_m")) ** 4
        )
        return np.where(band, psd, 0.0)

    f_w = wheel / (2 * np.pi)
    forcing = (m * r) ** 2 / 4 * (hub_psd(f + f_w) + hub_psd(f - f_w))
    s = 2j * np.pi * f
    armature = k_e * s / (generator.single_value("inductance_H") * s + resistance)
    current = armature / (inertia * s**2 + k_t * armature + m * r * radius * wheel**2)
    return load * np.trapezoid(np.abs(current) ** 2 * forcing, f)


@pytest.mark.slow
def test_pendulum_harvest_under_road_noise_is_the_linear_random_vibration_closed_form():
    """Class A at 50 km/h (pendulum amplitude ~0.05 rad RMS: linear): the mean power in the
    load over one period of the road (236 s, where each of the profile's lines gives its
    power), after 20 s of settling, within 3 % of closed_form_load_power."""
    speed, settle = 50.0 / 3.6, 20.0
    period = QuarterCarRoad("road").single_value("road_length_m") / speed
    sc = random_vibration_scenario("A", 50.0, round(settle + period, 3))
    result = run(sc, engine="compiled", record=["load.E_delivered_load_J"])
    energy = result.series["load.E_delivered_load_J"]
    t = energy.index.to_numpy()
    start = np.searchsorted(t, settle)
    simulated = (energy.iloc[-1] - energy.iloc[start]) / (t[-1] - t[start])
    expected = closed_form_load_power(sc, speed)
    assert simulated == pytest.approx(expected, rel=RANDOM_VIBRATION_TOLERANCE)


@pytest.mark.parametrize("input_order", [0, 1])
def test_the_road_under_the_tyre_keeps_its_phase_with_the_rim(input_order):
    """The thesis transient on the class C road, 2 s at 1 ms: under a polynomial coupling the
    road takes the wheel's outputs at the step's start, as the pendulum does (a Taylor
    polynomial with the exact acceleration), and the distance the car has covered on the road
    is the wheel's (its angle times the rolling radius) to 1e-6 m (the polynomial's j h^3 / 6 a
    step add up to 2.3e-7 m); held, both take them at t + h and the road leads the wheel by
    v h (5 mm at 2 s), as the pendulum's rim does."""
    rough = scenario.load(str(ROOT / "scenarios" / "road_transient_c.toml"))
    rough = dataclasses.replace(
        rough, duration_s=2.0, coupling={**rough.coupling, "input_order": input_order}
    )
    recorded = ["road.road_distance_m", "wheel.hub_velocity_x_m_s", "wheel.wheel_angle_rad"]
    result = run(rough, record=recorded)
    angle = result.series["wheel.wheel_angle_rad"].to_numpy()
    wheel = (angle[0] - angle) * 0.31725  # the drive's rolling radius [m]
    lead = result.series["road.road_distance_m"].to_numpy() - wheel
    if input_order:
        np.testing.assert_allclose(lead, 0.0, rtol=0, atol=1e-6)
    else:
        speed = result.series["wheel.hub_velocity_x_m_s"].to_numpy()
        np.testing.assert_allclose(lead[1:], speed[1:] * 1e-3, rtol=0.05)
