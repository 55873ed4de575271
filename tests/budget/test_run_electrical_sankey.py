"""The run report's electrical Sankey beside the mechanical one: its flows against the
run's ledger (what enters leaves, but for the ledger's residual; the generator's terminals
and the node's energy as the metrics give them), and labels whose boxes, as matplotlib's
renderer lays them out, do not meet."""

import itertools

import pandas as pd
import pytest
from conftest import shortened
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cosim.budget import sankey
from cosim.budget.html import electrical_sankey, run_electrical_ledger, sankey_figure
from cosim.budget.sankey import label_boxes, plot_sankey, sankey_flows
from cosim.run import run


@pytest.fixture(scope="module")
def pmic_run():
    return run(shortened("scenarios/chain_pmic_supercap_tpms.toml", 2.0))


def test_the_electrical_flows_close_on_the_runs_ledger(pmic_run):
    result = pmic_run
    ledger = run_electrical_ledger(result)
    labels, flows = sankey_flows(ledger, min_share=0.0)
    flow = dict(zip(labels, flows))
    bond = dict(result.balance.coupling.itertuples(index=False))
    harvested = result.metrics["harvested_electrical_J"]
    inflow = sum(f for f in flows if f > 0)
    assert harvested > 1e-4  # it harvests
    terminals = flow["generator: terminals (harvested)"]
    assert terminals == pytest.approx(harvested - bond["generator.terminal <-> pmic.terminal"])
    node = sum(-f for label, f in flow.items() if label.startswith("node: delivered"))
    assert node == pytest.approx(result.metrics["node_energy_J"], rel=1e-9)
    residual = -flow["(electrical side): residual integration"]
    assert abs(residual) < 1e-4 * inflow  # the ledger warns above 5e-3
    assert sum(flows) == pytest.approx(0.0, abs=1e-12 * inflow)  # what enters leaves
    # the drawn diagram gathers the small flows: the same total still leaves
    drawn_labels, drawn = sankey_flows(ledger)
    assert sum(drawn) == pytest.approx(0.0, abs=1e-12 * inflow)
    assert "storage: stored electric" in drawn_labels


def test_the_run_report_draws_the_electrical_sankey_beside_the_mechanical_one(
    pmic_run, monkeypatch
):
    """One figure, two diagrams side by side: the whole run's ledger on the left, the
    electrical side's on the right."""
    drawn = []
    original = sankey_figure.__globals__["plot_sankey"]

    def spy(table, ax, *args):
        drawn.append((table, ax.get_subplotspec().colspan.start))
        original(table, ax, *args)

    monkeypatch.setattr("cosim.budget.html.plot_sankey", spy)
    key, uri, caption = sankey_figure(pmic_run, electrical_sankey(pmic_run))
    assert key == "sankey" and uri.startswith("data:image/png;base64,")
    (whole, left), (electrical, right) = drawn
    assert whole is pmic_run.ledger and left == 0 and right == 1
    parts = {c for c in electrical.component if " <-> " not in c}  # and its own bonds
    assert parts == {"generator", "pmic", "storage", "node", "(electrical side)"}
    assert "Right: the electrical side" in caption


def test_a_single_load_gets_a_note_not_a_one_arrow_diagram():
    result = run(shortened("thesis_transient", 0.5))
    note = electrical_sankey(result)
    assert isinstance(note, str) and "'load: delivered to load'" in note
    _, uri, caption = sankey_figure(result, note)
    assert uri and caption.endswith(note)


def crowded_ledger() -> pd.DataFrame:
    """Two inflows side by side (a thin one beside a wide one) and outflows on both sides:
    their labels meet where matplotlib places them."""
    rows = [
        ("pendulum", "in", "drive", 95.0),
        ("storage", "in", "released (electric)", 5.0),
        ("generator", "loss", "friction", 80.0),
        ("pendulum", "loss", "damping", 6.0),
        ("generator", "loss", "copper", 5.0),
        ("pmic", "loss", "conversion", 4.0),
        ("node", "delivered", "sleep", 3.0),
        ("node", "delivered", "measure", 2.0),
    ]
    table = pd.DataFrame(rows, columns=["component", "kind", "mechanism", "energy_J"])
    table["share"] = table.energy_J / 100.0
    return table


def overlapping_pairs(fig) -> list:
    ax = fig.axes[0]
    renderer = fig.canvas.get_renderer()
    texts = [t for t in ax.texts if t.get_text()]
    boxes = label_boxes(texts, renderer)
    return [
        (texts[i].get_text(), texts[j].get_text())
        for i, j in itertools.combinations(range(len(boxes)), 2)
        if boxes[i].overlaps(boxes[j])
    ]


def draw(table, figsize=(8, 6)) -> Figure:
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    plot_sankey(table, fig.add_subplot(111))
    fig.canvas.draw()
    return fig


def test_no_two_labels_meet(pmic_run, monkeypatch):
    assert overlapping_pairs(draw(crowded_ledger())) == []
    assert overlapping_pairs(draw(run_electrical_ledger(pmic_run))) == []
    assert overlapping_pairs(draw(pmic_run.ledger, (10, 6))) == []
    monkeypatch.setattr(sankey, "separate_labels", lambda ax, texts: None)
    assert overlapping_pairs(draw(crowded_ledger()))  # the check can fail: unseparated they meet


def test_the_two_diagrams_labels_do_not_meet_across_them(pmic_run, monkeypatch):
    """In the report's figure (both diagrams, as drawn for the PNG), no label of one diagram
    meets a label of the other."""
    figures = []
    original = Figure.savefig

    def keep(fig, *args, **kwargs):
        figures.append(fig)
        return original(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    sankey_figure(pmic_run, electrical_sankey(pmic_run))
    (fig,) = figures
    renderer = fig.canvas.get_renderer()
    texts = [t for ax in fig.axes for t in ax.texts if t.get_text()]
    boxes = label_boxes(texts, renderer)
    assert len(fig.axes) == 2 and len(texts) >= 6
    assert not [
        (texts[i].get_text(), texts[j].get_text())
        for i, j in itertools.combinations(range(len(boxes)), 2)
        if boxes[i].overlaps(boxes[j])
    ]
