"""The transducer joint's bearing friction (tau_f = mu_r |F_A|, located stick phases): the
Coulomb-damped free oscillation against its closed form, the ledger, mu_r = 0 unchanged."""

import numpy as np
import pytest

from cosim.components.pendulum.bench import BenchDoublePendulum, BenchSimplePendulum
from cosim.components.pendulum.simple import SimplePendulum

HANG = -np.pi / 2
M, R_ROD, G = 0.01, 0.02, 9.81


def run(p, h, n, inputs):
    """Step the block n times by h with the inputs (name -> function of time), recording x."""
    xs = []
    for _ in range(n):
        p.set_inputs({k: np.asarray(f(p.time), dtype=float) for k, f in inputs.items()})
        p.do_step(p.time, h)
        xs.append(np.array(p.x, dtype=float))
    return np.array(xs)


AT_REST = {"wheel_angle_rad": lambda t: 0.0, "wheel_speed_rad_s": lambda t: 0.0}


def test_coulomb_damped_swing_loses_two_tau_over_k_per_half_swing_and_sticks_in_the_dead_band():
    """Disk at rest, point mass released from 0.02 rad: tau_f = mu_r m g (the centripetal part of
    the load, m r q'^2, is 4e-4 of it), k = m g r, so each half swing's amplitude falls by
    2 tau_f / k = 2 mu_r / r (Den Hartog, Mechanical Vibrations, sec. 8.2), and the pendulum sticks
    at the first turning point inside |q| <= tau_f / k."""
    mu_r, start = 1e-5, 0.0203
    band = mu_r / R_ROD
    p = SimplePendulum("pendulum", {"alpha0_rad": HANG + start, "bearing_friction_radius_m": mu_r})
    p.initialize(0.0)
    xs = run(p, 1e-3, 4000, AT_REST)
    q = xs[:, 0] - HANG
    turning = [q[i] for i in range(1, len(q) - 1) if (q[i] - q[i - 1]) * (q[i + 1] - q[i]) < 0]
    expected = []
    amplitude = start
    while amplitude > band:
        amplitude -= 2 * band
        expected.append(abs(amplitude))
    assert len(turning) >= 10
    got = [abs(v) for v in turning[: len(expected)]]
    assert np.allclose(got, expected[: len(got)], atol=0.01 * band)
    final = expected[-1] * (-1) ** len(expected)
    assert q[-1] == pytest.approx(final, abs=0.01 * band)
    assert abs(q[-1]) <= band
    assert np.all(xs[-1000:, 1] == 0.0)  # stuck: at rest, not creeping
    assert np.all(xs[-1000:, 0] == xs[-1, 0])


def ledger_gap(p):
    out = p.get_outputs()
    supplied = out["E_in_drive_J"] + out["E_port_shaft_J"]
    return supplied, out["E_stored_kinetic_J"] + out["E_loss_damping_J"]


@pytest.mark.parametrize("speed", [-25.0, -11.0])
def test_ledger_closes_with_the_bearing_stuck_and_slipping(speed):
    """The bench pendulum on a disk spun up to a speed where it sticks (25 rad/s) or swings (11
    rad/s), with a generator torque: drive + port = kinetic + loss, the bearing's loss in it."""
    p = BenchSimplePendulum(
        "pendulum",
        {"alpha0_rad": HANG, "bearing_friction_radius_m": 2e-3, "damping_Nms_per_rad": 1e-5},
    )
    p.initialize(0.0)

    def omega(t):
        return speed * min(t / 2.0, 1.0)

    def angle(t):
        return speed * (t * t / 4.0 if t < 2.0 else t - 1.0)

    inputs = {
        "wheel_angle_rad": angle,
        "wheel_speed_rad_s": omega,
        "wheel_accel_rad_s2": lambda t: speed / 2.0 if t < 2.0 else 0.0,
        "shaft_damping_Nms_per_rad": lambda t: 8e-6,
    }
    xs = run(p, 1e-3, 5000, inputs)
    supplied, used = ledger_gap(p)
    loss_damping = float(np.sum(1e-5 * xs[:, 1] ** 2) * 1e-3)
    assert p.get_outputs()["E_loss_damping_J"] > 2 * loss_damping  # the bearing's loss counts
    assert supplied == pytest.approx(used, rel=1e-6, abs=1e-9 * abs(supplied))
    stuck = np.mean(xs[:, 1] == 0.0)
    assert (stuck > 0.1) if speed == -25.0 else (stuck < 0.5)


