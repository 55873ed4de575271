"""Subcommands of ``tpms-cosim``; each module has ``register(subparsers)``."""
from . import export, profile, report, run

SUBCOMMANDS = [run, report, profile, export]
