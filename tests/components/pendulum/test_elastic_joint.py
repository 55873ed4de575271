"""The elastic transducer joint (cosim/components/pendulum/elastic.py) against closed forms and
conservation: small-oscillation frequencies with the spring, energy conserved without damping
(drive work = kinetic + spring energy), end-stop contact losing exactly what its damping books."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from cosim import scenario
from cosim.components.pendulum.elastic import ElasticDoublePendulum, ElasticSimplePendulum
from cosim.errors import ConfigError
from cosim.run import run

ROOT = Path(__file__).resolve().parents[3]
ROTOR = 1.18e-7  # kg m2, the 16N78's rotor on the joint
M, R_ROD, R_RIM = 0.01, 0.02, 0.1905  # the defaults: thesis Table 2.1


def block(cls=ElasticSimplePendulum, **params):
    p = cls("pendulum", params)
    p.initialize(0.0)
    return p


def simulate(p, inputs, h, n):
    """Step n times with inputs (a function of time); the joint angles and the outputs per step."""
    angles, outputs = [], []
    for _ in range(n):
        p.set_inputs({k: float(v) for k, v in inputs(p.time).items()})
        p.do_step(p.time, h)
        angles.append(float(p.state["x"][0]))
        outputs.append(p.get_outputs())
    return np.array(angles), outputs


def frequency(signal, mean, h):
    """Angular frequency [rad/s] from the zero crossings of signal - mean (linear interpolation)."""
    s = signal - mean
    i = np.where(np.sign(s[:-1]) * np.sign(s[1:]) < 0)[0]
    crossings = (i + 1 - s[i] / (s[i + 1] - s[i])) * h
    return math.pi / np.mean(np.diff(crossings))


@pytest.mark.parametrize("k", [0.0, 1e-3, 5e-3])
def test_frequency_at_constant_wheel_speed_is_the_closed_form(k):
    """Gravity off, rim at W: omega^2 = (m r R W^2 + k) / (m r^2 + J)."""
    speed, h = 30.0, 1e-3
    p = block(gravity_m_s2=0.0, alpha0_rad=1e-3, joint_stiffness_Nm_per_rad=k)
    angles, _ = simulate(
        p,
        lambda t: {
            "wheel_speed_rad_s": speed,
            "wheel_angle_rad": speed * t,
            "shaft_inertia_kgm2": ROTOR,
        },
        h,
        3000,
    )
    closed = math.sqrt((M * R_ROD * R_RIM * speed**2 + k) / (M * R_ROD**2 + ROTOR))
    assert frequency(angles, 0.0, h) == pytest.approx(closed, rel=1e-5)


@pytest.mark.parametrize("k", [1e-3, 1e-2])
def test_frequency_hanging_at_rest_is_the_closed_form(k):
    """Wheel at rest, neutral angle at the hanging position: omega^2 = (m r g + k)/(m r^2 + J)."""
    hang, h = -math.pi / 2, 2e-4
    p = block(
        alpha0_rad=hang + 1e-3,
        joint_stiffness_Nm_per_rad=k,
        joint_neutral_angle_rad=hang,
        max_substep_s=1e-4,
    )
    angles, _ = simulate(p, lambda t: {"shaft_inertia_kgm2": ROTOR}, h, 5000)
    closed = math.sqrt((M * R_ROD * 9.81 + k) / (M * R_ROD**2 + ROTOR))
    assert frequency(angles, hang, h) == pytest.approx(closed, rel=1e-5)


def test_preload_shifts_the_equilibrium_by_preload_over_stiffness():
    """Gravity off, wheel at rest: the joint swings about q_n - tau_p / k."""
    k, preload, h = 2e-3, 4e-4, 2e-4
    p = block(gravity_m_s2=0.0, alpha0_rad=0.0, joint_stiffness_Nm_per_rad=k)
    p.set_parameters({"joint_preload_Nm": preload})
    p.initialize(0.0)
    angles, _ = simulate(p, lambda t: {}, h, 4000)
    assert 0.5 * (angles.min() + angles.max()) == pytest.approx(-preload / k, rel=1e-6)


@pytest.mark.parametrize("cls", [ElasticSimplePendulum, ElasticDoublePendulum])
def test_energy_is_conserved_without_damping(cls):
    """A large swing through the spring, rim accelerating (drive work from gravity and the rim):
    E_in_drive = change of kinetic + spring energy, undamped."""
    p = block(
        cls,
        alpha0_rad=-1.0,
        alpha_rate0_rad_s=5.0,
        joint_stiffness_Nm_per_rad=3e-3,
        joint_preload_Nm=1e-4,
        damping_Nms_per_rad=0.0,
        **(
            {"second_damping_Nms_per_rad": 0.0, "elbow_mass_kg": 1e-2}
            if cls is not ElasticSimplePendulum
            else {}
        ),
        max_substep_s=1e-4,
    )
    p.set_inputs({"shaft_inertia_kgm2": ROTOR})  # the rotor's share of the start's energy
    start = p.get_outputs()
    _, out = simulate(
        p,
        lambda t: {
            "wheel_angle_rad": 2.0 * t * t,
            "wheel_speed_rad_s": 4.0 * t,
            "wheel_accel_rad_s2": 4.0,
            "shaft_inertia_kgm2": ROTOR,
        },
        1e-3,
        1500,
    )
    spring = np.array([o["E_stored_spring_J"] for o in out]) - start["E_stored_spring_J"]
    kinetic = np.array([o["E_stored_kinetic_J"] for o in out]) - start["E_stored_kinetic_J"]
    drive = np.array([o["E_in_drive_J"] for o in out])
    assert np.ptp(spring) > 0.1 * np.ptp(kinetic)  # the spring took part
    assert np.max(np.abs(drive - kinetic - spring)) < 1e-7 * np.ptp(kinetic)
    assert all(o["E_loss_damping_J"] == 0.0 for o in out)


@pytest.mark.parametrize("c_stop", [0.0, 2e-3])
def test_end_stop_contact_loses_what_its_damping_books(c_stop):
    """Gravity off, wheel at rest, no spring: the pendulum flies into the upper stop and back.
    Kinetic energy before = kinetic + stop energy + stop loss, at every step; an undamped stop
    returns the pendulum at its incoming speed, a damped one slower."""
    speed = 2.0
    p = block(
        gravity_m_s2=0.0,
        alpha0_rad=0.0,
        alpha_rate0_rad_s=speed,
        joint_stiffness_Nm_per_rad=0.0,
        stop_upper_rad=0.1,
        stop_stiffness_Nm_per_rad=0.05,
        stop_damping_Nms_per_rad2=c_stop,
        max_substep_s=2e-5,
    )
    p.set_inputs({"shaft_inertia_kgm2": ROTOR})
    kinetic0 = p.get_outputs()["E_stored_kinetic_J"]
    angles, out = simulate(p, lambda t: {"shaft_inertia_kgm2": ROTOR}, 1e-3, 150)
    assert angles.max() > 0.1 and angles[-1] < 0.1  # it hit the stop and came back
    loss = np.array([o["E_loss_damping_J"] for o in out])
    total = np.array([o["E_stored_kinetic_J"] + o["E_stored_spring_J"] for o in out]) + loss
    # RK4 crosses the contact's kink (the stop torque's slope jumps at touch-down): ~1e-7
    assert np.max(np.abs(total - kinetic0)) < 1e-6 * kinetic0
    rebound = p.get_outputs()["joint_speed_rad_s"]
    if c_stop == 0.0:
        assert loss[-1] == 0.0 and rebound == pytest.approx(-speed, rel=1e-6)
    else:
        assert loss[-1] > 0.05 * kinetic0 and -speed < rebound < 0.0


def test_stops_in_the_wrong_order_are_a_config_error():
    with pytest.raises(ConfigError, match="stop_lower_rad .* must be below stop_upper_rad"):
        block(stop_lower_rad=0.5, stop_upper_rad=-0.5)


def test_elastic_transient_closes_its_ledger_on_both_engines():
    """The shipped elastic transient: the run's energy check passes on each engine, equal runs."""
    sc = scenario.load(str(ROOT / "scenarios" / "thesis_transient_elastic.toml"))
    sc = dataclasses.replace(sc, duration_s=4.0)
    results = [run(sc, engine=e) for e in ("python", "compiled")]
    for r in results:
        assert abs(r.balance.relative_residual) < 1e-3
        assert r.balance.terms.query("mechanism == 'spring'").size > 0
    a, b = (r.balance.terms.energy_J.to_numpy() for r in results)
    np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-12)
