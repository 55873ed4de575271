"""Wheel drives: the source of the rim kinematics the pendulum needs."""
