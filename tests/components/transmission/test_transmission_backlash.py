"""The gear train's backlash (cosim/components/transmission/gear.py): without it the gear is the
rigid one whatever the contact parameters; with it, the free flight across the gap and the
elastic contact against their closed forms, the lost motion on a reversal, a stiff contact with
a vanishing gap against the rigid gear plus the rotor's inertia torque, the block's own ledger
through many contacts, and the gear in a system on both engines."""

import math

import numpy as np
import pytest
from comparisons import assert_same, every_output
from scipy.optimize import brentq
from test_transmission import ROTOR, block, thesis_with

from cosim.components.transmission.gear import GearTrain
from cosim.errors import ConfigError
from cosim.run import run

N, K_C = 5.0, 0.2  # ratio; contact stiffness [N m/rad] at the input shaft
GEAR = 'type = "transmission.gear:GearTrain"\nparameters = {{ ratio = 5.0, efficiency = 0.9{} }}'


def drive(g, h, steps, speed, load=lambda w: (0.0, 0.0)):
    """Step the gear ``steps`` times at the input speed ``speed(t)`` [rad/s] (held over each
    step), the generator a torque ``load(w) = (tau, d tau/dw)`` at the rotor speed it was given.
    Per step: (end time, outputs)."""
    history = []
    for _ in range(steps):
        w = float(g.get_outputs()["output_speed_rad_s"])
        tau, damping = load(w)
        g.set_inputs(
            {
                "input_speed_rad_s": speed(g.time),
                "output_torque_Nm": tau,
                "output_damping_Nms_per_rad": damping,
                "output_inertia_kgm2": ROTOR,
            }
        )
        g.do_step(g.time, h)
        history.append((g.time, g.get_outputs()))
    return history


def lash(**params):
    return block(GearTrain, ratio=N, contact_stiffness_Nm_per_rad=K_C, **params)


# -- no backlash: the rigid gear ------------------------------------------------------------
def test_without_backlash_the_contact_parameters_change_nothing(tmp_path):
    """b = 0 is the rigid gear of before: a system run is the same, bit for bit, whatever the
    contact's stiffness and damping, and the backlash outputs stay at rest."""
    record = [f"transmission.{v}" for v in block(GearTrain).names("output")]
    default = run(thesis_with(tmp_path, GEAR.format(""), seconds=3.0), record=record)
    other = run(
        thesis_with(
            tmp_path,
            GEAR.format(
                ", backlash_rad = 0.0, contact_stiffness_Nm_per_rad = 7.0, "
                "contact_damping_ratio = 0.05"
            ),
            seconds=3.0,
        ),
        record=record,
    )
    assert default.series.equals(other.series)
    assert default.metrics["harvested_electrical_J"] > 0
    series = default.series
    for column in ("E_stored_rotor_J", "E_stored_contact_J", "E_loss_contact_J", "lash_angle_rad"):
        assert (series[f"transmission.{column}"] == 0.0).all(), column
    assert (series["transmission.contact_flank"] == 1.0).all()


def test_backlash_parameters_out_of_range_are_config_errors():
    with pytest.raises(ConfigError, match="transmission.backlash_rad must be >= 0"):
        block(GearTrain, backlash_rad=-0.01)
    with pytest.raises(ConfigError, match="transmission.contact_stiffness_Nm_per_rad must be > 0"):
        block(GearTrain, backlash_rad=0.01, contact_stiffness_Nm_per_rad=0.0)


