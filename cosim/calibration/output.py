"""What a calibration writes: the fit as JSON, the fitted values as a scenario part with
their CAL sources, and the validation figure (model against measurement, log voltage)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from .data import BenchTable
from .fit import Calibration

PART_NAME = "calibrated.toml"


def write(calibration: Calibration, folder: Path) -> None:
    """``calibration.json``, ``calibrated.toml`` and ``validation.png`` (a panel per table)
    in ``folder``."""
    (folder / "calibration.json").write_text(json.dumps(summary(calibration), indent=2) + "\n")
    (folder / PART_NAME).write_text(scenario_part(calibration))
    note = f"rms log residual {calibration.rms_log_residual:.2f}"
    before = calibration.table_rows(calibration.before) if calibration.before is not None else None
    panels = [
        (table, rows, before[i][1] if before else None, note)
        for i, (table, rows) in enumerate(calibration.table_rows())
    ]
    _figure(panels, folder / "validation.png", ("model, calibrated", "model, before"))


def summary(calibration: Calibration) -> dict:
    """The fit as plain data: values, 95 % intervals, residual per row, cost."""
    return {
        "data": [
            {
                "scenario": name,
                "table": table.name,
                "source": table.source,
                "metric": table.metric,
                "floor_V": table.floor_V,
            }
            for name, table in calibration.data
        ],
        "free": {
            p.key: {
                "low": p.low,
                "high": p.high,
                "value": calibration.values[p.key],
                "interval_95": list(calibration.intervals[p.key]),
                "pinned_by_data": calibration.pinned(p.key),
                "start": calibration.start[p.key],
            }
            for p in calibration.free
        },
        "rms_log_residual": calibration.rms_log_residual,
        "regime_mismatches": calibration.regime_mismatches,
        "rows": json.loads(calibration.rows.to_json(orient="records")),
        "rows_before": json.loads(calibration.before.to_json(orient="records"))
        if calibration.before is not None
        else None,
        "wall_time_s": calibration.wall_time_s,
        "runs": calibration.runs,
        "optimizer": calibration.message,
    }


def scenario_part(calibration: Calibration) -> str:
    """The fitted values as a scenario part (``[scenario] include = ["calibrated.toml"]``),
    each with its CAL source (:mod:`cosim.provenance`)."""
    lines = [
        f"# Written by tpms-cosim calibrate: {calibration.reference()}.",
        '# Include it in a scenario: [scenario] include = ["calibrated.toml"].',
    ]
    by_component: dict[str, list[str]] = {}
    for key in calibration.values:
        by_component.setdefault(key.partition(".")[0], []).append(key.partition(".")[2])
    for component, names in by_component.items():
        lines += ["", f"[components.{component}.parameters]"]
        lines += [f"{par} = {calibration.values[f'{component}.{par}']!r}" for par in names]
        for par in names:
            low, high = calibration.intervals[f"{component}.{par}"]
            lines += [
                "",
                f"[components.{component}.calibrated.{par}]",
                f"low = {low!r}",
                f"high = {high!r}",
                f"reference = {json.dumps(_reference(calibration, f'{component}.{par}'))}",
            ]
    return "\n".join(lines) + "\n"


def _on_log_axis(model: pd.Series, measured: pd.Series) -> list[float]:
    """Model values to draw on a log axis: a 0 V (stuck) value at a third of the smallest
    reading, where its label says what it is."""
    bottom = float(measured.min()) / 3
    return [float(v) if v > 0 else bottom for v in model]


def _reference(calibration: Calibration, key: str) -> str:
    pinned = (
        "" if calibration.pinned(key) else "; not pinned by the data: the interval is the bounds"
    )
    return calibration.reference() + pinned


def plot(
    table: BenchTable,
    rows: pd.DataFrame,
    path: Path,
    before: pd.DataFrame | None = None,
    note: str = "",
    labels: tuple[str, str] = ("model, calibrated", "model, before"),
) -> None:
    """Measured and modelled voltage per row of ``table`` on a log axis (``rows`` as
    :func:`cosim.calibration.fit.compare` gives them, ``before``: another model's), the
    model's regime written beside its points (with the bench's where they differ) and the
    censored readings drawn as upper bounds."""
    _figure([(table, rows, before, note)], path, labels)


def _figure(panels, path: Path, labels: tuple[str, str]) -> None:
    """One :func:`_panel` per (table, rows, before, note) of ``panels``, stacked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(panels), 1, figsize=(8, 4.8 * len(panels)), constrained_layout=True, squeeze=False
    )
    for ax, (table, rows, before, note) in zip(axes[:, 0], panels):
        _panel(ax, table, rows, before, note, labels)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _panel(ax, table: BenchTable, rows: pd.DataFrame, before, note: str, labels) -> None:
    x = list(range(len(rows)))
    value = ~rows["censored"].to_numpy()
    ax.plot([i for i in x if value[i]], rows["measured_V"][value], "ks", label="measured")
    if not value.all():
        ax.plot(
            [i for i in x if not value[i]],
            rows["measured_V"][~value],
            "kv",
            label=f"measured, at the floor {table.floor_V:g} V (upper bound)",
        )
    if before is not None:
        ax.plot(
            x,
            _on_log_axis(before["model_V"], rows["measured_V"]),
            "o--",
            color="0.6",
            label=labels[1],
        )
    shown = _on_log_axis(rows["model_V"], rows["measured_V"])
    ax.plot(x, shown, "o-", color="C0", label=labels[0])
    for i, row in rows.iterrows():
        regime = f"{row['model_regime']}" + (
            "" if row["regime_match"] else f" (bench {row['measured_regime']})"
        )
        if row["model_V"] <= 0:
            regime = f"{regime}\n0 V, stuck"
        ax.annotate(
            regime, (i, shown[i]), textcoords="offset points", xytext=(4, 6), fontsize="small"
        )
    ax.set_yscale("log")
    ax.set_xticks(x, rows["condition"])
    ax.set_ylabel(table.quantity)
    ax.set_title(f"{table.source}\n{note}" if note else table.source)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
