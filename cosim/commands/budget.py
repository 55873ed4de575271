"""``tpms-cosim budget SCENARIO --profile P1 --profile P2 ... [--repeat N]``: does
the node stay alive across a sequence of drives and parking times?"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .. import scenario as scenarios
from ..errors import ConfigError
from .common import (
    add_accuracy_option,
    add_engine_options,
    add_profile_reader_options,
    check_output_folder,
    parse_set,
    profile_options,
    progress_bar,
    with_engine_options,
    write_atomically,
)


def register(sub):
    cmd = sub.add_parser(
        "budget", help="chain driving profiles and parking times and follow the storage"
    )
    cmd.add_argument(
        "scenario", help="scenario TOML file or built-in name (with a wheel named 'wheel')"
    )
    cmd.add_argument(
        "--profile",
        action="append",
        required=True,
        metavar="FILE|CYCLE|park:SECONDS",
        help="a driving profile, or park:SECONDS standing still; repeat the option to chain",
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
    add_engine_options(cmd)
    add_accuracy_option(cmd)
    add_profile_reader_options(cmd)
    cmd.set_defaults(func=command)


def command(args) -> int:
    from ..budget.chain import parse_phases, run_budget

    scenario = scenarios.load(args.scenario)
    scenario = with_engine_options(scenario, args)
    phases = parse_phases(args.profile, args.repeat)
    overrides = parse_set(args.set, scenario)
    for key in overrides:
        if key.split(".")[0] not in scenario.components:
            raise ConfigError(
                f"--set {key}: unknown component {key.split('.')[0]!r}; "
                f"components: {', '.join(scenario.components)}"
            )
    if args.step is not None and not args.step > 0:
        raise ConfigError(f"--step must be > 0 s, got {args.step}")
    out = args.out or Path("results") / f"{scenario.name}_budget"
    check_output_folder(out)
    table, series = run_budget(
        scenario,
        phases,
        park_step_s=args.park_step,
        options=profile_options(args),
        progress=lambda label: progress_bar(label, "step"),
        overrides=overrides,
        step_s=args.step,
    )
    check_phases(table, args)
    verdict = budget_verdict(table, series)
    write_atomically(out, lambda folder: _write(folder, table, series, verdict))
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
    print(f"results written to {out}")
    return 0


def check_phases(table, args):
    """Each phase's accuracy check: warnings on stderr; a failed phase fails the budget
    (exit 3, nothing written) unless ``--accept-inaccurate``."""
    from ..errors import InaccurateError

    for row in table.itertuples(index=False):
        if row.accuracy == "fail" and not args.accept_inaccurate:
            raise InaccurateError(
                f"budget phase {row.phase} ({row.profile}) is INACCURATE, results not written: "
                f"{row.accuracy_message} (or --accept-inaccurate to write them anyway)"
            )
        if row.accuracy != "ok":
            print(
                f"tpms-cosim: WARNING: budget phase {row.phase} ({row.profile}): "
                f"{row.accuracy_message}",
                file=sys.stderr,
            )


def budget_verdict(table, series) -> dict:
    """Alive across the sequence: no brown-out time accumulated in any phase."""
    last = table.iloc[-1]
    voltage = next((c for c in series.columns if c.endswith("storage.voltage_V")), None)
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


def _write(folder, table, series, verdict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table.to_csv(folder / "phases.csv", index=False)
    (folder / "budget.json").write_text(json.dumps(verdict, indent=2))
    voltage = [c for c in series.columns if c.endswith("storage.voltage_V")]
    if voltage:
        fig, ax = plt.subplots(figsize=(9, 3.2))
        ax.plot(series.index / 3600.0, series[voltage[0]], lw=0.7)
        for start in table.start_s.iloc[1:]:
            ax.axvline(start / 3600.0, color="0.7", lw=0.6)
        ax.set_xlabel("time [h]")
        ax.set_ylabel("storage voltage [V]")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(folder / "storage_voltage.png", dpi=110)
        plt.close(fig)
