"""Subcommands of ``tpms-cosim``; each module has ``register(subparsers)``."""
from . import report, run

SUBCOMMANDS = [run, report]
