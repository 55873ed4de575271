"""Figures of merit of a harvester run, computed from the recorded time series.

The transducer is the component named ``pendulum`` (its joint speed relative
to the rim) and the generator the component named ``generator``; the
harvested energy is what left the generator's terminals, -E_port_terminal_J.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

RECORDED = {
    "pendulum": ["shaft_speed_rad_s", "shaft_angle_rad"],
    "generator": ["terminal_voltage_V", "terminal_current_A", "shaft_torque_Nm"],
    "wheel": ["vehicle_speed_kmh", "wheel_speed_rad_s"],
}


def default_record(system) -> list[str]:
    """The variables a harvester run records, among those the system has: the
    chain's (above) and each component's ``metric_variables``."""
    wanted = [(comp, var) for comp, names in RECORDED.items() for var in names]
    wanted += [(name, var) for name, comp in system.components.items()
               for var in getattr(comp, "metric_variables", ())]
    present = {(name, v) for name, comp in system.components.items()
               for c in ("input", "output") for v in comp.names(c)}
    return [f"{comp}.{var}" for comp, var in dict.fromkeys(wanted) if (comp, var) in present]


def component_metrics(system, series: pd.DataFrame) -> dict:
    """Each component's own figures of merit (``Block.metrics``) on its recorded variables."""
    out = {}
    for name, comp in system.components.items():
        if hasattr(comp, "metrics"):
            prefix = f"{name}."
            own = series[[c for c in series.columns if c.startswith(prefix)]]
            out.update(comp.metrics(own.rename(columns=lambda c: c[len(prefix):])))
    return out


def rms(series: pd.Series) -> float:
    """Time-weighted RMS (trapezoidal) of a uniformly or irregularly sampled series."""
    t = series.index.to_numpy(dtype=float)
    y = series.to_numpy(dtype=float)
    return float(np.sqrt(np.trapezoid(y * y, t) / (t[-1] - t[0])))


def harvester_metrics(series: pd.DataFrame, energy_terms: dict, duration_s: float) -> dict:
    out = {}
    if "pendulum.shaft_speed_rad_s" in series:
        out["transducer_speed_rms_rad_s"] = rms(series["pendulum.shaft_speed_rad_s"])
    if "generator.terminal_voltage_V" in series:
        v = series["generator.terminal_voltage_V"]
        out["generator_terminal_voltage_rms_V"] = rms(v)
        out["generator_terminal_voltage_pp_V"] = float(v.max() - v.min())
    if "generator.E_port_terminal_J" in energy_terms:
        harvested = -energy_terms["generator.E_port_terminal_J"]
        out["harvested_electrical_J"] = harvested
        out["mean_harvested_power_W"] = harvested / duration_s
    return out
