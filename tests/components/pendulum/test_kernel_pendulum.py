"""The pendulums' generated kernels: the stiff Radau IIA path against tight scipy
solutions, its energy ledger, batches, the disk cache (no sympy in a warm process)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.cache import cache_dir
from cosim.components.pendulum import codegen
from cosim.components.pendulum.double import DoublePendulum
from cosim.components.pendulum.rigid_rott import RigidRottPendulum
from cosim.components.pendulum.simple import SimplePendulum

ROOT = Path(__file__).resolve().parents[3]
HANG = -np.pi / 2
M, R_ROD, BIG_R, G = 0.01, 0.02, 0.1905, 9.81
SPEED0, ACCEL = -30.0, -4.0  # wheel speed [rad/s] and acceleration [rad/s2]


def wheel(t):
    return {
        "wheel_angle_rad": SPEED0 * t + 0.5 * ACCEL * t * t,
        "wheel_speed_rad_s": SPEED0 + ACCEL * t,
        "wheel_accel_rad_s2": ACCEL,
    }


def simple_reference(c, t_end, shaft_torque=0.0, hub_accel_y=lambda t: 0.0):
    """The simple pendulum with its ledger (drive, loss, port) written by hand, Radau rtol 1e-10;
    ``hub_accel_y(t)`` [m/s2] adds to gravity (the hub's vertical acceleration)."""

    def rhs(t, y):
        th, thd = SPEED0 * t + 0.5 * ACCEL * t * t, SPEED0 + ACCEL * t
        a, ad = y[:2]
        drive_force = (
            -M * R_ROD * BIG_R * (thd**2 * np.sin(a) + ACCEL * np.cos(a))
            - M * R_ROD**2 * ACCEL
            - M * R_ROD * (G + hub_accel_y(t)) * np.cos(th + a)
        )
        add = (drive_force - c * ad - shaft_torque) / (M * R_ROD**2)
        return [ad, add, drive_force * ad, c * ad * ad, -shaft_torque * ad]

    return solve_ivp(
        rhs, (0, t_end), [HANG, 0.0, 0.0, 0.0, 0.0], method="Radau", rtol=1e-10, atol=1e-13
    ).y[:, -1]


def run_block(p, h, n, extra=None):
    for _ in range(n):
        p.set_inputs(
            {k: np.asarray(v, dtype=float) for k, v in {**wheel(p.time), **(extra or {})}.items()}
        )
        p.do_step(p.time, h)
    return p


@pytest.mark.parametrize("c, substep", [(0.01, 2e-3), (0.5, 5e-4)])
def test_stiff_radau_matches_a_tight_scipy_solution_and_the_ledger_closes(c, substep):
    rate_step = c / (M * R_ROD**2) * substep
    assert rate_step > codegen.STIFF_RATE_STEP  # the Radau IIA path, not RK4
    p = SimplePendulum(
        "pendulum", {"damping_Nms_per_rad": c, "alpha0_rad": HANG, "max_substep_s": substep}
    )
    p.initialize(0.0)
    run_block(p, 1e-2, 100, {"shaft_torque_Nm": 1e-4})
    ref = simple_reference(c, 1.0, shaft_torque=1e-4)
    x = p.x
    assert x[0] == pytest.approx(ref[0], abs=1e-9)
    assert x[1] == pytest.approx(ref[1], abs=1e-7 * max(1.0, abs(ref[1])))
    for got, want in zip(x[2:], ref[2:]):  # drive, loss, port integrals
        assert got == pytest.approx(want, rel=1e-7)
    out = p.get_outputs()
    assert out["E_in_drive_J"] + out["E_port_shaft_J"] == pytest.approx(
        out["E_stored_kinetic_J"] + out["E_loss_damping_J"], rel=1e-9
    )


SHAKE_M_S2, SHAKE_HZ = 30.0, 25.0  # the hub's vertical acceleration A sin(2 pi f t)


def shake(t):
    return SHAKE_M_S2 * np.sin(2 * np.pi * SHAKE_HZ * t)


def shake_line(t, h):
    """The least-squares line through :func:`shake` over [t, t + h]: (its mean, its slope),
    by 8-point Gauss-Legendre quadrature (exact to round-off for this smooth a signal)."""
    nodes, weights = np.polynomial.legendre.leggauss(8)
    u = 0.5 * h * nodes  # about the middle
    a = shake(t + 0.5 * h + u)
    return 0.5 * np.sum(weights * a), 12 / h**3 * 0.5 * h * np.sum(weights * a * u)


@pytest.mark.parametrize("c, substep", [(0.0, 5e-4), (0.5, 5e-4)])
def test_the_hub_acceleration_is_a_line_over_the_step(c, substep):
    """A 25 Hz, 30 m/s2 vertical shake given per 1 ms step as its line (mean and slope) against
    the tight scipy solution of the exact shake, on the RK4 path (c = 0) and the Radau IIA
    path (c = 0.5): within a hundredth of the error of the same mean held (slope unconnected),
    which is itself not small (the line is integrated, not the mean alone)."""
    h, n = 1e-3, 200
    ref = simple_reference(c, h * n, hub_accel_y=shake)
    errors = []
    for with_slope in (True, False):
        p = SimplePendulum(
            "pendulum", {"damping_Nms_per_rad": c, "alpha0_rad": HANG, "max_substep_s": substep}
        )
        p.initialize(0.0)
        for _ in range(n):
            mean, slope = shake_line(p.time, h)
            line = {"hub_accel_y_m_s2": mean, "hub_accel_y_slope_m_s3": slope * with_slope}
            p.set_inputs(
                {k: np.asarray(v, dtype=float) for k, v in {**wheel(p.time), **line}.items()}
            )
            p.do_step(p.time, h)
        swing = np.abs(ref[:3] - [HANG, 0.0, 0.0])  # the angle from hanging, speed, drive
        errors.append(np.abs(p.x[:3] - ref[:3]) / swing)
    line_error, held_error = errors
    assert np.all(line_error < held_error / 100), (line_error, held_error)
    assert np.all(held_error > 1e-7)


def test_stiff_path_ledger_closes_for_a_double_pendulum_with_gear_and_shaft_damping():
    """Stiff through the light elbow and the transducer's linearised torque (n^2 d)."""
    p = DoublePendulum("pendulum", {"damping_Nms_per_rad": 0.01, "gear_ratio": 3.0})
    p.initialize(0.0)
    shaft = {"shaft_torque_Nm": 2e-5, "shaft_damping_Nms_per_rad": 1e-3, "shaft_inertia_kgm2": 1e-8}
    run_block(p, 5e-2, 20, shaft)
    out = p.get_outputs()
    assert out["E_loss_damping_J"] > 0 and out["E_port_shaft_J"] < 0
    assert out["E_in_drive_J"] + out["E_port_shaft_J"] == pytest.approx(
        out["E_stored_kinetic_J"] + out["E_loss_damping_J"], rel=1e-8
    )


def test_stiff_double_pendulum_converges_with_the_sub_step():
    """The Radau IIA result at the default sub-step against one 8 times finer."""
    results = []
    for substep in (5e-4, 6.25e-5):
        p = DoublePendulum("pendulum", {"damping_Nms_per_rad": 0.01, "max_substep_s": substep})
        p.initialize(0.0)
        results.append(run_block(p, 5e-2, 20).x.copy())
    np.testing.assert_allclose(results[0][:4], results[1][:4], rtol=0, atol=1e-7)


@pytest.mark.parametrize("cls", [SimplePendulum, DoublePendulum, RigidRottPendulum])
def test_each_variant_of_a_batch_is_the_single_block(cls):
    damping = [0.0, 0.3]  # one RK4 variant, one stiff variant
    batch = cls("pendulum", {"damping_Nms_per_rad": damping}, batch_shape=(2,))
    batch.initialize(0.0)
    singles = [cls("pendulum", {"damping_Nms_per_rad": c}) for c in damping]
    for s in singles:
        s.initialize(0.0)
    for block in (batch, *singles):
        run_block(block, 1e-2, 20, {"shaft_torque_Nm": 1e-5})
    for k, s in enumerate(singles):
        assert np.array_equal(batch.x[k], s.x)
        assert batch.get_outputs()["E_stored_kinetic_J"][k] == s.get_outputs()["E_stored_kinetic_J"]


@pytest.mark.slow
def test_kernel_layout_and_generated_module():
    p = DoublePendulum("pendulum")
    p.initialize(0.0)
    assert p.state_names == (
        "alpha",
        "beta",
        "alpha_rate",
        "beta_rate",
        "E_in_drive",
        "E_loss_damping",
        "E_port_shaft",
    )
    assert len(p.p) == len(p.names("parameter"))
    module = DoublePendulum.compiled()
    assert Path(module.__file__).parent == cache_dir()
    assert p.kernel_for().advance is module.advance and p.kernel_for().outputs is module.outputs
    assert module.JOINT_MAP == ((1.0, 0.0), (0.0, 1.0))
    assert DoublePendulum.model().expressions["mass_matrix"].shape == (2, 2)  # sympy, on request
    assert RigidRottPendulum.compiled().JOINT_MAP == ((1.0, -1.0), (0.0, 1.0))


@pytest.mark.slow
def test_a_warm_process_neither_derives_nor_imports_sympy():
    DoublePendulum.compiled()  # the cache is warm now
    code = (
        "import sys\n"
        "from cosim.components.pendulum.double import DoublePendulum\n"
        "p = DoublePendulum('p'); p.initialize(0.0); p.do_step(0.0, 1e-3); p.get_outputs()\n"
        "assert 'sympy.physics.mechanics' not in sys.modules\n"
        "assert not any(m == 'sympy' or m.startswith('sympy.') for m in sys.modules), "
        "'sympy imported'\n"
    )
    env = {**os.environ, "COSIM_CACHE_DIR": str(cache_dir())}
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr


RIM_JERK, HUB_JERK_X = 100.0, 300.0  # rad/s3, m/s2 per s: both accelerations ramp over the run


def ramp_reference(c, t_end):
    """The simple pendulum on a rim whose acceleration and hub's along the road ramp with
    constant jerks (x0'' = HUB_JERK_X t), with its drive work, Radau rtol 1e-10."""

    def rhs(t, y):
        th = SPEED0 * t + 0.5 * ACCEL * t * t + RIM_JERK * t**3 / 6
        thd, thdd = SPEED0 + ACCEL * t + 0.5 * RIM_JERK * t * t, ACCEL + RIM_JERK * t
        a, ad = y[:2]
        drive_force = (
            -M * R_ROD * BIG_R * (thd**2 * np.sin(a) + thdd * np.cos(a))
            - M * R_ROD**2 * thdd
            - M * R_ROD * G * np.cos(th + a)
            + M * R_ROD * HUB_JERK_X * t * np.sin(th + a)  # -m x0'' dx/da, x = r cos(th + a)
        )
        return [ad, (drive_force - c * ad) / (M * R_ROD**2), drive_force * ad]

    return solve_ivp(rhs, (0, t_end), [HANG, 0.0, 0.0], method="Radau", rtol=1e-10, atol=1e-13).y[
        :, -1
    ]


def ramp_errors(c, substep, h, with_jerk, t_end=0.2):
    """The block's angle from hanging, speed and drive work after ``t_end`` in steps ``h``, the
    rim given exactly at each step's start, relative to the swing of :func:`ramp_reference`."""
    p = SimplePendulum(
        "pendulum", {"damping_Nms_per_rad": c, "alpha0_rad": HANG, "max_substep_s": substep}
    )
    p.initialize(0.0)
    for _ in range(round(t_end / h)):
        t = p.time
        rim = {
            "wheel_angle_rad": SPEED0 * t + 0.5 * ACCEL * t * t + RIM_JERK * t**3 / 6,
            "wheel_speed_rad_s": SPEED0 + ACCEL * t + 0.5 * RIM_JERK * t * t,
            "wheel_accel_rad_s2": ACCEL + RIM_JERK * t,
            "hub_accel_x_m_s2": HUB_JERK_X * t,
            "wheel_jerk_rad_s3": RIM_JERK * with_jerk,
            "hub_jerk_x_m_s3": HUB_JERK_X * with_jerk,
        }
        p.set_inputs({k: np.asarray(v, dtype=float) for k, v in rim.items()})
        p.do_step(t, h)
    ref = ramp_reference(c, t_end)
    return np.abs(p.x[:3] - ref) / np.abs(ref - [HANG, 0.0, 0.0])


# RK4 (angle, speed, drive work); Radau IIA at c / (m r^2) = 1.25e5 /s, overdamped: its speed
# follows the forcing at the step's end, which is J h / 2 off with the mean (J h held), first
# order either way (measured: 5.8e-3 held, 2.9e-3 mean at 4 ms), so its angle and drive work
@pytest.mark.parametrize(("c", "substep", "checked"), [(0.0, 1e-4, [0, 1, 2]), (0.5, 5e-4, [0, 2])])
def test_with_their_jerks_the_accelerations_are_the_steps_mean(c, substep, checked):
    """Held at the step's start, the rim's and the hub's accelerations lag by h/2: the error
    is first order in the step (halves from 4 to 2 ms).  With the jerks (what
    ``input_order = 1`` gives) the pendulum takes their step's mean, and it is second order.
    Measured at 4 / 2 ms, RK4 held: angle 1.0e-3 / 4.9e-4, speed 8.7e-2 / 4.4e-2, drive
    1.7e-1 / 8.6e-2; mean: 1.5e-5 / 3.7e-6, 7.2e-4 / 1.8e-4, 1.4e-3 / 3.6e-4."""
    held = [ramp_errors(c, substep, h, False)[checked] for h in (4e-3, 2e-3)]
    mean = [ramp_errors(c, substep, h, True)[checked] for h in (4e-3, 2e-3)]
    assert np.all((held[0] / held[1] > 1.7) & (held[0] / held[1] < 2.3)), held
    assert np.all(mean[0] / mean[1] > 3.5), mean
    assert np.all(mean[1] < held[1] / 20), (mean, held)
