"""Test-bench wheel drive: a disk in a vertical plane following a speed command (thesis ch. 3.4-3.5).

Rotation only: the hub O is fixed (no translation, hub accelerations zero),
the disk angle theta [rad] turns about the horizontal axis z (positive
counter-clockwise seen along -z, gravity -g*y); the generator sits at the
radius given by the pendulum's ``pivot_radius_m`` (0.19 m on the bench).
The speed loop of :mod:`.speed_loop` (PI on the motor + disk model, designed
with python-control) tracks the command

    constant:   w_ref(t) = speed_rpm * 2 pi / 60                  (half_sine_s = 0)
    half sine:  w_ref(t) = speed_rpm * 2 pi / 60 * sin(pi t / T)   for t < T, then 0

(DESIGN.md §2.3: 0 -> 418 rpm -> 0 over T = 10 s, then 10 s at rest).  The
block steps the loop's discrete-time closed-loop realisation exactly, one
control period at a time with the command sampled at its start; theta(0) =
``initial_angle_rad``, the disk starting at rest.  Outputs are the rim
kinematics of :mod:`.vehicle`'s interface.
"""
from __future__ import annotations

import math

import numpy as np

from ...block import Block, out, param
from ...errors import ConfigError
from . import speed_loop

RPM = 2 * math.pi / 60  # rad/s per rpm


class BenchDrive(Block):
    """Disk on the motor shaft, speed-controlled (rotation only)."""

    variables = (
        param("speed_rpm", 100.0, "rpm", "commanded disk speed (half sine: its peak)", "tunable"),
        param("half_sine_s", 0.0, "s", "duration T of the half-sine command; 0: constant command"),
        param("initial_angle_rad", 0.0, "rad", "disk angle theta at t = 0"),
        param("disk_inertia_kgm2", speed_loop.DISK_INERTIA_KGM2, "kg.m2", "motor + disk inertia J (EST)"),
        param("friction_Nms_per_rad", speed_loop.FRICTION_NMS_PER_RAD, "N.m.s/rad", "viscous friction b (EST)"),
        param("drive_lag_s", speed_loop.DRIVE_LAG_S, "s", "drive's torque time constant (EST)"),
        param("crossover_rad_s", speed_loop.CROSSOVER_RAD_S, "rad/s", "speed loop design crossover"),
        param("control_period_s", 1e-3, "s", "sample period of the discrete speed loop"),
        out("wheel_angle_rad", "rad", "disk angle theta"),
        out("wheel_speed_rad_s", "rad/s", "disk angular speed"),
        out("wheel_accel_rad_s2", "rad/s2", "disk angular acceleration"),
        out("hub_accel_x_m_s2", "m/s2", "hub acceleration (zero: the disk does not translate)"),
        out("hub_accel_y_m_s2", "m/s2", "hub acceleration (zero: the disk does not translate)"),
        out("wheel_speed_rpm", "rpm", "disk speed"),
        out("speed_command_rpm", "rpm", "speed command"),
    )

    def validate_parameters(self):
        self.require_positive("disk_inertia_kgm2", "drive_lag_s", "crossover_rad_s", "control_period_s")
        self.require_non_negative("half_sine_s", "friction_Nms_per_rad")

    def initial_state(self):
        # one speed loop for the whole batch; the command and start angle may differ per variant
        loop = speed_loop.design(*map(self.single_value, ("disk_inertia_kgm2", "friction_Nms_per_rad",
                                                            "drive_lag_s", "crossover_rad_s")))
        self._loop = speed_loop.discrete_loop(loop, self.single_value("control_period_s"))
        x0 = np.zeros((self._loop.nstates, *self.batch_shape))
        x0[0] = self.params["initial_angle_rad"]
        return {"x": x0}

    def command(self, t):
        """Speed command [rad/s] at time t [s] (per variant of a batch)."""
        peak, duration = self.params["speed_rpm"] * RPM, self.params["half_sine_s"]
        if not self.batch_shape:
            peak, duration = float(peak), float(duration)
            if duration == 0:
                return peak
            return peak * math.sin(math.pi * t / duration) if t < duration else 0.0
        sine = peak * np.sin(math.pi * t / np.where(duration > 0, duration, 1.0))
        return np.where(duration == 0, peak, np.where(t < duration, sine, 0.0))

    def outputs(self):
        theta, speed, accel = self._loop.C @ self.state["x"]
        zero = 0.0 * speed
        return {"wheel_angle_rad": theta, "wheel_speed_rad_s": speed, "wheel_accel_rad_s2": accel,
                "hub_accel_x_m_s2": zero, "hub_accel_y_m_s2": zero, "wheel_speed_rpm": speed / RPM,
                "speed_command_rpm": self.command(self.time) / RPM + zero}

    def advance(self, t, h):
        period = self.single_value("control_period_s")
        n = round(h / period)
        if n < 1 or not math.isclose(n * period, h, rel_tol=1e-9):
            raise ConfigError(f"{self.name}: macro step {h} s is not a multiple of control_period_s {period} s")
        a, x = self._loop.A, self.state["x"]
        b = self._loop.B[:, 0].reshape(-1, *[1] * len(self.batch_shape))  # one column per variant
        for k in range(n):
            x = a @ x + b * self.command(t + k * period)
        self.state["x"] = x
