"""Physics of the first components against closed forms and conservation laws."""

import numpy as np
import pytest
from comparisons import assert_staged_is_plain
from python_blocks import step_block

from cosim.components.electrical.resistor import Resistor
from cosim.components.generator import RPM, DCGenerator
from cosim.components.pendulum.simple import SimplePendulum
from cosim.components.wheel.vehicle import AnalyticVehicleDrive


# -- wheel ---------------------------------------------------------------------------
def test_thesis_profile_gives_111_67_rotations_in_20_s():
    wheel = AnalyticVehicleDrive("wheel")
    wheel.initialize(0.0)
    step_block(wheel, {}, 0.01, 2000)
    turns = -wheel.get_outputs()["wheel_angle_rad"] / (2 * np.pi)
    assert turns == pytest.approx(111.67, abs=0.005)


def test_wheel_outputs_are_consistent_derivatives():
    wheel = AnalyticVehicleDrive("wheel")
    wheel.initialize(0.0)
    h, samples = 1e-4, []
    for k in range(3):  # sample at t = 2, 2 + h, 2 + 2h (outputs are a closed form of time)
        wheel.do_step(2.0 + (k - 1) * h, h)
        samples.append(wheel.get_outputs())
    th = [s["wheel_angle_rad"] for s in samples]
    assert (th[2] - th[0]) / (2 * h) == pytest.approx(
        float(samples[1]["wheel_speed_rad_s"]), rel=1e-6
    )
    v = [s["hub_velocity_x_m_s"] for s in samples]
    assert (v[2] - v[0]) / (2 * h) == pytest.approx(float(samples[1]["hub_accel_x_m_s2"]), rel=1e-6)
    assert float(samples[1]["wheel_speed_rad_s"]) == pytest.approx(
        -float(samples[1]["hub_velocity_x_m_s"]) / 0.31725, rel=1e-12
    )


# -- pendulum --------------------------------------------------------------------------
def pendulum(**params):
    p = SimplePendulum("pendulum", params)
    p.initialize(0.0)
    return p


def run_pendulum(p, inputs, h, n):
    history = []
    p.set_inputs({k: np.asarray(v, dtype=float) for k, v in inputs.items()})
    for _ in range(n):
        p.do_step(p.time, h)
        history.append(p.state["x"][:2].copy())
    return np.array(history)


@pytest.mark.parametrize("inertia", [0.0, 1.18e-7])
def test_energy_is_conserved_with_the_wheel_at_rest(inertia):
    m, r, g = 0.01, 0.02, 9.81
    p = pendulum(alpha0_rad=0.4, alpha_rate0_rad_s=3.0)
    hist = run_pendulum(p, {"shaft_inertia_kgm2": inertia}, 1e-3, 3000)
    energy = 0.5 * (m * r * r + inertia) * hist[:, 1] ** 2 + m * g * r * np.sin(hist[:, 0])
    scale = m * g * r
    assert np.max(np.abs(energy - energy[0])) / scale < 1e-6
    out = (
        p.get_outputs()
    )  # the ledger: drive work = change of kinetic energy (no damping, no torque)
    kinetic0 = 0.5 * (m * r * r + inertia) * 3.0**2
    assert out["E_in_drive_J"] == pytest.approx(
        out["E_stored_kinetic_J"] - kinetic0, rel=1e-6, abs=1e-9 * scale
    )


def test_jacobi_integral_is_conserved_at_constant_wheel_speed():
    m, r, big_r, omega = 0.01, 0.02, 0.1905, 40.0
    p = pendulum(alpha0_rad=2.0, gravity_m_s2=0.0)
    hist = run_pendulum(p, {"wheel_speed_rad_s": omega}, 2e-4, 5000)
    jacobi = 0.5 * m * r * r * hist[:, 1] ** 2 - 0.5 * m * omega**2 * (
        big_r**2 + r**2 + 2 * big_r * r * np.cos(hist[:, 0])
    )
    assert np.ptp(jacobi) / (m * omega**2 * big_r * r) < 1e-6


def period(angles, h):
    up = np.where((angles[:-1] < 0) & (angles[1:] >= 0))[0]
    frac = angles[up] / (angles[up] - angles[up + 1])  # linear interpolation of the crossing
    times = (up + frac) * h
    return np.mean(np.diff(times))


def test_small_angle_frequency_is_sqrt_g_over_r():
    p = pendulum(alpha0_rad=-np.pi / 2 + 1e-3)
    hist = run_pendulum(p, {}, 2e-4, 10000)
    assert 2 * np.pi / period(hist[:, 0] + np.pi / 2, 2e-4) == pytest.approx(
        np.sqrt(9.81 / 0.02), rel=1e-4
    )


def test_radial_frequency_at_constant_wheel_speed():
    omega = 40.0
    p = pendulum(alpha0_rad=1e-3, gravity_m_s2=0.0)
    hist = run_pendulum(p, {"wheel_speed_rad_s": omega}, 2e-4, 5000)
    assert 2 * np.pi / period(hist[:, 0], 2e-4) == pytest.approx(
        omega * np.sqrt(0.1905 / 0.02), rel=1e-4
    )


def test_pendulum_ledger_closes_with_damping_and_torque():
    p = pendulum(damping_Nms_per_rad=2e-5)
    run_pendulum(
        p,
        {
            "wheel_speed_rad_s": -20.0,
            "wheel_accel_rad_s2": -5.0,
            "hub_accel_x_m_s2": 1.6,
            "shaft_torque_Nm": 1e-4,
            "shaft_damping_Nms_per_rad": 6e-6,
        },
        1e-3,
        2000,
    )
    out = p.get_outputs()
    lhs = out["E_in_drive_J"] + out["E_port_shaft_J"]
    rhs = out["E_stored_kinetic_J"] + out["E_loss_damping_J"]
    assert out["E_loss_damping_J"] > 0 and out["E_port_shaft_J"] != 0
    assert lhs == pytest.approx(rhs, rel=1e-7)


