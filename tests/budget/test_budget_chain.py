"""tpms-cosim budget: drives and parking in sequence, the electrical side carried over."""

import json

import numpy as np
import pandas as pd
import pytest

from cosim import scenario
from cosim.budget.chain import parse_phases, run_budget
from cosim.budget.verdict import accuracy_lines, budget_accuracy, budget_metrics
from cosim.cli import main
from cosim.errors import ConfigError

CHAIN = "scenarios/chain_bridge_supercap_tpms.toml"


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    folder = tmp_path_factory.mktemp("budget")
    profile = folder / "hop.csv"
    profile.write_text("time_s,speed_kmh\n0,0\n2,40\n5,40\n6,0\n")
    sc = scenario.load(CHAIN)
    sc.components["node"]["parameters"] = {"frame_phase_s": 3.0, "frame_interval_s": 46.0}
    budget = run_budget(sc, parse_phases([str(profile), "park:40"], repeat=2), park_step_s=0.5)
    return budget.phases, budget.series, profile, folder


def test_phases_follow_each_other(sequence):
    table, series, _, _ = sequence
    assert list(table.kind) == ["drive", "park", "drive", "park"]
    np.testing.assert_allclose(
        table.start_s, np.concatenate([[0.0], np.cumsum(table.duration_s)[:-1]])
    )
    assert list(table.macro_step_s) == [1e-3, 0.5, 1e-3, 0.5]
    assert series.index.is_monotonic_increasing and series.index[-1] == pytest.approx(
        table.duration_s.sum()
    )


def test_storage_and_node_carry_over(sequence):
    table, series, _, _ = sequence
    voltage = series["storage.voltage_V"]
    for k in range(1, len(table)):  # each phase starts where the previous one ended
        at_boundary = voltage.loc[table.start_s[k]]
        assert float(np.asarray(at_boundary).ravel()[-1]) == pytest.approx(
            table.storage_final_voltage_V[k - 1], rel=1e-12
        )
    assert (
        voltage.iloc[-1] < voltage.iloc[0]
    )  # the node lives on the storage: no harvest at 40 km/h here
    # frame slots at 3 s (driving), 49 s (driving again) and 95 s (parked): due only
    # while driving above 25 km/h; the counters carry over
    assert list(table.tpms_frames_due) == [1, 1, 2, 2]


def test_cli_writes_the_verdict(sequence, capsys):
    _, _, profile, folder = sequence
    out = folder / "cli"
    # a park long enough that one step's node energy (the storage sees the node's current a
    # step late: a measurement in the last 1-s step) stays well inside the 5 % accuracy check
    park = "park:120"
    assert (
        main(["budget", CHAIN, "--profile", str(profile), "--profile", park, "--out", str(out)])
        == 0
    )
    verdict = json.loads((out / "budget.json").read_text())
    assert verdict["phases"] == 2 and verdict["node_alive"] is True
    assert verdict["storage_voltage_end_V"] < verdict["storage_voltage_start_V"]
    assert (out / "phases.csv").is_file() and (out / "storage_voltage.png").is_file()
    page = (out / "report.html").read_text()
    # the verdict comes first, before any figure or table
    assert page.index('id="verdict"') < page.index("<img") < page.index("<table")
    assert "Node energy-autonomous: NO." in page  # alive, but the storage loses energy
    printed = capsys.readouterr().out
    assert "Node energy-autonomous: NO." in printed and "Frames: none fell due" in printed
    # tpms-cosim report reads a budget folder: its verdict and storage figure
    assert main(["report", str(out), "--out", str(folder / "cmp.html")]) == 0
    comparison = (folder / "cmp.html").read_text()
    assert comparison.count('id="verdict"') == 1 and "Node energy-autonomous: NO." in comparison
    assert 'data-figure="budget_storage"' in comparison


def test_the_budget_surplus_is_the_storage_energy_change_over_all_phases(sequence):
    table, series, _, _ = sequence
    capacitance = next(v for _, p, v, *_ in table.attrs["parameters"] if p == "capacitance_F")
    voltage = series["storage.voltage_V"]
    stored = 0.5 * capacitance * (voltage.iloc[-1] ** 2 - voltage.iloc[0] ** 2)
    metrics = budget_metrics(table)
    # the parked phases count too: without them the sum would miss the node's park draw
    assert metrics["energy_surplus_J"] == pytest.approx(stored, rel=1e-4)  # the residuals
    assert metrics["energy_surplus_per_hour_J"] == pytest.approx(
        stored / table.duration_s.sum() * 3600.0, rel=1e-4
    )
    assert metrics["tpms_frames_due"] == 2  # the node's counters run on: the last phase's
    # net power in = break-even + surplus / T over the whole budget, as in each phase: the
    # duration-weighted means keep it
    total = table.duration_s.sum()
    assert metrics["mean_storage_input_power_W"] == pytest.approx(
        metrics["break_even_storage_input_power_W"] + metrics["energy_surplus_J"] / total,
        rel=1e-9,
    )


