"""Errors the package raises on purpose; the CLI turns them into one-line messages."""


class CosimError(Exception):
    """Base of all deliberate errors (exit code 2 in the CLI)."""


class ConfigError(CosimError):
    """Bad scenario, unknown name, invalid connection or parameter value."""


class SimulationError(CosimError):
    """A run that cannot continue: NaN, divergence, a failed FMU step (exit 3)."""


class InaccurateError(SimulationError):
    """A run's own checks (energy residual) say its results cannot be trusted."""
