"""What a run leaves behind: summary.json, timeseries.csv, a plot, report.html, and the budget table."""

from __future__ import annotations

import json
from pathlib import Path


def budget_table(result) -> str:
    """The energy budget as a short text table (mJ)."""
    b = result.balance
    lines = [
        f"{result.scenario.name}: {result.summary()['simulated_time_s']:g} s simulated, "
        f"{result.steps} steps of {result.macro_step_s:g} s ({result.algorithm}), "
        f"wall {result.wall_time_s:.2f} s",
        "",
        f"{'energy term':<38}{'mJ':>12}",
    ]
    for c, kind, mech, e in b.terms.itertuples(index=False):
        if kind != "port":
            lines.append(f"{c + '.' + kind + '.' + mech:<38}{e * 1e3:>12.5f}")
    for bond, e in b.coupling.itertuples(index=False):
        lines.append(f"{'coupling ' + bond:<38}{e * 1e3:>12.5f}")
    lines += [
        "",
        f"{'input':<38}{b.input_J * 1e3:>12.5f}",
        f"{'losses + stored + delivered':<38}{(b.losses_J + b.stored_J + b.delivered_J) * 1e3:>12.5f}",
        f"{'residual (relative)':<38}{b.residual_J * 1e3:>12.5f}   ({_relative(b.relative_residual)})",
    ]
    for key, value in result.metrics.items():
        lines.append(
            f"{key:<38}{value:>12.6g}"
            if isinstance(value, (int, float))
            else f"{key:<38}{value!s:>12}"
        )
    return "\n".join(lines)


def _relative(value):
    return "n/a" if value is None else f"{value:.2e}"


MAX_CSV_ROWS = 200_000  # longer runs are written decimated (metrics use every step)


def write_outputs(result, folder: Path):
    from .budget.html import run_report

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "summary.json").write_text(json.dumps(result.summary(), indent=2))
    every = -(-len(result.series) // MAX_CSV_ROWS)
    result.series.iloc[::every].to_csv(folder / "timeseries.csv")
    plot_run(result, folder / "transducer_and_voltage.png")
    (folder / "report.html").write_text(run_report(result))


def plot_run(result, path: Path):
    """Transducer joint speed and generator terminal voltage against time, with their envelopes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .budget.figures import plot_series

    series, recording = result.series, result.recording
    columns = [
        c for c in ("pendulum.shaft_speed_rad_s", "generator.terminal_voltage_V") if c in series
    ]
    if not columns:
        return
    fig = plt.figure(figsize=(8, 2.6 * len(columns)))
    plot_series(series, columns, fig, recording.minimum, recording.maximum)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
