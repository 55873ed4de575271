"""One run of a scenario (or a batch of variants): build, simulate, balance the ledger, compute
the metrics."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
import numpy.typing as npt
import pandas as pd

from . import ledger, metrics, regime
from .autonomy import autonomy_metrics
from .block import Block, Capability, optional_method
from .errors import ConfigError
from .master import Master
from .provenance import calibrated_sources
from .recording import Recording, labels_index, steps_per_row
from .scenario import Scenario
from .settle import continue_until_settled
from .system import System

if TYPE_CHECKING:
    from .accuracy import Accuracy
    from .block import Component
    from .error_estimate import ErrorEstimate

ENGINES = ("auto", "compiled", "python")

Progress: TypeAlias = Callable[[int, int], object]
"""``progress(steps_done, n_steps)``, told how far a run is."""
Overrides: TypeAlias = Mapping[str, npt.ArrayLike]
"""Parameter overrides ``{'comp.param': value}`` (an array of the batch shape in a batch)."""
ParameterRow: TypeAlias = tuple[str, str, float | str, str, str]
"""(component, parameter, value, unit, description and where the value came from)."""


@dataclass(kw_only=True)
class RunResult:
    """What one run (or one variant of a batch) gives: what was simulated, the recorded series,
    the energy ledger, the figures of merit and the run's own accuracy check.

    Built by :func:`run` and :func:`run_batch`, keyword-only (``RunResult(scenario=...,
    ...)``); :func:`dataclasses.replace` gives a changed copy.  Units are SI, in the field
    names (``_s``) or stated below; the series' and the metrics' columns carry theirs in
    their own names (``voltage_V``, ``E_loss_copper_J``).
    """

    # -- what was simulated ----------------------------------------------------------------
    scenario: Scenario
    """The scenario run, its ``duration_s`` the simulated time [s] (a run continued until
    settled: the time it ran)."""
    parameters: list[ParameterRow]
    """Every parameter's value: (component, parameter, value in its unit, unit, description
    and where the value came from)."""
    algorithm: str
    """The coupling algorithm, ``"gauss-seidel"`` or ``"jacobi"``."""
    macro_step_s: float
    """The macro step [s]."""
    engine: str = "python"
    """``"compiled"`` (:mod:`cosim.engine`) or ``"python"`` (:mod:`cosim.master`)."""
    engine_note: str = ""
    """Why a run that asked for ``"auto"`` fell back to the Python master ("" if it did not)."""
    steps: int
    """Macro steps taken [1]."""
    wall_time_s: float
    """Wall-clock time of the whole run [s] (a batch: of all its variants together)."""
    stopped_by: dict[str, Any] | None = None
    """A block that ended the run early: who, when [s], why; None if it ran its duration."""
    system: System | None = None
    """The simulated :class:`~cosim.system.System`, in its final state."""
    variant: int | None = None
    """The result's index in a batch (:func:`run_batch`), None for a single run."""

    # -- the recorded series ---------------------------------------------------------------
    series: pd.DataFrame
    """The recorded rows: index time [s], one column ``component.variable`` per recorded
    variable, in that variable's declared unit."""
    recording: Recording | None = None
    """Envelopes (minimum, maximum between rows) and full-rate statistics of the series, in
    the variables' units (:class:`cosim.recording.Recording`)."""

    # -- the energy ledger -----------------------------------------------------------------
    balance: ledger.Balance
    """The energy balance [J]: each block's ledger terms and the coupling's interface energy
    error (:class:`cosim.ledger.Balance`)."""
    ledger: pd.DataFrame
    """The balance as one table along the chain: one row per ledger term, per bond's coupling
    error and the residual, ``energy_J`` [J] and ``share`` of the input [1]
    (:func:`cosim.ledger.table`)."""

    # -- the metrics -----------------------------------------------------------------------
    metrics: dict[str, Any]
    """Figures of merit by name, the unit in the name (``harvested_electrical_J``,
    ``mean_harvested_power_W``):
    the harvester's, the blocks' own, the regime windows' and the autonomy figures."""

    # -- accuracy --------------------------------------------------------------------------
    step_checks: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    """The blocks' step-adequacy figures (``step_check``, :mod:`cosim.accuracy`)."""
    ratings: list[str] = dataclasses.field(default_factory=list)
    """What the blocks say of the ratings the run exceeded (``rating_check``)."""
    error_estimate: ErrorEstimate | None = None
    """The figures' estimated relative error [1] (:mod:`cosim.error_estimate`), None if not
    estimated."""

    @property
    def accuracy(self) -> Accuracy:
        """The run's own accuracy check (:mod:`cosim.accuracy`)."""
        from .accuracy import assess

        return assess(
            self.balance, self.macro_step_s, self.step_checks, self.ratings, self.error_estimate
        )

    def final_states(self, names: Iterable[str]) -> dict[str, Any]:
        """Snapshots of the named components at the end of the run."""
        if self.variant is not None:
            raise ConfigError("a variant of a batch run has no states of its own to continue from")
        if self.system is None:
            raise ConfigError("this result carries no system to continue from")
        return {n: self.system.components[n].get_state() for n in names}

    def summary(self) -> dict[str, Any]:
        terms = self.balance.terms
        return {
            "scenario": self.scenario.name,
            "description": self.scenario.description,
            "algorithm": self.algorithm,
            "macro_step_s": self.macro_step_s,
            "engine": self.engine,
            "simulated_time_s": float(self.series.index[-1]),
            "steps": self.steps,
            "wall_time_s": self.wall_time_s,
            "stopped_by": self.stopped_by,
            "energy_J": {
                f"{c}.E_{k}_{m}_J": float(e) for c, k, m, e in terms.itertuples(index=False)
            },
            "energy_balance": self.balance.as_dict(),
            "accuracy": self.accuracy.as_dict(),
            "error_estimate": self.error_estimate.as_dict() if self.error_estimate else None,
            "metrics": self.metrics,
            "ledger": self.ledger.to_dict(orient="records"),
            "parameters": [
                {
                    "component": component,
                    "parameter": parameter,
                    "value": _json_value(value),
                    "unit": unit,
                    "description_and_source": description,
                }
                for component, parameter, value, unit, description in self.parameters
            ],
            **self._shaft_law(),
        }

    def _shaft_law(self) -> dict[str, Any]:
        """``{"shaft_law": {component: its part}}`` when the load's torque law ran
        (``[coupling] shaft_law = true``): which blocks evaluate, compose and declare it, so
        that a reader knows why the run converges as it does; else nothing (the summary of a
        run without it is as it was)."""
        if not self.scenario.coupling.get("shaft_law") or self.system is None:
            return {}
        parts = {  # a class attribute of cosim's blocks; an FMU declares none
            n: type(c).shaft_law if isinstance(c, Block) else None
            for n, c in self.system.components.items()
        }
        return {"shaft_law": {n: part for n, part in parts.items() if part is not None}}


