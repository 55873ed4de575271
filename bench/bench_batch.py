"""Benchmark of batched variants (run by hand: ``python bench/bench_batch.py``).

The default chain with N load resistances (1 Ohm .. 10 kOhm, log-spaced), once
as N single runs (:func:`cosim.run.run`) and once as one NumPy batch
(:func:`cosim.run.run_batch`).  Prints, measured in one run on this machine,
the wall times, the per-variant cost and the ratio single / batched, and the
largest difference of the harvested energy between the two (round-off).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cosim import scenario
from cosim.run import run, run_batch


def timed(function, *args):
    start = time.perf_counter()
    value = function(*args)
    return value, time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated time per run [s]")
    parser.add_argument("--sizes", default="8,64,256", help="batch sizes N, comma-separated")
    args = parser.parse_args()
    default = scenario.load(None)
    default.duration_s = args.seconds
    run(default)  # warm: the sympy derivation and imports are not timed
    print(f"default scenario, {args.seconds:g} s simulated, macro step {default.macro_step_s:g} s")
    print(
        f"{'N':>5} {'single runs [s]':>16} {'batch [s]':>10} {'per variant [s]':>16} "
        f"{'single / batch':>15} {'max rel. diff':>14}"
    )
    for n in map(int, args.sizes.split(",")):
        variants = [{"load.resistance_ohm": r} for r in np.geomspace(1.0, 1e4, n)]
        batch, batch_wall = timed(run_batch, default, variants)
        singles, single_wall = timed(lambda vs=variants: [run(default, v) for v in vs])
        gap = max(
            abs(b.metrics["harvested_electrical_J"] / s.metrics["harvested_electrical_J"] - 1)
            for b, s in zip(batch, singles)
        )
        print(
            f"{n:5d} {single_wall:16.2f} {batch_wall:10.2f} {batch_wall / n:16.4f} "
            f"{single_wall / batch_wall:15.1f} {gap:14.1e}"
        )


if __name__ == "__main__":
    main()
