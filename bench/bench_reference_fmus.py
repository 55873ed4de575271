"""The FMI project's Reference FMUs through cosim, against the published results and FMPy.

For every Reference FMU in ``tests/data/reference-fmus`` (FMI 2.0 and 3.0): whether cosim
loads it (or the reason it refuses it), the largest difference of its outputs from the
published ``reference/<Model>_out.csv`` and from FMPy's ``simulate_fmu`` at the same step,
and the wall time of a whole run (load, instantiate, step, record) in cosim against FMPy's,
measured in this run, best of ``--repeat`` each.

Then the cost per step of each, side by side: every model that loads runs ``--steps`` macro
steps (default 1e5, the step its horizon / steps, so that a model ending early, Stair, still
ends by request) and 10 steps, in cosim (a scenario file, as ``tpms-cosim run``) and in
FMPy's ``simulate_fmu`` (output at every step, as cosim's rows), interleaved, best of
``--repeat``.  Per step = (long wall - short wall) / (long steps - short steps); the fixed
cost of a run = the short wall less its steps (load, validation, extract, instantiate,
initialize, results, clean-up).  Run by hand::

    .venv/bin/python bench/bench_reference_fmus.py [--repeat 3] [--steps 100000] [--markdown]
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import fmpy
import numpy as np
import pandas as pd

from cosim.errors import CosimError
from cosim.fmi import FMUBlock
from cosim.run import run
from cosim.scenario import load

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "reference-fmus"
# step and horizon [s]: each model's DefaultExperiment, except where it has none usable
HORIZON = {"Roberts": (0.01, 1.0)}  # its default runs to 1e8 s; the published file is not its own
MODELS = ("BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Roberts", "Stair")
MODELS += ("StateSpace", "VanDerPol", "Clocks")


def experiment(path: Path, reference: pd.DataFrame | None) -> tuple[float, float]:
    """(step, stop) [s] of a model: its DefaultExperiment, the published file's spacing."""
    model = path.stem
    if model in HORIZON:
        return HORIZON[model]
    default = fmpy.read_model_description(str(path)).defaultExperiment
    stop = float(default.stopTime)
    if default.stepSize is not None:
        return float(default.stepSize), stop
    times = np.unique(reference.index) if reference is not None else [0.0, stop / 500]
    return float(np.min(np.diff(times))), stop


def published(model: str) -> pd.DataFrame | None:
    path = DATA / "reference" / f"{model}_out.csv"
    return pd.read_csv(path, index_col=0) if path.exists() else None


def cosim_run(path: Path, step: float, stop: float, folder: Path) -> pd.DataFrame:
    """A cosim run of the FMU alone from a scenario file; columns: its outputs by name."""
    scenario = folder / f"{path.stem}.toml"
    scenario.write_text(
        f'[scenario]\nname = "{path.stem}"\nduration_s = {stop!r}\nmacro_step_s = {step!r}\n'
        f'connections = []\n[components.m]\ntype = "{path}"\n'
    )
    series = run(load(str(scenario))).series
    return series.rename(columns=lambda c: c.removeprefix("m."))


def fmpy_run(path: Path, step: float, stop: float) -> pd.DataFrame:
    result = fmpy.simulate_fmu(
        str(path),
        start_time=0.0,  # as cosim's runs (Roberts' DefaultExperiment starts at 1e-5 s)
        step_size=step,
        output_interval=step,
        stop_time=stop,
        fmi_type="CoSimulation",
    )
    return pd.DataFrame({n: result[n] for n in result.dtype.names[1:]}, index=result["time"])


def largest_difference(ours: pd.DataFrame, theirs: pd.DataFrame) -> float | None:
    """The largest |difference| of the numeric columns both have, at the times both have
    (the first row of a time stamp repeated at an event); None if they share none."""
    theirs = theirs[~theirs.index.duplicated(keep="first")]
    ours = ours[~ours.index.duplicated(keep="first")]
    columns = [c for c in theirs.columns if c in ours.columns]
    times = np.round(ours.index.to_numpy(float), 9)
    other = np.round(theirs.index.to_numpy(float), 9)
    common, ia, ib = np.intersect1d(times, other, return_indices=True)
    worst = None
    if not columns:
        return None
    for c in columns:
        a, b = ours[c].iloc[ia].to_numpy(), theirs[c].iloc[ib].to_numpy()
        try:
            diff = float(np.max(np.abs(a.astype(float) - b.astype(float)), initial=0.0))
        except (TypeError, ValueError):  # text: equal or not
            diff = 0.0 if [str(x).lower() for x in a] == [str(x).lower() for x in b] else np.inf
        worst = diff if worst is None else max(worst, diff)
    return worst if common.size else None


def best_of(repeat: int, call):
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = call()
        times.append(time.perf_counter() - start)
    return min(times), result


def row(version: int, model: str, repeat: int, folder: Path) -> dict[str, object]:
    path = DATA / f"fmi{version}" / f"{model}.fmu"
    out: dict[str, object] = {"FMI": f"{version}.0", "model": model}
    if not path.exists():
        return {**out, "loaded": "not built for this FMI version"}
    try:
        FMUBlock(path)
    except CosimError as exc:
        return {**out, "loaded": f"refused: {str(exc).split(': ', 1)[-1][:60]}..."}
    reference = published(model)
    step, stop = experiment(path, reference)
    cosim_run(path, step, stop, folder)  # once untimed: imports and compiled recording loaded
    cosim_s, ours = best_of(repeat, lambda: cosim_run(path, step, stop, folder))
    fmpy_s, theirs = best_of(repeat, lambda: fmpy_run(path, step, stop))
    versus_reference = None if reference is None else largest_difference(ours, reference)
    return {
        **out,
        "loaded": "yes",
        "step_s": step,
        "steps": round(stop / step),
        "max |diff| vs reference": versus_reference,
        "max |diff| vs FMPy": largest_difference(ours, theirs),
        "cosim_s": cosim_s,
        "fmpy_s": fmpy_s,
        "cosim / FMPy": cosim_s / fmpy_s,
    }


