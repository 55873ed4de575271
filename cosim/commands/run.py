"""``tpms-cosim run [SCENARIO] [--out DIR] [--set C.P=V ...] [--step S] [--algorithm A] [--profile P]``."""
from __future__ import annotations

from pathlib import Path

from .. import scenario as scenarios
from ..errors import ConfigError
from ..master import ALGORITHMS
from .common import parse_set, write_atomically


def register(sub):
    run = sub.add_parser("run", help="run a scenario (default: the built-in thesis transient)")
    run.add_argument("scenario", nargs="?", help="scenario TOML file or built-in name")
    run.add_argument("--out", type=Path, help="output folder (default ./results/<scenario>)")
    run.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE", help="override a parameter")
    run.add_argument("--step", type=float, metavar="SECONDS", help="macro step [s]")
    run.add_argument("--algorithm", choices=ALGORITHMS, help="coupling algorithm")
    run.add_argument("--profile", metavar="FILE_OR_CYCLE",
                     help="drive the scenario's wheel along a GPS trace or standard cycle (duration: the profile's)")
    run.set_defaults(func=command)


def command(args) -> int:
    from ..report import budget_table, write_outputs
    from ..run import run

    scenario = scenarios.load(args.scenario)
    if args.profile:
        scenario = scenario.with_profile(args.profile)
    if args.step is not None and not args.step > 0:
        raise ConfigError(f"--step must be > 0 s, got {args.step}")
    result = run(scenario, parse_set(args.set), args.step, args.algorithm)
    out = args.out or Path("results") / scenario.name
    write_atomically(out, lambda folder: write_outputs(result, folder))
    print(budget_table(result))
    print(f"results written to {out}")
    return 0
