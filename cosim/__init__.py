"""cosim: co-simulation of pendulum energy harvesters for battery-free TPMS."""

__version__ = "0.1.0"
