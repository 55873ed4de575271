"""Subcommands of ``tpms-cosim``; each module has ``register(subparsers)``."""
from . import export, profile, report, run, sweep

SUBCOMMANDS = [run, report, profile, export, sweep]