def _json_value(value: float | str) -> float | str:
    """A parameter value as JSON can hold it: a non-finite number as its text ("inf")."""
    return value if isinstance(value, str) or np.isfinite(value) else str(value)


def run(
    scenario: Scenario,
    overrides: Overrides | None = None,
    step_s: float | None = None,
    algorithm: str | None = None,
    record: Iterable[str] | None = None,
    t0: float = 0.0,
    states: Mapping[str, Any] | None = None,
    progress: Progress | None = None,
    engine: str | None = None,
    override_origin: str = "run() overrides",
    until_settled_s: float | None = None,
    tolerance: float | None = None,
    estimate_error: bool = False,
) -> RunResult:
    """Simulate ``scenario`` (optionally with parameter overrides, another macro
    step or algorithm) and return its series, ledger balance and metrics.
    ``t0`` and ``states`` continue components from an earlier run (see
    :meth:`RunResult.final_states`); ``progress(steps_done, n_steps)`` is told how far it is.
    ``engine`` (default: the scenario's, ``"auto"``): ``"auto"`` runs the compiled loop when every
    component has a kernel (:mod:`cosim.kernel`) and the Python master otherwise;
    ``"compiled"`` or ``"python"`` force one.  ``override_origin`` names where the overrides
    came from in the parameter table (the command line says ``"command line"``).
    ``until_settled_s`` [s] (default: ``[analysis] until_settled_max_s``, else none) continues
    the run from its final state until it has settled or lasted that long
    (:func:`cosim.settle.continue_until_settled`).
    ``tolerance`` (default: the scenario's ``error_tolerance``, else none): the relative error
    the run's figures are held to; the step is chosen for it, halving from ``step_s``
    (:func:`cosim.error_estimate.refine`).  Without one, ``estimate_error`` estimates the
    error at the given step from a run at twice the step
    (:func:`cosim.error_estimate.with_estimate`).  Either way ``error_estimate`` holds it,
    and the accuracy check warns when it exceeds the tolerance (default
    :data:`cosim.error_estimate.DEFAULT_TOLERANCE`)."""
    from . import error_estimate as ee

    def run_at(h: float, sc: Scenario = scenario, settle: float | None = None) -> RunResult:
        return _simulate(
            sc,
            sc.build(overrides),
            h,
            algorithm,
            record,
            t0,
            states,
            progress,
            engine,
            (overrides, override_origin),
            settle,
        )[0]

    def coarse_at(h: float, sc: Scenario = scenario) -> RunResult:
        """The run at a coarser step for the estimate: never settling, rows at its default
        interval (the scenario's need not be a multiple of the coarse step; none is kept)."""
        analysis = {k: v for k, v in sc.analysis.items() if k != "until_settled_max_s"}
        return run_at(h, dataclasses.replace(sc, analysis=analysis, record_interval_s=None))

    tolerance = scenario.error_tolerance if tolerance is None else tolerance
    h = step_s or scenario.macro_step_s
    if tolerance is not None:
        if _settles(scenario, until_settled_s):
            raise ConfigError(
                f"--tolerance: {scenario.source} continues until settled ([analysis] "
                "until_settled_max_s or --until-settled), its duration unknown before it runs; "
                "give --step instead"
            )
        result, chosen = ee.refine(
            run_at, coarse_at, h, scenario.duration_s, ee.check_tolerance(tolerance)
        )
        return dataclasses.replace(result, error_estimate=chosen)
    result = run_at(h, settle=until_settled_s)
    if not estimate_error:
        return result
    # the coarse run ends where the fine one settled
    found = ee.with_estimate(result, lambda step: coarse_at(step, result.scenario))
    return dataclasses.replace(result, error_estimate=found)