def test_zero_bearing_friction_runs_the_frictionless_kernel():
    """mu_r = 0 and a vanishing mu_r give the same swing to ~mu_r (the friction path is the
    continuous limit of the frictionless one, which mu_r = 0 runs bit for bit: the previous
    results are the ones tests/components/pendulum/test_pendulums.py and
    tests/coupling/test_engine_equality.py check)."""
    states = []
    for mu_r in (0.0, 1e-12):
        p = SimplePendulum(
            "pendulum", {"alpha0_rad": HANG + 0.3, "bearing_friction_radius_m": mu_r}
        )
        p.initialize(0.0)
        states.append(run(p, 1e-3, 500, AT_REST)[-1])
    assert states[0][:2] == pytest.approx(states[1][:2], abs=1e-8)
    assert states[0][3] == 0.0 < states[1][3]


def test_a_stuck_first_link_leaves_the_second_a_compound_pendulum_on_a_fixed_elbow():
    """Bench double pendulum, disk at rest, a bearing that never lets go (mu_r = 1 m): link 1
    stays where it hangs, link 2 swings about the fixed elbow as the bench simple pendulum (one
    rod and the tip mass about a hole, rotor inertia 0) swings about its pivot: beta(t) is
    alpha(t) + pi/2 of that pendulum, the row-1 equation solved with alpha'' = 0."""
    double = BenchDoublePendulum(
        "pendulum", {"alpha0_rad": HANG, "beta0_rad": 0.4, "bearing_friction_radius_m": 1.0}
    )
    single = BenchSimplePendulum("pendulum", {"alpha0_rad": HANG + 0.4})
    for p in (double, single):
        p.initialize(0.0)
    xs_double = run(double, 1e-3, 1500, AT_REST)
    xs_single = run(single, 1e-3, 1500, AT_REST)
    assert np.all(xs_double[:, 0] == HANG) and np.all(xs_double[:, 2] == 0.0)
    assert np.ptp(xs_double[:, 1]) > 0.7  # it swings
    assert xs_double[:, 1] == pytest.approx(xs_single[:, 0] - HANG, abs=1e-12)
    assert xs_double[:, 3] == pytest.approx(xs_single[:, 1], abs=1e-11)
    supplied, used = ledger_gap(double)
    assert supplied == pytest.approx(used, abs=1e-12)


def test_ledger_closes_with_stick_slip_of_a_double_pendulum_on_a_spinning_disk():
    p = BenchDoublePendulum(
        "pendulum",
        {"alpha0_rad": 0.0, "bearing_friction_radius_m": 1e-3, "second_damping_Nms_per_rad": 1e-6},
    )
    p.initialize(0.0)
    w = -20.0
    inputs = {"wheel_angle_rad": lambda t: w * t, "wheel_speed_rad_s": lambda t: w}
    xs = run(p, 1e-3, 3000, inputs)
    assert 0.05 < np.mean(xs[:, 2] == 0.0) < 0.95  # both phases
    supplied, used = ledger_gap(p)
    assert supplied == pytest.approx(used, rel=1e-6)


