"""Wheel drives: the source of the rim kinematics the pendulum needs."""
from ...block import out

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