# -- generator ---------------------------------------------------------------------------
def generator(set_name="datasheet", **params):
    values = {k: v for k, v in DCGenerator.parameter_sets[set_name].items() if k != "source"}
    g = DCGenerator("generator", {**values, **params})
    g.initialize(0.0)
    return g


def test_parameter_sets_name_their_source():
    for name, values in DCGenerator.parameter_sets.items():
        assert values["source"], name
        assert set(values) - {"source"} <= set(DCGenerator("g").params)


@pytest.mark.parametrize("h", [1e-6, 1e-4, 1e-3, 1e-1])
def test_open_terminal_step_response_is_the_exact_exponential(h):
    g = generator()
    w, n = 50.0, 20
    out = step_block(g, {"shaft_speed_rad_s": w}, h, n)  # v = 0 held, R_d = 0: short circuit
    p = g.params
    i_inf = p["emf_constant_Vs_per_rad"] * w / p["resistance_ohm"]
    expected = i_inf * (1 - np.exp(-n * h * p["resistance_ohm"] / p["inductance_H"]))
    assert float(out["terminal_current_A"]) == pytest.approx(float(expected), rel=1e-10)


def chain_generator_resistor(g, r_load, w, h, n):
    """Generator and resistor coupled as the master does it (Gauss-Seidel)."""
    load = Resistor("load", {"resistance_ohm": r_load})
    load.initialize(0.0)
    g.set_inputs({"shaft_speed_rad_s": np.asarray(w)})
    currents = []
    for _ in range(n):
        lo = load.get_outputs()
        g.set_inputs(
            {
                "terminal_source_voltage_V": lo["terminal_source_voltage_V"],
                "terminal_resistance_ohm": lo["terminal_resistance_ohm"],
            }
        )
        g.do_step(g.time, h)
        load.set_inputs({"terminal_current_A": g.get_outputs()["terminal_current_A"]})
        load.do_step(load.time, h)
        currents.append(float(g.get_outputs()["terminal_current_A"]))
    return np.array(currents), load


@pytest.mark.parametrize("r_load", [1e-3, 1.0, 59.0, 200.0, 1e4, 1e6])
@pytest.mark.parametrize("h", [1e-5, 1e-3, 1e-2])
def test_stiff_armature_is_stable_and_exact_at_any_step(r_load, h):
    g = generator()
    w = 100.0
    currents, _ = chain_generator_resistor(g, r_load, w, h, 400)
    i_inf = float(g.params["emf_constant_Vs_per_rad"] * w / (g.params["resistance_ohm"] + r_load))
    tau = float(g.params["inductance_H"] / (g.params["resistance_ohm"] + r_load))
    t = h * np.arange(1, 401)
    assert np.allclose(currents, i_inf * (1 - np.exp(-t / tau)), rtol=1e-9, atol=1e-15)


def test_measured_set_reproduces_the_bench_characterisation():
    g = generator("measured")
    for rpm in (100.0, 400.0, 1000.0):
        currents, load = chain_generator_resistor(g, 59.0, rpm * RPM, 1e-3, 50)
        voltage = float(load.get_outputs()["voltage_V"])
        assert voltage == pytest.approx(59.0 * currents[-1], rel=1e-12)
        assert voltage / rpm == pytest.approx(1.576e-3, rel=1e-3)  # K_w, thesis ch. 3.2.3
        # P(w) fit [mW]: the thesis' own K_w and P fit differ by 1.2 %
        # (1.576e-3^2/59 = 4.21e-8 W/rpm^2)
        assert voltage**2 / 59.0 * 1e3 == pytest.approx(4.16e-5 * rpm**2, rel=0.015)


def test_generator_ledger_closes_to_rounding():
    g = generator()
    rng = np.random.default_rng(1)
    for w, v, rd in zip(rng.normal(0, 30, 300), rng.normal(0, 0.3, 300), rng.uniform(0, 100, 300)):
        g.set_inputs(
            {
                "shaft_speed_rad_s": np.asarray(w),
                "terminal_source_voltage_V": np.asarray(v),
                "terminal_resistance_ohm": np.asarray(rd),
            }
        )
        g.do_step(g.time, 1e-3)
    o = g.get_outputs()
    out_terms = (
        -o["E_port_terminal_J"]
        + o["E_loss_copper_J"]
        + o["E_loss_friction_J"]
        + o["E_loss_conversion_J"]
        + o["E_stored_magnetic_J"]
    )
    assert float(o["E_port_shaft_J"]) == pytest.approx(float(out_terms), rel=1e-12)


def test_generator_staged_kernel_is_the_kernel_bit_for_bit():
    """outputs and advance through the stage's w (cosim.kernel.Staged, what the compiled loop
    calls) give the plain kernel's floats: in friction's smooth and saturated ranges, at a
    zero speed of either sign, an open circuit and a short."""
    g = generator()
    # the last step's load line (0.3 V, 12.5 ohm) and tangent current: the turn-off rule runs
    # where this step's line is the bridge's off state (2.5 V, 1 Mohm)
    x0 = np.array([2e-3, 1e-4, -5e-5, 3e-5, 1e-6, 0.0, 0.3, 12.5, 1e-3])
    lines = ((0.0, np.inf), (0.3, 12.5), (-1.0, 0.0), (2.5, 1e6))
    speeds = (-300.0, -0.7, -0.0, 0.0, 1e-6, 0.4, 80.0)
    assert_staged_is_plain(g, x0, [(w, v_th, r_th) for w in speeds for v_th, r_th in lines])
