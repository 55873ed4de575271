"""``tpms-cosim budget SCENARIO --profile P1 --profile P2 ... [--repeat N]``: does
the node stay alive across a sequence of drives and parking times?

``--profiles-from FOLDER``: the random rotation of real use.  Every trace of the
folder (GPX, NMEA, CSV, JSON; by name) is its own budget -- the trace, then the
``--profile`` phases if any (e.g. ``park:3600``), repeated ``--repeat`` times --
and the figures' distribution over the traces (mean, standard deviation,
minimum, maximum) is reported with the worst trace for the node's survival: the
longest brown-out, then the lowest storage voltage, then the fewest frames sent
(``traces.csv``, ``distribution.json``, ``traces.png``)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from .. import scenario as scenarios
from ..errors import ConfigError
from ..output import path_component
from .common import (
    MAX_PARK_S,
    add_accuracy_option,
    add_engine_options,
    add_force_option,
    add_profile_reader_options,
    add_tolerance_option,
    add_uncertainty_options,
    check_limit,
    check_output_folder,
    check_uncertainty_options,
    parse_set,
    parse_tolerance,
    profile_options,
    progress_bar,
    tolerance_exit,
    with_engine_options,
    write_atomically,
)


def register(sub):
    cmd = sub.add_parser(
        "budget", help="chain driving profiles and parking times and follow the storage"
    )
    cmd.add_argument(
        "scenario",
        help="scenario TOML file or built-in name (with a drive: a component of role 'drive')",
    )
    cmd.add_argument(
        "--profile",
        action="append",
        default=[],
        metavar="FILE|CYCLE|park:SECONDS",
        help="a driving profile, or park:SECONDS standing still; repeat the option to chain",
    )
    cmd.add_argument(
        "--profiles-from",
        type=Path,
        metavar="FOLDER",
        help="one budget per trace file of FOLDER (then the --profile phases), and their "
        "distribution",
    )
    cmd.add_argument("--repeat", type=int, default=1, help="repeat the whole sequence N times")
    cmd.add_argument(
        "--park-step",
        type=float,
        default=1.0,
        metavar="SECONDS",
        help="macro step while parked [s]",
    )
    cmd.add_argument("--out", type=Path, help="output folder (default ./results/<scenario>_budget)")
    cmd.add_argument(
        "--set",
        action="append",
        metavar="COMPONENT.PARAM=VALUE",
        help="override a parameter in every phase",
    )
    cmd.add_argument("--step", type=float, metavar="SECONDS", help="macro step of the drives [s]")
    add_tolerance_option(cmd)
    add_uncertainty_options(cmd)
    add_engine_options(cmd)
    add_force_option(cmd)
    add_accuracy_option(cmd)
    add_profile_reader_options(cmd)
    cmd.set_defaults(func=command)


def command(args) -> int:
    from ..budget.chain import parse_phases, run_budget
    from ..budget.verdict import budget_banner

    scenario = scenarios.load(args.scenario)
    scenario = with_engine_options(scenario, args)
    if args.profiles_from is not None:
        return per_trace_command(scenario, args)
    if not args.profile:
        raise ConfigError("budget needs --profile (repeat to chain) or --profiles-from FOLDER")
    phases = parse_phases(args.profile, args.repeat)
    check_parking(phases, args)
    overrides = parse_set(args.set, scenario)
    for key in overrides:
        if key.split(".")[0] not in scenario.components:
            raise ConfigError(
                f"--set {key}: unknown component {key.split('.')[0]!r}; "
                f"components: {', '.join(scenario.components)}"
            )
    if args.step is not None and not args.step > 0:
        raise ConfigError(f"--step must be > 0 s, got {args.step}")
    args.tolerance = parse_tolerance(args, scenario)
    out = args.out or Path("results") / f"{path_component(scenario.name)}_budget"
    check_output_folder(out)
    check_uncertainty_options(args, scenario)
    budget = run_budget(
        scenario,
        phases,
        park_step_s=args.park_step,
        options=profile_options(args),
        progress=lambda label: progress_bar(label, "step"),
        overrides=overrides,
        step_s=args.step,
        tolerance=args.tolerance,
        estimate_error=True,
    )
    table, series = budget.phases, budget.series
    check_phases(table, args)
    verdict = budget_verdict(table, series)
    study = budget_study(scenario, phases, args, overrides)
    write_atomically(
        out, lambda folder: _write(folder, table, series, verdict, study, scenario.name)
    )
    print(
        table[
            [
                c
                for c in (
                    "phase",
                    "kind",
                    "profile",
                    "duration_s",
                    "harvested_electrical_J",
                    "tpms_frames_due",
                    "tpms_frames_sent",
                    "tpms_brownout_s",
                    "storage_final_voltage_V",
                )
                if c in table
            ]
        ].to_string(index=False)
    )
    print(json.dumps(verdict, indent=1))
    if line := estimate_line(table):
        print(line)
    print(budget_banner(table, study))
    if study:
        from ..uncertainty import text_table

        print(text_table(study))
    print(f"results written to {out}")
    return tolerance_exit(args.tolerance, phases_unmet(table, args.tolerance), "budget")


BUDGET_OUTCOMES = (
    "tpms_frames_sent_fraction",
    "tpms_brownout_s",
    "energy_surplus_J",
    "storage_voltage_min_V",
    "storage_voltage_end_V",
    "harvested_energy_per_km_J",
)
"""What a budget's ``--uncertainty`` study reports (those the budget has)."""


