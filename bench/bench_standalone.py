"""Standalone FMUs (no Python inside) against the Python-based ones (pythonfmu3), in FMPy.

For the default chain's blocks (wheel, pendulum, generator, load), FMI 3.0: the FMU's size
and build time of each route (the standalone time includes numba's compile of the kernel;
a second export of the same kernel reuses it), then the cost per step in FMPy's own
FMI 3.0 stepping: set the inputs, doStep, get the outputs, the loop a host runs.  Per step =
(wall of N steps - wall of N/10 steps) / (0.9 N), best of ``--repeat``, both routes measured
interleaved in this one run.  Run by hand::

    .venv/bin/python bench/bench_standalone.py [--steps 20000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave

from cosim.export.fmu import build_fmu
from cosim.export.standalone import build_standalone_fmu
from cosim.scenario import load

BLOCKS = ("wheel", "pendulum", "generator", "load")


def build_both(folder: Path) -> dict[str, dict[str, tuple[Path, float]]]:
    """name -> route -> (FMU, build wall time [s])."""
    system = load("thesis_transient").build()
    built: dict[str, dict[str, tuple[Path, float]]] = {}
    for name in BLOCKS:
        block = system.components[name]
        start = time.perf_counter()
        standalone = build_standalone_fmu(block, folder / "standalone", f"{name}_standalone")
        middle = time.perf_counter()
        python = build_fmu(type(block), folder / "python", name=f"{name}_python")
        built[name] = {
            "standalone": (standalone, middle - start),
            "python": (python, time.perf_counter() - middle),
        }
    return built


def loop_wall(fmu: Path, steps: int, folder: Path) -> float:
    """Wall time [s] of ``steps`` host steps (set inputs, doStep, get outputs) in FMPy."""
    description = read_model_description(str(fmu))
    inputs = [v.valueReference for v in description.modelVariables if v.causality == "input"]
    outputs = [v.valueReference for v in description.modelVariables if v.causality == "output"]
    slave = FMU3Slave(
        guid=description.guid,
        unzipDirectory=extract(str(fmu), unzipdir=str(folder / fmu.stem)),
        modelIdentifier=description.coSimulation.modelIdentifier,
    )
    slave.instantiate()
    slave.enterInitializationMode(startTime=0.0)
    slave.exitInitializationMode()
    values = [1.0 for _ in inputs]
    h = 1e-3
    start = time.perf_counter()
    for k in range(steps):
        if inputs:
            slave.setFloat64(inputs, values)
        slave.doStep(k * h, h)
        slave.getFloat64(outputs)
    wall = time.perf_counter() - start
    slave.terminate()
    slave.freeInstance()
    return wall


def per_step_us(fmu: Path, steps: int, repeat: int, folder: Path) -> float:
    short = max(steps // 10, 1)
    best = min(
        loop_wall(fmu, steps, folder / f"l{r}") - loop_wall(fmu, short, folder / f"s{r}")
        for r in range(repeat)
    )
    return best / (steps - short) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        built = build_both(folder)
        print(
            f"{'block':10s} {'size standalone':>16s} {'size python':>12s} "
            f"{'build standalone':>17s} {'build python':>13s} "
            f"{'us/step standalone':>19s} {'us/step python':>15s} {'ratio':>6s}"
        )
        for name, routes in built.items():
            (alone, alone_s), (python, python_s) = routes["standalone"], routes["python"]
            alone_us = per_step_us(alone, args.steps, args.repeat, folder / "run")
            python_us = per_step_us(python, args.steps, args.repeat, folder / "run")
            print(
                f"{name:10s} {alone.stat().st_size / 1e3:13.1f} kB"
                f" {python.stat().st_size / 1e6:9.2f} MB"
                f" {alone_s:15.1f} s {python_s:11.1f} s"
                f" {alone_us:19.2f} {python_us:15.2f} {python_us / alone_us:5.1f}x"
            )


if __name__ == "__main__":
    main()
