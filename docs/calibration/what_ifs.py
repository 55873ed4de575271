"""The what-ifs of docs/calibration.md on the calibration's two misses: nothing here is fitted.

1. Table 3.8 also prints the peaks V_max, V_min and their difference ΔV of each half-sine
   run; the fit uses only the RMS.  The calibrated double bench's peaks, and its RMS over
   the first 10 s (the drive) as well as over the 20 s record, against the table.
2. Table 3.5 at 30 rpm: the calibrated simple bench's ΔV over windows that start 0.5 to
   6 s after the disk starts (the settled window is what the fit compares).
3. The same 30 rpm point with a speed ripple of the disk at n per revolution, in an
   independent prototype (:func:`ripple_pp_V`, scipy's ``solve_ivp``, not the package's
   model): the pendulum's 2.52 Hz hanging frequency is 5.04 times the disk's 0.5 Hz, so a
   ripple at 4 or 6 per revolution, seen by the pendulum at (n +- 1) turns, is resonant.

Run from the project's root: ``python docs/calibration/what_ifs.py`` (about a minute).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from cosim import scenario
from cosim.calibration import bench_table
from cosim.run import run

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
VOLTAGE = "generator.terminal_voltage_V"


def half_sine_peaks() -> None:
    table = bench_table("double_halfsine")
    sc = scenario.load(str(SCENARIOS / "bench_halfsine_double.toml"))
    print("Table 3.8, calibrated / measured: dV (peaks), RMS over 20 s, RMS over the first 10 s")
    for row, condition in zip(table.frame.itertuples(), table.conditions()):
        v = run(sc, condition).series[VOLTAGE]
        t = v.index.to_numpy()
        drive = t <= 10.0
        rms_20 = math.sqrt(np.trapezoid(v**2, t) / t[-1])
        rms_10 = math.sqrt(np.trapezoid(v[drive] ** 2, t[drive]) / 10.0)
        print(
            f"  theta {row.initial_disk_angle_rad:.4f}:"
            f" max {v.max():+.3f} V ({row.v_out_max_V:+.2f}),"
            f" min {v.min():+.3f} V ({row.v_out_min_V:+.2f}),"
            f" dV {(v.max() - v.min()) / row.delta_v_out_V:.2f}x,"
            f" RMS 20 s {rms_20 / row.v_out_rms_V:.2f}x, RMS 10 s {rms_10 / row.v_out_rms_V:.2f}x"
        )


def windows_at_30_rpm() -> None:
    sc = scenario.load(str(SCENARIOS / "bench_constant_simple.toml"))
    v = run(sc, {"wheel.speed_rpm": 30.0}, until_settled_s=0.0).series[VOLTAGE]
    t = v.index.to_numpy()
    print("Table 3.5 at 30 rpm (measured 80 mV): calibrated dV over [start, 12 s]")
    for start in (0.5, 1.0, 2.0, 4.0, 6.0):
        window = v[t >= start]
        print(f"  from {start:g} s: {1e3 * (window.max() - window.min()):.1f} mV")


# -- the prototype of item 3: the bench's simple pendulum (cosim.components.pendulum.bench's
# geometry: 47 x 13 x 4 mm steel rod, holes 6.5 mm from the ends, 5.8 g tip at the rod's end,
# 3.1e-6 kg m2 shaft line) at the calibrated radius, in the lab frame.
G = 9.81
ROD_KG = 7850 * 0.047 * 0.013 * 0.004
ROD_CENTRE_M, TIP_M = 0.047 / 2 - 0.0065, 0.047 - 0.013 + 0.0065
INERTIA_KGM2 = (
    ROD_KG * (0.047**2 + 0.013**2) / 12 + ROD_KG * ROD_CENTRE_M**2 + 0.0058 * TIP_M**2 + 3.1e-6
)
MOMENT_KGM = ROD_KG * ROD_CENTRE_M + 0.0058 * TIP_M
TERMINAL_VS = 14.99e-3  # load voltage per rad/s at 59 ohm (thesis §3.2.3)
EMF_VS = TERMINAL_VS * (63.4 + 59.0) / 59.0
DAMPING_NMS = EMF_VS**2 / (63.4 + 59.0) + 3.2e-6  # electrical + the calibrated viscous part
COULOMB_NM = 0.08e-3  # the generator's datasheet friction
RADIUS_M = 0.144


def ripple_pp_V(rpm: float, ripple: float, per_turn: int, end_s=60.0, settled_s=40.0) -> float:
    """ΔV [V] of the prototype once settled, the disk's speed W = W0 (1 + ripple sin(n W0 t)):
    I phi'' = -M (g sin phi + a_y sin phi + a_x cos phi) - c (phi' - W) - tau_c sign(phi' - W),
    phi from the downward vertical, a the pivot's acceleration on its circle, V = K (phi' - W).
    The joint's load-dependent friction is left out (in SV its torque is under 1 uN m)."""
    w0 = rpm * 2 * math.pi / 60
    wr = per_turn * w0

    def rhs(t, y):
        angle = w0 * t - ripple * w0 / wr * math.cos(wr * t)
        speed = w0 * (1 + ripple * math.sin(wr * t))
        accel = w0 * ripple * wr * math.cos(wr * t)
        ax = RADIUS_M * (-(speed**2) * math.cos(angle) - accel * math.sin(angle))
        ay = RADIUS_M * (-(speed**2) * math.sin(angle) + accel * math.cos(angle))
        slip = y[1] - speed
        torque = (
            -MOMENT_KGM * (G * math.sin(y[0]) + ay * math.sin(y[0]) + ax * math.cos(y[0]))
            - DAMPING_NMS * slip
            - COULOMB_NM * math.tanh(slip / 0.05)
        )
        return [y[1], torque / INERTIA_KGM2]

    t = np.arange(settled_s, end_s, 1e-3)
    sol = solve_ivp(rhs, (0, end_s), [0.0, 0.0], t_eval=t, rtol=1e-9, atol=1e-11, max_step=2e-3)
    speed = w0 * (1 + ripple * np.sin(wr * sol.t))
    v = TERMINAL_VS * (sol.y[1] - speed)
    return float(v.max() - v.min())


def ripple_at_30_rpm() -> None:
    f0 = math.sqrt(G * MOMENT_KGM / INERTIA_KGM2) / (2 * math.pi)
    print(f"Prototype: hanging frequency {f0:.3f} Hz = {f0 / 0.5:.2f} x the 0.5 Hz turn")
    print(f"  no ripple: {1e3 * ripple_pp_V(30.0, 0.0, 1):.1f} mV")
    for per_turn in (2, 4, 6):
        print(f"  1.2 % at {per_turn}/turn: {1e3 * ripple_pp_V(30.0, 0.012, per_turn):.1f} mV")
    print(f"  1.2 % at 4/turn, 29.5 rpm: {1e3 * ripple_pp_V(29.5, 0.012, 4):.1f} mV")


if __name__ == "__main__":
    half_sine_peaks()
    windows_at_30_rpm()
    ripple_at_30_rpm()
