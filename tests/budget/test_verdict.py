"""The verdict at the top of the reports, against hand-computed cases, and the accuracy
lines: a step-check warning is not the energy ledger's."""

from __future__ import annotations

from types import SimpleNamespace

import pandas as pd
import pytest

from cosim.accuracy import assess
from cosim.budget.compare import key_figures_table
from cosim.budget.html import _accuracy
from cosim.budget.verdict import accuracy_lines, node_verdict, survival_sentence, sweep_verdict
from cosim.error_estimate import ErrorEstimate

# a PMIC (load switch opens below 2.2 V) in front of a node (brown-out 1.9 V), 0.22 F store
PARAMETERS = [
    ("pmic", "undervoltage_V", 2.2),
    ("pmic", "undervoltage_hysteresis_V", 0.3),
    ("storage", "capacitance_F", 0.22),
    ("node", "brownout_voltage_V", 1.9),
]


def metrics(surplus_J, brownout_s=0.0, hours=1.0, final_V=2.4):
    """An hour's run: the node drew 36 mJ (10 µW); the storage gained ``surplus_J``."""
    duration = hours * 3600.0
    return {
        "tpms_frames_due": 60,
        "tpms_frames_sent": 60 if brownout_s == 0 else 41,
        "tpms_brownout_s": brownout_s,
        "energy_surplus_J": surplus_J,
        "energy_surplus_per_hour_J": surplus_J / hours,
        "energy_surplus_per_km_J": surplus_J / 50.0,
        "break_even_storage_input_power_W": 0.036 / duration,
        "mean_storage_input_power_W": (0.036 + surplus_J) / duration,
        "storage_final_voltage_V": final_V,
    }


def test_a_deficit_is_not_autonomous_and_the_time_to_the_pmic_cut_off_is_the_closed_form():
    verdict = node_verdict(metrics(-0.018), PARAMETERS)
    # E above the PMIC's 2.2 V (the higher cut-off): C (V^2 - Vc^2) / 2 = 0.11 * (5.76 - 4.84)
    usable = 0.5 * 0.22 * (2.4**2 - 2.2**2)
    assert verdict.autonomous is False
    assert verdict.time_to_brownout_s == pytest.approx(usable / (0.018 / 3600.0), rel=1e-12)
    text = "\n".join(verdict.lines)
    assert verdict.lines[0].startswith("Node energy-autonomous: NO.")
    assert "5 µW into storage against 10 µW needed (50%)" in text  # (36 - 18) mJ / h
    assert "60 of 60 due" in text
    assert "-18 mJ per hour" in text and "-360 µJ per km" in text
    assert "5.62 h" in text and "2.2 V" in text  # 0.1012 J / 18 mJ/h = 5.62 h
    assert "extrapolated from the mean of the 60 min simulated" in text


def test_a_surplus_without_brown_out_is_autonomous_and_has_no_time_to_brown_out():
    verdict = node_verdict(metrics(0.009), PARAMETERS)
    assert verdict.autonomous is True
    assert verdict.time_to_brownout_s is None
    assert verdict.lines[0].startswith("Node energy-autonomous: YES.")
    assert "12.5 µW into storage against 10 µW needed (125%)" in verdict.lines[0]
    # a YES rests on a harvest the bench does not validate: the banner says so
    assert "not validated against the device" in verdict.lines[-1]


def test_a_brown_out_is_not_autonomous_even_with_a_surplus():
    verdict = node_verdict(metrics(0.009, brownout_s=120.0), PARAMETERS)
    assert verdict.autonomous is False
    assert verdict.time_to_brownout_s == 0.0
    assert "41 of 60 due" in "\n".join(verdict.lines)
    # what the node drew while unpowered part of the time is not what it needs
    assert "10 µW the node and the storage's losses drew (less than" in verdict.lines[0]


def test_without_a_node_there_is_no_verdict():
    assert node_verdict({"harvested_electrical_J": 1e-3}).autonomous is None


def test_the_share_of_uncertainty_points_that_survive():
    outcomes = pd.DataFrame(
        {"tpms_brownout_s": [0.0, 0.0, 5.0, 0.0], "energy_surplus_per_km_J": [1.0, -1.0, 1.0, 0.0]}
    )
    assert "autonomous at 50% of the 4 points" in survival_sentence(outcomes)


def closed_balance():
    terms = pd.DataFrame({"energy_J": [1.0]})
    return SimpleNamespace(relative_residual=2e-5, residual_J=2e-5, terms=terms)


STEP = {
    "component": "pendulum",
    "what": "fastest mode",
    "period_s": 3e-3,
    "integration_step_s": 5e-4,
    "steps_per_period": 6.0,
    "remedy": "--set pendulum.max_substep_s=0.00015",
}
HARVEST = {"value": 1e-3, "coarse": 0.97e-3, "error": -3e-5, "relative": -0.03}
ESTIMATE = ErrorEstimate(1e-3, 2e-3, 1, 1e-2, {"harvested_electrical_J": HARVEST})