def budget_study(scenario, phases, args, overrides):
    """The ``--uncertainty`` study of a budget, or None: the whole sequence of phases once per
    Latin-hypercube point (one point after the other: a budget's phases carry states that a
    batch cannot), with the ``--set`` overrides at every point; every phase's accuracy
    checked as the nominal budget's is."""
    from ..budget.chain import run_budget
    from ..uncertainty import study, study_parameters

    if args.uncertainty is None:
        return None
    parameters = study_parameters(scenario, args.range, overrides)
    warned: set[str] = set()

    def evaluate(points):
        figures = []
        with progress_bar("uncertainty", "point") as progress:
            for k, point in enumerate(points):
                budget = run_budget(
                    scenario,
                    phases,
                    park_step_s=args.park_step,
                    options=profile_options(args),
                    overrides={**overrides, **point},
                    step_s=args.step,
                    tolerance=args.tolerance,
                )
                table, series = budget.phases, budget.series
                check_phases(table, args, f"uncertainty point {k},", warned)
                figures.append(trace_figures(table, series))
                if progress:
                    progress(k + 1, len(points))
        return figures

    return study(parameters, args.uncertainty, args.seed, evaluate, BUDGET_OUTCOMES)


def check_phases(table, args, what: str = "budget", warned: set | None = None):
    """The phases' accuracy checks: one warning on stderr per check and distinct message
    over all phases (:func:`cosim.budget.verdict.budget_accuracy`; each check once when
    ``warned`` collects those already given); a failed phase fails the budget (exit 3,
    nothing written) unless ``--accept-inaccurate``."""
    from ..budget.verdict import budget_accuracy
    from ..errors import InaccurateError

    for row in table.itertuples(index=False):
        if row.accuracy == "fail" and not args.accept_inaccurate:
            raise InaccurateError(
                f"{what} phase {row.phase} ({row.profile}) is INACCURATE, results not written: "
                f"{row.accuracy_message} (or --accept-inaccurate to write them anyway)"
            )
    for cause in budget_accuracy(table)["causes"]:
        if cause["check"] in (warned or ()):
            continue
        again = "" if warned is None else " (the first point to warn so; others not shown)"
        print(f"tpms-cosim: WARNING: {what} {cause['message']}{again}", file=sys.stderr)
        if warned is not None:
            warned.add(cause["check"])


def phases_unmet(table, tolerance: float | None) -> list[str]:
    """The phases whose error estimate exceeds ``tolerance`` or is not reliable, in words
    (nothing without a tolerance or estimates)."""
    if tolerance is None or "error_estimate_figure" not in table:
        return []
    estimates = table.error_estimate.astype(float)
    unknown = estimates.isna() & table.error_estimate_figure.notna()
    rows = table[unknown | (estimates.abs() > tolerance)]
    if not len(rows):
        return []
    which = ", ".join(str(k) for k in rows.phase)
    return [
        f"the error estimate of phase{'s' if len(rows) > 1 else ''} {which} exceeds it or is "
        "not reliable (phases.csv: error_estimate)"
    ]