def test_the_electrical_sankey_closes_on_the_ledger_of_every_phase(sequence):
    """The budget's electrical Sankey (the phases' summed ledgers, from the generator's
    terminals on): its inflow is what the generator delivered at its terminals plus what the
    storage released (1/2 C V^2 from the recorded voltage), the node's flows are its energy
    metric, and what goes in goes out but for a residual inside the ledger's threshold."""
    from cosim.budget.budget_report import budget_electrical_ledger
    from cosim.budget.sankey import sankey_flows

    table, series, _, _ = sequence
    ledger = budget_electrical_ledger(table)
    flows = dict(zip(*sankey_flows(ledger, min_share=0.0)))
    capacitance = next(v for _, p, v, *_ in table.attrs["parameters"] if p == "capacitance_F")
    voltage = series["storage.voltage_V"]
    released = -0.5 * capacitance * (voltage.iloc[-1] ** 2 - voltage.iloc[0] ** 2)
    assert released > 0  # this budget drains the storage (test_storage_and_node_carry_over)
    harvested = table.harvested_electrical_J.sum()  # the generator's own ledger output
    assert flows["generator: terminals (harvested)"] == pytest.approx(harvested, rel=1e-3)
    assert flows["storage: released (electric)"] == pytest.approx(released, rel=1e-4)
    node = sum(-f for label, f in flows.items() if label.startswith("node: delivered"))
    assert node == pytest.approx(table.node_energy_J.sum(), rel=1e-9)
    inflow = harvested + released
    residual = -flows["(electrical side): residual integration"]
    assert abs(residual) < 1e-4 * inflow  # the ledger warns above 5e-3
    assert sum(flows.values()) == pytest.approx(0.0, abs=1e-12 * inflow)
    assert all(f < 0 for label, f in flows.items() if ": loss " in label)


def test_the_electrical_ledger_of_a_harvesting_run_starts_at_the_generator_terminals():
    """2 s of the PMIC chain: the electrical side takes in what left the generator's
    terminals, less the coupling error at that bond, and every electrical loss and delivery
    of the full ledger, nothing mechanical."""
    from conftest import shortened

    from cosim.budget.chain import electrical_side
    from cosim.budget.sankey import electrical_ledger
    from cosim.run import run

    sc = shortened("scenarios/chain_pmic_supercap_tpms.toml", 2.0)
    result = run(sc)
    b = result.balance
    ledger = electrical_ledger(b.terms, b.coupling, electrical_side(sc))
    inflow = ledger.energy_J[ledger.kind == "in"].sum()
    bond = dict(b.coupling.itertuples(index=False))["generator.terminal <-> pmic.terminal"]
    assert result.metrics["harvested_electrical_J"] > 1e-4  # it harvests
    assert inflow == pytest.approx(result.metrics["harvested_electrical_J"] - bond, rel=1e-9)
    electrical = b.terms[b.terms.component.isin(["pmic", "storage", "node"])]
    for kind in ("loss", "delivered"):
        expected = electrical.energy_J[electrical.kind == kind].sum()
        assert ledger.energy_J[ledger.kind == kind].sum() == pytest.approx(expected, rel=1e-12)
    assert not {"wheel", "pendulum"} & set(ledger.component)  # nothing mechanical
    residual = ledger.energy_J[ledger.kind == "residual"].iloc[0]
    assert abs(residual) < 1e-4 * inflow


def test_a_budget_names_each_accuracy_cause_once_with_its_phases():
    rating = "storage: charged to 2.6 V, above its rated 2.5 V"
    estimates = ["estimated error 2.1 %", "", "estimated error 3.4 %"]
    table = pd.DataFrame(
        {
            "phase": [0, 1, 2],
            "profile": ["wltc", "park:60", "wltc"],
            "accuracy": ["warn", "warn", "warn"],
            "residual_status": ["ok", "ok", "ok"],
            "relative_residual": [1e-5, -3e-4, None],
            "accuracy_residual": ["", "", ""],
            "accuracy_step": estimates,
            "accuracy_rating": ["", rating, ""],
            "error_estimate": [0.021, 1e-5, -0.034],
        }
    )
    accuracy = budget_accuracy(table)
    assert accuracy["status"] == "warn" and accuracy["relative_residual"] == -3e-4
    # the estimates differ phase by phase: one line, the largest's (phase 2's)
    assert accuracy["causes"] == [
        {"check": "step", "message": "phases 0, 2, the largest in phase 2: estimated error 3.4 %"},
        {"check": "rating", "message": f"phase 1 (park:60): {rating}"},
    ]
    texts = [text for _, text in accuracy_lines(accuracy)]
    assert texts[1].startswith("Energy ledger: closes: largest relative residual of a phase")


