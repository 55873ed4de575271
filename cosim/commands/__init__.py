"""Subcommands of ``tpms-cosim``; each module has ``register(subparsers)``."""
from . import export, report, run

SUBCOMMANDS = [run, report, export]
