"""Benchmark of the default chain (run by hand: ``python bench/bench_default.py``).

Prints, measured in one run on this machine:
1. the co-simulation's wall time per simulated second (default scenario);
2. the master's own cost per macro step, with trivial blocks of the same wiring;
3. the same chain with every component as an FMU (FMI 3.0, pythonfmu3);
4. the monolithic scipy model (tests/monolithic.py, LSODA) at the same accuracy
   on ``harvested_electrical_J`` as the co-simulation at its default step;
5. the same equations as a numba-compiled fixed-step RK4 loop
   (tests/monolithic.py: fixed_step_chain), at the largest step as accurate as
   the co-simulation: the practical speed limit of this chain;
and the ratios between them.  Item 5 needs numba (``pip install -e '.[bench]'``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from monolithic import chain_constants, fixed_step_chain, scenario_params, thesis_chain  # noqa: E402

from cosim import scenario  # noqa: E402
from cosim.block import Block, inp, out  # noqa: E402
from cosim.export.as_fmus import with_fmus  # noqa: E402
from cosim.master import Master  # noqa: E402
from cosim.run import run  # noqa: E402
from cosim.system import System  # noqa: E402


class Trivial(Block):
    """Passes its inputs through: measures the master, not the physics."""

    variables = (
        inp("a", "1", "in"),
        inp("b", "1", "in"),
        out("x", "1", "out"),
        out("y", "1", "out"),
    )

    def outputs(self):
        return {"x": self.inputs["a"], "y": self.inputs["b"]}

    def advance(self, t, h):
        pass


def master_overhead_per_step(n_steps=20000):
    names = ["wheel", "pendulum", "generator", "load"]
    blocks = {n: Trivial(n) for n in names}
    conns = [f"{a}.x -> {b}.a" for a, b in zip(names, names[1:])] + [
        f"{b}.y -> {a}.b" for a, b in zip(names, names[1:])
    ]
    master = Master(System(blocks, conns), 1e-3)
    master.run(n_steps * 1e-3)
    return master.wall_time_s / n_steps


def monolithic_at_equal_accuracy(params, duration, reference, target_error):
    """Loosest LSODA tolerance whose harvested energy is as accurate as the co-simulation."""
    for rtol in 10.0 ** -np.arange(3, 11):
        start = time.perf_counter()
        _, energy = thesis_chain(params, duration, rtol=rtol, atol=rtol * 1e-3)
        wall = time.perf_counter() - start
        if abs(energy - reference) <= target_error:
            return rtol, wall, abs(energy - reference)
    raise RuntimeError("no tolerance reached the co-simulation's accuracy")


def compiled_loop(params, duration, reference, target_error, cosim_step):
    """[(step, wall [s], error [J])] of the numba-compiled loop at the largest step of
    16, 8, 4, 2, 1 ms as accurate as the co-simulation, and at the co-simulation's
    step (compilation not timed)."""
    import monolithic
    import numba

    monolithic._chain_rhs = numba.njit(
        monolithic._chain_rhs
    )  # numba resolves the loop's globals when compiling
    loop = numba.njit(fixed_step_chain)
    constants = chain_constants(params)
    loop(constants, 0.01, 1e-3)  # compile

    def timed(h):
        start = time.perf_counter()
        energy = loop(constants, duration, h)
        return h, time.perf_counter() - start, abs(energy - reference)

    accurate = next(
        (r for r in map(timed, (16e-3, 8e-3, 4e-3, 2e-3, 1e-3)) if r[2] <= target_error), None
    )
    if accurate is None:
        raise RuntimeError("no step reached the co-simulation's accuracy")
    return [accurate, timed(cosim_step)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--fmu-seconds", type=float, default=2.0, help="simulated time of the all-FMU run [s]"
    )
    args = parser.parse_args()
    default = scenario.load(None)
    params = scenario_params(default.build())

    cosim_run = run(default)
    per_sim_s = cosim_run.wall_time_s / default.duration_s
    _, reference = thesis_chain(params, default.duration_s)
    cosim_error = abs(cosim_run.metrics["harvested_electrical_J"] - reference)
    overhead = master_overhead_per_step()
    rtol, mono_wall, mono_error = monolithic_at_equal_accuracy(
        params, default.duration_s, reference, cosim_error
    )

    short = scenario.parse(Path(default.source).read_text(), default.source)
    short.duration_s = args.fmu_seconds
    in_process_short = run(short).wall_time_s
    with tempfile.TemporaryDirectory() as tmp:
        fmu_scenario = with_fmus(short, "all", Path(tmp))
        fmu_run = run(fmu_scenario)
    fmu_gap = abs(
        fmu_run.metrics["harvested_electrical_J"] / run(short).metrics["harvested_electrical_J"] - 1
    )

    steps_per_run = cosim_run.steps
    print(
        f"default scenario: {default.duration_s:g} s simulated, "
        f"macro step {cosim_run.macro_step_s:g} s"
    )
    print(
        f"  co-simulation          {cosim_run.wall_time_s:8.3f} s wall = "
        f"{per_sim_s:.4f} s per simulated s "
        f"({cosim_run.wall_time_s / steps_per_run * 1e6:.1f} us per macro step)"
    )
    print(
        f"  harvested_electrical_J {cosim_run.metrics['harvested_electrical_J']:.6e} J, "
        f"reference {reference:.6e} J, error {cosim_error / reference:.2e} relative"
    )
    print(
        f"  master overhead        {overhead * 1e6:8.1f} us per macro step with trivial blocks "
        f"= {overhead * steps_per_run / cosim_run.wall_time_s:.1%} of the default run"
    )
    print(
        f"  monolithic scipy       {mono_wall:8.3f} s wall at rtol {rtol:.0e} "
        f"(error {mono_error / reference:.2e} relative)"
    )
    print(
        f"  all components as FMUs {fmu_run.wall_time_s:8.3f} s wall for "
        f"{short.duration_s:g} s simulated vs {in_process_short:.3f} s in-process "
        f"(harvested energy differs by {fmu_gap:.1e})"
    )
    try:
        compiled = compiled_loop(
            params, default.duration_s, reference, cosim_error, cosim_run.macro_step_s
        )
    except ImportError:
        compiled = None
        print(
            "  compiled loop          skipped: numba is not installed (pip install -e '.[bench]')"
        )
    else:
        for c_step, c_wall, c_error in compiled:
            print(
                f"  compiled loop (numba)  {c_wall:8.4f} s wall, RK4 at {c_step * 1e3:g} ms "
                f"(error {c_error / reference:.2e} relative)"
            )
    print("ratios (measured in this run):")
    print(
        f"  co-simulation / monolithic at equal accuracy   {cosim_run.wall_time_s / mono_wall:8.2f}"
    )
    fmu_ratio = fmu_run.wall_time_s / in_process_short
    overhead_ratio = overhead * steps_per_run / cosim_run.wall_time_s
    print(f"  all-FMU / in-process co-simulation             {fmu_ratio:8.2f}")
    print(f"  master overhead / co-simulation step           {overhead_ratio:8.3f}")
    if compiled:
        equal_accuracy = cosim_run.wall_time_s / compiled[0][1]
        equal_step = cosim_run.wall_time_s / compiled[1][1]
        print(f"  co-simulation / compiled loop, equal accuracy  {equal_accuracy:8.0f}")
        print(f"  co-simulation / compiled loop, equal step      {equal_step:8.0f}")


if __name__ == "__main__":
    main()