def test_an_estimate_that_is_not_reliable_is_the_budgets_worst():
    """A phase whose estimate is not reliable (nan) outranks one whose estimate exceeds the
    tolerance by a number: its message is the one line, on stderr and in the Steps line."""
    from cosim.commands.budget import estimate_line

    table = pd.DataFrame(
        {
            "phase": [0, 1, 2],
            "profile": ["wltc", "park:60", "wltc"],
            "macro_step_s": [1e-3, 1.0, 1e-3],
            "accuracy": ["warn", "ok", "warn"],
            "residual_status": ["ok"] * 3,
            "relative_residual": [1e-5] * 3,
            "accuracy_residual": [""] * 3,
            "accuracy_step": ["estimated error 3.4 %", "", "error estimate NOT RELIABLE"],
            "accuracy_rating": [""] * 3,
            "error_estimate": [-0.034, 1e-6, float("nan")],
            "error_estimate_figure": [
                "harvested_electrical_J",
                "rectifier.E_port_dc_J",
                "generator.E_loss_copper_J",
            ],
            "error_tolerance": [0.01] * 3,
        }
    )
    assert budget_accuracy(table)["causes"] == [
        {
            "check": "step",
            "message": "phases 0, 2, the largest in phase 2: error estimate NOT RELIABLE",
        }
    ]
    assert estimate_line(table) == (
        "Steps: 0.001, 1 s; error estimate NOT RELIABLE in phase 2 (first: "
        "generator.E_loss_copper_J; tolerance 0.01; phases.csv: error_estimate)."
    )


def test_with_a_tolerance_every_phase_chooses_its_step_from_the_same_start(sequence):
    """From 4 ms, each drive refines until its estimate is within 0.2 %; each phase's runs
    start from the previous phase's end, so the budget is the same, to the bit, as the one
    run at the steps chosen."""
    _, _, profile, _ = sequence
    sc = scenario.load(CHAIN)
    sc.components["node"]["parameters"] = {"frame_phase_s": 3.0, "frame_interval_s": 46.0}
    phases = parse_phases([str(profile), "park:40"], repeat=2)
    table = run_budget(sc, phases, park_step_s=0.5, step_s=4e-3, tolerance=2e-3).phases
    assert (table.error_estimate.abs() <= 2e-3).all() and (table.error_tolerance == 2e-3).all()
    drives = table[table.kind == "drive"]
    assert (drives.macro_step_s < 4e-3).all() and drives.macro_step_s.nunique() == 1
    step = float(drives.macro_step_s.iloc[0])
    again = run_budget(sc, phases, park_step_s=0.5, step_s=step).phases
    for column in ("harvested_electrical_J", "storage_final_voltage_V", "tpms_frames_sent"):
        assert list(again[column].fillna(0)) == list(table[column].fillna(0))


def test_a_day_of_phases_above_the_tolerance_prints_one_warning_line(capsys):
    """24 drives whose estimates exceed the tolerance (a simulated day of WLTC printed the
    old step check 24 times): one line, naming the phases and the largest estimate."""
    from types import SimpleNamespace

    from cosim.commands.budget import check_phases

    n = 48
    drives = [k % 2 == 0 for k in range(n)]
    table = pd.DataFrame(
        {
            "phase": range(n),
            "profile": ["wltc_class3b" if d else "park:1800" for d in drives],
            "accuracy": ["warn" if d else "ok" for d in drives],
            "residual_status": ["ok"] * n,
            "relative_residual": [1e-5] * n,
            "accuracy_residual": [""] * n,
            "accuracy_step": [
                f"estimated error {0.02 + k * 1e-4:.4f}" if d else "" for k, d in enumerate(drives)
            ],
            "accuracy_rating": [""] * n,
            "error_estimate": [0.02 + k * 1e-4 if d else 1e-6 for k, d in enumerate(drives)],
        }
    )
    check_phases(table, SimpleNamespace(accept_inaccurate=False))
    lines = capsys.readouterr().err.strip().splitlines()
    phases = ", ".join(str(k) for k in range(0, n, 2))
    assert lines == [
        f"tpms-cosim: WARNING: budget phases {phases}, the largest in phase 46: "
        "estimated error 0.0246"
    ]


