"""``tpms-cosim sweep SCENARIO --vary KEY=V1,V2,... [--vary KEY=START:STOP:N ...] [--set C.P=V ...]
[--out DIR] [--jobs N] [--batch N] [--scheduler ADDRESS] [--metric NAME] [--step S]``."""
from __future__ import annotations

import os
from pathlib import Path

from .. import scenario as scenarios
from ..errors import ConfigError
from .common import add_engine_options, check_output_folder, parse_set, write_atomically, with_engine_options


def register(sub):
    sweep = sub.add_parser("sweep", help="run a scenario over a grid of parameters on Dask")
    sweep.add_argument("scenario", help="scenario TOML file or built-in name")
    sweep.add_argument("--vary", action="append", required=True, metavar="COMPONENT.PARAM=V1,V2,...|START:STOP:N",
                       help="a varied parameter (repeat for a cartesian product)")
    sweep.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE", help="a fixed override")
    sweep.add_argument("--out", type=Path, help="output folder (default ./results/sweep_<scenario>)")
    sweep.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                       help="worker processes of the local Dask cluster (default: the cores)")
    sweep.add_argument("--batch", type=int, default=1, metavar="N",
                       help="points stepped together per task as one NumPy batch (default 1); "
                            "large batches cost little more than one run")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="use the Dask scheduler at ADDRESS instead")
    sweep.add_argument("--metric", help="metric plotted against a single varied key")
    sweep.add_argument("--step", type=float, metavar="SECONDS", help="macro step [s]")
    add_engine_options(sweep)
    sweep.set_defaults(func=command)


def command(args) -> int:
    from .. import sweep

    scenario = scenarios.load(args.scenario)
    scenario = with_engine_options(scenario, args)
    vary, fixed = sweep.parse_vary(args.vary), parse_set(args.set)
    if args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {args.jobs}")
    if args.step is not None and not args.step > 0:
        raise ConfigError(f"--step must be > 0 s, got {args.step}")
    scenario.build({**fixed, **{k: v[0] for k, v in vary.items()}})  # names checked before any worker starts
    out = args.out or Path("results") / f"sweep_{scenario.name}"
    check_output_folder(out)
    table = sweep.run_sweep(scenario, vary, fixed, args.jobs, args.scheduler, args.step, batch=args.batch)
    metric = args.metric or sweep.default_metric(table)
    if metric is not None and metric not in table:
        raise ConfigError(f"--metric {metric}: not a column of the sweep; columns: {', '.join(table.columns)}")

    def write(folder):
        table.to_csv(folder / "sweep.csv", index=False)
        if len(vary) == 1 and metric is not None:
            sweep.plot(table, next(iter(vary)), metric, folder / f"{metric}_vs_{next(iter(vary))}.png")

    write_atomically(out, write)
    failed = int((table["status"] != "ok").sum())
    print(table.drop(columns=["error"]).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"{len(table)} runs, {failed} failed, {table['wall_time_s'].sum():.1f} s of run time; "
          f"results written to {out}")
    return 0