def bench_reference(rpm, mu_r, c, t_end, inertia):
    """The bench simple pendulum on a disk at constant speed W (theta = W t) written by hand, with
    tau_f = mu_r m |a_G - g_vec| (a_G at alpha'' = 0) and the stick and let-go instants located
    by scipy's event finder: alpha(t) and alpha'(t) on a grid (rtol 1e-10)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    mass = 7850.0 * 47e-3 * 13e-3 * 4e-3
    d, spacing, tip, big_r = 47e-3 / 2 - 6.5e-3, 47e-3 - 13e-3, 5.8e-3, 0.19
    m_total, moment = mass + tip, mass * d + tip * spacing
    i_a = mass * ((47e-3**2 + 13e-3**2) / 12 + d**2) + tip * spacing**2 + inertia
    w = rpm * 2 * np.pi / 60

    def drive(t, a):
        return -moment * G * np.cos(w * t + a) - moment * big_r * w * w * np.sin(a)

    def load(t, a, ad):
        phi = w * t + a
        x = -big_r * w * w * np.cos(w * t) - moment / m_total * (w + ad) ** 2 * np.cos(phi)
        y = -big_r * w * w * np.sin(w * t) - moment / m_total * (w + ad) ** 2 * np.sin(phi) + G
        return m_total * np.hypot(x, y)

    def held(t, a):
        return abs(drive(t, a)) - mu_r * load(t, a, 0.0)

    grid = np.linspace(0.0, t_end, 201)
    t, y, samples, let_go = 0.0, np.array([0.0, 0.0]), {}, False
    while t < t_end:
        if y[1] == 0.0 and not let_go and held(t, y[0]) <= 0.0:  # stuck until the bearing lets go
            probe = np.arange(t, t_end, 1e-3)
            go = [k for k, s in enumerate(probe) if held(s, y[0]) > 0.0]
            t_go = t_end
            if go:
                t_go = brentq(held, probe[go[0] - 1], probe[go[0]], args=(y[0],), xtol=1e-14)
            samples |= {s: (y[0], 0.0) for s in grid if t <= s <= t_go}
            t, let_go = t_go, True
            continue
        sign = np.sign(y[1]) or np.sign(drive(t, y[0]))
        let_go = False

        def rhs(s, z, sign=sign):
            return [z[1], (drive(s, z[0]) - c * z[1] - sign * mu_r * load(s, z[0], z[1])) / i_a]

        def stop(s, z, sign=sign, start=t):
            return z[1] if s > start else sign

        stop.terminal, stop.direction = True, -sign
        sol = solve_ivp(
            rhs,
            (t, t_end),
            y,
            events=stop,
            dense_output=True,
            rtol=1e-10,
            atol=1e-13,
            max_step=1e-3,
        )
        samples |= {s: tuple(sol.sol(s)) for s in grid if t <= s <= sol.t[-1]}
        t, y = sol.t[-1], np.array([sol.y[0, -1], 0.0 if sol.status == 1 else sol.y[1, -1]])
    return grid, np.array([samples[s] for s in grid])


@pytest.mark.parametrize("rpm, mu_r", [(150.0, 2e-3), (243.0, 1e-3)])
def test_stick_slip_on_the_spinning_bench_disk_matches_an_event_located_reference(rpm, mu_r):
    """The bench pendulum from rest on the disk at constant speed, with viscous damping and the
    bearing friction: its angle and speed against the scipy solution with located events (the
    kernel locates them by bisection: both agree to ~1e-9 rad, the stuck samples exactly)."""
    c, inertia, t_end, h = 1e-5, 1.18e-7, 2.0, 1e-3
    grid, ref = bench_reference(rpm, mu_r, c, t_end, inertia)
    w = rpm * 2 * np.pi / 60
    p = BenchSimplePendulum(
        "pendulum", {"alpha0_rad": 0.0, "bearing_friction_radius_m": mu_r, "damping_Nms_per_rad": c}
    )
    p.initialize(0.0)
    inputs = {
        "wheel_angle_rad": lambda t: w * t,
        "wheel_speed_rad_s": lambda t: w,
        "shaft_inertia_kgm2": lambda t: inertia,
    }
    xs = run(p, h, int(round(t_end / h)), inputs)
    at = np.rint(grid[1:] / h).astype(int) - 1
    stuck_ref = ref[1:, 1] == 0.0
    assert 0.05 < np.mean(stuck_ref) < 0.95  # both phases in the comparison
    assert np.array_equal(xs[at, 1] == 0.0, stuck_ref)
    assert xs[at, 0] == pytest.approx(ref[1:, 0], abs=1e-7)
    assert xs[at, 1] == pytest.approx(ref[1:, 1], abs=1e-6)