def test_a_budget_says_each_accuracy_line_once_however_many_phases_warn(tmp_path, capsys):
    """The WLTC chain (double pendulum) slowing from 12 km/h, three times with parking, at
    2 ms: each drive's estimate, checked at 1 ms, is not reliable (its copper loss at 4, 2,
    1 ms does not converge); the budget says so in one warning on stderr and, on stdout, in
    one line of each kind, not one per phase; the phases' rows name the figure."""
    profile = tmp_path / "slow.csv"
    profile.write_text("time_s,speed_kmh\n0,0\n3,12\n6,12\n12,0\n")
    out = tmp_path / "out"
    args = ["budget", "scenarios/wltc_budget.toml", "--profile", str(profile)]
    args += ["--profile", "park:20", "--repeat", "3", "--step", "0.002", "--park-step", "0.5"]
    assert main([*args, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    warnings = [line for line in captured.err.splitlines() if "WARNING" in line]
    assert len(warnings) == 1 and "budget phases 0, 2, 4, " in warnings[0]
    assert "error estimate NOT RELIABLE: " in warnings[0]
    heads = ("Steps:", "Accuracy:", "Energy ledger:", "Step-doubling error estimate:")
    lines = [line for line in captured.out.splitlines() if line.startswith(heads)]
    assert [line.split(":")[0] for line in lines] == [h.rstrip(":") for h in heads]
    assert "error estimate NOT RELIABLE in phases 0, 2, 4 " in lines[0]
    table = pd.read_csv(out / "phases.csv")
    drives = table[table.kind == "drive"]
    assert drives.error_estimate.isna().all() and drives.error_estimate_figure.notna().all()
    assert (table[table.kind == "park"].error_estimate.abs() < 1e-2).all()


def test_a_budget_whose_phase_cannot_meet_the_tolerance_asked_for_exits_4(sequence, capsys):
    """The 6 s hop from 40 ms: its harvest at 80, 40, 20 ms converges at order 0.26, and its
    drive energy at 40, 20, 10 ms oscillates, so the drive's step cannot be chosen; the
    budget writes its phases and exits 4, naming the phase.  Without --tolerance, at the
    step it stopped at: a warning, exit 0."""
    _, _, profile, folder = sequence
    args = ["budget", CHAIN, "--profile", str(profile), "--profile", "park:20"]
    args += ["--step", "0.04", "--park-step", "0.5"]
    out = folder / "unmet"
    assert main([*args, "--tolerance", "0.01", "--out", str(out)]) == 4
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (
        "tpms-cosim: budget does NOT meet the tolerance 0.01 asked for: the error estimate of "
        "phase 0 exceeds it or is not reliable (phases.csv: error_estimate) (results "
        "written; exit 4)"
    )
    table = pd.read_csv(out / "phases.csv")
    assert np.isnan(table.error_estimate[0]) and table.error_estimate[1] <= 0.01
    # without --tolerance, the step it stopped at warns the same and exits 0
    args[-3] = "0.02"
    assert main([*args, "--out", str(folder / "no_tolerance")]) == 0
    err = capsys.readouterr().err
    assert "error estimate NOT RELIABLE" in err and "exit 4" not in err


@pytest.mark.parametrize("bad", ["park:", "park:-3", "park:abc"])
def test_bad_parking_is_a_user_error(bad):
    with pytest.raises(ConfigError, match="park:SECONDS"):
        parse_phases([bad])


def test_set_and_step_reach_every_phase(sequence):
    """--set applies in drives and parks (the storage starts at the set voltage and a parked
    phase keeps it), --step sets the drives' macro step, parking keeps --park-step."""
    _, _, profile, folder = sequence
    out = folder / "cli_set"
    args = ["budget", CHAIN, "--profile", str(profile), "--profile", "park:20"]
    args += ["--set", "storage.initial_voltage_V=3.1", "--set", "wheel.rolling_radius_m=0.3"]
    assert main([*args, "--step", "5e-4", "--park-step", "2", "--out", str(out)]) == 0
    phases = pd.read_csv(out / "phases.csv")
    assert list(phases.macro_step_s) == [5e-4, 2.0]
    verdict = json.loads((out / "budget.json").read_text())
    assert verdict["storage_voltage_start_V"] == pytest.approx(3.1, abs=1e-3)


def test_set_of_an_unknown_component_is_a_user_error(sequence, capsys):
    _, _, profile, folder = sequence
    args = ["budget", CHAIN, "--profile", str(profile), "--set", "nothere.x=1"]
    assert main([*args, "--out", str(folder / "cli_bad")]) == 2
    assert "--set nothere.x: unknown component 'nothere'" in capsys.readouterr().err
    assert not (folder / "cli_bad").exists()
