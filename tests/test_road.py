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

from cosim import scenario
from cosim.components.road import iso8608
from cosim.components.road.quarter_car import (
    PROFILE,
    SAMPLES,
    SPACING,
    QuarterCarRoad,
    _advance,
    _outputs,
)
from cosim.errors import ConfigError
from cosim.run import run, run_batch

ROOT = Path(__file__).resolve().parents[1]
SPACING_M, SAMPLES_N = 0.05, 2**16
BAND = (0.011, 2.83)  # cycles/m
PSD_TOLERANCE = 0.10  # Welch over 1/3-octave bands: ~60 averages a band at the low end
CAR = dict(ms=290.0, mu=35.0, ks=22e3, cs=1500.0, kt=200e3)


def closed_form_hub_transmissibility(f_hz, ms, mu, ks, cs, kt):
    """z_u'' / z_r of the quarter car at f [Hz] (module docstring of quarter_car.py)."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    body = ms * s**2 + cs * s + ks
    hub = mu * s**2 + cs * s + ks + kt
    return s**2 * kt * body / (body * hub - (cs * s + ks) ** 2)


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


def sine_road_response(f_hz, speed_m_s=20.0, seconds=6.0, step_s=1e-3):
    """Amplitude and phase [rad] of the block's hub acceleration on a unit sine road."""
    block = QuarterCarRoad("road", {"road_class": "smooth"})
    block.initialize()
    p, x = block.p.copy(), block.x.copy()
    wavelength = speed_m_s / f_hz
    p[SPACING] = wavelength / 64  # 64 samples a wavelength: the linear interpolation is exact
    samples = int(p[SAMPLES])
    p[PROFILE:] = np.sin(2 * np.pi * np.arange(samples) / 64)
    u, y = np.array([speed_m_s, 0.0]), np.empty(len(block.names("output")))
    times, accel = [], []
    for k in range(round(seconds / step_s)):
        _outputs(p, x, u, y)
        times.append(k * step_s)
        accel.append(y[0])
        _advance(p, x, u, k * step_s, step_s)
    t, a = np.array(times), np.array(accel)
    settled = t >= seconds - 2.0  # the body mode (1.4 Hz, 30 % damping) has decayed
    w = 2 * np.pi * f_hz
    basis = np.column_stack([np.sin(w * t[settled]), np.cos(w * t[settled])])
    (b_sin, b_cos), *_ = np.linalg.lstsq(basis, a[settled], rcond=None)
    return math.hypot(b_sin, b_cos), math.atan2(b_cos, b_sin)


@pytest.mark.parametrize("f_hz", [1.0, 1.4, 5.0, 12.7, 25.0])
def test_hub_transmissibility_matches_the_closed_form(f_hz):
    gain, phase = sine_road_response(f_hz)
    expected = closed_form_hub_transmissibility(f_hz, **CAR)
    assert gain == pytest.approx(abs(expected), rel=2e-3)
    assert math.remainder(phase - np.angle(expected), 2 * math.pi) == pytest.approx(0, abs=3e-3)


def test_python_control_model_is_the_closed_form():
    block = QuarterCarRoad("road")
    f = np.array([0.3, 1.4, 12.7, 40.0])
    response = block.model()(2j * np.pi * f)[0, 0]  # output 0 (hub acceleration), input 0
    np.testing.assert_allclose(response, closed_form_hub_transmissibility(f, **CAR), rtol=1e-10)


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
