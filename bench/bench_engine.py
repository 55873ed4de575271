"""Benchmark of the compiled engine (run by hand: ``python bench/bench_engine.py``).

Prints, measured in one run on this machine, each against the target of the
compiled-engine issue:

1. the default scenario (20 s) on the compiled engine, compile excluded, vs real
   time, vs the Python master, and vs the hand-written numba loop of the same
   equations at the same step (tests/monolithic.py: fixed_step_chain);
2. the full chain over the WLTC class 3b cycle (1800 s) at 1 ms with each rectifier
   (wltc_budget.toml, _bat54, _pmic): wall time, real-time ratio, frames sent / due,
   storage voltage at the start, minimum and end;
3. compile time in a new process with a cold cache and with a warm one;
4. batches: variant-cycles of WLTC per hour (run_batch on the compiled loop, all cores);
5. a 16-point Dask sweep on a LocalCluster with 1 and with 2 workers, and an ``optimize``
   search in process and on 2 workers;
6. a simulated day (24 x WLTC + parking, ``tpms-cosim budget``): peak RSS;
7. the Python master's own cost per step (trivial blocks, bench_default.py).

``--quick`` shortens items 2, 4, 5 and 6 (fewer seconds simulated) for a smoke run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_report import report

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from cosim import scenario  # noqa: E402
from cosim.run import run, run_batch  # noqa: E402

WLTC = ("wltc_budget", "wltc_budget_bat54", "wltc_budget_pmic")


def shortened(sc, seconds):
    return dataclasses.replace(sc, duration_s=seconds) if seconds else sc


def default_scenario(report):
    import monolithic
    import numba
    from monolithic import chain_constants, fixed_step_chain, scenario_params

    default = scenario.load(None)
    run(shortened(default, 0.01), engine="compiled")  # compile (or load from the cache)
    compiled = run(default, engine="compiled")
    python = run(shortened(default, 2.0), engine="python")
    python_per_s = python.wall_time_s / 2.0
    monolithic._chain_rhs = numba.njit(monolithic._chain_rhs)
    loop = numba.njit(fixed_step_chain)
    constants = chain_constants(scenario_params(default.build()))
    loop(constants, 0.01, 1e-3)
    start = time.perf_counter()
    loop(constants, default.duration_s, default.macro_step_s)
    hand = time.perf_counter() - start
    report(
        "default scenario (20 s at 1 ms)",
        {
            "compiled_wall_s": compiled.wall_time_s,
            "real_time_ratio": default.duration_s / compiled.wall_time_s,
            "target": ">= 2000x real time (<= 10 ms)",
            "python_master_wall_per_simulated_s": python_per_s,
            "compiled_vs_python_speedup": python_per_s * default.duration_s / compiled.wall_time_s,
            "hand_written_numba_loop_wall_s": hand,
            "compiled / hand-written": compiled.wall_time_s / hand,
            "target_ratio": "<= 3",
            "harvested_J_compiled": compiled.metrics["harvested_electrical_J"],
        },
    )


def wltc(report, seconds):
    for name in WLTC:
        sc = shortened(scenario.load(str(ROOT / "scenarios" / f"{name}.toml")), seconds)
        run(shortened(sc, 0.01), engine="compiled")  # compile / load
        result = run(sc, engine="compiled")
        m, stats = result.metrics, result.recording.statistics
        voltage = result.series["storage.voltage_V"]
        report(
            f"{name} ({sc.duration_s:g} s at {sc.macro_step_s:g} s)",
            {
                "wall_s": result.wall_time_s,
                "real_time_ratio": sc.duration_s / result.wall_time_s,
                "target": ">= 1000x real time (<= 1.8 s for 1800 s)",
                "frames_sent": m.get("tpms_frames_sent"),
                "frames_due": m.get("tpms_frames_due"),
                "storage_voltage_start_V": float(voltage.iloc[0]),
                "storage_voltage_min_V": float(stats.loc["storage.voltage_V", "min"]),
                "storage_voltage_end_V": float(voltage.iloc[-1]),
                "relative_residual": result.balance.relative_residual,
                "rows_recorded": len(result.series),
            },
        )


def compile_times(report):
    code = (
        "import time; t = time.perf_counter(); from cosim import scenario; "
        "from cosim.run import run; import dataclasses; sc = scenario.load('{path}'); "
        "r = run(dataclasses.replace(sc, duration_s=0.01), engine='compiled'); "
        "print(time.perf_counter() - t)"
    )
    for name in ("thesis_transient", "wltc_budget"):
        path = ROOT / "scenarios" / f"{name}.toml"
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "COSIM_CACHE_DIR": tmp, "NUMBA_CACHE_DIR": tmp}
            cold = float(
                subprocess.check_output([sys.executable, "-c", code.format(path=path)], env=env)
            )
            warm = float(
                subprocess.check_output([sys.executable, "-c", code.format(path=path)], env=env)
            )
        report(
            f"compile, new process ({name}: import, build, compile or load, 10 steps)",
            {
                "cold_cache_s": cold,
                "target_cold": "<= 30 s",
                "warm_cache_s": warm,
                "target_warm": "<= 2 s",
            },
        )


def batches(report, seconds, n=16, law_step_s=None):
    """run_batch of ``n`` variants of wltc_budget over ``seconds`` (None: the whole cycle).
    A run shorter than the cycle is counted as seconds / 1800 of one, which also multiplies
    its duration-free costs (the variant's result tables, the batch's set-up) by 1800 /
    seconds: only whole cycles measure the throughput.  The CPU figure is the wall figure of
    one core that the process had to itself (numba's threads summed).  ``law_step_s``: the
    chain with the load's torque law and ``input_order = 1`` at that step instead (its
    scenario docs/design_notes/wltc_budget_law.toml)."""
    if law_step_s is None:
        sc = scenario.load(str(ROOT / "scenarios" / "wltc_budget.toml"))
    else:
        law = scenario.load(str(ROOT / "docs" / "design_notes" / "wltc_budget_law.toml"))
        sc = dataclasses.replace(law, macro_step_s=law_step_s)
    sc = shortened(sc, seconds)
    variants = [{"pendulum.mass_kg": m} for m in np.linspace(0.005, 0.04, n)]
    run_batch(shortened(sc, 10 * sc.macro_step_s), variants[:2], engine="compiled")  # compile
    start, cpu = time.perf_counter(), time.process_time()
    results = run_batch(sc, variants, engine="compiled")
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    cycles = n * sc.duration_s / 1800.0
    report(
        f"batch of {n} variants of {sc.name} ({sc.duration_s:g} s each, "
        f"{sc.macro_step_s * 1e3:g} ms, {os.cpu_count()} cores)",
        {
            "wall_s": wall,
            "cpu_s": cpu,
            "variant_cycles_per_hour": cycles / wall * 3600,
            "variant_cycles_per_CPU_hour (per core)": cycles / cpu * 3600,
            "target": ">= 10000 per hour on 2 cores",
            "frames_sent": [r.metrics.get("tpms_frames_sent") for r in results],
        },
    )


def dask_sweep(report, seconds):
    from cosim.sweep import run_sweep

    sc = shortened(scenario.load(str(ROOT / "scenarios" / "wltc_budget.toml")), seconds)
    vary = {"pendulum.mass_kg": list(np.linspace(0.005, 0.04, 16))}
    run(shortened(sc, 0.01), engine="compiled")  # the disk caches are warm before workers start
    walls = {}
    for jobs in (1, 2):
        start = time.perf_counter()
        table = run_sweep(sc, vary, jobs=jobs, progress=False)
        walls[jobs] = time.perf_counter() - start
        failed = int((table["status"] != "ok").sum())
    report(
        f"Dask sweep, 16 points of wltc_budget ({sc.duration_s:g} s each)",
        {
            "wall_1_worker_s": walls[1],
            "wall_2_workers_s": walls[2],
            "speedup": walls[1] / walls[2],
            "target": ">= 1.8",
            "failed_points": failed,
        },
    )


def dask_optimize(report, seconds):
    """``optimize`` (differential evolution, 2 parameters, 3 generations of 16) in this
    process and on 2 local Dask workers: each generation split into one task per worker."""
    from cosim.optimize import optimize

    sc = shortened(scenario.load(str(ROOT / "scenarios" / "wltc_budget.toml")), seconds)
    run(shortened(sc, 0.01), engine="compiled")  # the disk caches are warm before workers start
    bounds = {"pendulum.mass_kg": (0.005, 0.04), "pendulum.length_m": (0.01, 0.04)}
    walls, optima = {}, {}
    for jobs in (1, 2):
        start = time.perf_counter()
        study = optimize(
            sc, bounds, "harvested_electrical_J", max_generations=3, population=8, jobs=jobs
        )
        walls[jobs] = time.perf_counter() - start
        optima[jobs] = study.optimum
    report(
        f"optimize on Dask, 3 generations of 16 variants of wltc_budget ({sc.duration_s:g} s each)",
        {
            "wall_in_process_s": walls[1],
            "wall_2_workers_s": walls[2],
            "speedup": walls[1] / walls[2],
            "same_optimum": optima[1] == optima[2],
        },
    )


def simulated_day(report, repeats):
    """``tpms-cosim budget`` in a process of its own, its peak RSS read by a parent that ran
    nothing else."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-m",
            "cosim",
            "budget",
            str(ROOT / "scenarios" / "wltc_budget.toml"),
            "--profile",
            "wltc_class3b",
            "--profile",
            "park:1800",
            "--repeat",
            str(repeats),
            "--out",
            str(Path(tmp) / "day"),
        ]
        parent = (
            "import resource, subprocess, sys, time; t = time.perf_counter(); "
            f"subprocess.run({cmd!r}, check=True, stdout=subprocess.DEVNULL); "
            "print(time.perf_counter() - t, "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)"
        )
        wall, peak_mb = map(float, subprocess.check_output([sys.executable, "-c", parent]).split())
        verdict = json.loads((Path(tmp) / "day" / "budget.json").read_text())
    report(
        f"budget: {repeats} x (WLTC + 30 min parked) = {verdict['simulated_time_s'] / 3600:g} h",
        {
            "wall_s": wall,
            "peak_rss_MB": peak_mb,
            "target": "<= 500 MB",
            "node_alive": verdict.get("node_alive"),
            "frames_sent / due": (
                f"{verdict.get('tpms_frames_sent')} / {verdict.get('tpms_frames_due')}"
            ),
            "storage_voltage_min_V": verdict.get("storage_voltage_min_V"),
        },
    )


def python_master(report):
    from bench_default import master_overhead_per_step

    report(
        "Python master, trivial blocks",
        {
            "us_per_step": master_overhead_per_step() * 1e6,
            "target": "<= 8 us (FMPy's own loop: 6-8 us)",
        },
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs, for a smoke test")
    parser.add_argument(
        "--only",
        help="comma-separated items: default,wltc,compile,batch,dask,optimize,day,python",
    )
    args = parser.parse_args()
    seconds = 60.0 if args.quick else None

    items = {
        "default": lambda: default_scenario(report),
        "wltc": lambda: wltc(report, seconds),
        "compile": lambda: compile_times(report),
        "batch": lambda: batches(report, seconds),
        "dask": lambda: dask_sweep(report, seconds),
        "optimize": lambda: dask_optimize(report, seconds),
        "day": lambda: simulated_day(report, 2 if args.quick else 24),
        "python": lambda: python_master(report),
    }
    for name in args.only.split(",") if args.only else items:
        items[name]()


if __name__ == "__main__":
    main()
