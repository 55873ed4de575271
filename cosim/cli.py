"""Command line: ``tpms-cosim run [SCENARIO] [--out DIR] [--set C.P=V ...] [--step S] [--algorithm A]``.

User errors (bad file, unknown name, bad value) print one line and exit 2; a
simulation that cannot continue (NaN, divergence, failed FMU step) exits 3.
Results are written to a temporary folder that replaces ``--out`` only when
complete, so a failed run never leaves partial output.
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
from pathlib import Path

from . import scenario as scenarios
from .errors import ConfigError, CosimError, SimulationError
from .master import ALGORITHMS


def _parse_set(items) -> dict[str, float]:
    out = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        if not eq or "." not in key:
            raise ConfigError(f"--set {item!r}: expected COMPONENT.PARAM=VALUE")
        try:
            number = float(value)
        except ValueError:
            raise ConfigError(f"--set {item!r}: value {value!r} is not a number") from None
        if not math.isfinite(number):
            raise ConfigError(f"--set {item!r}: value {value!r} is not a finite number")
        out[key.strip()] = number
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tpms-cosim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario (default: the built-in thesis transient)")
    run.add_argument("scenario", nargs="?", help="scenario TOML file or built-in name")
    run.add_argument("--out", type=Path, help="output folder (default ./results/<scenario>)")
    run.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE", help="override a parameter")
    run.add_argument("--step", type=float, metavar="SECONDS", help="macro step [s]")
    run.add_argument("--algorithm", choices=ALGORITHMS, help="coupling algorithm")
    return parser


def command_run(args) -> int:
    from .report import budget_table, write_outputs
    from .run import run

    scenario = scenarios.load(args.scenario)
    if args.step is not None and not args.step > 0:
        raise ConfigError(f"--step must be > 0 s, got {args.step}")
    result = run(scenario, _parse_set(args.set), args.step, args.algorithm)
    out = args.out or Path("results") / scenario.name
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        write_outputs(result, tmp)
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(budget_table(result))
    print(f"results written to {out}")
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return {"run": command_run}[args.command](args)
    except SimulationError as exc:
        print(f"tpms-cosim: simulation failed: {exc}", file=sys.stderr)
        return 3
    except CosimError as exc:
        print(f"tpms-cosim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
