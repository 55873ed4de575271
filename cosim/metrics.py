"""Figures of merit of a harvester run, computed from the recorded time series.

The components are found by their role (:data:`cosim.block.ROLES`), not their names: the
transducer is the ``pendulum`` (its joint speed relative to the rim), the ``generator``
the machine whose terminals the harvested energy leaves, -E_port_terminal_J.  The chain's
figures read the recorded values in role terms (:func:`role_keys`): ``generator.
terminal_voltage_V`` is the generator's terminal voltage whatever its instance is called.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

from .block import ROLES, Block

RECORDED = {  # per role
    "pendulum": ["shaft_speed_rad_s", "shaft_angle_rad"],
    "generator": [
        "terminal_voltage_V",
        "terminal_current_A",
        "shaft_torque_Nm",
        "E_port_terminal_J",
    ],
    "drive": ["vehicle_speed_kmh", "wheel_speed_rad_s"],
}


def players(system) -> dict[str, str]:
    """Per role: the component that plays it, the first in the system's order that
    declares it (:meth:`cosim.system.System.by_role`)."""
    return {role: names[0] for role in ROLES if (names := system.by_role(role))}


def role_keys(system, keys: Iterable[str]) -> dict[str, str]:
    """Of recorded keys ``'instance.variable'``: those of a role's player, each to
    ``'role.variable'``."""
    role_of = {name: role for role, name in players(system).items()}
    out = {}
    for key in keys:
        name, _, var = key.partition(".")
        if name in role_of:
            out[key] = f"{role_of[name]}.{var}"
    return out


def in_role_terms(frame: pd.DataFrame, renames: Mapping[str, str], axis: str = "columns"):
    """The rows or columns of ``frame`` that :func:`role_keys` names, renamed to them."""
    # by position, the names set on the copy: a third of .loc and rename's cost (a run's
    # fixed cost)
    labels = frame.index if axis == "index" else frame.columns
    keys = labels.tolist()
    kept = [k for k, key in enumerate(keys) if key in renames]
    renamed = [renames[keys[k]] for k in kept]  # none kept: the labels' type, as .loc gives
    names = pd.Index(renamed, name=labels.name, dtype=None if renamed else labels.dtype)
    if axis == "index":
        out = frame.iloc[kept]
        out.index = names
    else:
        out = frame.iloc[:, kept]
        out.columns = names
    return out


def default_record(system) -> list[str]:
    """The variables a harvester run records, among those the system has: the
    chain's (above, by role) and each component's ``metric_variables``."""
    playing = players(system)
    wanted = [
        (playing[role], var) for role, names in RECORDED.items() if role in playing for var in names
    ]
    wanted += [
        (name, var) for name, comp in system.components.items() for var in comp.metric_variables
    ]
    present = {
        (name, v)
        for name, comp in system.components.items()
        for v in [*comp.names("input"), *comp.names("output"), *comp.observables]
    }  # an FMU's observables: its locals, recorded when it has no outputs
    return [f"{comp}.{var}" for comp, var in dict.fromkeys(wanted) if (comp, var) in present]


def component_metrics(system, series: pd.DataFrame) -> dict:
    """Each component's own figures of merit (``Block.metrics``) on its recorded variables."""
    out = {}
    for name, comp in system.components.items():
        # Block's own metrics are {}: not worth the columns' copy (a run's fixed cost)
        if type(comp).metrics is not Block.metrics:
            prefix = f"{name}."
            own = series[[c for c in series.columns if c.startswith(prefix)]]
            out.update(comp.metrics(own.rename(columns=lambda c, p=prefix: c.removeprefix(p))))
    return out


def rms(series: pd.Series) -> float:
    """Time-weighted RMS (trapezoidal) of a uniformly or irregularly sampled series."""
    t = series.index.to_numpy(dtype=float)
    y = series.to_numpy(dtype=float)
    return float(np.sqrt(np.trapezoid(y * y, t) / (t[-1] - t[0])))


def statistics(series: pd.DataFrame) -> pd.DataFrame:
    """Per column of a series: time-weighted mean and RMS (trapezoidal), min and max, as
    :class:`cosim.recording.Recording` streams them over every step of a run."""
    t = series.index.to_numpy(dtype=float)
    y = series.to_numpy(dtype=float)
    span = t[-1] - t[0]
    return pd.DataFrame(
        {
            "mean": np.trapezoid(y, t, axis=0) / span,
            "rms": np.sqrt(np.trapezoid(y * y, t, axis=0) / span),
            "min": y.min(axis=0),
            "max": y.max(axis=0),
        },
        index=series.columns,
    )


def harvester_metrics(
    stats: pd.DataFrame,
    energy_terms: dict,
    duration_s: float,
    labels: Mapping[str, str] | None = None,
) -> dict:
    """The chain's figures from the recorded columns' statistics (:func:`statistics`)
    and the energy terms' changes over the run, both in role terms (:func:`role_keys`);
    ``labels``: per role term, the row of ``stats`` that holds it (default: its own name,
    ``stats`` in role terms)."""
    out = {}
    # cell by cell from the values (.at costs ~8 us a cell, a renamed frame more than the
    # figures: a run's fixed cost)
    values, columns = stats.to_numpy(), stats.columns.tolist()
    rows = {key: k for k, key in enumerate(stats.index.tolist())}
    row_of = {term: rows[key] for term, key in (labels or {}).items() if key in rows}
    if labels is None:
        row_of = rows

    def cell(term: str, column: str):
        return values[row_of[term], columns.index(column)]

    def has(term: str) -> bool:
        return term in row_of

    if has("pendulum.shaft_speed_rad_s"):
        out["transducer_speed_rms_rad_s"] = float(cell("pendulum.shaft_speed_rad_s", "rms"))
    if has("generator.terminal_voltage_V"):
        v = "generator.terminal_voltage_V"
        out["generator_terminal_voltage_rms_V"] = float(cell(v, "rms"))
        out["generator_terminal_voltage_pp_V"] = float(cell(v, "max") - cell(v, "min"))
    if "generator.E_port_terminal_J" in energy_terms:
        harvested = -energy_terms["generator.E_port_terminal_J"]
        out["harvested_electrical_J"] = harvested
        out["mean_harvested_power_W"] = harvested / duration_s
    return out