# -- closed forms ------------------------------------------------------------------------------
def test_free_flight_across_the_gap_and_an_elastic_contact_match_the_closed_form():
    """Input at a held speed W from mid-gap, rotor at rest, no load, eta = 1, zeta = 0: the
    driving flank touches at t1 = b / (2 W); the undamped contact lasts pi / omega_c,
    omega_c = sqrt(k_c / (n^2 J)), and throws the rotor off at 2 n W (restitution 1 against the
    driver); it crosses the gap in b / W and the reverse flank stops it dead (relative speed
    back to 0), and so on.  Between contacts phi is linear in time with those event times."""
    b, w, h = 0.02, 2.0, 1e-4
    g = lash(efficiency=1.0, backlash_rad=b, contact_damping_ratio=0.0)
    history = drive(g, h, 1000, lambda t: w)
    omega = math.sqrt(K_C / (N * N * ROTOR))
    t1 = b / (2 * w)
    t2 = t1 + math.pi / omega  # off the driving flank at 2 n W
    t3 = t2 + b / w  # onto the reverse flank
    t4 = t3 + math.pi / omega  # off it, at rest
    t5 = t4 + b / w  # onto the driving flank again
    checked = 0
    for t, out in history:
        phi, speed = out["lash_angle_rad"], out["output_speed_rad_s"]
        if t < t1:
            expected = (w * t, 0.0)
        elif t2 < t < t3:
            expected = (b / 2 - w * (t - t2), 2 * N * w)
        elif t4 < t < t5:
            expected = (-b / 2 + w * (t - t4), 0.0)
        else:
            continue
        checked += 1
        # to the RK4's phase error over a contact (sub-steps of 0.02 / omega_c): ~1e-9
        assert phi == pytest.approx(expected[0], abs=1e-8 * b), t
        assert speed == pytest.approx(expected[1], abs=1e-8 * N * w), t
        assert out["contact_flank"] == 0.0 and out["input_torque_Nm"] == 0.0
    assert checked >= 240  # t < t1, (t2, t3), (t4, t5): 50 + 100 + 100 steps


def test_lost_motion_on_reversal_matches_the_closed_form():
    """Driven forward on the driving flank against a damper tau = d w, the input reverses to -W:
    the flank lets go at once (k_c s < 2 c_c W), the rotor coasts down, w = w_r exp(-d t / J),
    and the lash angle runs phi = phi_r - W t - (w_r / n)(J / d)(1 - exp(-d t / J)) until the
    reverse flank touches, phi = -b/2: the input turns W t* while the gear transmits nothing."""
    b, w, h, damping = 0.03, 3.0, 1e-4, 6e-6
    g = lash(efficiency=0.9, backlash_rad=b, contact_damping_ratio=0.5)
    forward = drive(g, h, 5000, lambda t: w, lambda v: (damping * v, damping))
    reversed_at, start = forward[-1]
    phi_r, w_r = start["lash_angle_rad"], start["output_speed_rad_s"]
    # steady on the driving flank: the deflection carries n^2 d W / eta
    assert phi_r - b / 2 == pytest.approx(N * N * damping * w / (0.9 * K_C), rel=1e-6)
    assert w_r == pytest.approx(N * w, rel=1e-9)
    tau = ROTOR / damping

    def phi(t):
        return phi_r - w * t - (w_r / N) * tau * (1 - math.exp(-t / tau))

    t_star = brentq(lambda t: phi(t) + b / 2, 0.0, 1.0)
    back = drive(g, h, int(t_star / h) + 20, lambda t: -w, lambda v: (damping * v, damping))
    free = [(t - reversed_at, out) for t, out in back if t - reversed_at < t_star]
    assert len(free) == int(t_star / h)  # contact again in the step holding t*
    for t, out in free:
        assert out["contact_flank"] == 0.0
        assert out["lash_angle_rad"] == pytest.approx(phi(t), abs=1e-9 * b)
        assert out["output_speed_rad_s"] == pytest.approx(w_r * math.exp(-t / tau), rel=1e-8)
    first = next(out for t, out in back if t - reversed_at >= t_star)
    assert first["contact_flank"] == -1.0


def test_a_stiff_contact_with_a_vanishing_gap_is_the_rigid_gear_plus_the_rotor_inertia():
    """b -> 0 and omega_c >> the driving frequency: the contact torque is the rigid gear's
    n tau_out (eta = 1) plus the torque that accelerates the rotor, n^2 J W', which the rigid
    gear leaves to the driving shaft (its reflected inertia)."""
    h, omega, amplitude, damping = 1e-4, 10.0, 20.0, 6e-6
    g = block(
        GearTrain, ratio=N, efficiency=1.0, backlash_rad=1e-7, contact_stiffness_Nm_per_rad=2.0
    )
    history = drive(
        g, h, 3000, lambda t: amplitude * math.sin(omega * t), lambda v: (damping * v, damping)
    )
    t = np.array([t for t, _ in history])[1000:]
    torque = np.array([out["input_torque_Nm"] for _, out in history])[1000:]
    speed, accel = amplitude * np.sin(omega * t), amplitude * omega * np.cos(omega * t)
    rigid = N * N * (damping * speed + ROTOR * accel)
    rms = np.sqrt(np.mean(rigid**2))
    assert np.sqrt(np.mean((torque - rigid) ** 2)) < 0.02 * rms


