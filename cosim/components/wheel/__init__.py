"""Wheel drives: the source of the rim kinematics the pendulum needs."""

from numba import njit

from ...block import out

KMH = 1 / 3.6  # m/s per km/h

RIM_KINEMATICS = (
    out("wheel_angle_rad", "rad", "wheel angle theta"),
    out("wheel_speed_rad_s", "rad/s", "wheel angular speed dtheta/dt"),
    out("wheel_accel_rad_s2", "rad/s2", "wheel angular acceleration"),
    out("hub_velocity_x_m_s", "m/s", "hub velocity along the road"),
    out("hub_velocity_y_m_s", "m/s", "hub vertical velocity"),
    out("hub_accel_x_m_s2", "m/s2", "hub acceleration along the road"),
    out("hub_accel_y_m_s2", "m/s2", "hub vertical acceleration"),
    out("vehicle_speed_kmh", "km/h", "vehicle speed"),
)
"""The outputs every road wheel drive gives (the pendulum's kinematic inputs)."""


@njit(cache=True)
def rim_outputs(theta0, rolling_radius, distance, speed, accel, y):
    """y[0:8] (:data:`RIM_KINEMATICS`) of a hub at ``distance`` [m], ``speed`` [m/s] and
    ``accel`` [m/s2] along the road, rolling without slip: theta = theta0 - x / R0."""
    y[0] = theta0 - distance / rolling_radius  # wheel_angle_rad
    y[1] = -speed / rolling_radius  # wheel_speed_rad_s
    y[2] = -accel / rolling_radius  # wheel_accel_rad_s2
    y[3], y[4] = speed, 0.0  # hub velocity x, y
    y[5], y[6] = accel, 0.0  # hub acceleration x, y
    y[7] = speed / KMH  # vehicle_speed_kmh
