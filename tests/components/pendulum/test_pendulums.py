"""Physics of every pendulum design against independent computations.

Each design's geometry is written here again by hand, as numpy position
vectors in the rim frame (the parts: mass, inertia about its centre, centre,
angle of the body relative to the rim).  Kinetic and potential energies and
the linearised mass and stiffness matrices are computed from it by finite
differences, independently of the sympy derivation, and compared with the
blocks' simulated motion and derived equations; closed forms where they exist.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from cosim import scenario
from cosim.components.pendulum.bench import (
    BenchDoublePendulum,
    BenchRottPendulum,
    BenchSimplePendulum,
)
from cosim.components.pendulum.double import DoublePendulum
from cosim.components.pendulum.rigid_rott import (
    DESIGNS,
    RigidRottPendulum,
    linearised_frequencies,
    radial_equilibrium,
)
from cosim.components.pendulum.rott import RottPendulum
from cosim.components.pendulum.simple import SimplePendulum
from cosim.components.pendulum.tilted import TiltedPendulum
from cosim.run import run

HANG = -np.pi / 2  # joint angle that points x2 down with the wheel at theta = 0


def planar(angle):
    return np.array([np.cos(angle), np.sin(angle), 0.0])


def normal(angle):
    return np.array([-np.sin(angle), np.cos(angle), 0.0])


def rods(p):
    mass = p["rod_density_kg_m3"] * p["rod_length_m"] * p["rod_width_m"] * p["rod_thickness_m"]
    return (
        mass,
        mass * (p["rod_length_m"] ** 2 + p["rod_width_m"] ** 2) / 12,
        p["rod_length_m"] / 2 - p["hole_offset_m"],
        p["rod_length_m"] - 2 * p["hole_offset_m"],
    )


# (mass [kg], inertia about the centre [kg m2], centre in the rim frame [m], body angle [rad])
# per part
def simple_parts(q, p, a):
    return [(p["mass_kg"], 0.0, a + p["length_m"] * planar(q[0]), 0.0)]


def double_parts(q, p, a):
    elbow = a + p["length_m"] / 2 * planar(q[0])
    return [
        (p["elbow_mass_kg"], 0.0, elbow, 0.0),
        (p["mass_kg"], 0.0, elbow + p["length_m"] / 2 * planar(q[0] + q[1]), 0.0),
    ]


def tilted_parts(q, p, a):
    y2 = normal(p["axis_angle_rad"])
    return [
        (
            p["mass_kg"],
            0.0,
            a + p["length_m"] * (np.cos(q[0]) * y2 + np.sin(q[0]) * np.array([0, 0, 1.0])),
            0.0,
        )
    ]


def rott_parts(q, p, a):
    r1, r2, m = p["arm_m"], p["length_m"], p["mass_kg"]
    return [
        (m, 0.0, a + r1 * normal(q[0]) + r2 * planar(q[0] + q[1]), 0.0),
        (m, 0.0, a - r1 * normal(q[0]) + r2 * planar(q[0]), 0.0),
    ]


def rigid_rott_parts(q, p, a):
    g1 = a + p["g1_x_m"] * planar(q[0]) + p["g1_y_m"] * normal(q[0])
    g2 = a + p["joint_offset_m"] * normal(q[0]) + p["g2_m"] * planar(q[1])
    return [
        (p["body1_mass_kg"], p["body1_inertia_kgm2"], g1, q[0]),
        (p["body2_mass_kg"], p["body2_inertia_kgm2"], g2, q[1]),
    ]


def bench_simple_parts(q, p, a):
    m, inertia, d, hole = rods(p)
    return [
        (m, inertia, a + d * planar(q[0]), q[0]),
        (p["tip_mass_kg"], 0.0, a + (hole + p["tip_offset_m"]) * planar(q[0]), 0.0),
    ]


def bench_double_parts(q, p, a):
    m, inertia, d, hole = rods(p)
    elbow = a + hole * planar(q[0])
    return [
        *bench_simple_parts(q, p, a)[:1],
        (m, inertia, elbow + d * planar(q[0] + q[1]), q[0] + q[1]),
        (p["tip_mass_kg"], 0.0, elbow + (hole + p["tip_offset_m"]) * planar(q[0] + q[1]), 0.0),
    ]


def bench_rott_parts(q, p, a):
    m, inertia, d, hole = rods(p)
    joint = a + d * normal(q[0])
    return [
        (m, inertia, a, q[0]),
        (
            p["counterweight_mass_kg"],
            0.0,
            a - d * normal(q[0]) + p["counterweight_drop_m"] * planar(q[0]),
            0.0,
        ),
        (m, inertia, joint + d * planar(q[0] + q[1]), q[0] + q[1]),
        (p["tip_mass_kg"], 0.0, joint + (hole + p["tip_offset_m"]) * planar(q[0] + q[1]), 0.0),
    ]


DESIGN_PARTS = {
    SimplePendulum: simple_parts,
    DoublePendulum: double_parts,
    TiltedPendulum: tilted_parts,
    RottPendulum: rott_parts,
    RigidRottPendulum: rigid_rott_parts,
    BenchSimplePendulum: bench_simple_parts,
    BenchDoublePendulum: bench_double_parts,
    BenchRottPendulum: bench_rott_parts,
}
START = {
    SimplePendulum: [0.4],
    DoublePendulum: [0.4, 0.9],
    TiltedPendulum: [2.0],
    RottPendulum: [0.4, -0.7],
    RigidRottPendulum: [0.4, -0.7],
    BenchSimplePendulum: [0.4],
    BenchDoublePendulum: [0.4, 0.9],
    BenchRottPendulum: [0.4, -0.7],
}


class Hand:
    """Energies and linearisations of a design from its hand-written parts."""

    def __init__(self, cls, params, rotor_kgm2=0.0, step=1e-6):
        self.parts, self.p, self.rotor, self.h = DESIGN_PARTS[cls], params, rotor_kgm2, step
        self.pivot = np.array([params["pivot_radius_m"], 0.0, 0.0])

    def bodies(self, q):
        return [
            *self.parts(q, self.p, self.pivot),
            (0.0, self.rotor, self.pivot, self.p["gear_ratio"] * q[0]),
        ]

    def jacobians(self, q):
        """Per part: d(centre)/dq (3 x n) and d(angle)/dq (n)."""
        q = np.asarray(q, float)
        shifted = [
            (self.bodies(q + self.h * e), self.bodies(q - self.h * e)) for e in np.eye(len(q))
        ]
        return [
            (
                np.array([(plus[k][2] - minus[k][2]) / (2 * self.h) for plus, minus in shifted]).T,
                np.array([(plus[k][3] - minus[k][3]) / (2 * self.h) for plus, minus in shifted]),
            )
            for k in range(len(shifted[0][0]))
        ]

    def mass_matrix(self, q):
        return sum(
            m * jp.T @ jp + inertia * np.outer(ja, ja)
            for (m, inertia, _, _), (jp, ja) in zip(self.bodies(q), self.jacobians(q))
        )

    def kinetic(self, q, qd):
        return 0.5 * qd @ self.mass_matrix(q) @ qd

    def potential(self, q, theta, gravity, speed):
        """Gravity (wheel at rest at theta) plus the centrifugal potential at constant speed [J]."""
        total = 0.0
        for m, _, centre, _ in self.bodies(q):
            height = np.sin(theta) * centre[0] + np.cos(theta) * centre[1]
            total += m * gravity * height - 0.5 * m * speed**2 * (centre[0] ** 2 + centre[1] ** 2)
        return total

    def frequencies(self, q, theta=0.0, gravity=9.81, speed=0.0, step=1e-4):
        q = np.asarray(q, float)
        n = len(q)
        stiffness = np.zeros((n, n))
        for i, ei in enumerate(np.eye(n) * step):
            for j, ej in enumerate(np.eye(n) * step):
                stiffness[i, j] = (
                    self.potential(q + ei + ej, theta, gravity, speed)
                    - self.potential(q + ei - ej, theta, gravity, speed)
                    - self.potential(q - ei + ej, theta, gravity, speed)
                    + self.potential(q - ei - ej, theta, gravity, speed)
                ) / (4 * step * step)
        return np.sort(
            np.sqrt(np.linalg.eigvals(np.linalg.solve(self.mass_matrix(q), stiffness)).real)
        )


def block(cls, **params):
    p = cls("pendulum", params)
    p.initialize(0.0)
    return p


def values(p):
    return {k: float(v) for k, v in p.params.items()}


def simulate(p, inputs, h, n):
    """Step ``n`` times; ``inputs`` is a dict of constants or a function of time giving one."""
    k = len(p.coordinates)
    history = []
    for _ in range(n):
        given = inputs(p.time) if callable(inputs) else inputs
        p.set_inputs({key: np.asarray(v, dtype=float) for key, v in given.items()})
        p.do_step(p.time, h)
        history.append(p.state["x"][: 2 * k].copy())
    return np.array(history)[:, :k], np.array(history)[:, k:]


def start_params(cls):
    """A large swing without damping; the double pendulum's elbow mass made 10 g so that
    passing the stretched (near-singular) configuration stays accurate."""
    start = {f"{c}0_rad": a for c, a in zip(cls.coordinates, START[cls])} | {
        f"{c}_rate0_rad_s": 2.0 for c in cls.coordinates
    }
    return (
        start
        | undamped(cls)
        | ({"elbow_mass_kg": 1e-2} if cls is DoublePendulum else {})
        | {"max_substep_s": 2e-4}
    )


def undamped(cls):
    return {name: 0.0 for name in cls.damping_parameters}


# -- invariants without damping ----------------------------------------------------
@pytest.mark.parametrize("cls", list(DESIGN_PARTS))
def test_energy_is_conserved_with_the_wheel_at_rest(cls):
    rotor, theta = 2e-7, 0.3
    p = block(cls, **start_params(cls), gear_ratio=3.0)
    q, qd = simulate(p, {"shaft_inertia_kgm2": rotor, "wheel_angle_rad": theta}, 1e-3, 250)
    hand = Hand(cls, values(p), rotor)
    kinetic = np.array([hand.kinetic(a, b) for a, b in zip(q, qd)])
    potential = np.array([hand.potential(a, theta, 9.81, 0.0) for a in q])
    assert np.ptp(kinetic + potential) / np.ptp(kinetic) < 1e-6
    assert np.ptp(q[:, 0]) > 0.1  # it moved


@pytest.mark.parametrize("cls", list(DESIGN_PARTS))
def test_jacobi_integral_is_conserved_at_constant_wheel_speed(cls):
    speed = 40.0
    p = block(cls, **start_params(cls), gravity_m_s2=0.0)
    q, qd = simulate(p, {"wheel_speed_rad_s": speed}, 1e-3, 300)
    hand = Hand(cls, values(p))
    kinetic = np.array([hand.kinetic(a, b) for a, b in zip(q, qd)])
    potential = np.array([hand.potential(a, 0.0, 0.0, speed) for a in q])
    assert np.ptp(kinetic + potential) / np.ptp(kinetic) < 1e-6


# -- small oscillations ------------------------------------------------------------------
HANGING = {
    SimplePendulum: [HANG],
    DoublePendulum: [HANG, 0],
    TiltedPendulum: [np.pi],
    RottPendulum: [HANG, 0],
    RigidRottPendulum: [HANG, 0.3],
    BenchSimplePendulum: [HANG],
    BenchDoublePendulum: [HANG, 0],
    BenchRottPendulum: [HANG, 0],
}


BENCH_TIP = {"tip_offset_m": 4e-3}  # off the far hole: the hand geometry checks the offset


@pytest.mark.parametrize("cls", list(DESIGN_PARTS))
def test_derived_linearisation_matches_the_hand_geometry(cls):
    p = block(cls, **(BENCH_TIP if "tip_offset_m" in cls("x", {}).params else {}))
    q = HANGING[cls] if cls is not RigidRottPendulum else fsolve_hanging(p)
    assert linearised_frequencies(p, 0.0, q, gravity=True) == pytest.approx(
        Hand(cls, values(p)).frequencies(q), rel=1e-5
    )


def fsolve_hanging(p):
    hand = Hand(RigidRottPendulum, values(p))
    return minimize(
        lambda q: hand.potential(q, 0.0, 9.81, 0.0), HANGING[RigidRottPendulum], tol=1e-14
    ).x


def test_double_pendulum_frequencies_are_the_closed_form():
    p = block(DoublePendulum)
    m, m_b, half = 0.01, 1e-4, 0.01
    closed = [
        np.sqrt(9.81 / half * (m_b + m) / m_b * (1 + s * np.sqrt(m / (m_b + m)))) for s in (-1, 1)
    ]
    assert linearised_frequencies(p, 0.0, HANGING[DoublePendulum], gravity=True) == pytest.approx(
        closed, rel=1e-6
    )


def test_tilted_pendulum_frequencies_are_the_closed_forms():
    r, big_r, tilt, speed = 0.02, 0.1905, np.pi / 4, 40.0
    p = block(TiltedPendulum, axis_angle_rad=tilt)
    at_rest = linearised_frequencies(p, 0.0, [np.pi], gravity=True)
    assert at_rest[0] == pytest.approx(np.sqrt(9.81 * np.cos(tilt) / r), rel=1e-6)
    spinning = linearised_frequencies(p, speed, [np.pi])
    assert spinning[0] == pytest.approx(speed * np.sqrt((r + big_r * np.sin(tilt)) / r), rel=1e-6)


def period(signal, h):
    s = signal - np.mean(signal)
    up = np.where((s[:-1] < 0) & (s[1:] >= 0))[0]
    return np.mean(np.diff((up + s[up] / (s[up] - s[up + 1])) * h))


@pytest.mark.parametrize("parameter_set, ratio", [(None, math.sqrt(7)), ("rott_2to1", 2.0)])
def test_rott_modes_are_the_two_partial_pendulums(parameter_set, ratio):
    params = {
        k: v for k, v in RottPendulum.parameter_sets.get(parameter_set, {}).items() if k != "source"
    }
    p = block(RottPendulum, **params)
    r1, r2 = float(p.params["arm_m"]), float(p.params["length_m"])
    closed = [np.sqrt(9.81 * r2 / (2 * r1**2 + r2**2)), np.sqrt(9.81 / r2)]
    assert linearised_frequencies(p, 0.0, HANGING[RottPendulum], gravity=True) == pytest.approx(
        closed, rel=1e-6
    )
    h, eps = 2e-4, 1e-3  # the modes from simulated motion: link 2 alone, link 2 translating
    beta_only = block(
        RottPendulum, **params, **undamped(RottPendulum), alpha0_rad=HANG, beta0_rad=eps
    )
    alpha_beta = block(
        RottPendulum, **params, **undamped(RottPendulum), alpha0_rad=HANG + eps, beta0_rad=-eps
    )
    w_small = 2 * np.pi / period(simulate(beta_only, {}, h, 3000)[0][:, 1], h)
    w_large = 2 * np.pi / period(simulate(alpha_beta, {}, h, 6000)[0][:, 0], h)
    assert w_small / w_large == pytest.approx(ratio, rel=2e-3)


def test_bench_simple_pendulum_is_the_compound_pendulum():
    p = block(BenchSimplePendulum)
    m, inertia, d, hole = rods(values(p))
    tip = 5.8e-3
    closed = np.sqrt(9.81 * (m * d + tip * hole) / (inertia + m * d * d + tip * hole * hole))
    assert linearised_frequencies(p, 0.0, [HANG], gravity=True)[0] == pytest.approx(
        closed, rel=1e-6
    )


# thesis Tables 3.2 (rod on the shaft, 59 ohm) and 3.3 (second rod, the first held): tip mass
# [kg] -> measured natural frequency [Hz]
TABLE_3_2_HZ = {0.0: 2.57, 6.577e-3: 2.50, 12.440e-3: 2.49}
TABLE_3_3_HZ = {0.0: 2.93, 6.577e-3: 2.70, 12.440e-3: 2.69}
BENCH_SHAFT_KGM2 = 3.1e-6  # scenarios/bench_constant_simple_uncalibrated.toml: the shaft line


@pytest.mark.parametrize(
    ("table", "shaft_kgm2"), [(TABLE_3_2_HZ, BENCH_SHAFT_KGM2), (TABLE_3_3_HZ, 0)]
)
def test_the_bench_geometry_gives_the_measured_natural_frequencies(table, shaft_kgm2):
    """The bench scenarios' tip at the rod's end and shaft-line inertia reproduce the
    frequencies the thesis measured within 2.2 %; the tip at the far hole with the rotor's
    datasheet 1.18 g cm2 alone gives 2.84 Hz against 2.50 Hz (docs/calibration.md)."""
    for mass, measured in table.items():
        p = block(BenchSimplePendulum, tip_mass_kg=mass or 1e-9, tip_offset_m=6.5e-3)
        p.set_inputs({"shaft_inertia_kgm2": np.asarray(shaft_kgm2, dtype=float)})
        hz = linearised_frequencies(p, 0.0, [HANG], gravity=True)[0] / (2 * np.pi)
        assert hz == pytest.approx(measured, rel=0.022), (mass, hz)
    p = block(BenchSimplePendulum, tip_mass_kg=6.577e-3)
    p.set_inputs({"shaft_inertia_kgm2": np.asarray(1.18e-8)})
    assert linearised_frequencies(p, 0.0, [HANG], gravity=True)[0] / (2 * np.pi) > 2.8


@pytest.mark.parametrize("shaft_line", [False, True])
def test_bench_rott_partial_frequencies_are_two_to_one(shaft_line):
    """Rott's definition (thesis ch. 3.3.2.3): link 2 alone, link 1 with link 2 lumped at B;
    the block's defaults with the rotor alone, the bench scenario's with its shaft line."""
    if shaft_line:
        system = scenario.load("scenarios/bench_constant_rott.toml").build()
        p = {k: float(v) for k, v in system.components["pendulum"].params.items()}
        shaft = float(system.components["generator"].params["rotor_inertia_kgm2"])
        assert shaft == BENCH_SHAFT_KGM2
    else:
        p, shaft = values(block(BenchRottPendulum)), 0.0
    m, inertia, d, hole = rods(p)
    tip, cw, drop = p["tip_mass_kg"], p["counterweight_mass_kg"], p["counterweight_drop_m"]
    lt = hole + p["tip_offset_m"]
    small = np.sqrt(9.81 * (m * d + tip * lt) / (inertia + m * d * d + tip * lt * lt))
    lumped = inertia + (m + tip) * d * d + cw * (d * d + drop * drop) + shaft
    large = np.sqrt(9.81 * cw * drop / lumped)
    assert small / large == pytest.approx(2.0, rel=1e-3)


# -- rigid Rott: radial equilibrium and frequencies at 55 rad/s ------------------------------------
PRINTED_EQUILIBRIUM_DEG = {"design1": -3.04, "design2": -24.73}


def rigid(name):
    return block(RigidRottPendulum, **{k: v for k, v in DESIGNS[name].items() if k != "source"})


@pytest.mark.parametrize("name", list(DESIGNS))
def test_radial_equilibrium_solves_the_hand_geometry(name):
    p = rigid(name)
    q = radial_equilibrium(p, 55.0)
    hand = Hand(RigidRottPendulum, values(p))
    independent = minimize(
        lambda x: hand.potential(x, 0.0, 0.0, 55.0),
        [0.0, 0.0],
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-16},
    ).x
    assert q == pytest.approx(independent, abs=1e-6)
    joint = (
        np.array([p.params["pivot_radius_m"], 0.0])
        + float(p.params["joint_offset_m"]) * normal(q[0])[:2]
    )
    assert q[1] == pytest.approx(np.arctan2(joint[1], joint[0]), abs=1e-9)  # P2 lies along O -> B
    assert radial_equilibrium(p, 20.0) == pytest.approx(q, abs=1e-9)  # independent of the speed


@pytest.mark.parametrize("name", list(DESIGNS))
def test_printed_equilibrium_is_eq_4_17_with_alpha0_equal_minus_beta0(name):
    """The thesis' values solve R sin(beta0) = b cos(alpha0 - beta0) with alpha0 = -beta0
    imposed."""
    p = DESIGNS[name]
    beta0 = -np.radians(PRINTED_EQUILIBRIUM_DEG[name])
    assert p["pivot_radius_m"] * np.sin(beta0) == pytest.approx(
        p["joint_offset_m"] * np.cos(2 * beta0), rel=2e-3
    )


@pytest.mark.parametrize("name", list(DESIGNS))
def test_linearised_frequencies_at_55_rad_s_match_the_hand_geometry(name):
    p = rigid(name)
    q = radial_equilibrium(p, 55.0)
    derived = linearised_frequencies(p, 55.0, q)
    assert derived == pytest.approx(
        Hand(RigidRottPendulum, values(p)).frequencies(q, gravity=0.0, speed=55.0), rel=1e-5
    )
    assert derived == pytest.approx(
        linearised_frequencies(p, 27.5, q) * 2, rel=1e-6
    )  # proportional to the speed


# -- joints, gear, stiff damping, regularisation ---------------------------------------------------
@pytest.mark.parametrize("cls", [DoublePendulum, RigidRottPendulum, BenchRottPendulum])
def test_ledger_closes_with_damped_joints_gear_and_torque(cls):
    p = block(cls, damping_Nms_per_rad=2e-5, second_damping_Nms_per_rad=1e-5, gear_ratio=4.0)
    simulate(
        p,
        {
            "wheel_speed_rad_s": -20.0,
            "wheel_accel_rad_s2": -5.0,
            "hub_accel_x_m_s2": 1.6,
            "shaft_torque_Nm": 1e-5,
            "shaft_damping_Nms_per_rad": 1e-7,
            "shaft_inertia_kgm2": 1e-7,
        },
        1e-3,
        1000,
    )
    out = p.get_outputs()
    assert out["E_loss_damping_J"] > 0 and out["E_port_shaft_J"] != 0
    assert out["shaft_speed_rad_s"] == pytest.approx(4.0 * out["joint_speed_rad_s"])
    assert out["E_in_drive_J"] + out[
        "E_port_shaft_J"
    ] == pytest.approx(  # starting at rest relative to the rim
        out["E_stored_kinetic_J"] + out["E_loss_damping_J"], rel=1e-6
    )


def test_stiff_damping_matches_an_independent_solution():
    """c = 0.5 N m s/rad on the point mass (c / (m r^2) = 1.25e5 1/s): Radau IIA takes over
    from RK4."""
    m, r, big_r, c, g = 0.01, 0.02, 0.1905, 0.5, 9.81
    wheel_speed, accel = -30.0, -4.0
    p = block(SimplePendulum, damping_Nms_per_rad=c, alpha0_rad=HANG)
    q, _ = simulate(
        p,
        lambda t: {
            "wheel_angle_rad": wheel_speed * t + 0.5 * accel * t * t,
            "wheel_speed_rad_s": wheel_speed + accel * t,
            "wheel_accel_rad_s2": accel,
        },
        1e-2,
        100,
    )

    def rhs(t, y):
        th, thd = wheel_speed * t + 0.5 * accel * t * t, wheel_speed + accel * t
        a, ad = y
        return [
            ad,
            (
                -m * r * big_r * (thd**2 * np.sin(a) + accel * np.cos(a))
                - m * r * r * accel
                - m * r * g * np.cos(th + a)
                - c * ad
            )
            / (m * r * r),
        ]

    ref = solve_ivp(
        rhs, (0, 1.0), [HANG, 0.0], method="Radau", rtol=1e-10, atol=1e-12, t_eval=[1.0]
    )
    assert q[-1, 0] == pytest.approx(ref.y[0, -1], abs=1e-6)


def transient(design, **overrides):
    sc = scenario.load(f"scenarios/thesis_transient_{design}.toml")
    sc.duration_s = 3.0
    return run(sc, overrides)


def test_double_pendulum_result_does_not_depend_on_the_elbow_regularisation():
    """RMS joint speed of the thesis transient for elbow masses 4e-4, 1e-4 (default), 2.5e-5 kg:
    the default is within 1 % of the smallest, and the change shrinks with the elbow mass
    (first order: a quarter of the mass, about a quarter of the change)."""
    rms = [
        transient("double", **{"pendulum.elbow_mass_kg": mb}).metrics["transducer_speed_rms_rad_s"]
        for mb in (4e-4, 1e-4, 2.5e-5)
    ]
    assert rms[1] == pytest.approx(rms[2], rel=1e-2)
    assert 2.0 < (rms[0] - rms[1]) / (rms[1] - rms[2]) < 8.0
