"""Sankey diagram of a run's energy budget (matplotlib.sankey).

One inflow, the work entering the system, splits into where every joule went:
each loss mechanism, the change of stored energy, the delivered energy, the
coupling error and the residual.  Flows below ``min_share`` of the input are
gathered into "other" so the labels stay readable; negative terms (energy
released from storage, coupling that created energy) enter as inflows.
"""

from __future__ import annotations

from matplotlib.sankey import Sankey


def sankey_flows(table, min_share=0.02):
    """(labels, flows [J]) with inflows positive and outflows negative; they sum to ~0."""
    inputs = table[table.kind == "in"]
    outputs = table[table.kind != "in"]
    labels = [f"{c}: {m}" for c, m in zip(inputs.component, inputs.mechanism)]
    flows = list(inputs.energy_J)
    other = 0.0
    for c, kind, m, e, share in outputs.itertuples(index=False):
        if abs(share) < min_share:
            other += e
            continue
        labels.append(f"{c}: {kind} {m}".replace(": delivered", ": delivered to").strip(": "))
        flows.append(-e)
    if other:
        labels.append(f"other (< {min_share:.0%} each)")
        flows.append(-other)
    return labels, flows


def plot_sankey(table, ax, unit_scale=1e3, unit="mJ"):
    """Draw the budget on ``ax``: inflows from the left, the delivered energy
    straight on to the right, the other outflows alternately up and down."""
    labels, flows = sankey_flows(table)
    total = max(sum(f for f in flows if f > 0), 1e-300)
    orientations, lengths, side, stagger = [], [], 1, {1: 0, -1: 0}
    for label, flow in zip(labels, flows):
        if flow > 0 or "delivered" in label:
            orientations.append(0)
            lengths.append(0.6)
        else:  # alternately up and down; neighbours on a side at staggered lengths: labels part
            orientations.append(side)
            lengths.append(0.45 + 0.85 * (stagger[side] % 2))
            stagger[side] += 1
            side = -side
    sankey = Sankey(ax=ax, scale=1.0 / total, unit=None, gap=0.6, offset=0.45, margin=0.9)
    sankey.add(
        flows=flows,
        labels=[f"{lab}\n{abs(f) * unit_scale:.3g} {unit}" for lab, f in zip(labels, flows)],
        orientations=orientations,
        pathlengths=lengths,
        trunklength=2.0,
        facecolor="#8fb8de",
        edgecolor="#3a6b96",
    )
    for text in sankey.finish()[0].texts:
        text.set_fontsize(9)
        text.set_bbox(
            {"facecolor": "white", "alpha": 0.85, "edgecolor": "none", "pad": 1.5}
        )  # readable over arrows
    ax.set_aspect("equal", adjustable="box")
    ax.axis("off")
