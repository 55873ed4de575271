"""The comparison's shared axes and energy shares: the stored-energy rate against
d(½CV²)/dt and the ledger's stored energy, the voltage filter against an ESR dip, the
shares' colours and merged slivers against the shares they came from."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from cosim.budget import compare_series
from cosim.budget.compare import SHARE_COLOURS, SLIVER, comparison_report, load_runs, plot_shares
from cosim.budget.compare_series import WINDOWS, storage_traces, trace
from cosim.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_the_net_power_is_the_rate_of_the_stored_energy():
    """V = V0 + a t on a 0.22 F capacitor: each window's power is C V dV/dt at its middle
    (½CV² is quadratic in t, so the window's mean rate is exact there), and the windows add
    up to ½C(V_end² − V0²)."""
    capacitance, v0, slope = 0.22, 2.0, 1e-3  # [F], [V], [V/s]
    t = np.arange(0.0, 300.0 + 1e-9, 0.003)
    tr = trace(t, v0 + slope * t, capacitance, 300.0)
    middle = 0.5 * (tr.edges[1:] + tr.edges[:-1])
    expected = capacitance * (v0 + slope * middle) * slope
    np.testing.assert_allclose(tr.power, expected, rtol=1e-9)
    total = np.sum(tr.power * np.diff(tr.edges))
    assert total == pytest.approx(0.5 * capacitance * ((v0 + slope * 300) ** 2 - v0**2), 1e-12)
    assert len(tr.power) == WINDOWS


def test_the_voltage_filter_drops_an_esr_dip_at_a_window_edge(tmp_path):
    """A 3-row 1 mV dip (a burst through the ESR) right at a window edge: unfiltered it would
    read as C V ΔV / Δt = 0.55 mJ / 2 s moving; the running median leaves the constant
    voltage, so every window's power is 0."""
    t = np.arange(0.0, 300.0 + 1e-9, 0.003)
    v = np.full_like(t, 2.5)
    edge = np.searchsorted(t, 2.0)
    v[edge - 1 : edge + 2] -= 1e-3
    folder = tmp_path / "run"
    folder.mkdir()
    pd.DataFrame({"time_s": t, "storage.voltage_V": v}).to_csv(folder / "timeseries.csv")
    run = {
        "folder": str(folder),
        "energy_J": {"storage.E_stored_electric_J": 0.0},
        "parameters": [{"component": "storage", "parameter": "capacitance_F", "value": 0.22}],
    }
    traces, missing = storage_traces([run])
    assert not missing
    assert np.abs(traces[0].power).max() < 1e-12
    assert traces[0].low.min() == pytest.approx(2.5)  # the band is the filtered voltage's too


def test_a_run_without_a_series_is_named_not_dropped(tmp_path):
    run = {"folder": str(tmp_path), "energy_J": {"storage.E_stored_electric_J": 0.0}}
    traces, missing = storage_traces([run, {"folder": str(tmp_path), "energy_J": {}}])
    assert traces == {} and missing == {0: "no timeseries.csv", 1: "no electric storage"}


def test_distinct_colours_per_category_and_slivers_merged_into_other():
    """25 categories in two runs: each drawn category has a colour of its own; those below
    SLIVER in both runs, and those beyond the palette, are one "other" bar whose width is
    their sum, so every run's bars still add up to its shares."""
    rows = [{"component": f"c{k}", "kind": "loss", "share": 0.3 / (k + 1)} for k in range(25)]
    rows += [{"component": "thin", "kind": "loss", "share": SLIVER / 10}]
    other = [dict(r, share=r["share"] * 0.5) for r in rows]
    runs = [{"folder": "a", "ledger": rows}, {"folder": "b", "ledger": other}]
    fig = Figure()
    plot_shares(runs, fig)
    ax = fig.axes[0]
    colours = [tuple(c.patches[0].get_facecolor()) for c in ax.containers]
    assert len(colours) == len(set(colours)) == len(SHARE_COLOURS) + 1  # the palette + other
    labels = [c.get_label() for c in ax.containers]
    assert labels[-1].startswith("other (")
    widths = np.array([[p.get_width() for p in c.patches] for c in ax.containers])
    expected = [100 * sum(r["share"] for r in rs) for rs in (rows, other)]
    np.testing.assert_allclose(widths.sum(axis=0), expected, rtol=1e-12)
    merged = [r["share"] for r in rows[len(SHARE_COLOURS) :]]
    assert widths[-1, 0] == pytest.approx(100 * sum(merged), rel=1e-12)


@pytest.fixture(scope="module")
def two_chains(tmp_path_factory):
    """2 s of the bridge and the PMIC chain (same storage and node, other rectifiers)."""
    folder = tmp_path_factory.mktemp("chains")
    outs = []
    for name in ("chain_bridge_supercap_tpms", "chain_pmic_supercap_tpms"):
        out = folder / name
        toml = str(ROOT / "scenarios" / f"{name}.toml")
        assert main(["run", toml, "--duration", "2", "--out", str(out)]) == 0
        outs.append(out)
    return outs


def test_the_windows_add_up_to_the_ledgers_stored_energy(two_chains):
    """Over the shared time (both runs 2 s), the stored-energy rate summed over the windows is the
    run's change of the stored energy in its ledger (``storage.E_stored_electric_J``), but
    for the ESR: the recorded voltage is the terminal's, off the capacitor's by ESR i at the
    end, worth C V ESR i; i bounded by the mean charge and supply currents."""
    runs, _, _ = load_runs(two_chains)
    traces, missing = storage_traces(runs)
    assert not missing and set(traces) == {0, 1}
    for k, run in enumerate(runs):
        energy = run["energy_J"]
        parameters = {p["parameter"]: p["value"] for p in run["parameters"]}
        capacitance, esr, v = parameters["capacitance_F"], parameters["esr_ohm"], 2.5
        ports = abs(energy["storage.E_port_dc_J"]) + abs(energy["storage.E_port_supply_J"])
        current = ports / (2.0 * v)  # [A], mean over the 2 s
        tr = traces[k]
        total = np.sum(tr.power * np.diff(tr.edges))
        stored = energy["storage.E_stored_electric_J"]
        assert abs(stored) > 10 * capacitance * v * esr * current  # a test that can fail
        assert total == pytest.approx(stored, abs=capacitance * v * esr * current)


def test_the_comparison_draws_the_runs_on_shared_axes(two_chains, monkeypatch):
    drawn = {}
    original = compare_series.plot_shared

    def spy(traces, labels, reference, fig):
        drawn.update(labels=labels, reference=reference)
        original(traces, labels, reference, fig)

    monkeypatch.setattr("cosim.budget.compare.plot_shared", spy)
    text = comparison_report(two_chains)
    assert 'data-figure="shared_axes"' in text
    assert drawn["reference"] == "chain_bridge_supercap_tpms"
    runs, _, _ = load_runs(two_chains)
    for label, run in zip(drawn["labels"], runs):  # each run's accuracy kept in its legend
        flagged = run["accuracy"]["status"] != "ok"
        assert label.startswith(Path(run["folder"]).name)
        assert ("WARNING" in label or "INACCURATE" in label) == flagged
