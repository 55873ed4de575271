"""cosim: co-simulation of pendulum energy harvesters for battery-free TPMS."""

# the one version source: setuptools reads it (pyproject.toml, dynamic = ["version"])
__version__ = "0.2.0.dev0"