def _settles(scenario: Scenario, until_settled_s: float | None) -> bool:
    """Whether a run continues until settled (``until_settled_s`` or the scenario's)."""
    limit = until_settled_s or scenario.analysis.get("until_settled_max_s")
    return bool(limit and limit > scenario.duration_s)


def make_master(
    system: System,
    step_s: float,
    algorithm: str,
    coupling: Mapping[str, Any],
    engine: str = "auto",
) -> tuple[Master, str]:
    """The master for ``system`` and a note (empty, or why ``auto`` fell back to Python)."""
    from .engine import compiled_master, unsupported_components

    if engine not in ENGINES:
        raise ConfigError(f"--engine {engine!r}: expected one of {', '.join(ENGINES)}")
    # the load's torque law is the system's (its blocks, Scenario.build), not the master's
    coupling = {k: v for k, v in coupling.items() if k != "shaft_law"}
    missing = unsupported_components(system) if engine != "python" else []
    if engine == "compiled" and missing:
        raise ConfigError(
            f"--engine compiled: {', '.join(missing)} {'has' if len(missing) == 1 else 'have'} "
            "no compiled kernel "
            f"(an FMU or a Python block); use --engine python or auto"
        )
    if engine == "python" or missing:
        verb = "has" if len(missing) == 1 else "have"
        note = f"Python master: {', '.join(missing)} {verb} no compiled kernel" if missing else ""
        return Master(system, step_s, algorithm, **coupling), note
    return compiled_master(system, step_s, algorithm, **coupling), ""


