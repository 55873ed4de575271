"""Subcommands of ``tpms-cosim``; each module has ``register(subparsers)``."""
from . import run

SUBCOMMANDS = [run]
