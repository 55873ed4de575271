"""Vehicle wheel drive with the thesis' analytic speed profile (thesis ch. 2, eq. 2.1-2.3).

Equations (SI)::

    dx0/dt = V0 * (1 - exp(-k t))            vehicle (hub) speed     [m/s]
    x0     = V0/k * (exp(-k t) + k t - 1)    distance travelled      [m]
    theta  = theta0 - x0 / R0                wheel angle (rolling without slip) [rad]

The hub moves along +x, gravity is -g*y; the wheel turns clockwise (theta < 0)
when the car drives forward.  V0 = 50 km/h and k = 0.25 1/s reproduce the
thesis' "20 s = 111.67 wheel rotations"; R0 = 0.31725 m is the rolling radius
of a 195/65 R15 tyre.  The hub has no vertical motion (road input zero).
The outputs are closed-form functions of time, exact at every step.
"""
from __future__ import annotations

import numpy as np

from ...block import Block, param
from . import RIM_KINEMATICS

KMH = 1 / 3.6  # m/s per km/h


class AnalyticVehicleDrive(Block):
    """Rim kinematics of a car following dx0/dt = V0 (1 - exp(-k t))."""

    variables = (
        param("cruise_speed_kmh", 50.0, "km/h", "cruise speed V0 (thesis ch. 2)"),
        param("accel_rate_per_s", 0.25, "1/s", "acceleration rate k (reproduces 111.67 turns in 20 s)"),
        param("rolling_radius_m", 0.31725, "m", "rolling radius R0 of a 195/65 R15 tyre"),
        param("initial_angle_rad", 0.0, "rad", "wheel angle theta at t = 0"),
        *RIM_KINEMATICS,
    )

    def validate_parameters(self):
        self.require_positive("accel_rate_per_s", "rolling_radius_m")

    def kinematics(self, t):
        """Distance [m], speed [m/s] and acceleration [m/s2] of the hub at time t [s]."""
        v0, k = self.params["cruise_speed_kmh"] * KMH, self.params["accel_rate_per_s"]
        decay = np.exp(-k * t)
        return v0 / k * (decay + k * t - 1), v0 * (1 - decay), v0 * k * decay

    def outputs(self):
        x, v, a = self.kinematics(self.time)
        r0 = self.params["rolling_radius_m"]
        zero = 0 * x
        return {"wheel_angle_rad": self.params["initial_angle_rad"] - x / r0,
                "wheel_speed_rad_s": -v / r0, "wheel_accel_rad_s2": -a / r0,
                "hub_velocity_x_m_s": v, "hub_velocity_y_m_s": zero,
                "hub_accel_x_m_s2": a, "hub_accel_y_m_s2": zero, "vehicle_speed_kmh": v / KMH}

    def advance(self, t, h):
        pass  # a closed form of time: nothing to integrate
