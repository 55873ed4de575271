"""Pendulum designs on the rim, one file each; equations from derive.py."""
