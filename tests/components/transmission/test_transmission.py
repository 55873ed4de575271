"""The transmission blocks (cosim/components/transmission/): the gear train's closed forms and
direction-dependent loss, a unit gear equal to direct drive; the freewheel-and-spring's events
against an independent event-located solution (scipy), its spring energy at release, its ledger
through releases, and both in a system on both engines."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from comparisons import assert_same, every_output
from scipy.integrate import solve_ivp

from cosim import scenario
from cosim.components.pendulum.double import DoublePendulum
from cosim.components.transmission.freewheel import FreewheelSpring
from cosim.components.transmission.gear import GearTrain
from cosim.errors import ConfigError
from cosim.run import run

ROOT = Path(__file__).resolve().parents[3]
ROTOR = 1.18e-7  # kg m2, the 16N78's rotor

CONNECTIONS = """connections = [
  "wheel -> pendulum",
  "pendulum.shaft_speed_rad_s -> transmission.input_speed_rad_s",{extra}
  "transmission.input_torque_Nm -> pendulum.shaft_torque_Nm",
  "transmission.input_damping_Nms_per_rad -> pendulum.shaft_damping_Nms_per_rad",
  "transmission.input_inertia_kgm2 -> pendulum.shaft_inertia_kgm2",
  "transmission.output_speed_rad_s -> generator.shaft_speed_rad_s",
  "generator.shaft_torque_Nm -> transmission.output_torque_Nm",
  "generator.shaft_damping_Nms_per_rad -> transmission.output_damping_Nms_per_rad",
  "generator.shaft_inertia_kgm2 -> transmission.output_inertia_kgm2",
  "generator -> load",
  "load -> generator",
]
"""
WORK = '\n  "pendulum.E_port_shaft_J -> transmission.input_work_J",'


def thesis_with(tmp_path, transmission, extra="", seconds=20.0):
    """The default scenario (thesis transient) with a transmission between pendulum and
    generator."""
    path = tmp_path / "with_transmission.toml"
    path.write_text(
        '[scenario]\nextends = "builtin:thesis_transient"\nname = "with_transmission"\n'
        + CONNECTIONS.format(extra=extra)
        + f"\n[components.transmission]\n{transmission}\n"
    )
    return dataclasses.replace(scenario.load(str(path)), duration_s=seconds)


def block(cls, **params):
    b = cls("transmission", params)
    b.initialize(0.0)
    return b


# -- gear train ----------------------------------------------------------------------------
@pytest.mark.parametrize("torque, forward", [(2e-4, True), (-2e-4, False)])
def test_gear_reflects_torque_damping_inertia_by_the_closed_forms(torque, forward):
    n, eta, w_in, d, j = 5.0, 0.8, 3.0, 6e-6, ROTOR
    g = block(GearTrain, ratio=n, efficiency=eta, input_gear_inertia_kgm2=1e-8)
    g.set_parameters({"output_gear_inertia_kgm2": 2e-8})
    g.initialize(0.0)
    g.set_inputs(
        {
            "input_speed_rad_s": w_in,
            "output_torque_Nm": torque,
            "output_damping_Nms_per_rad": d,
            "output_inertia_kgm2": j,
        }
    )
    out = g.get_outputs()
    factor = 1 / eta if forward else eta
    assert out["output_speed_rad_s"] == pytest.approx(n * w_in, rel=1e-15)
    assert out["input_torque_Nm"] == pytest.approx(n * torque * factor, rel=1e-15)
    assert out["input_damping_Nms_per_rad"] == pytest.approx(n * n * d * factor, rel=1e-15)
    assert out["input_inertia_kgm2"] == pytest.approx(1e-8 + n * n * (2e-8 + j), rel=1e-15)
    h = 1e-3
    g.do_step(0.0, h)
    out = g.get_outputs()
    p_out = torque * n * w_in
    expected_loss = (1 / eta - 1) * p_out * h if forward else (1 - eta) * abs(p_out) * h
    assert out["E_loss_gear_J"] == pytest.approx(expected_loss, rel=1e-12)
    assert out["E_loss_gear_J"] > 0
    assert out["E_port_input_J"] + out["E_port_output_J"] == pytest.approx(
        out["E_loss_gear_J"], rel=1e-12
    )


def test_gear_parameters_out_of_range_are_config_errors():
    with pytest.raises(ConfigError, match=r"transmission.efficiency must be in \(0, 1\]"):
        block(GearTrain, efficiency=1.2)
    with pytest.raises(ConfigError, match="transmission.ratio must be > 0"):
        block(GearTrain, ratio=0.0)


def test_unit_gear_without_loss_is_direct_drive(tmp_path):
    """Ratio 1, efficiency 1: the thesis transient through the gear equals the direct drive."""
    direct = run(dataclasses.replace(scenario.load("builtin:thesis_transient"), duration_s=5.0))
    geared = run(
        thesis_with(
            tmp_path,
            'type = "transmission.gear:GearTrain"\nparameters = { ratio = 1.0, efficiency = 1.0 }',
            seconds=5.0,
        )
    )
    a, b = direct.series, geared.series
    for column in ("pendulum.joint_angle_rad", "generator.terminal_current_A"):
        scale = np.abs(a[column]).max()
        assert np.max(np.abs(a[column] - b[column])) <= 1e-9 * scale, column
    assert geared.balance.terms.query("mechanism == 'gear'").energy_J.abs().max() < 1e-15


def test_gear_system_ledger_closes_and_books_the_mesh_loss(tmp_path):
    r = run(
        thesis_with(
            tmp_path,
            'type = "transmission.gear:GearTrain"\nparameters = { ratio = 5.0, efficiency = 0.9 }',
            seconds=5.0,
        )
    )
    terms = r.balance.terms.set_index(["component", "mechanism"]).energy_J
    port_out = -terms["transmission", "output"]
    assert terms["transmission", "gear"] == pytest.approx(
        terms["transmission", "input"] - port_out, rel=1e-12
    )
    assert 0 < terms["transmission", "gear"] < 0.2 * terms["transmission", "input"]
    assert abs(r.balance.relative_residual) < 1e-3


# -- freewheel and spring: standalone, against an independent solution ------------------------
K, THETA_REL, THETA_LOCK, DAMPER, POWER = 1e-4, 4 * math.pi, math.pi, 2e-6, 5e-3


def freewheel(**params):
    return block(
        FreewheelSpring,
        spring_stiffness_Nm_per_rad=K,
        release_angle_rad=THETA_REL,
        lock_angle_rad=THETA_LOCK,
        initial_wound_angle_rad=THETA_LOCK,
        **params,
    )


def drive(b, h, n, power=POWER):
    """Step the block n times: a driver doing ``power`` [W] on the arbor (its port energy falling
    at that rate, its shaft turning forward), the generator a linear damper tau = d w (so the
    block's linearisation tau0 + d (w - w0) is exact).  Per step: (time, outputs)."""
    history = []
    for i in range(n):
        w = float(b.get_outputs()["output_speed_rad_s"])
        b.set_inputs(
            {
                "input_speed_rad_s": 1.0,
                "input_work_J": -power * (i + 1) * h,  # Gauss-Seidel: the driver stepped first
                "output_torque_Nm": DAMPER * w,
                "output_damping_Nms_per_rad": DAMPER,
                "output_inertia_kgm2": ROTOR,
            }
        )
        b.do_step(b.time, h)
        history.append((b.time, b.get_outputs()))
    return history


def reference(t_end, power=POWER, n=1.0):
    """The same mechanism by scipy's solve_ivp (DOP853, event location), from the start: the
    driver's work winds from the third step (the first one sets the block's reference; in the
    second the clutch, free at the start, catches the shaft turning forward, its work a loss)."""
    t, theta, w, releases, h0 = 1e-3, THETA_LOCK, 0.0, 0, 2e-3

    def locked(_, y):
        return [power / (K * y[0]), -DAMPER * y[1] / ROTOR]

    def released(_, y):
        return [power / (K * y[0]) - y[1] / n, (K * y[0] / n - DAMPER * y[1]) / ROTOR]

    def wound(_, y):
        return y[0] - THETA_REL

    def unwound(_, y):
        return y[0] - THETA_LOCK

    wound.terminal, unwound.terminal = True, True
    wound.direction, unwound.direction = 1, -1
    phase = locked
    t = h0
    while t < t_end:
        event = wound if phase is locked else unwound
        sol = solve_ivp(
            phase, (t, t_end), [theta, w], method="DOP853", rtol=1e-13, atol=1e-15, events=event
        )
        t, (theta, w) = sol.t[-1], sol.y[:, -1]
        if sol.status == 1:  # an event: switch
            theta = THETA_REL if phase is locked else THETA_LOCK
            releases += phase is locked
            phase = released if phase is locked else locked
    return theta, w, releases


def test_freewheel_events_match_an_independent_event_located_solution():
    h, steps = 1e-3, 4000
    history = drive(freewheel(), h, steps)
    out = history[-1][1]
    theta, w, releases = reference(steps * h)
    assert out["release_count"] == releases >= 2
    assert out["wound_angle_rad"] == pytest.approx(theta, rel=1e-8)
    assert out["output_speed_rad_s"] == pytest.approx(w, rel=1e-7, abs=1e-9 * 300)


def test_spring_energy_at_release_is_half_k_theta_release_squared():
    """The release falls inside a step (the winding time is no multiple of it): the spring
    holds 1/2 k theta_rel^2 when the pawl lets go, not the step end's overshoot."""
    h = 1e-3
    history = drive(freewheel(), h, 1600, power=POWER * 1.0001)
    first = next(out for _, out in history if out["release_count"] == 1)
    assert first["release_spring_energy_J"] == pytest.approx(0.5 * K * THETA_REL**2, rel=1e-15)
    overshoot = 0.5 * K * (THETA_REL + POWER / (K * THETA_REL) * h) ** 2  # a step-end release
    assert abs(overshoot - 0.5 * K * THETA_REL**2) > 1e-6 * overshoot


def test_freewheel_ledger_closes_through_releases():
    """port in + port out = change of spring + rotor energy + clutch loss, to <= 1e-9 of the
    work put in, at every step through two releases and locks."""
    b = freewheel()
    start = b.get_outputs()
    history = drive(b, 1e-3, 4000)
    releasing = [out["releasing"] for _, out in history]
    assert sum(np.diff(releasing) > 0) >= 2 and sum(np.diff(releasing) < 0) >= 2
    worst = 0.0
    for _, out in history:
        residual = (
            out["E_port_input_J"]
            + out["E_port_output_J"]
            - (out["E_stored_spring_J"] - start["E_stored_spring_J"])
            - out["E_stored_rotor_J"]
            - out["E_loss_clutch_J"]
        )
        worst = max(worst, abs(residual))
    assert worst <= 1e-9 * history[-1][1]["E_port_input_J"]


@pytest.mark.parametrize(
    "params, message",
    [
        ({"lock_angle_rad": 20.0}, "lock_angle_rad .* must be below release_angle_rad"),
        ({"initial_wound_angle_rad": 1.0}, "initial_wound_angle_rad .* must be at least"),
        ({"two_way": 0.5}, "two_way must be 0 or 1"),
    ],
)
def test_freewheel_parameters_out_of_range_are_config_errors(params, message):
    with pytest.raises(ConfigError, match=message):
        block(FreewheelSpring, **params)


# -- freewheel and spring in a system ----------------------------------------------------------
FREEWHEEL = (
    'type = "transmission.freewheel:FreewheelSpring"\n'
    "parameters = { spring_stiffness_Nm_per_rad = 1e-4, release_angle_rad = 12.566370614359172, "
    "arbor_inertia_kgm2 = 1.18e-7 }"
)


def test_freewheel_system_releases_and_its_bond_conserves_energy(tmp_path):
    r = run(thesis_with(tmp_path, FREEWHEEL, WORK), record=["transmission.release_count"])
    assert r.series["transmission.release_count"].iloc[-1] >= 1
    coupling = r.balance.as_dict()["coupling_by_bond_J"]
    assert abs(coupling["pendulum.shaft <-> transmission.input"]) < 1e-12 * r.balance.input_J
    assert abs(r.balance.relative_residual) < 1e-3
    assert r.metrics["harvested_electrical_J"] > 0


def test_freewheel_system_is_the_same_on_both_engines(tmp_path):
    """Through a release (the spring wound near its release point at the start)."""
    sc = thesis_with(
        tmp_path,
        FREEWHEEL.replace("}", ", initial_wound_angle_rad = 12.5 }"),
        WORK,
        seconds=2.0,
    )
    python = run(sc, record=every_output(sc), engine="python")
    compiled = run(sc, record=every_output(sc), engine="compiled")
    assert python.series["transmission.release_count"].iloc[-1] >= 1
    assert_same(python, compiled)


# -- freewheel on the double pendulum: the clutch's stick phases against an event-located solution
SPIN, ALPHA0, C2, T_WIND = 30.0, 0.3, 1e-6, 2.0  # rad/s, rad, N m s/rad, s
DOUBLE = {"alpha0_rad": ALPHA0, "second_damping_Nms_per_rad": C2, "max_substep_s": 1.5e-4}
NO_RELEASE = {
    "spring_stiffness_Nm_per_rad": K,
    "release_angle_rad": 1e4,
    "lock_angle_rad": THETA_LOCK,
    "initial_wound_angle_rad": THETA_LOCK,
    "arbor_inertia_kgm2": ROTOR,
}


def wind_double_pendulum(h, two_way):
    """The WLTC chain's double pendulum on a rim turning at SPIN, winding the spring from its
    set-up through the clutch (no release), the two blocks stepped Gauss-Seidel by h as the
    master does: the freewheel's outputs at the end."""
    p = DoublePendulum("pendulum", DOUBLE)
    f = block(FreewheelSpring, **NO_RELEASE, two_way=float(two_way))
    p.initialize(0.0)
    for i in range(round(T_WIND / h)):
        t, out = i * h, f.get_outputs()
        p.set_inputs(
            {
                "wheel_angle_rad": SPIN * t,
                "wheel_speed_rad_s": SPIN,
                "wheel_accel_rad_s2": 0.0,
                "shaft_torque_Nm": out["input_torque_Nm"],
                "shaft_damping_Nms_per_rad": out["input_damping_Nms_per_rad"],
                "shaft_inertia_kgm2": out["input_inertia_kgm2"],
            }
        )
        p.do_step(t, h)
        shaft = p.get_outputs()
        f.set_inputs(
            {
                "input_speed_rad_s": shaft["shaft_speed_rad_s"],
                "input_work_J": shaft["E_port_shaft_J"],
                "output_torque_Nm": 0.0,
                "output_damping_Nms_per_rad": 0.0,
                "output_inertia_kgm2": ROTOR,
            }
        )
        f.do_step(t, h)
    return f.get_outputs()


def wound_reference(two_way):
    """The same chain by solve_ivp (DOP853, events located), with the clutch exact: slipping
    forward (torque k theta on joint 0, theta' = q0') until q0' = 0; turning back free (no
    torque; two-way: slipping backward, torque -k theta, theta' = -q0') until q0' comes back
    through 0; stuck (q0' = q0'' = 0, q1'' = F1 / M11 from row 1, the clutch holding
    tau_h = F0 - M01 q1'' from row 0) while tau_h is inside the band [0, k theta] (two-way:
    [-k theta, k theta]), slipping the way tau_h leaves it.  The equations of motion M q'' = F
    are the pendulum's derivation (evaluate_model, joint 1's viscous torque added).  Returns
    (spring energy wound [J], stick phases)."""
    p = DoublePendulum("pendulum", DOUBLE)
    p.initialize(0.0)
    p.set_inputs({"shaft_inertia_kgm2": ROTOR})
    back = -1.0 if two_way else 0.0  # the clutch's torque / (k theta) while the shaft turns back

    def model(t, y, tau):
        kinematics = (SPIN * t, SPIN, 0.0, 0.0, 0.0)
        return p.evaluate_model(y[0:2], y[2:4], kinematics, [-tau, -C2 * y[3]])[:2]

    def slipping(c):
        def rates(t, y):
            acc = np.linalg.solve(*model(t, y, c * K * y[4]))
            return [y[2], y[3], acc[0], acc[1], c * y[2]]

        return rates

    forward, backward = slipping(1.0), slipping(back)

    def held(t, y):
        m, f = model(t, [y[0], y[1], 0.0, y[3]], 0.0)
        acc1 = f[1] / m[1, 1]
        return acc1, f[0] - m[0, 1] * acc1

    def stuck(t, y):
        return [0.0, y[3], 0.0, held(t, y)[0], 0.0]

    def stops(_, y):
        return y[2]

    def lets_go_back(t, y):
        return held(t, y)[1] - back * K * y[4]

    def slips_on(t, y):
        return held(t, y)[1] - K * y[4]

    for event in (stops, lets_go_back, slips_on):
        event.terminal = True
    lets_go_back.direction, slips_on.direction = -1, 1

    def mode_at(t, y):
        tau = held(t, y)[1]
        return forward if tau > K * y[4] else backward if tau < back * K * y[4] else stuck

    t, y, phases = 0.0, [ALPHA0, 0.0, 0.0, 0.0, THETA_LOCK], 0
    mode = mode_at(t, y)
    while True:
        if mode is stuck:
            events = [lets_go_back, slips_on]
        else:
            stops.direction = -1 if mode is forward else 1
            events = [stops]
        sol = solve_ivp(
            mode, (t, T_WIND), y, method="DOP853", rtol=1e-11, atol=1e-13, events=events
        )
        t, y = sol.t[-1], list(sol.y[:, -1])
        if sol.status != 1:
            return 0.5 * K * (y[4] ** 2 - THETA_LOCK**2), phases
        if mode is stuck:
            mode = backward if len(sol.t_events[0]) else forward
        else:
            y[2] = 0.0
            mode = mode_at(t, y)
            phases += mode is stuck


@pytest.mark.parametrize("two_way", [False, True])
def test_freewheel_on_the_double_pendulum_converges_to_the_event_located_stick_slip(two_way):
    """The clutch stops the light joint (its effective inertia ~1e-7 kg m2 with the elbow free)
    dozens of times in 2 s.  Held over the step, its torque chattered through each stick phase
    and, one-way at 1 ms, wound 6.9 % too little, and 0.6 % too much at 0.5 to 0.125 ms (the
    wrong limit); with the stick as its own mode (tau = D w) the spring's wound energy is within
    1 % of the exact solution at 1 ms and 0.1 % at 0.25 ms (measured one-way -0.52 % and -0.05 %,
    two-way -0.19 % and -0.02 %), it changes by less than 1 % from 1 to 0.25 ms (the issue's
    criterion), the stick's loss is under 1 % of the port's work, and port in = spring wound +
    clutch loss (the rotor never turns)."""
    exact, phases = wound_reference(two_way)
    assert phases >= 20
    wound = {}
    for h in (1e-3, 2.5e-4):
        out = wind_double_pendulum(h, two_way)
        wound[h] = out["E_stored_spring_J"] - 0.5 * K * THETA_LOCK**2
        assert out["E_loss_clutch_J"] < 1e-2 * out["E_port_input_J"]
        assert out["E_port_input_J"] == pytest.approx(wound[h] + out["E_loss_clutch_J"], rel=1e-12)
    assert wound[1e-3] == pytest.approx(exact, rel=1e-2)
    assert wound[2.5e-4] == pytest.approx(exact, rel=1e-3)
    assert abs(wound[1e-3] / wound[2.5e-4] - 1.0) < 1e-2
