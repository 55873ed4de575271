"""``tpms-cosim run [SCENARIO] [--out DIR] [--set C.P=V ...] [--step S] [--algorithm A]
[--profile P] [--as-fmu NAME,...|all]``; SCENARIO may also be an SSP archive (``system.ssp``)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import sys
from pathlib import Path

from .. import scenario as scenarios
from ..errors import ConfigError
from ..master import ALGORITHMS
from ..output import path_component, scratch_folder
from .common import (
    MAX_RUN_STEPS,
    add_accuracy_option,
    add_engine_options,
    add_force_option,
    add_profile_reader_options,
    add_tolerance_option,
    add_uncertainty_options,
    check_accuracy,
    check_limit,
    check_output_folder,
    check_uncertainty_options,
    estimate_unmet,
    parse_set,
    parse_tolerance,
    profile_options,
    progress_bar,
    tolerance_exit,
    with_engine_options,
    words_into_scenario,
    write_atomically,
)


def register(sub):
    run = sub.add_parser("run", help="run a scenario (default: the built-in thesis transient)")
    run.add_argument("scenario", nargs="?", help="scenario TOML file or built-in name")
    run.add_argument("--out", type=Path, help="output folder (default ./results/<scenario>)")
    run.add_argument(
        "--set", action="append", metavar="COMPONENT.PARAM=VALUE", help="override a parameter"
    )
    run.add_argument("--step", type=float, metavar="SECONDS", help="macro step [s]")
    add_tolerance_option(run)
    run.add_argument(
        "--duration",
        type=float,
        metavar="SECONDS",
        help="simulated time [s] (default: the scenario's)",
    )
    run.add_argument("--algorithm", choices=ALGORITHMS, help="coupling algorithm")
    run.add_argument(
        "--profile",
        metavar="FILE_OR_CYCLE",
        help=(
            "drive the scenario's wheel along a GPS trace or standard cycle "
            "(duration: the profile's)"
        ),
    )
    run.add_argument(
        "--as-fmu",
        metavar="NAME,...|all",
        help="run these components (or all) as FMI 3.0 FMUs built from the same classes",
    )
    run.add_argument(
        "--until-settled",
        type=float,
        metavar="MAX_SECONDS",
        help="continue the run until its response has settled ([analysis] table), at most "
        "this long [s] (default: [analysis] until_settled_max_s)",
    )
    add_uncertainty_options(run)
    add_engine_options(run)
    add_force_option(run)
    add_profile_reader_options(run)
    add_accuracy_option(run)
    run.set_defaults(func=command)


def command(args) -> int:
    with (
        contextlib.ExitStack() as stack
    ):  # the temporary folders of an SSP's and of --as-fmu's FMUs
        return _command(args, stack)


def _command(args, stack) -> int:
    from ..budget.verdict import run_banner
    from ..regime import unsettled_warning
    from ..report import budget_table
    from ..run import run
    from ..uncertainty import text_table

    scenario = load_scenario(args.scenario, stack)
    scenario = with_engine_options(scenario, args)
    if args.profile:
        scenario = scenario.with_profile(args.profile, profile_options(args))
    if args.step is not None and not args.step > 0:
        raise ConfigError(f"--step must be > 0 s, got {args.step}")
    if args.until_settled is not None and not 0 < args.until_settled < float("inf"):
        raise ConfigError(
            f"--until-settled must be a finite number > 0 s, got {args.until_settled}"
        )
    if args.duration is not None:
        if not 0 < args.duration < float("inf"):
            raise ConfigError(f"--duration must be a finite number > 0 s, got {args.duration}")
        scenario = dataclasses.replace(scenario, duration_s=args.duration)
    tolerance = parse_tolerance(args, scenario)
    longest = max(scenario.duration_s, args.until_settled or 0.0)  # the longest it may run
    steps = longest / (args.step or scenario.macro_step_s)
    check_limit("the run", steps, MAX_RUN_STEPS, args, " macro steps")
    out = args.out or Path("results") / path_component(scenario.name)
    check_output_folder(out)  # before hours of simulation, not after
    if args.as_fmu:
        scenario = as_fmus(scenario, args.as_fmu, stack)
    check_uncertainty_options(args, scenario)
    with progress_bar(f"{scenario.name}", "step") as progress:
        result = run(
            scenario,
            parse_set(args.set, scenario),
            args.step,
            args.algorithm,
            progress=progress,
            override_origin="command line",
            until_settled_s=args.until_settled,
            tolerance=tolerance,
            estimate_error=True,
        )
    if result.engine_note:
        print(f"note: {result.engine_note}", file=sys.stderr)
    check_accuracy([result], args)
    if unsettled := unsettled_warning(result.metrics):
        print(f"tpms-cosim: WARNING: {unsettled}", file=sys.stderr)
    study = uncertainty_study(scenario, args, result)
    write_atomically(out, lambda folder: _write(result, study, folder))
    print(budget_table(result))
    if result.error_estimate:
        print(result.error_estimate.line())
    if result.stopped_by:
        stop = result.stopped_by
        print(f"stopped early by {stop['component']} at t = {stop['time_s']:g} s: {stop['reason']}")
    if study:
        print(text_table(study))
    print(run_banner(result, study))
    print(f"results written to {out}")
    return tolerance_exit(tolerance, estimate_unmet(result.error_estimate))


def uncertainty_study(scenario, args, nominal):
    """The ``--uncertainty`` study of the scenario, or None, with the estimates' swings of the
    ``nominal`` run's budget terms and whether each moves each outcome alone (the same runs
    at the range ends); every point's accuracy checked; at the nominal run's step (the one
    ``--tolerance`` chose)."""
    from types import SimpleNamespace

    from ..uncertainty import budget_swings, end_runs, moves_alone, scenario_study

    if args.uncertainty is None:
        return None
    scenario, fixed = words_into_scenario(scenario, parse_set(args.set, scenario))
    study, accuracies = scenario_study(
        scenario, args.uncertainty, args.seed, args.range, nominal.macro_step_s, fixed
    )
    check_accuracy([SimpleNamespace(accuracy=a) for a in accuracies], args, "uncertainty point")
    ends = end_runs(scenario, study.parameters, nominal, nominal.macro_step_s, fixed)
    study.swings = budget_swings(scenario, study.parameters, nominal, ends=ends)
    study.alone = moves_alone(study.parameters, nominal, ends, study.outcomes.columns)
    return study


def _write(result, study, folder):
    from ..report import write_outputs
    from ..uncertainty import summary

    write_outputs(result, folder, study)
    if study:
        study.samples.join(study.outcomes).to_csv(folder / "uncertainty.csv", index_label="point")
        (folder / "uncertainty.json").write_text(json.dumps(summary(study), indent=2))


def load_scenario(ref, stack):
    """A scenario file or built-in name, or an SSP archive extracted into a temporary folder."""
    if ref is not None and ref.endswith(".ssp"):
        from ..export.ssp import open_ssp

        return stack.enter_context(open_ssp(ref))
    return scenarios.load(ref)


def as_fmus(scenario, spec: str, stack):
    """``--as-fmu generator,load`` or ``all``: those components as FMUs in a temporary folder."""
    names = "all" if spec.strip() == "all" else [n.strip() for n in spec.split(",") if n.strip()]
    unknown = [n for n in names if n not in scenario.components] if names != "all" else []
    if unknown or not names:
        raise ConfigError(
            f"--as-fmu {spec!r}: unknown component(s) {', '.join(unknown) or '(none given)'}; "
            f"components: {', '.join(scenario.components)}"
        )
    folder = stack.enter_context(scratch_folder("as-fmu"))
    from ..export.as_fmus import with_fmus

    return with_fmus(scenario, names, folder)
