"""Issue 25's "Done when" figures in one run (by hand: ``python bench/bench_issue25.py --quick``).

Prints, each measured in this run, against its target:

1. the pinned default chain at 0.1 % harvest error against a converged stiff solve, against
   the monolithic compiled loop at the same accuracy, and the coupling's order, for
   ``[coupling] input_order`` 0 (held inputs: before) and 1 (polynomial inputs: after)
   (bench_coupling.py: coupling_order, against_monolithic);
2. the WLTC chain's real-time factor at 0.1 % (bench_coupling.py: wltc);
3. the fixed cost per run: a one-step ``run()``, compiled, warm (bench_coupling.py: fixed_cost);
4. the road and transmission class C scenarios' real-time factor at the accuracy of a
   0.25 ms run, this code's and stop 33's (:func:`matched_accuracy`);
5. batch variant-cycles per hour: one NumPy batch in process (bench_engine.py: batches), as
   shipped at 1 ms and with the load's torque law at 16 ms, and a Dask sweep with 1 and 2
   workers (:func:`dask_cycles`);
6. the Python master's cost per step with trivial blocks (bench_default.py);
7. the FMU loop's fixed cost per run against FMPy's ``simulate_fmu`` on Reference FMUs
   (bench_reference_fmus.py: per_step_row);
8. the start of a new process running the WLTC chain on the compiled engine, warm and (not
   in ``--quick``) with empty caches, and the warm ``tpms-cosim run --duration 1``
   (:func:`start_times`).

Times in process are CPU times (bench_coupling.py switches the runs' timer to
``time.process_time``); the Dask items give wall times and the CPU time of the sweep's
processes (the client and its workers).  Item 5 runs whole cycles (``--batch-seconds``
shortens them; a run then counts as seconds / 1800 of a cycle, which overstates its
duration-free costs 1800 / seconds times), 8 variants with ``--quick`` (Dask: batches of 4),
else 16 (Dask: one point per task, and batches of 8).
``--quick`` shortens the class C runs to ``--seconds`` of the cycle (120 s by default) and
takes 2 runs per timing instead of 5; item 2 runs ``--wltc-seconds`` (the whole cycle by
default: over its first 120 s the harvest is too small to converge, -93 % at 2 ms).  It takes a few
minutes on a loaded 2-core machine (the first run after a change of the package also compiles
every loop: about 30 s each).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import bench_coupling
import bench_engine
import bench_reference_fmus
import numpy as np
from bench_coupling import clock
from bench_report import report

from cosim import scenario
from cosim.run import run, run_batch

ROOT = Path(__file__).resolve().parents[1]
CYCLE_S = 1800.0  # WLTC class 3b [s]
CLASS_C = (
    "road_wltc_budget_c",
    "road_transient_c",
    "transmission_direct_wltc_c",
    "transmission_gear_wltc_c",
    "transmission_freewheel_wltc_c",
)
LAW_STEP_S = 16e-3  # item 5's step for the load's torque law (within 0.1 % in item 2)
MATCHED_STEP_S = 2.5e-4  # the step whose accuracy the others are held to
# The bar, "the accuracy of today's 0.25 ms runs": the 0.25 ms harvest error of
# stop 33's code (b35fb1e), measured at stop 34 against Richardson of its 0.25/0.125 ms runs
# (which agrees with today's to 3e-5 of the harvest), per scenario and seconds run.  This
# run's own 0.25 ms error is the stricter bar (it moves with every improvement).
B35FB1E_ERROR_AT_025_MS = {
    ("road_transient_c", 20.0): 1.037e-3,
    ("transmission_gear_wltc_c", 120.0): 2.969e-3,
    ("transmission_gear_wltc_c", 1800.0): 0.68e-4,
}
REFERENCE_FMUS = Path("/work/shared/data/fmus/reference-fmus")
FMU_MODELS = ((2, "Dahlquist"), (3, "Dahlquist"), (2, "VanDerPol"), (3, "BouncingBall"))


def shortened(sc, seconds):
    return dataclasses.replace(sc, duration_s=min(sc.duration_s, seconds)) if seconds else sc


def matched_accuracy(seconds, report):
    """Per class C scenario: the harvest at 2, 1, 0.5, 0.25 and 0.125 ms against Richardson's
    extrapolation of the two finest, and the real-time factor of the largest step whose error
    (and every finer step's) is within this run's 0.25 ms error and, where measured, within
    b35fb1e's (the issue's bar, :data:`B35FB1E_ERROR_AT_025_MS`)."""
    steps = (2e-3, 1e-3, 5e-4, MATCHED_STEP_S, MATCHED_STEP_S / 2)
    for name in CLASS_C:
        sc = shortened(scenario.load(str(ROOT / "scenarios" / f"{name}.toml")), seconds)
        run(dataclasses.replace(sc, duration_s=0.01), engine="compiled")  # compile / load
        harvest, cpu, residual = {}, {}, {}
        for h in steps:
            result = run(sc, step_s=h, engine="compiled")
            harvest[h] = result.metrics["harvested_electrical_J"]
            cpu[h] = result.wall_time_s
            residual[h] = result.balance.relative_residual
        reference = 2 * harvest[steps[-1]] - harvest[steps[-2]]  # Richardson, first order
        errors = {h: harvest[h] / reference - 1 for h in steps}
        differences = [abs(harvest[a] - harvest[b]) for a, b in zip(steps, steps[1:])]
        figures = {
            f"{h * 1e3:g} ms": (
                f"{errors[h]:+.4%}  {sc.duration_s / cpu[h]:.0f}x real time (CPU), "
                f"ledger residual {residual[h]:+.2e}"
            )
            for h in steps
        }
        figures["shipped step"] = f"{sc.macro_step_s * 1e3:g} ms"
        bars = {"this run's": abs(errors[MATCHED_STEP_S])}
        if (name, sc.duration_s) in B35FB1E_ERROR_AT_025_MS:
            bars["b35fb1e's"] = B35FB1E_ERROR_AT_025_MS[name, sc.duration_s]
        for label, bar in bars.items():
            within = bench_coupling.largest_within(errors, cpu, bar * (1 + 1e-9))
            figures[f"real-time factor at {label} 0.25 ms accuracy ({bar:.3%})"] = matched_verdict(
                sc.duration_s, within, differences, reference
            )
        figures["target"] = ">= 500x"
        report(f"{name} ({sc.duration_s:g} s, harvest vs Richardson 0.25/0.125 ms)", figures)


CONVERGED = 1e-3  # of the harvest: differences below it are converged, whatever their order


def matched_verdict(duration_s, within, differences, harvest_J):
    """The real-time factor at the matched accuracy, or why there is none: a harvest whose
    successive differences between the steps do not shrink, and are not below CONVERGED of
    it, has no converged value to be accurate against (a chaotic motion's, docs/physics.md)."""
    growing = [
        later
        for earlier, later in zip(differences, differences[1:])
        if later >= earlier and later > CONVERGED * abs(harvest_J)
    ]
    if growing:
        listed = ", ".join(f"{d * 1e3:.3g}" for d in differences)
        return f"none: the harvest does not converge (differences {listed} mJ from 1 ms on)"
    return f"{duration_s / within[2]:.0f}x at {within[0] * 1e3:g} ms" if within else "none"


def dask_cycles(seconds, report, batches, n=16):
    """A Dask sweep of ``n`` WLTC variants (pendulum mass) over ``seconds`` each (None: the
    whole cycle), ``batches``: points per task (one NumPy batch each), on a local cluster of 1
    and of 2 workers: variant-cycles per hour from the wall time, the cluster's start
    included, and from the CPU time of this process and its workers (a run of ``seconds``
    counts as seconds / 1800 of a cycle)."""
    from cosim.sweep import run_sweep

    sc = shortened(scenario.load(str(ROOT / "scenarios" / "wltc_budget.toml")), seconds)
    vary = {"pendulum.mass_kg": list(np.linspace(0.005, 0.04, n))}
    warm = dataclasses.replace(sc, duration_s=0.01)
    run(warm, engine="compiled")  # warm disk caches
    run_batch(warm, [{"pendulum.mass_kg": 0.01}, {"pendulum.mass_kg": 0.02}], engine="compiled")
    figures = {}
    cycles = n * sc.duration_s / CYCLE_S
    for batch in batches:
        walls = {}
        for jobs in (1, 2):
            start, cpu = time.perf_counter(), cpu_with_children()
            table = run_sweep(sc, vary, jobs=jobs, progress=False, batch=batch)
            walls[jobs], cpu = time.perf_counter() - start, cpu_with_children() - cpu
            failed = int((table["status"] != "ok").sum())
            figures[
                f"batch {batch}, {jobs} worker(s): wall / CPU s / variant-cycles per hour / "
                "per CPU-hour"
            ] = (
                f"{walls[jobs]:.1f} s / {cpu:.1f} s / {cycles / walls[jobs] * 3600:.0f} / "
                f"{cycles / cpu * 3600:.0f}" + (f" ({failed} failed)" if failed else "")
            )
        figures[f"batch {batch}: 1 -> 2 workers speedup"] = walls[1] / walls[2]
    figures["target"] = ">= 10000 variant-cycles per hour on 2 cores"
    report(f"Dask sweep of {n} wltc_budget variants ({sc.duration_s:g} s each)", figures)


def cpu_with_children() -> float:
    """CPU time [s] of this process and of its ended children (a closed cluster's workers)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def fmu_fixed_cost(n_steps, repeat, report):
    """bench_reference_fmus.py's fixed cost per run (short run less its steps), on the
    Reference FMUs of /work/shared (tests/data holds only their input tables)."""
    bench_reference_fmus.DATA = REFERENCE_FMUS
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as folder:
        for version, model in FMU_MODELS:
            row = bench_reference_fmus.per_step_row(version, model, n_steps, repeat, Path(folder))
            if row is None:
                report(f"FMU {model} (FMI {version}.0)", {"loaded": "refused"})
                continue
            report(
                f"FMU {model} (FMI {version}.0): {n_steps} and 10 steps, best of {repeat}, wall "
                "(and CPU)",
                {
                    "cosim fixed cost per run [ms]": row["cosim fixed ms"],
                    "FMPy simulate_fmu fixed cost per run [ms]": row["fmpy fixed ms"],
                    "fixed cosim / FMPy": row["fixed cosim / FMPy"],
                    "CPU: cosim / FMPy fixed cost per run [ms]": (
                        f"{row['cosim fixed ms CPU']:.3f} / {row['fmpy fixed ms CPU']:.3f}"
                    ),
                    "fixed cosim / FMPy CPU": row["fixed cosim / FMPy CPU"],
                    "cosim / FMPy us per step": (
                        f"{row['cosim us/step']:.2f} / {row['fmpy us/step']:.2f}"
                    ),
                    "target": "fixed cosim / FMPy <= 1",
                },
            )


START_CODE = """
import time
wall = time.perf_counter()
from cosim import scenario
from cosim.run import run
import dataclasses
sc = scenario.load({path!r})
run(dataclasses.replace(sc, duration_s=10 * sc.macro_step_s), engine="compiled")
print(time.perf_counter() - wall, time.process_time())
"""


def start_times(cold, report, name="wltc_budget"):
    """A new process that imports cosim, builds ``name`` and runs 10 steps on the compiled
    engine, with the caches it leaves warm (the user's cache folder) and, with ``cold``, also
    with empty caches (a temporary folder: everything compiled): wall from its first line and
    the whole process's CPU [s]; and the command ``tpms-cosim run --duration 1`` of the same
    scenario, warm (its outputs written to a temporary folder)."""
    path = str(ROOT / "scenarios" / f"{name}.toml")

    def child(env=None):
        out = subprocess.check_output(
            [sys.executable, "-c", START_CODE.format(path=path)], env=env, text=True
        )
        return [float(x) for x in out.split()]

    child()  # the user's caches warm (this code's loop compiled once)
    figures = {}
    if cold:
        with tempfile.TemporaryDirectory() as tmp:
            wall, cpu = child({**os.environ, "COSIM_CACHE_DIR": tmp, "NUMBA_CACHE_DIR": tmp})
        figures["cold: wall / CPU [s]"] = f"{wall:.2f} / {cpu:.2f}"
        figures["cold: wall / target 20 s"] = wall / 20.0
    runs = [child() for _ in range(3)]
    wall, cpu = min(r[0] for r in runs), min(r[1] for r in runs)
    figures["warm, best of 3: wall / CPU [s]"] = f"{wall:.2f} / {cpu:.2f}"
    figures["warm: wall / target 1 s"] = wall
    figures["warm: CPU / target 1 s"] = cpu
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, "-m", "cosim", "run", path, "--duration", "1", "--out", tmp]
        best = []
        for k in range(3):
            before, start = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
            subprocess.run([*command[:-1], f"{tmp}/{k}"], check=True, capture_output=True)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            used = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
            best.append((time.perf_counter() - start, used))
    figures["tpms-cosim run --duration 1, warm, best of 3: wall / CPU [s]"] = (
        f"{min(b[0] for b in best):.2f} / {min(b[1] for b in best):.2f}"
    )
    report(f"start of a new process: {name}, import, build, compiled loop, 10 steps", figures)


def pinned_default(orders, report):
    sc = scenario.load(None)
    params = bench_coupling.scenario_params(sc.build(bench_coupling.PINNED))
    reference, tables = bench_coupling.coupling_order(sc, params, orders, report)
    bench_coupling.against_monolithic(sc, params, reference, tables, report)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shortened cycles, fewer repeats")
    parser.add_argument("--seconds", type=float, default=120.0, help="--quick: cycle seconds")
    parser.add_argument(
        "--wltc-seconds", type=float, default=None, help="item 2's cycle seconds (all)"
    )
    parser.add_argument(
        "--only", help="comma-separated: default,wltc,fixed,corners,batch,python,fmu,start"
    )
    parser.add_argument(
        "--batch-seconds",
        type=float,
        default=None,
        help="item 5's cycle seconds (default: the whole cycle)",
    )
    args = parser.parse_args()
    seconds = args.seconds if args.quick else None
    n_batch = 8 if args.quick else 16  # variants of item 5
    dask_batches = (n_batch // 2,) if args.quick else (1, n_batch // 2)
    repeat = 2 if args.quick else 5
    bench_coupling.REPEAT = repeat
    orders = (0, 1)
    items = {
        "default": lambda: pinned_default(orders, report),
        "wltc": lambda: bench_coupling.wltc(args.wltc_seconds, orders, report),
        "fixed": lambda: bench_coupling.fixed_cost(orders, report),
        "corners": lambda: matched_accuracy(seconds, report),
        "batch": lambda: (  # whole cycles unless --batch-seconds: see bench_engine.batches
            bench_engine.batches(report, args.batch_seconds, n_batch),
            # the chain that meets 0.1 % at 16 ms (item 2): the load's torque law
            bench_engine.batches(report, args.batch_seconds, n_batch, law_step_s=LAW_STEP_S),
            # batches of half the variants: one per worker of two (--quick: only those)
            dask_cycles(args.batch_seconds, report, dask_batches, n_batch),
        ),
        "python": lambda: bench_engine.python_master(report),
        "fmu": lambda: fmu_fixed_cost(10_000 if args.quick else 100_000, repeat + 1, report),
        "start": lambda: start_times(not args.quick, report),
    }
    start = clock()
    wall = time.perf_counter()
    for name in args.only.split(",") if args.only else items:
        items[name]()
    report(
        "this bench",
        {"CPU_s": clock() - start, "wall_s": time.perf_counter() - wall},
    )


if __name__ == "__main__":
    main()