SHORT = 10  # steps of the short run, which measures the fixed cost


def steps_done(result: pd.DataFrame) -> int:
    """Macro steps a run made: its rows less the start (one a step)."""
    return len(result.index) - 1


def per_step_row(version: int, model: str, n_steps: int, repeat: int, folder: Path):
    """Cost per step and fixed cost of a run, cosim and FMPy; None if cosim refuses it."""
    path = DATA / f"fmi{version}" / f"{model}.fmu"
    try:
        FMUBlock(path)
    except (CosimError, OSError):
        return None
    _, stop = experiment(path, published(model))
    h = stop / n_steps
    runs = {
        ("cosim", "short"): lambda: cosim_run(path, h, SHORT * h, folder),
        ("fmpy", "short"): lambda: fmpy_run(path, h, SHORT * h),
        ("cosim", "long"): lambda: cosim_run(path, h, stop, folder),
        ("fmpy", "long"): lambda: fmpy_run(path, h, stop),
    }
    runs[("cosim", "short")]()  # once untimed: compiled recording loaded
    best: dict[tuple[str, str], float] = {}
    cpu: dict[tuple[str, str], float] = {}  # CPU time: the load inflates it less
    steps: dict[tuple[str, str], int] = {}
    for _ in range(repeat):  # interleaved: a busy machine slows both alike
        for key, call in runs.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            steps[key] = steps_done(call())
            best[key] = min(best.get(key, np.inf), time.perf_counter() - start)
            cpu[key] = min(cpu.get(key, np.inf), time.process_time() - start_cpu)
    out: dict[str, object] = {
        "FMI": f"{version}.0",
        "model": model,
        "steps": steps["cosim", "long"],
    }
    for who in ("cosim", "fmpy"):
        long_, short = (who, "long"), (who, "short")
        for suffix, times in (("", best), (" CPU", cpu)):
            each = (times[long_] - times[short]) / (steps[long_] - steps[short])
            out[f"{who} us/step{suffix}"] = each * 1e6
            out[f"{who} fixed ms{suffix}"] = (times[short] - steps[short] * each) * 1e3
        out[f"{who} long s"] = best[long_]
    out["per step cosim / FMPy"] = out["cosim us/step"] / out["fmpy us/step"]
    out["fixed cosim / FMPy"] = out["cosim fixed ms"] / out["fmpy fixed ms"]
    out["fixed cosim / FMPy CPU"] = out["cosim fixed ms CPU"] / out["fmpy fixed ms CPU"]
    return out


def markdown(table: pd.DataFrame) -> str:
    """``table`` as a Markdown table, numbers to 3 significant digits (no tabulate needed)."""

    def cell(value) -> str:
        return f"{value:.3g}" if isinstance(value, float) else str(value)

    lines = ["| " + " | ".join(map(str, table.columns)) + " |", "|" + "---|" * table.shape[1]]
    lines += [
        "| " + " | ".join(cell(v) for v in row) + " |" for row in table.itertuples(index=False)
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--steps", type=int, default=100_000, help="0: no per-step table")
    parser.add_argument("--models", nargs="*", default=MODELS, help="default: all")
    parser.add_argument("--markdown", action="store_true", help="a Markdown table")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as folder:
        rows = [row(v, m, args.repeat, Path(folder)) for v in (2, 3) for m in args.models]
    table = pd.DataFrame(rows).fillna("")
    for column in ("max |diff| vs reference", "max |diff| vs FMPy"):
        table[column] = ["n/a" if x is None or x == "" else f"{x:.2g}" for x in table[column]]
    for column in ("cosim_s", "fmpy_s", "cosim / FMPy"):
        table[column] = [f"{x:.3g}" if isinstance(x, float) else x for x in table[column]]
    print(markdown(table) if args.markdown else table.to_string(index=False))
    print(
        "\nn/a vs reference: no published file of the model's own outputs "
        "(Roberts_out.csv holds BouncingBall's h, v)."
    )
    if args.steps <= SHORT:
        return
    with tempfile.TemporaryDirectory() as folder:
        found = [
            per_step_row(v, m, args.steps, args.repeat, Path(folder))
            for v in (2, 3)
            for m in args.models
        ]
    costs = pd.DataFrame([r for r in found if r is not None])
    print(f"\nper step ({args.steps} steps of horizon / {args.steps}) and fixed cost per run:")
    print(
        markdown(costs)
        if args.markdown
        else costs.to_string(index=False, float_format="{:.3g}".format)
    )
    met = costs["per step cosim / FMPy"] <= 1.0
    print(
        f"\ncosim per step <= FMPy's: {int(met.sum())} of {len(costs)}"
        + (
            ""
            if met.all()
            else f" (not: {', '.join(costs.loc[~met, 'FMI'] + ' ' + costs.loc[~met, 'model'])})"
        )
    )


if __name__ == "__main__":
    main()
