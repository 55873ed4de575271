"""Comparison report across finished runs (folders with ``summary.json``) or a
sweep folder (``sweep.csv``)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from ..errors import ConfigError
from .html import _img, _table, figure_png, page, versions

SHARE_KINDS = ("loss", "stored", "delivered", "coupling")


SUMMARY_KEYS = {"scenario": str, "energy_balance": dict, "metrics": dict}
BALANCE_KEYS = ("input_J", "relative_residual")
SWEEP_COLUMNS = ("status", "error", "wall_time_s")


def load_runs(folders) -> tuple[list[dict], list[pd.DataFrame]]:
    """The summaries of run folders and the tables of sweep folders; a file that is not
    what cosim writes is a :class:`ConfigError` naming it and what was expected."""
    runs, sweeps = [], []
    for folder in map(Path, folders):
        if not folder.is_dir():
            raise ConfigError(
                f"{folder}: "
                + ("not a folder" if folder.exists() else "no such folder")
                + "; expected a run folder (summary.json) or a sweep folder (sweep.csv)"
            )
        if (folder / "summary.json").is_file():
            runs.append({"folder": str(folder), **read_summary(folder / "summary.json")})
        elif (folder / "sweep.csv").is_file():
            sweeps.append(read_sweep(folder / "sweep.csv"))
        else:
            raise ConfigError(
                f"{folder}: neither a run folder (summary.json) nor a sweep folder (sweep.csv)"
            )
    return runs, sweeps


def read_summary(path: Path) -> dict:
    """A run's ``summary.json``, checked for what the report reads."""
    try:
        summary = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})"
        ) from None
    if not isinstance(summary, dict):
        raise ConfigError(
            f"{path}: expected a JSON object (a cosim run summary), got {type(summary).__name__}"
        )
    for key, kind in SUMMARY_KEYS.items():
        if not isinstance(summary.get(key), kind):
            found = "missing" if key not in summary else f"a {type(summary[key]).__name__}"
            raise ConfigError(
                f"{path}: not a cosim run summary: expected key {key!r} "
                f"({'an object' if kind is dict else 'a string'}), {found}"
            )
    for key in BALANCE_KEYS:  # input_J a number; relative_residual a number or null (nothing moved)
        value = summary["energy_balance"].get(key, "missing")
        if (value is not None or key == "input_J") and (
            isinstance(value, bool) or not isinstance(value, (int, float))
        ):
            raise ConfigError(
                f"{path}: not a cosim run summary: expected energy_balance.{key} (a number)"
            )
    ledger = summary.get("ledger", [])
    if not isinstance(ledger, list) or not all(
        isinstance(row, dict) and {"component", "kind", "share"} <= set(row) for row in ledger
    ):
        raise ConfigError(
            f"{path}: not a cosim run summary: expected 'ledger' as a list of rows with "
            f"component, kind and share"
        )
    return summary


def read_sweep(path: Path) -> pd.DataFrame:
    """A sweep's ``sweep.csv``, checked for the columns every sweep row has."""
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"{path}: not a readable CSV table ({detail})") from None
    missing = [c for c in SWEEP_COLUMNS if c not in table.columns]
    if missing:
        raise ConfigError(
            f"{path}: not a cosim sweep table: expected columns {', '.join(SWEEP_COLUMNS)}; "
            f"missing {', '.join(missing)}"
        )
    return table


def shares(run: dict) -> dict[str, float]:
    """Fraction of the input per component and kind (losses, stored, delivered, coupling)."""
    out = {}
    for row in run.get("ledger", []):
        if row["kind"] in SHARE_KINDS and row["share"] is not None:
            key = f"{row['component']} {row['kind']}"
            out[key] = out.get(key, 0.0) + row["share"]
    return out


def plot_shares(runs, fig):
    frame = pd.DataFrame(
        [shares(r) for r in runs], index=[Path(r["folder"]).name for r in runs]
    ).fillna(0.0)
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
        rows = [
            (
                Path(r["folder"]).name,
                r["scenario"],
                r["energy_balance"]["input_J"] * 1e3,
                r["energy_balance"]["relative_residual"],
                *[r["metrics"].get(m, "") for m in metric_names],
            )
            for r in runs
        ]
        header = ["run", "scenario", "input [mJ]", "relative residual", *metric_names]
        parts += [
            _table(rows, header, header[2:]),
            "<h2>Where the energy went</h2>",
            _img(
                figure_png(lambda fig: plot_shares(runs, fig), (10, 1.2 + 0.5 * len(runs))),
                "shares",
            ),
        ]
    for sweep in sweeps:
        parts += ["<h2>Sweep</h2>", sweep.to_html(index=False, float_format=lambda v: f"{v:.6g}")]
    parts += ["<h2>Versions</h2>", _table(sorted(versions().items()), ["package", "version"])]
    return page("comparison", parts)
