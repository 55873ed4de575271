"""Comparison report across finished runs (folders with ``summary.json``) or a
sweep folder (``sweep.csv``)."""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from ..errors import ConfigError
from .html import _img, _table, figure_png, page, versions

SHARE_KINDS = ("loss", "stored", "delivered", "coupling")


def load_runs(folders) -> tuple[list[dict], list[pd.DataFrame]]:
    """The summaries of run folders and the tables of sweep folders."""
    runs, sweeps = [], []
    for folder in map(Path, folders):
        if (folder / "summary.json").is_file():
            try:
                runs.append({"folder": str(folder), **json.loads((folder / "summary.json").read_text())})
            except json.JSONDecodeError as exc:
                raise ConfigError(f"{folder / 'summary.json'}: not valid JSON ({exc})") from None
        elif (folder / "sweep.csv").is_file():
            sweeps.append(pd.read_csv(folder / "sweep.csv"))
        else:
            raise ConfigError(f"{folder}: neither a run folder (summary.json) nor a sweep folder (sweep.csv)")
    return runs, sweeps


def shares(run: dict) -> dict[str, float]:
    """Fraction of the input per component and kind (losses, stored, delivered, coupling)."""
    out = {}
    for row in run.get("ledger", []):
        if row["kind"] in SHARE_KINDS and row["share"] is not None:
            key = f"{row['component']} {row['kind']}"
            out[key] = out.get(key, 0.0) + row["share"]
    return out


def plot_shares(runs, fig):
    frame = pd.DataFrame([shares(r) for r in runs], index=[Path(r["folder"]).name for r in runs]).fillna(0.0)
    ax = fig.add_subplot(111)
    frame.plot.barh(stacked=True, ax=ax, width=0.7)
    ax.set_xlabel("share of the input energy")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    ax.grid(alpha=0.3, axis="x")


def comparison_report(folders) -> str:
    runs, sweeps = load_runs(folders)
    parts = ["<h1>Comparison of runs</h1>"]
    if runs:
        metric_names = sorted({k for r in runs for k in r["metrics"]})
        rows = [(Path(r["folder"]).name, r["scenario"], r["energy_balance"]["input_J"] * 1e3,
                 r["energy_balance"]["relative_residual"], *[r["metrics"].get(m, "") for m in metric_names])
                for r in runs]
        header = ["run", "scenario", "input [mJ]", "relative residual", *metric_names]
        parts += [_table(rows, header, header[2:]), "<h2>Where the energy went</h2>",
                  _img(figure_png(lambda fig: plot_shares(runs, fig), (10, 1.2 + 0.5 * len(runs))), "shares")]
    for sweep in sweeps:
        parts += ["<h2>Sweep</h2>", sweep.to_html(index=False, float_format=lambda v: f"{v:.6g}")]
    parts += ["<h2>Versions</h2>", _table(sorted(versions().items()), ["package", "version"])]
    return page("comparison", parts)