def test_an_unresolved_mode_alone_is_a_figure_not_a_warning():
    accuracy = assess(closed_balance(), 5e-4, [STEP]).as_dict()
    assert accuracy["status"] == "ok" and accuracy["step_checks"] == [STEP]


def test_an_error_estimate_warning_is_not_reported_as_the_ledger_not_closing():
    accuracy = assess(closed_balance(), 5e-4, [STEP], estimate=ESTIMATE).as_dict()
    assert accuracy["status"] == "warn" and accuracy["residual_status"] == "ok"
    page = "".join(_accuracy(accuracy))
    assert "does not close" not in page
    assert "Energy ledger: closes" in page
    assert "WARNING from the step-doubling error estimate" in page
    assert (
        "Step-doubling error estimate: estimated error of harvested_electrical_J (0.001) "
        "-3.00% at the 0.001 s step (step doubling against 0.002 s, order 1), 3x the "
        "tolerance 0.01" in page
    )


def test_an_estimate_within_the_tolerance_does_not_warn():
    within = ErrorEstimate(1e-3, 2e-3, 1, 0.05, {"harvested_electrical_J": HARVEST})
    assert assess(closed_balance(), 1e-3, estimate=within).status == "ok"


def test_a_residual_warning_names_the_ledger_and_the_estimate_has_its_own_line():
    balance = SimpleNamespace(relative_residual=0.01, residual_J=0.01, terms=None)
    lines = accuracy_lines(assess(balance, 1e-3, [STEP], estimate=ESTIMATE).as_dict())
    texts = [text for _, text in lines]
    assert texts[0] == (
        "Accuracy: WARNING from the energy ledger residual and the step-doubling error estimate."
    )
    assert texts[1].startswith("Energy ledger: WARNING: does not close well: relative residual")
    assert [t.split(":")[0] for t in texts[2:]] == [
        "Energy ledger residual",
        "Step-doubling error estimate",
    ]


def summary(name, accuracy):
    """A run's summary.json, as the comparison reads it: a node alive on a surplus."""
    run = {
        "folder": f"/runs/{name}",
        "scenario": name,
        "metrics": metrics(0.009),
        "energy_balance": {"input_J": 1.0, "relative_residual": 1e-5},
        "parameters": [{"component": c, "parameter": p, "value": v} for c, p, v in PARAMETERS],
    }
    return run | ({"accuracy": accuracy} if accuracy is not None else {})


def test_the_comparison_keeps_each_runs_accuracy_and_names_its_cause():
    inaccurate = SimpleNamespace(relative_residual=0.08, residual_J=0.08, terms=None)
    runs = [
        summary("fine", assess(closed_balance(), 5e-4).as_dict()),
        summary("coarse", assess(closed_balance(), 5e-4, [STEP], estimate=ESTIMATE).as_dict()),
        summary("broken", assess(inaccurate, 1e-3).as_dict()),
        summary("old", None),  # written before summaries kept the accuracy
    ]
    table = key_figures_table(runs)
    row = table[table.index("<td>accuracy (its own checks)</td>") :].split("</tr>")[0]
    cells = [c.split("</td>")[0] for c in row.split('<td class="num">')[1:]]
    assert cells == [
        "ok",
        "WARNING: step-doubling error estimate",
        "INACCURATE: energy ledger residual",
        "n/a (not recorded)",
    ]
    assert "<td>node energy-autonomous</td><td></td>" + '<td class="num">YES</td>' * 4 in table


def test_a_sweep_counts_the_accurate_points_where_the_node_lives():
    table = pd.DataFrame(
        {
            "storage.capacitance_F": [0.1, 0.2, 0.5, 1.0],
            "tpms_brownout_s": [30.0, 0.0, 0.0, 0.0],
            "energy_surplus_J": [-2e-3, 1e-3, 3e-3, 9.0],  # the last point: inaccurate
            "accuracy": ["ok", "warn", "ok", "fail"],
            "status": ["ok", "ok", "ok", "inaccurate"],
        }
    )
    verdict = sweep_verdict(table, ["storage.capacitance_F"])
    assert verdict.autonomous is None  # mixed
    assert verdict.lines[0] == "Node energy-autonomous at 2 of the 3 accurate points (67%)."
    # the inaccurate point's larger surplus is not the best one
    assert verdict.lines[1] == (
        "Largest change of the stored energy: 3 mJ, at storage.capacitance_F = 0.5."
    )
    assert "1 point(s) INACCURATE" in verdict.lines[2]
    assert verdict.lines[3] == "Accuracy: WARNING at 1 of the accurate points (their own checks)."
    alive = sweep_verdict(table.iloc[1:3], ["storage.capacitance_F"])
    assert alive.autonomous is True and len(alive.lines) == 3