def run_batch(
    scenario: Scenario,
    variants: Sequence[Mapping[str, float]],
    step_s: float | None = None,
    algorithm: str | None = None,
    record: Iterable[str] | None = None,
    engine: str | None = None,
    estimate_error: bool = False,
) -> list[RunResult]:
    """Simulate the variants ``[{'comp.param': value, ...}, ...]`` (all with the same
    keys) at once: every component steps them as one batch (NumPy arrays), which
    costs little more than one run, and each variant gets its own RunResult,
    the same as :func:`run` with its overrides gives (to round-off).  ``estimate_error``:
    each variant's ``error_estimate`` as :func:`run` makes it, from the same batch at about
    twice the step, checked at half the step (one batch of the variants whose estimate
    exceeds the default tolerance) (:func:`cosim.error_estimate.batch_estimates`; none for
    a scenario that continues until settled, whose variants end at their own times)."""
    from . import error_estimate as ee

    if not variants:
        raise ConfigError("run_batch needs at least one variant")
    keys = list(variants[0])
    if any(list(v) != keys for v in variants):
        raise ConfigError(
            "run_batch: every variant must override the same parameters, in the same order"
        )
    overrides = {k: np.array([float(v[k]) for v in variants]) for k in keys}

    def batch_at(sc: Scenario, h: float | None, which: list[int] | None = None) -> list[RunResult]:
        """The batch at step ``h`` (of the variants ``which``, default all)."""
        chosen = overrides if which is None else {k: v[which] for k, v in overrides.items()}
        return _simulate(
            sc,
            sc.build(chosen, batch_shape=(len(variants) if which is None else len(which),)),
            h,
            algorithm,
            record,
            engine=engine,
            overrides=(chosen, "batch variant"),
        )

    results = batch_at(scenario, step_s)
    duration, h = scenario.duration_s, results[0].macro_step_s
    n_coarse = ee.coarse_steps(round(duration / h))
    if not estimate_error or not n_coarse or _settles(scenario, None):
        return results
    light = dataclasses.replace(scenario, record_interval_s=None)  # no rows are kept
    found = ee.batch_estimates(
        results, batch_at(light, duration / n_coarse), lambda h, which: batch_at(light, h, which)
    )
    return [dataclasses.replace(r, error_estimate=e) for r, e in zip(results, found)]


def _simulate(
    scenario: Scenario,
    system: System,
    step_s: float | None,
    algorithm: str | None,
    record: Iterable[str] | None,
    t0: float = 0.0,
    states: Mapping[str, Any] | None = None,
    progress: Progress | None = None,
    engine: str | None = None,
    overrides: tuple[Overrides | None, str] = (None, ""),
    until_settled_s: float | None = None,
) -> list[RunResult]:
    """Run the system; one RunResult per variant (one for an unbatched system)."""
    h = step_s or scenario.macro_step_s
    _check_overrides_kept(system, overrides, states or {})
    master, note = make_master(
        system, h, algorithm or scenario.algorithm, scenario.coupling, engine or scenario.engine
    )
    # the metrics need the default columns: a caller's record adds to them
    record = list(
        dict.fromkeys(metrics.default_record(system) + scenario.record + list(record or []))
    )
    every = steps_per_row(round(scenario.duration_s / h), h, scenario.record_interval_s)
    start: list[dict[tuple[str, str], float]] = []
    master.run(
        scenario.duration_s,
        record=record,
        record_every=every,
        on_start=lambda m: start.extend(ledger.snapshots(m)),
        t0=t0,
        states=states,
        progress=progress,
    )
    ends, recordings = ledger.snapshots(master), master.recordings
    if _settles(scenario, until_settled_s):
        limit = until_settled_s or scenario.analysis["until_settled_max_s"]
        recordings, ends, durations = continue_until_settled(
            master, scenario, limit, record, every, start, ends
        )
    else:
        durations = [scenario.duration_s] * len(recordings)
    variants = [None] if not system.batch_shape else range(len(ends))
    return [
        _result(dataclasses.replace(scenario, duration_s=d), master, rec, s, e, k, note, overrides)
        for rec, s, e, k, d in zip(recordings, start, ends, variants, durations)
    ]


