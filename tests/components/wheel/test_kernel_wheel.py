"""Kernel form of the bench and profile wheel drives: layouts, the kernels against
independent evaluations of the same equations, batches, rollback and the horizon check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.components.wheel import bench, profile, speed_loop
from cosim.components.wheel.bench import RPM, BenchDrive
from cosim.components.wheel.profile import ProfileDrive
from cosim.errors import ConfigError

# -- bench -----------------------------------------------------------------------------------


def bench_drive(**params):
    d = BenchDrive("wheel", params)
    d.initialize(0.0)
    return d


def test_bench_kernel_layout():
    d = bench_drive(speed_rpm=300.0, initial_angle_rad=0.5)
    n = bench.N_LOOP
    assert len(d.p) == 8 + 1 + n * n + n + 3 * n and d.p[bench.ORDER] == n
    loop = speed_loop.discrete_loop(speed_loop.design(), 1e-3)
    np.testing.assert_array_equal(d.p[bench.A0 : bench.B0].reshape(n, n), loop.A)
    np.testing.assert_array_equal(d.p[bench.B0 : bench.C0], loop.B[:, 0])
    np.testing.assert_array_equal(d.p[bench.C0 :].reshape(3, n), loop.C)
    assert d.state_names == ("t", "theta", "w", "tau", "controller")
    np.testing.assert_array_equal(d.x, [0.0, 0.5, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("h", [1e-3, 5e-3])
def test_bench_kernel_steps_the_discrete_closed_loop(h):
    """The kernel against the python-control realisation stepped with NumPy."""
    d = bench_drive(speed_rpm=418.0, half_sine_s=0.8, initial_angle_rad=0.2)
    loop = speed_loop.discrete_loop(speed_loop.design(), 1e-3)
    z = np.array([0.2, 0.0, 0.0, 0.0])
    for k in range(int(round(1.0 / h))):
        d.do_step(k * h, h)
        for j in range(int(round(h / 1e-3))):
            t = k * h + j * 1e-3
            z = loop.A @ z + loop.B[:, 0] * (
                418 * RPM * math.sin(math.pi * t / 0.8) if t < 0.8 else 0.0
            )
        y = d.get_outputs()
        theta, w, acc = loop.C @ z
        assert y["wheel_angle_rad"] == pytest.approx(theta, rel=1e-12, abs=1e-14)
        assert y["wheel_speed_rad_s"] == pytest.approx(w, rel=1e-12, abs=1e-12)
        assert y["wheel_accel_rad_s2"] == pytest.approx(acc, rel=1e-10, abs=1e-10)
        assert y["wheel_speed_rpm"] == pytest.approx(w / RPM, rel=1e-12, abs=1e-12)
        assert y["speed_command_rpm"] == pytest.approx(d.command(d.time) / RPM, rel=1e-15)


def test_bench_kernel_answers_nan_off_the_control_period():
    d = bench_drive()
    x = d.x.copy()
    d.kernel.advance(d.p, x, np.empty(0), 0.0, 1.5e-3)
    assert np.all(np.isnan(x[1:])) and x[0] == 1.5e-3
    with pytest.raises(ConfigError, match="multiple"):
        d.check_step(1.5e-3)
    d.check_step(2e-3)


def test_bench_batch_matches_single_variants():
    speeds, sines = np.array([50.0, 418.0, 200.0]), np.array([0.0, 0.5, 0.3])
    batch = BenchDrive("w", {"speed_rpm": speeds, "half_sine_s": sines}, batch_shape=(3,))
    batch.initialize(0.0)
    singles = [bench_drive(speed_rpm=s, half_sine_s=T) for s, T in zip(speeds, sines)]
    for k in range(400):
        for block in (batch, *singles):
            block.do_step(k * 2e-3, 2e-3)
    out = batch.get_outputs()
    for j, single in enumerate(singles):
        for name, value in single.get_outputs().items():
            assert out[name][j] == value
    np.testing.assert_array_equal(batch.command(0.1), [s.command(0.1) for s in singles])


def test_bench_speed_command_is_tunable_mid_run():
    d = bench_drive(speed_rpm=100.0)
    for k in range(1000):
        d.do_step(k * 1e-3, 1e-3)
    d.set_parameters({"speed_rpm": 200.0})
    assert d.get_outputs()["speed_command_rpm"] == 200.0
    for k in range(1000, 4000):
        d.do_step(k * 1e-3, 1e-3)
    assert d.get_outputs()["wheel_speed_rpm"] == pytest.approx(200.0, rel=1e-4)


def test_bench_state_rolls_back():
    d = bench_drive(speed_rpm=250.0, half_sine_s=2.0)
    for k in range(300):
        d.do_step(k * 1e-3, 1e-3)
    snapshot, before = d.get_state(), d.get_outputs()
    for k in range(300, 500):
        d.do_step(k * 1e-3, 1e-3)
    d.set_state(snapshot)
    assert d.get_outputs() == before


# -- profile ---------------------------------------------------------------------------------


def profile_wheel(ref="us06", **params):
    block = ProfileDrive("wheel", {"profile": ref, **params})
    block.initialize(0.0)
    return block


def test_profile_kernel_layout():
    block = profile_wheel(rolling_radius_m=0.3)
    kin = block.kinematics
    n = profile.N_PARAMETERS
    assert n == len(block.names("parameter"))
    assert (block.p[profile.STEP], block.p[profile.END], block.p[profile.ROWS]) == (
        kin.step_s,
        kin.end_s,
        len(kin.table),
    )
    np.testing.assert_array_equal(block.p[profile.TABLE :].reshape(-1, profile.ROW_LEN), kin.table)
    assert block.state_names == ("t", "start_s") and list(block.x) == [0.0, 0.0]


def test_profile_kernel_evaluates_the_hermite_table():
    """The kernel at random instants against the interpolant evaluated from the table with NumPy."""
    block = profile_wheel(rolling_radius_m=0.3, initial_angle_rad=0.4)
    kin, h = block.kinematics, block.kinematics.step_s
    rng = np.random.default_rng(1)
    y = np.empty(len(block.names("output")))
    for t in rng.uniform(0, kin.end_s, 200):
        block.kernel.outputs(block.p, np.array([t + 3.0, 3.0]), np.empty(0), y)
        k = int(t / h)
        s = t / h - k
        x0, c0, c1, c2, c3, vr, dvr, f, df = kin.table[k]
        v = np.polyval([c3, c2, c1, c0], s)
        a = np.polyval([3 * c3, 2 * c2, c1], s) / h
        x = x0 + h * np.polyval([c3 / 4, c2 / 3, c1 / 2, c0, 0.0], s)
        out = dict(zip(block.names("output"), y))
        assert out["hub_velocity_x_m_s"] == pytest.approx(v, rel=1e-12, abs=1e-12)
        assert out["hub_accel_x_m_s2"] == pytest.approx(a, rel=1e-9, abs=1e-9)
        assert out["distance_m"] == pytest.approx(x, rel=1e-12)
        assert out["wheel_angle_rad"] == pytest.approx(0.4 - x / 0.3, rel=1e-12)
        assert out["reference_speed_kmh"] == pytest.approx(
            (vr + s * dvr) * 3.6, rel=1e-12, abs=1e-12
        )
        assert out["drive_force_N"] == pytest.approx(f + s * df, rel=1e-12, abs=1e-9)


def test_profile_kernel_holds_past_the_end():
    block = profile_wheel()
    end = block.kinematics.end_s
    y_end, y_past = np.empty(11), np.empty(11)
    block.kernel.outputs(block.p, np.array([end, 0.0]), np.empty(0), y_end)
    x = np.array([end, 0.0])
    block.kernel.advance(block.p, x, np.empty(0), end, 5.0)  # no exception in the kernel
    block.kernel.outputs(block.p, x, np.empty(0), y_past)
    assert x[0] == end + 5.0 and np.all(np.isfinite(y_past))
    np.testing.assert_allclose(y_past, y_end, rtol=1e-12, atol=1e-12)


def test_profile_check_horizon():
    block = ProfileDrive("wheel", {"profile": "us06"})
    block.check_horizon(660.0)  # not initialised: checked when the start is known
    with pytest.raises(ConfigError, match="ends at 600"):
        block.initialize(50.0)
    block.check_horizon(650.0)
    block.initialize(50.0)  # the profile starts when the block does: fits
    block.check_horizon(650.0)
    with pytest.raises(ConfigError, match="ends at 600"):
        block.check_horizon(650.01)
    block.check_horizon(600.0, t0_s=0.0)
    with pytest.raises(ConfigError, match="ends at 600"):
        block.check_horizon(700.0, t0_s=99.0)
    block.initialize(100.0)  # nothing pending: a check is used once
    block.check_horizon(700.0)


def test_a_run_beyond_the_profile_fails_before_stepping(tmp_path):
    from cosim import scenario
    from cosim.run import run

    path = tmp_path / "short.csv"
    path.write_text("time_s,speed_kmh\n0,0\n1,20\n2,20\n")
    sc = scenario.load(None).with_profile(str(path))
    sc.duration_s = 2.5
    for engine in ("python", "compiled"):
        with pytest.raises(ConfigError, match="ends at 2 s"):
            run(sc, engine=engine)


def test_profile_set_state_keeps_p_and_a_parameter_change_rebuilds_it():
    block = profile_wheel()
    p = block.p
    for k in range(100):
        block.do_step(k * 1e-2, 1e-2)
    snapshot, before = block.get_state(), block.get_outputs()
    block.do_step(1.0, 1e-2)
    block.set_state(snapshot)
    assert block.p is p and block.get_outputs() == before
    block.set_parameters({"initial_angle_rad": 1.0})
    assert block.p is not p and block.p[profile.THETA0] == 1.0
    assert block.get_outputs()["wheel_angle_rad"] == pytest.approx(before["wheel_angle_rad"] + 1.0)


def test_profile_batch_matches_the_single_block():
    batch = ProfileDrive(
        "w", {"profile": "us06", "rolling_radius_m": np.array([0.3, 0.3])}, batch_shape=(2,)
    )
    batch.initialize(0.0)
    single = profile_wheel(rolling_radius_m=0.3)
    assert batch.p.shape == (2, len(single.p))
    for k in range(3000):
        batch.do_step(k * 1e-2, 1e-2)
        single.do_step(k * 1e-2, 1e-2)
    out = batch.get_outputs()
    for name, value in single.get_outputs().items():
        np.testing.assert_array_equal(out[name], [value, value])
