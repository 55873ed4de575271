"""``tpms-cosim calibrate SCENARIO --data TABLE[=SCENARIO2] ... --free C.P=LOW:HIGH ...
[--grid N] [--max-evaluations N] [--set C.P=V ...] [--out DIR]``: fit free parameters to
bench data.

``TABLE`` is a shipped bench table (``simple_constant_speed``: thesis Table 3.5;
``double_halfsine``: Table 3.8) or a CSV file with the same columns.  Repeated, the tables
are fitted jointly (:func:`cosim.calibration.calibrate_tables`), the free parameters shared;
each table is reproduced by ``SCENARIO2`` when given after ``=``, else by ``SCENARIO``.  The
fit writes ``calibration.json`` (values, 95 % intervals, residual per row),
``calibrated.toml`` (a scenario part with the values and their CAL sources) and
``validation.png`` (a panel per table); it prints the rows and the fitted values.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .. import scenario as scenarios
from ..errors import ConfigError
from ..output import path_component
from .common import (
    add_engine_options,
    check_output_folder,
    parse_set,
    with_engine_options,
    write_atomically,
)

VALIDATION_FACTOR = 2.0  # a calibrated model within this factor of every reading is validated


def register(sub):
    cal = sub.add_parser("calibrate", help="fit free parameters of a scenario to bench data")
    cal.add_argument("scenario", help="scenario TOML file of the bench test")
    cal.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="TABLE[=SCENARIO]",
        help="simple_constant_speed (thesis Table 3.5), double_halfsine (Table 3.8), or a CSV "
        "file with the columns of one of them; =SCENARIO: the scenario that reproduces it "
        "(default: the positional one); repeat to fit several tables jointly",
    )
    cal.add_argument(
        "--free",
        action="append",
        required=True,
        metavar="COMPONENT.PARAM=LOW:HIGH",
        help="a parameter the fit may move, within its bounds (repeat for several)",
    )
    cal.add_argument("--grid", type=int, default=3, help="start grid points per parameter")
    cal.add_argument(
        "--max-evaluations", type=int, default=12, help="least-squares evaluations at most"
    )
    cal.add_argument(
        "--set", action="append", metavar="COMPONENT.PARAM=VALUE", help="a fixed override"
    )
    cal.add_argument(
        "--out", type=Path, help="output folder (default ./results/calibrate_<scenario>)"
    )
    add_engine_options(cal)
    cal.set_defaults(func=command)


def command(args) -> int:
    from ..calibration import FreeParameter, calibrate_tables
    from ..calibration.output import write

    for option in ("grid", "max_evaluations"):
        if getattr(args, option) < 1:
            raise ConfigError(
                f"--{option.replace('_', '-')} must be >= 1, got {getattr(args, option)}"
            )
    scenario = with_engine_options(scenarios.load(args.scenario), args)
    fixed = parse_set(args.set)
    data = [_dataset(item, scenario, args) for item in args.data]
    free = [FreeParameter.parse(item) for item in args.free]
    out = args.out or Path("results") / f"calibrate_{path_component(scenario.name)}"
    check_output_folder(out)  # refused now, not after the fit
    result = calibrate_tables(data, free, args.grid, args.max_evaluations, fixed=fixed)
    write_atomically(out, lambda folder: write(result, folder))
    print(result.rows.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for p in free:
        low, high = result.intervals[p.key]
        pinned = (
            "" if result.pinned(p.key) else "  (not pinned by the data: interval reaches a bound)"
        )
        print(f"{p.key} = {result.values[p.key]:.4g}  95 % [{low:.3g}, {high:.3g}]{pinned}")
    print(
        f"rms log residual {result.rms_log_residual:.3g}, {result.regime_mismatches} regime "
        f"mismatch(es); {result.runs} runs in {result.wall_time_s:.0f} s; wrote {out}"
    )
    misses = result.misses(VALIDATION_FACTOR)
    if misses:
        print(
            f"tpms-cosim: WARNING: NOT VALIDATED: the calibrated model is outside "
            f"{VALIDATION_FACTOR:g}x of the reading or in another regime at {', '.join(misses)} "
            f"(exit 3; the files are written, their values are the best fit, not a validated one)",
            file=sys.stderr,
        )
        return 3
    return 0


def _dataset(item: str, default, args):
    """``TABLE`` or ``TABLE=SCENARIO`` -> a Dataset (the default scenario when none)."""
    from ..calibration import Dataset, bench_table

    name, eq, path = item.partition("=")
    if eq and not path:
        raise ConfigError(f"--data {item}: expected TABLE or TABLE=SCENARIO")
    scenario = with_engine_options(scenarios.load(path), args) if eq else default
    return Dataset(scenario, bench_table(name))