def _check_overrides_kept(
    system: System, overrides: tuple[Overrides | None, str], states: Mapping[str, Any]
) -> None:
    """A component continued from ``states`` takes its parameters from the snapshot
    (:meth:`cosim.block.Block.set_state`): an override of one of them that differs from the
    snapshot's would be silently replaced, so it is a ConfigError naming it."""
    given, origin = overrides
    for key, value in (given or {}).items():
        name, _, parameter = key.partition(".")
        snapshot = states.get(name)
        if not (isinstance(snapshot, tuple) and len(snapshot) == 4):
            continue  # no snapshot of this component, or an opaque one (an FMU's)
        stored = snapshot[3].get(parameter) if isinstance(snapshot[3], Mapping) else None
        built = system.components[name].params.get(parameter)
        if stored is not None and built is not None and not np.array_equal(stored, built):
            raise ConfigError(
                f"{origin}: {key} = {value!r}, but {name} continues from a state whose "
                f"{parameter} is {np.asarray(stored).tolist()!r} (a continued component keeps "
                "its parameters): change it in that state, or start the component afresh"
            )


def _result(
    scenario: Scenario,
    master: Master,
    recording: Recording,
    start: dict[tuple[str, str], float],
    end: dict[tuple[str, str], float],
    variant: int | None,
    note: str = "",
    overrides: tuple[Overrides | None, str] = (None, ""),
) -> RunResult:
    """The ledger, balance and metrics of one (variant of a) finished run."""
    system, series = master.system, recording.series
    balance, table = ledger.balance_and_table(system, start, end, system.stepping_order)
    energy = {f"{c}.{v}": e - start.get((c, v), 0.0) for (c, v), e in end.items()}
    roles = metrics.role_keys(system, [*series.columns, *energy])  # the chain's, by role
    figures = {
        **metrics.harvester_metrics(
            recording.statistics,
            {roles[k]: e for k, e in energy.items() if k in roles},
            scenario.duration_s,
            {role: key for key, role in roles.items()},
        ),
        **metrics.component_metrics(system, series),
    }
    if scenario.analysis:  # the window's figures; {} without one (then not worth the renames)
        rows, low, high = (
            metrics.in_role_terms(f, roles) for f in (series, recording.minimum, recording.maximum)
        )
        figures.update(regime.window_metrics(rows, low, high, scenario.analysis))
    figures.update(
        autonomy_metrics(
            table,
            figures,
            series,
            system.stepping_order,
            scenario.duration_s,
            metrics.players(system),
        )
    )
    engine = "compiled" if type(master) is not Master else "python"
    return RunResult(
        scenario=scenario,
        parameters=parameter_rows(scenario, system, variant, *overrides),
        algorithm=master.algorithm,
        macro_step_s=master.h,
        engine=engine,
        engine_note=note,
        steps=master.steps,
        wall_time_s=master.wall_time_s,
        stopped_by=master.stopped_by.as_dict() if master.stopped_by else None,
        system=system,
        variant=variant,
        series=series,
        recording=recording,
        balance=balance,
        ledger=table,
        metrics=figures,
        step_checks=step_checks(system, recording.statistics, master.h),
        ratings=rating_checks(system, recording.statistics, variant),
    )


