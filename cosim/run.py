"""One run of a scenario (or a batch of variants): build, simulate, balance the ledger, compute metrics."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import ledger, metrics, regime
from .budget.autonomy import autonomy_metrics
from .budget.table import ledger_table
from .errors import ConfigError
from .master import Master
from .scenario import Scenario


@dataclass
class RunResult:
    scenario: Scenario
    algorithm: str
    macro_step_s: float
    series: pd.DataFrame
    balance: ledger.Balance
    metrics: dict
    steps: int
    wall_time_s: float          # of the whole run (a batch: of all its variants)
    ledger: pd.DataFrame        # the balance along the chain (cosim.budget.table)
    parameters: list            # (component, parameter, value, unit, description / source)
    system: object = None       # the simulated System, in its final state
    variant: int | None = None  # the result's index in a batch (run_batch), else None

    def final_states(self, names) -> dict:
        """Snapshots of the named components at the end of the run."""
        if self.variant is not None:
            raise ConfigError("a variant of a batch run has no states of its own to continue from")
        return {n: self.system.components[n].get_state() for n in names}

    def summary(self) -> dict:
        terms = self.balance.terms
        return {
            "scenario": self.scenario.name, "description": self.scenario.description,
            "algorithm": self.algorithm, "macro_step_s": self.macro_step_s,
            "simulated_time_s": float(self.series.index[-1]), "steps": self.steps,
            "wall_time_s": self.wall_time_s,
            "energy_J": {f"{c}.E_{k}_{m}_J": float(e) for c, k, m, e in terms.itertuples(index=False)},
            "energy_balance": self.balance.as_dict(), "metrics": self.metrics,
            "ledger": self.ledger.to_dict(orient="records"),
        }


def run(scenario: Scenario, overrides=None, step_s=None, algorithm=None, record=None,
        t0: float = 0.0, states=None, progress=None) -> RunResult:
    """Simulate ``scenario`` (optionally with parameter overrides, another macro
    step or algorithm) and return its series, ledger balance and metrics.
    ``t0`` and ``states`` continue components from an earlier run (see
    :meth:`RunResult.final_states`); ``progress(steps_done, n_steps)`` is told how far it is."""
    return _simulate(scenario, scenario.build(overrides), step_s, algorithm, record, t0, states, progress)[0]


def run_batch(scenario: Scenario, variants: list[dict], step_s=None, algorithm=None, record=None) -> list[RunResult]:
    """Simulate the variants ``[{'comp.param': value, ...}, ...]`` (all with the same
    keys) at once: every component steps them as one batch (NumPy arrays), which
    costs little more than one run, and each variant gets its own RunResult,
    the same as :func:`run` with its overrides gives (to round-off)."""
    if not variants:
        raise ConfigError("run_batch needs at least one variant")
    keys = list(variants[0])
    if any(list(v) != keys for v in variants):
        raise ConfigError("run_batch: every variant must override the same parameters, in the same order")
    overrides = {k: np.array([float(v[k]) for v in variants]) for k in keys}
    return _simulate(scenario, scenario.build(overrides, batch_shape=(len(variants),)), step_s, algorithm, record)


def _simulate(scenario, system, step_s, algorithm, record, t0=0.0, states=None, progress=None) -> list[RunResult]:
    """Run the system; one RunResult per variant (one for an unbatched system)."""
    h = step_s or scenario.macro_step_s
    master = Master(system, h, algorithm or scenario.algorithm, **scenario.coupling)
    record = list(record or dict.fromkeys(metrics.default_record(system) + scenario.record))
    start = []
    series = master.run(scenario.duration_s, record=record, on_start=lambda m: start.extend(ledger.snapshots(m)),
                        t0=t0, states=states, progress=progress)
    if not system.batch_shape:
        return [_result(scenario, master, series, start[0], ledger.snapshot(master), None)]
    return [_result(scenario, master, series_k, start_k, end_k, k)
            for k, (series_k, start_k, end_k) in enumerate(zip(series, start, ledger.snapshots(master)))]


def _result(scenario, master, series, start, end, variant) -> RunResult:
    """The ledger, balance and metrics of one (variant of a) finished run."""
    system = master.system
    balance = ledger.balance(system, start, end)
    energy = {f"{c}.{v}": e - start.get((c, v), 0.0) for (c, v), e in end.items()}
    figures = {**metrics.harvester_metrics(series, energy, scenario.duration_s),
               **metrics.component_metrics(system, series), **regime.window_metrics(series, scenario.analysis)}
    table = ledger_table(balance, system.stepping_order)
    figures.update(autonomy_metrics(table, figures, series, system.stepping_order, scenario.duration_s))
    return RunResult(scenario, master.algorithm, master.h, series, balance, figures, master.steps, master.wall_time_s,
                     table, parameter_rows(scenario, system, variant), system, variant)


def parameter_rows(scenario: Scenario, system, variant: int | None = None) -> list[tuple]:
    """Every parameter's value with its unit and description (of the ``variant``-th
    variant of a batched system); a named parameter set's source is given for the
    parameters it set."""
    rows = []
    for name, comp in system.components.items():
        spec = scenario.components.get(name, {})
        chosen = comp.parameter_sets.get(spec.get("parameter_set"), {}) if hasattr(comp, "parameter_sets") else {}

        def provenance(par):
            source = f"; set {spec['parameter_set']!r}: {chosen['source']}" if par in chosen else ""
            return source + ("; scenario value" if par in spec.get("parameters", {}) else "")

        for par in comp.names("parameter"):
            var = comp.variable(par)
            value = np.asarray(comp.params[par], dtype=float)
            value = value if variant is None or value.ndim == 0 else value.reshape(-1)[variant]
            rows.append((name, par, float(value), var.unit, var.description + provenance(par)))
        rows += [(name, par, comp.text[par], "", description + provenance(par))
                 for par, description in comp.text_parameters.items()]
    return rows
