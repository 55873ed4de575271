"""The FMI project's Reference FMUs through cosim, against the published results and FMPy.

For every Reference FMU in ``tests/data/reference-fmus`` (FMI 2.0 and 3.0): whether cosim
loads it (or the reason it refuses it), the largest difference of its outputs from the
published ``reference/<Model>_out.csv`` and from FMPy's ``simulate_fmu`` at the same step,
and the wall time of a whole run (load, instantiate, step, record) in cosim against FMPy's,
measured in this run, best of ``--repeat`` each.  Run by hand::

    .venv/bin/python bench/bench_reference_fmus.py [--repeat 3] [--markdown]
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
from cosim.fmu import FMUBlock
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--markdown", action="store_true", help="a Markdown table")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as folder:
        rows = [row(v, m, args.repeat, Path(folder)) for v in (2, 3) for m in MODELS]
    table = pd.DataFrame(rows).fillna("")
    for column in ("max |diff| vs reference", "max |diff| vs FMPy"):
        table[column] = ["n/a" if x is None or x == "" else f"{x:.2g}" for x in table[column]]
    for column in ("cosim_s", "fmpy_s", "cosim / FMPy"):
        table[column] = [f"{x:.3g}" if isinstance(x, float) else x for x in table[column]]
    print(table.to_markdown(index=False) if args.markdown else table.to_string(index=False))
    print(
        "\nn/a vs reference: no published file of the model's own outputs "
        "(Roberts_out.csv holds BouncingBall's h, v)."
    )


if __name__ == "__main__":
    main()