def estimate_line(table) -> str:
    """One line: the phases' steps and their largest error estimate, or the phases whose
    estimate is not reliable ("" without estimates)."""
    if "error_estimate_figure" not in table or table.error_estimate_figure.isna().all():
        return ""
    estimates = table.error_estimate.astype(float)
    steps = ", ".join(f"{h:g}" for h in dict.fromkeys(table.macro_step_s))
    unknown = table[estimates.isna() & table.error_estimate_figure.notna()]
    if len(unknown):
        first = unknown.iloc[0]
        return (
            f"Steps: {steps} s; error estimate NOT RELIABLE in phase"
            f"{'s' if len(unknown) > 1 else ''} {', '.join(str(k) for k in unknown.phase)} "
            f"(first: {first.error_estimate_figure}; tolerance {first.error_tolerance:.2g}; "
            "phases.csv: error_estimate)."
        )
    worst = table.loc[estimates.abs().idxmax()]
    return (
        f"Steps: {steps} s; largest estimated error {worst.error_estimate:+.2e} of "
        f"{worst.error_estimate_figure} in phase {worst.phase} (tolerance "
        f"{worst.error_tolerance:.2g}; step doubling, phases.csv: error_estimate)."
    )


def budget_verdict(table, series) -> dict:
    """Alive across the sequence: no brown-out time accumulated in any phase."""
    last = table.iloc[-1]
    voltage = table.attrs.get("storage_voltage")
    voltage = voltage if voltage in series else None
    verdict = {
        "phases": len(table),
        "simulated_time_s": float(table.duration_s.sum()),
        "harvested_electrical_J": float(
            table.get("harvested_electrical_J", 0.0 * table.duration_s).sum()
        ),
    }
    if "tpms_brownout_s" in table:
        verdict.update(
            node_alive=bool(float(last["tpms_brownout_s"]) == 0.0),
            tpms_brownout_s=float(last["tpms_brownout_s"]),
            tpms_frames_due=int(last["tpms_frames_due"]),
            tpms_frames_sent=int(last["tpms_frames_sent"]),
        )
    if voltage:
        verdict.update(
            storage_voltage_start_V=float(series[voltage].iloc[0]),
            storage_voltage_min_V=float(
                table["storage_min_voltage_V"].min()
                if "storage_min_voltage_V" in table
                else series[voltage].min()
            ),
            storage_voltage_end_V=float(series[voltage].iloc[-1]),
        )
    return verdict


def _write(folder, table, series, verdict, study=None, name="budget"):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..budget.budget_report import budget_report
    from ..uncertainty import summary

    table.to_csv(folder / "phases.csv", index=False)
    (folder / "report.html").write_text(budget_report(name, table, series, verdict, study))
    (folder / "budget.json").write_text(json.dumps(verdict, indent=2))
    if study:
        study.samples.join(study.outcomes).to_csv(folder / "uncertainty.csv", index_label="point")
        (folder / "uncertainty.json").write_text(json.dumps(summary(study), indent=2))
    voltage = table.attrs.get("storage_voltage")
    if voltage in series:
        fig, ax = plt.subplots(figsize=(9, 3.2))
        ax.plot(series.index / 3600.0, series[voltage], lw=0.7)
        for start in table.start_s.iloc[1:]:
            ax.axvline(start / 3600.0, color="0.7", lw=0.6)
        ax.set_xlabel("time [h]")
        ax.set_ylabel("storage voltage [V]")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(folder / "storage_voltage.png", dpi=110)
        plt.close(fig)


TRACE_SUFFIXES = (".gpx", ".nmea", ".csv", ".json", ".geojson")
SURVIVAL = ("tpms_brownout_s", "storage_voltage_min_V", "tpms_frames_sent_fraction")
"""The worst trace: the longest brown-out, then the lowest storage voltage, then the
fewest frames sent."""


def trace_files(folder: Path) -> list[Path]:
    """The trace files of ``folder`` (by suffix, sorted by name); a ConfigError if none."""
    if not folder.is_dir():
        raise ConfigError(f"--profiles-from {folder}: not a folder")
    traces = sorted(p for p in folder.iterdir() if p.suffix.lower() in TRACE_SUFFIXES)
    if not traces:
        raise ConfigError(
            f"--profiles-from {folder}: no trace file ({', '.join(TRACE_SUFFIXES)}) in it"
        )
    return traces


def check_parking(phases, args):
    """``--park-step`` a finite number > 0 s; each parking phase within the limit."""
    if not 0 < args.park_step < math.inf:
        raise ConfigError(f"--park-step must be a finite number > 0 s, got {args.park_step}")
    for phase in phases:
        if phase.kind == "park":
            check_limit(f"--profile {phase.ref}", phase.duration_s, MAX_PARK_S, args, " s")