# -- ledger ------------------------------------------------------------------------------------
def test_the_ledger_closes_through_many_contacts():
    """Input reversing, a damper and a Coulomb-like torque as load, eta = 0.8, zeta = 0.3:
    input = mesh loss + contact loss + contact spring + rotor + delivered to <= 1e-9 of the input
    at every step.  The RK4's own error is ~1e-11 of it here; an event handled one sub-step late
    (the touch-down missed) leaves ~1e-4, a term left out more."""
    b, h = 0.02, 2e-4
    g = lash(efficiency=0.8, backlash_rad=b, contact_damping_ratio=0.3)

    def load(v):
        return 6e-6 * v + 2e-5 * math.tanh(v / 0.5), 6e-6 + 2e-5 / 0.5 / math.cosh(v / 0.5) ** 2

    history = drive(
        g, h, 10000, lambda t: 15.0 * math.sin(7.0 * t) + 4.0 * math.sin(23.0 * t), load
    )
    flanks = np.array([out["contact_flank"] for _, out in history])
    assert (flanks == 1).sum() > 100 and (flanks == -1).sum() > 100 and (flanks == 0).sum() > 100
    worst, previous = 0.0, (0.0, 0.0)
    for _, out in history:
        residual = (
            out["E_port_input_J"]
            + out["E_port_output_J"]
            - out["E_loss_gear_J"]
            - out["E_loss_contact_J"]
            - out["E_stored_contact_J"]
            - out["E_stored_rotor_J"]
        )
        worst = max(worst, abs(residual))
        losses = (out["E_loss_gear_J"], out["E_loss_contact_J"])
        assert all(now >= before - 1e-15 for now, before in zip(losses, previous))
        previous = losses
    final = history[-1][1]
    assert final["E_loss_gear_J"] > 0.05 * final["E_port_input_J"] > 0
    assert final["E_loss_contact_J"] > 0
    assert worst <= 1e-9 * final["E_port_input_J"]


# -- in a system -------------------------------------------------------------------------------
BACKLASH = GEAR.format(", backlash_rad = 0.02")


def test_backlash_in_the_thesis_transient_closes_the_system_ledger(tmp_path):
    sc = thesis_with(tmp_path, BACKLASH, seconds=5.0)
    r = run(sc, record=["transmission.contact_flank"])
    flanks = r.series["transmission.contact_flank"]
    assert flanks.max() == 1.0 and flanks.min() == -1.0 and (flanks == 0.0).any()
    terms = r.balance.terms.set_index(["component", "kind", "mechanism"]).energy_J
    assert terms["transmission", "loss", "contact"] > 0
    assert abs(r.balance.relative_residual) < 5e-3
    assert r.metrics["harvested_electrical_J"] > 0
    check = next(c for c in r.step_checks if c["component"] == "transmission")
    omega = math.sqrt(0.9 * K_C / (N * N * 1.18e-7))
    assert check["period_s"] == pytest.approx(2 * math.pi / omega, rel=1e-3)


def test_backlash_is_the_same_on_both_engines(tmp_path):
    sc = thesis_with(tmp_path, BACKLASH, seconds=2.0)
    python = run(sc, record=every_output(sc), engine="python")
    compiled = run(sc, record=every_output(sc), engine="compiled")
    assert (python.series["transmission.contact_flank"] == 0.0).any()
    assert_same(python, compiled)


def test_the_estimate_warns_when_the_macro_step_misses_the_contact_mode(tmp_path):
    """A stiff contact at 1 ms: the harvest is 1.3 % above its converged 0.2854 mJ (0.2857 at
    0.25 ms, 0.2854 at 62.5 us); the step check names the mode, the estimate warns."""
    stiff = GEAR.format(", backlash_rad = 0.02, contact_stiffness_Nm_per_rad = 1.0")
    r = run(thesis_with(tmp_path, stiff, seconds=0.5), estimate_error=True)
    check = next(c for c in r.step_checks if c["component"] == "transmission")
    assert check["what"].startswith("tooth contact mode")
    assert r.metrics["harvested_electrical_J"] / 0.2854e-3 - 1 > 0.01
    assert any(
        m.startswith("estimated error of harvested_electrical_J") for m in r.accuracy.messages
    )
