"""Analytical tools beside the co-simulation: the thesis' chapter 4 (multiple scales on the
rigid Rott pendulum at constant wheel speed), :mod:`cosim.analysis.multiple_scales`."""