def step_checks(system: System, statistics: pd.DataFrame, step_s: float) -> list[dict[str, Any]]:
    """The blocks' own step-adequacy figures (``step_check``) from the run's statistics."""
    return _ask_blocks(system, statistics, "step_check", step_s)


def rating_checks(system: System, statistics: pd.DataFrame, variant: int | None) -> list[str]:
    """What the blocks say of the ratings the run (its ``variant`` in a batch) exceeded
    (``rating_check``, e.g. a supercapacitor above its rated voltage)."""
    return _ask_blocks(system, statistics, "rating_check", variant)


def _ask_blocks(system: System, statistics: pd.DataFrame, method: str, *args: Any) -> list[Any]:
    """The answers of the blocks that declare ``method(own statistics, *args)`` (a
    :class:`~cosim.block.Capability`), None left out."""
    answers = []
    for name, comp in system.components.items():
        if ask := optional_method(comp, Capability(method)):
            answer = ask(own_statistics(statistics, name), *args)
            if answer:
                answers.append(answer)
    return answers


def own_statistics(statistics: pd.DataFrame, name: str) -> pd.DataFrame:
    """The rows of component ``name`` in a run's statistics, by variable name."""
    prefix = f"{name}."
    keys = statistics.index.tolist()
    rows = [k for k, key in enumerate(keys) if key.startswith(prefix)]
    # the float values' rows in a new frame, its index a kept one's copy: a third of
    # .iloc's and a new Index's cost (a run's fixed cost)
    index = labels_index([keys[k].removeprefix(prefix) for k in rows], statistics.index.name)
    return pd.DataFrame(statistics.to_numpy()[rows], index=index, columns=statistics.columns)


def parameter_rows(
    scenario: Scenario,
    system: System,
    variant: int | None = None,
    overrides: Overrides | None = None,
    origin: str = "override",
) -> list[ParameterRow]:
    """Every parameter's value with its unit and description (of the ``variant``-th
    variant of a batched system) and where the value came from (:func:`value_origin`)."""
    rows: list[ParameterRow] = []
    overridden = set(overrides or {})
    for name, comp in system.components.items():
        spec = scenario.components.get(name, {})

        def described(
            par: str,
            text: str,
            comp: Component = comp,
            name: str = name,
            spec: dict[str, Any] = spec,
        ) -> str:
            where = value_origin(comp, spec, par, f"{name}.{par}" in overridden, origin)
            return text + (f"; {where}" if where else "")

        for par in comp.names("parameter"):
            var = comp.variable(par)
            value = np.asarray(comp.params[par], dtype=float)
            value = value if variant is None or value.ndim == 0 else value.reshape(-1)[variant]
            rows.append((name, par, float(value), var.unit, described(par, var.description)))
        rows += [
            (name, par, comp.text[par], "", described(par, description))
            for par, description in comp.text_parameters.items()
        ]
    return rows


def value_origin(
    comp: Component, spec: dict[str, Any], par: str, overridden: bool, origin: str
) -> str:
    """Where parameter ``par`` of ``comp`` got its value, the last word winning: an override
    (from ``origin``: the command line, a batch variant), the scenario file (``spec``), a
    named parameter set (with its source), else the block's default with its declared
    source (:mod:`cosim.provenance`: DS, SEC, or EST with its range); "" if none is known."""
    chosen = comp.parameter_sets.get(spec.get("parameter_set", ""), {})
    if overridden:
        return origin
    if par in spec.get("parameters", {}):
        fitted = calibrated_sources(spec, "").get(par)
        return fitted.label(comp.variable(par).unit) if fitted else "scenario value"
    if par in chosen:
        return f"set {spec['parameter_set']!r}: {chosen['source']}"
    if par not in comp.params:  # a text parameter: no declared source
        return ""
    var = comp.variable(par)
    return var.source.label(var.unit) if var.source else ""
