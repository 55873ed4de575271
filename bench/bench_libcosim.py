"""libcosim (libcosimpy) against this package's Jacobi master on the same FMI 2.0 FMUs
(run by hand: ``python bench/bench_libcosim.py [SCENARIO ...] [--seconds S]``).

Each scenario (default: the built-in default) is written as an SSP with FMI 2.0 FMUs
(``export-ssp --fmi 2``); libcosim loads it with its own SSP loader and runs its
fixed-step algorithm; cosim runs the same archive with ``Master(..., 'jacobi')``.
Prints, measured in one run on this machine: the largest relative difference of
the outputs computed from state alone and of those with direct feedthrough (which
libcosim reports with the inputs of the step before; see tests/export/test_libcosim.py),
the variable where it is largest, and both wall times (loading + simulating).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests" / "export"), str(ROOT / "tests")]  # test_libcosim, conftest

from test_libcosim import largest_relative_difference, run_jacobi, run_libcosim  # noqa: E402

from cosim import scenario as scenarios  # noqa: E402
from cosim.export.ssp import write_ssp  # noqa: E402


def bench(ref, seconds, folder: Path):
    scenario = scenarios.load(ref)
    if seconds:
        scenario = dataclasses.replace(scenario, duration_s=seconds)
    ssp = write_ssp(scenario, folder / f"{scenario.name}.ssp", fmi_version=2)
    theirs, libcosim_wall = run_libcosim(ssp, scenario.macro_step_s, scenario.duration_s)
    ours, cosim_wall, deps = run_jacobi(
        ssp, scenario.macro_step_s, scenario.duration_s, theirs.columns
    )
    print(
        f"{scenario.name}: {scenario.duration_s:g} s simulated, "
        f"macro step {scenario.macro_step_s:g} s, {len(theirs)} steps, FMI 2.0 FMUs from one SSP"
    )
    if scenario.coupling.get("iterate"):
        print(
            "  note: its [coupling] iterate groups are not used on either side "
            "(libcosim does not iterate)"
        )
    for label, columns in (
        ("state-only outputs", [c for c in theirs.columns if not deps[c]]),
        ("feedthrough outputs", [c for c in theirs.columns if deps[c]]),
    ):
        if columns:
            gap = largest_relative_difference(theirs[columns], ours)
            print(f"  largest relative difference, {label:20s} {gap.max():.3e} ({gap.idxmax()})")
    print(f"  wall time libcosim fixed-step  {libcosim_wall:8.3f} s")
    print(f"  wall time cosim Jacobi         {cosim_wall:8.3f} s")
    print(f"  ratio libcosim / cosim         {libcosim_wall / cosim_wall:8.2f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "scenarios",
        nargs="*",
        default=[None],
        metavar="SCENARIO",
        help="scenario files or built-in names (default: the built-in default)",
    )
    parser.add_argument(
        "--seconds", type=float, help="simulated time (default: each scenario's duration)"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for ref in args.scenarios:
            bench(ref, args.seconds, Path(tmp))


if __name__ == "__main__":
    main()