def per_trace_command(scenario, args) -> int:
    import pandas as pd

    from ..budget.chain import parse_phases, run_budget

    traces = trace_files(args.profiles_from)
    check_parking(parse_phases(args.profile or [], args.repeat), args)
    overrides = parse_set(args.set, scenario)
    if args.step is not None and not args.step > 0:
        raise ConfigError(f"--step must be > 0 s, got {args.step}")
    args.tolerance = parse_tolerance(args, scenario)
    out = args.out or Path("results") / f"{path_component(scenario.name)}_traces"
    check_output_folder(out)
    rows, unmet = [], []
    for trace in traces:
        try:
            budget = run_budget(
                scenario,
                parse_phases([str(trace), *args.profile], args.repeat),
                park_step_s=args.park_step,
                options=profile_options(args),
                progress=lambda label, t=trace: progress_bar(f"{t.name} {label}", "step"),
                overrides=overrides,
                step_s=args.step,
                tolerance=args.tolerance,
                estimate_error=True,
            )
            table, series = budget.phases, budget.series
        except ConfigError as exc:
            raise ConfigError(f"--profiles-from {trace}: {exc}") from None
        check_phases(table, args)
        rows.append({"trace": trace.name, **trace_figures(table, series)})
        unmet += [f"{trace.name}: {words}" for words in phases_unmet(table, args.tolerance)]
    traces_table = pd.DataFrame(rows)
    summary = distribution(traces_table)
    write_atomically(out, lambda folder: _write_traces(folder, traces_table, summary))
    print(traces_table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(json.dumps(summary, indent=1))
    print(f"results written to {out}")
    return tolerance_exit(args.tolerance, unmet, "budget")


def trace_figures(table, series) -> dict:
    """One trace's budget as a row: its verdict, distance, energy per km, frames sent and
    the change of the stored energy over all phases (the verdict's surplus)."""
    from ..budget.verdict import budget_metrics

    verdict = budget_verdict(table, series)
    row = {k: v for k, v in verdict.items() if isinstance(v, (int, float))}
    if "energy_surplus_J" in (metrics := budget_metrics(table)):
        row["energy_surplus_J"] = metrics["energy_surplus_J"]
    km = float(table.get("distance_km", 0.0 * table.duration_s).fillna(0.0).sum())
    row["distance_km"] = km
    if km > 0:
        row["harvested_energy_per_km_J"] = row["harvested_electrical_J"] / km
    if row.get("tpms_frames_due"):
        row["tpms_frames_sent_fraction"] = row["tpms_frames_sent"] / row["tpms_frames_due"]
    return row


def distribution(table) -> dict:
    """Mean, standard deviation (ddof 1; 0 for a single trace), minimum and maximum of every
    numeric figure over the traces, and the worst trace for the node's survival."""
    numeric = table.drop(columns=["trace"]).select_dtypes("number")
    stats = {
        name: {
            "mean": float(column.mean()),
            "std": float(column.std(ddof=1)) if len(column) > 1 else 0.0,
            "min": float(column.min()),
            "max": float(column.max()),
        }
        for name, column in numeric.items()
    }
    keys = [k for k in SURVIVAL if k in table]
    worst = None
    if keys:  # descending brown-out, ascending voltage and frames: the first row is the worst
        ranked = table.sort_values(
            keys, ascending=[k != "tpms_brownout_s" for k in keys], kind="stable"
        )
        worst = str(ranked.trace.iloc[0])
    return {
        "traces": len(table),
        "alive": int(table["node_alive"].sum()) if "node_alive" in table else None,
        "worst_trace": worst,
        "figures": stats,
    }


def _write_traces(folder, table, summary):
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table.to_csv(folder / "traces.csv", index=False)
    (folder / "distribution.json").write_text(json.dumps(summary, indent=2))
    shown = [
        c
        for c in ("harvested_energy_per_km_J", "storage_voltage_min_V", "tpms_brownout_s")
        if c in table
    ]
    fig, axes = plt.subplots(1, len(shown), figsize=(4.2 * len(shown), 0.5 * len(table) + 1.6))
    for ax, column in zip(np.atleast_1d(axes), shown):
        colours = ["C3" if t == summary["worst_trace"] else "C0" for t in table.trace]
        ax.scatter(table[column], table.trace, color=colours, zorder=3)  # dots: the axis
        ax.grid(axis="x", alpha=0.3)  # autoscales to the spread, not from zero
        ax.axvline(table[column].mean(), color="black", lw=0.8, ls="--", label="mean")
        ax.set_xlabel(column)
        ax.tick_params(axis="y", labelsize=7)
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle(f"{len(table)} traces; worst for the node (red): {summary['worst_trace']}")
    fig.tight_layout()
    fig.savefig(folder / "traces.png", dpi=110, metadata={"Software": "cosim"})
    plt.close(fig)
