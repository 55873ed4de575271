"""Self-contained ``report.html`` of a run (figures embedded as base64 PNG)."""

from __future__ import annotations

import base64
import html
import io
import platform
from importlib import metadata

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .figures import harvested_power_vs_speed, plot_power_vs_speed, plot_series  # noqa: E402
from .sankey import plot_sankey  # noqa: E402

PACKAGES = ("cosim", "numpy", "scipy", "pandas", "sympy", "matplotlib", "control", "fmpy")
STYLE = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;font-size:13px;margin:.5em 0 1.5em}td,th{border:1px solid #ccc;padding:3px 8px}
th{background:#eee}td.num{text-align:right;font-family:monospace}h2{border-bottom:1px solid #ccc}"""


def figure_png(draw, size=(9, 4)) -> str:
    """Render ``draw(fig)`` to a base64 PNG data URI."""
    fig = plt.figure(figsize=size)
    draw(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _table(rows, header, numeric=()) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = []
    for row in rows:
        cells = []
        for h, v in zip(header, row):
            text = f"{v:.6g}" if isinstance(v, float) else html.escape(str(v))
            cells.append(f'<td class="num">{text}</td>' if h in numeric else f"<td>{text}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _img(uri, alt) -> str:
    return f'<p><img alt="{html.escape(alt)}" src="{uri}" style="max-width:100%"></p>'


BALANCE_LABELS = {
    "input_J": "energy in (work of the drive on the harvester)",
    "sources_J": "energy drawn on (input + storage released)",
    "losses_J": "losses",
    "stored_change_J": "change of the stored energy",
    "delivered_J": "delivered to the end load",
    "residual_J": "residual = in - losses - stored - delivered",
    "coupling_J": "of which: coupling error at the bonds",
    "unexplained_J": "of which: the blocks' integration error",
}


def _balance_rows(balance: dict) -> list[tuple]:
    """The energy balance in mJ with words for its terms (the ledger table's unit)."""
    return [(label, balance[key] * 1e3) for key, label in BALANCE_LABELS.items() if key in balance]


def _accuracy(accuracy) -> list[str]:
    """The run's own accuracy check, loud when it found a problem."""
    relative = accuracy["relative_residual"]
    figure = "n/a (no energy moved)" if relative is None else f"{relative:+.2e}"
    verdict = {
        "ok": "the energy ledger closes",
        "warn": "WARNING: the energy ledger does not close well",
        "fail": "INACCURATE: the energy ledger does not close",
    }[accuracy["status"]]
    style = "" if accuracy["status"] == "ok" else ' style="color:#b00020;font-weight:bold"'
    rows = [
        f"<h2>Accuracy</h2><p{style}>{html.escape(verdict)}: relative residual {figure} "
        f"(warn above {accuracy['warn_above']:.1%}, fail above {accuracy['fail_above']:.0%}).</p>"
    ]
    rows += [f"<p{style}>{html.escape(m)}</p>" for m in accuracy["messages"]]
    return rows


def run_report(result) -> str:
    """The HTML text of one run's report."""
    s, table = result.summary(), result.ledger
    bal = s["energy_balance"]
    parts = [
        f"<h1>{html.escape(s['scenario'])}</h1><p>{html.escape(s['description'])}</p>",
        f"<p>{s['simulated_time_s']:g} s simulated in {s['steps']} macro steps of {s['macro_step_s']:g} s "
        f"({html.escape(s['algorithm'])}, {html.escape(s['engine'])} engine), wall time "
        f"{s['wall_time_s']:.2f} s.</p>",
        *_accuracy(s["accuracy"]),
        "<h2>Energy budget</h2>",
        _img(
            figure_png(lambda fig: plot_sankey(table, fig.add_subplot(111)), (10, 6)),
            "Sankey diagram",
        ),
        _table(_balance_rows(bal), ["quantity", "energy [mJ]"], ["energy [mJ]"]),
        _table(
            [(c, k, m, e * 1e3, sh) for c, k, m, e, sh in table.itertuples(index=False)],
            ["component", "kind", "mechanism", "energy [mJ]", "share of input"],
            ["energy [mJ]", "share of input"],
        ),
        "<h2>Metrics</h2>",
        _table(sorted(s["metrics"].items()), ["metric", "value"], ["value"]),
    ]
    columns = list(result.series.columns)
    if columns:
        parts += [
            "<h2>Time series</h2>",
            _img(
                figure_png(
                    lambda fig: plot_series(
                        result.series,
                        columns,
                        fig,
                        result.recording.minimum,
                        result.recording.maximum,
                    ),
                    (9, 1.6 * len(columns)),
                ),
                "time series",
            ),
        ]
    if harvested_power_vs_speed(result.series) is not None:
        parts += [
            "<h2>Harvest by wheel speed</h2><p>The energy delivered while the wheel turned at each speed "
            "(not a steady-state characteristic: a transient run harvests from its speed changes).</p>",
            _img(
                figure_png(
                    lambda f: plot_power_vs_speed(result.series, f.add_subplot(111)), (7, 3.5)
                ),
                "harvested energy by wheel speed",
            ),
        ]
    parts += [
        "<h2>Parameters</h2>",
        _table(
            result.parameters,
            ["component", "parameter", "value", "unit", "description / source"],
            ["value"],
        ),
        "<h2>Versions</h2>",
        _table(sorted(versions().items()), ["package", "version"]),
    ]
    return page(s["scenario"], parts)


def page(title, parts) -> str:
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><meta name='generator' content='cosim'>"
        f"<title>{html.escape(title)}</title>"
        f"<style>{STYLE}</style></head><body>{''.join(parts)}</body></html>"
    )
