"""Electrical loads and power electronics downstream of the generator."""
