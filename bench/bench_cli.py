"""Warm time of ``tpms-cosim run --duration 2``, report included (run by hand:
``python bench/bench_cli.py [--repeat N]``).

The command runs once to warm the caches (numba's compiled kernels, the OS's file cache),
then ``--repeat`` times, each as a fresh process as a user starts it.  Each run prints, measured
in that one run:

* ``wall``: the process from start to exit, as the shell sees it; ``cpu``: its user + sys time
  (on a shared machine the wall time waits for a core, the CPU time much less);
* ``import``: importing ``cosim.cli`` (what every command pays before it parses its arguments);
* ``build``: loading the scenario, building its system and its master (kernels loaded from
  numba's cache, the lazy imports that takes);
* ``run``: the simulation and its metrics;
* ``report``: summary.json, timeseries.csv, the PNG and report.html (the figures, the imports
  they need);
* ``rest``: the interpreter's start and exit, argument parsing, the console tables.

The target of issue 28 is 2 s of wall time for the whole command.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMAND = ["run", "--duration", "2"]
PHASES = ("import", "build", "run", "report", "rest")


def clocks() -> tuple[float, float]:
    """(wall, this process's user + sys CPU) [s]."""
    return time.perf_counter(), time.process_time()


def child(out: str) -> None:
    """One timed run of the command in this process; prints its phases as JSON: each phase's
    [wall, CPU] [s], and the CPU time of the whole process up to its end."""
    start = clocks()
    import cosim.cli

    spent = {p: [0.0, 0.0] for p in PHASES[:-1]}
    spent["import"] = [b - a for a, b in zip(start, clocks())]
    import cosim.report
    import cosim.run
    import cosim.scenario

    def timed(owner, name, phase, minus=()):
        inner = getattr(owner, name)

        def wrapper(*args, **kwargs):
            before = {p: list(spent[p]) for p in minus}
            t = clocks()
            try:
                return inner(*args, **kwargs)
            finally:
                for k, (a, b) in enumerate(zip(t, clocks())):
                    spent[phase][k] += b - a  # less what nested phases took
                    spent[phase][k] -= sum(spent[p][k] - before[p][k] for p in minus)

        setattr(owner, name, wrapper)

    timed(cosim.scenario, "load", "build")
    timed(cosim.scenario.Scenario, "build", "build")
    timed(cosim.run, "make_master", "build")
    timed(cosim.run, "run", "run", minus=("build",))
    timed(cosim.report, "write_outputs", "report")
    with open(os.devnull, "w") as quiet:
        stdout, sys.stdout = sys.stdout, quiet
        try:
            sys.argv = ["tpms-cosim", *COMMAND, "--out", out]
            code = cosim.cli.main()  # as the console script calls it
        finally:
            sys.stdout = stdout
    if code != 0:
        raise SystemExit(f"tpms-cosim {' '.join(COMMAND)} exited with {code}")
    print(json.dumps(spent))


def one_run(folder: Path) -> dict[str, list[float]]:
    """A fresh process's run: each phase's [wall, CPU] [s], and the whole process's."""
    out = folder / f"run{time.monotonic_ns()}"
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    before = os.times()
    t = time.perf_counter()
    done = subprocess.run(
        [sys.executable, __file__, "--child", str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": path},
        check=False,
    )
    wall = time.perf_counter() - t
    after = os.times()
    if done.returncode != 0:
        raise SystemExit(done.stderr.strip() or f"exit {done.returncode}")
    spent = json.loads(done.stdout.strip().splitlines()[-1])
    cpu = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    spent["total"] = [wall, cpu]
    spent["rest"] = [
        total - sum(spent[p][k] for p in PHASES[:-1]) for k, total in enumerate((wall, cpu))
    ]
    return spent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed runs after the warm-up")
    parser.add_argument("--child", metavar="OUT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    with tempfile.TemporaryDirectory(prefix="bench_cli_") as tmp:
        one_run(Path(tmp))  # warm-up: numba's cache written or read, files cached
        runs = [one_run(Path(tmp)) for _ in range(args.repeat)]
    print(
        f"tpms-cosim {' '.join(COMMAND)} (warm): wall / CPU (user + sys) seconds; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    columns = ("total", *PHASES)
    print("      " + "".join(f"{c:>13}" for c in columns))
    for k, r in enumerate(runs, 1):
        print(f"run {k} " + "".join(f"{r[c][0]:6.2f} /{r[c][1]:5.2f}" for c in columns))
    best = min(runs, key=lambda r: r["total"][0])
    wall, cpu = best["total"]
    verdict = "meets" if wall <= 2.0 else "misses"
    print(f"fastest: {wall:.2f} s wall, {cpu:.2f} s CPU: {verdict} the 2 s target")


if __name__ == "__main__":
    main()
