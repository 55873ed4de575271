"""The uncertainty sampler: Latin-hypercube strata, a linear toy's known variance and variance
shares, provenance tags, and a scenario study equal to single runs point by point."""

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from conftest import short_toml

from cosim import scenario as scenarios
from cosim.block import Block, param
from cosim.cli import main
from cosim.errors import ConfigError
from cosim.provenance import Source, ds, est
from cosim.run import run
from cosim.uncertainty import (
    UncertainParameter,
    estimated_parameters,
    latin_hypercube,
    parse_ranges,
    scenario_study,
    study,
)

pytestmark = pytest.mark.slow  # sampled studies, many runs each

A = UncertainParameter("toy.a", 1.0, 3.0, "1", "toy")
B = UncertainParameter("toy.b", -2.0, 2.0, "1", "toy")


def linear_toy(points):
    return [{"y": 3.0 * p["toy.a"] + 1.0 * p["toy.b"]} for p in points]


def test_latin_hypercube_puts_one_point_in_each_stratum():
    n = 50
    samples = latin_hypercube([A, B], n, seed=7)
    for par in (A, B):
        strata = np.floor((samples[par.key] - par.low) / (par.high - par.low) * n).astype(int)
        assert sorted(strata) == list(range(n))


def test_same_seed_same_points_other_seed_other_points():
    first, again = latin_hypercube([A, B], 20, 3), latin_hypercube([A, B], 20, 3)
    assert first.equals(again)
    assert not first.equals(latin_hypercube([A, B], 20, 4))


def test_linear_toy_recovers_its_variance_and_shares():
    """y = 3a + b, a ~ U(1, 3), b ~ U(-2, 2): var y = 9 * 4/12 + 16/12 = 13/3; S1 = 9/13, 4/13."""
    result = study([A, B], 4000, seed=1, evaluate=linear_toy, outcomes=("y",))
    y = result.outcomes["y"]
    assert y.mean() == pytest.approx(6.0, abs=1e-3)  # LHS: the mean is almost exact
    assert y.var() == pytest.approx(13 / 3, rel=0.02)
    table = result.influence("y")
    assert list(table.index) == ["toy.a", "toy.b"]  # sorted by influence
    np.testing.assert_allclose(table["first_order_index"], [9 / 13, 4 / 13], atol=0.04)
    assert (table["rank_correlation"] > 0).all()
    dist = result.distribution().loc["y"]
    # y's 5 % and 95 % quantiles from its exact distribution (a uniform convolution), by sampling
    exact = np.quantile(
        3 * np.random.default_rng(0).uniform(1, 3, 10**6)
        + np.random.default_rng(1).uniform(-2, 2, 10**6),
        [0.05, 0.95],
    )
    np.testing.assert_allclose([dist["p5"], dist["p95"]], exact, atol=0.05)


def test_a_decade_wide_range_is_sampled_log_uniformly():
    leak = UncertainParameter("cap.leak_A", 1e-6, 1e-4, "A", "estimate")
    samples = latin_hypercube([leak], 1000, seed=2)["cap.leak_A"]
    assert leak.log_uniform and not A.log_uniform
    assert np.median(samples) == pytest.approx(1e-5, rel=0.02)  # the geometric midpoint
    assert samples.min() >= 1e-6 and samples.max() <= 1e-4


def test_a_constant_outcome_has_no_influence_and_json_has_no_nan():
    from cosim.uncertainty import summary, text_table

    result = study([A, B], 30, 0, lambda pts: [{"y": 1.0} for _ in pts], outcomes=("y",))
    assert result.influence("y")["rank_correlation"].isna().all()
    text = json.dumps(summary(result), allow_nan=False)
    assert '"rank_correlation": null' in text
    table = text_table(result)
    assert "the same at every point" in table and "nan" not in table


class Tagged(Block):
    variables = (
        param("leak_A", 2e-6, "A", "leakage", source=est(1e-6, 7e-6, "3-7 uA in datasheets")),
        param("capacitance_F", 0.22, "F", "capacitance", source=ds("Doc X, table 1")),
        param("untagged", 1.0, "1", "no source"),
    )


def test_estimated_parameters_are_the_est_tagged_defaults():
    system = SimpleNamespace(components={"cap": Tagged("cap")})
    found = estimated_parameters(system)
    assert [(p.key, p.low, p.high, p.unit) for p in found] == [("cap.leak_A", 1e-6, 7e-6, "A")]
    given = SimpleNamespace(components={"cap": {"parameters": {"leak_A": 3e-6}}})
    assert estimated_parameters(system, given) == []  # the scenario's value is not the estimate


def test_sources_are_checked():
    with pytest.raises(ValueError, match="EST source needs a finite range"):
        Source("EST", "why", 2.0, 1.0)
    with pytest.raises(ValueError, match="has no range"):
        Source("DS", "doc", 1.0, 2.0)
    with pytest.raises(ValueError, match="expected one of"):
        Source("GUESS", "why")
    assert est(1e-6, 7e-6, "why").label("A") == "EST 1e-06..7e-06 A: why"


@pytest.mark.parametrize(
    "text", ["load.r", "load.r=1", "load.r=2:1", "r=1:2", "load.r=a:b", "load.r=1:inf"]
)
def test_bad_ranges_are_config_errors(text):
    with pytest.raises(ConfigError, match="--range"):
        parse_ranges([text])


def test_scenario_study_points_equal_single_runs(tmp_path):
    """Each point of a batched study has the metrics of a single run with its values."""
    sc = dataclasses.replace(scenarios.load(None), duration_s=0.5)  # the built-in default
    result, accuracies = scenario_study(sc, 3, seed=5, ranges=["load.resistance_ohm=20:200"])
    assert len(accuracies) == 3 and all(a.status == "ok" for a in accuracies)
    for (_, point), (_, outcome) in zip(result.samples.iterrows(), result.outcomes.iterrows()):
        single = run(sc, {"load.resistance_ohm": point["load.resistance_ohm"]})
        assert outcome["harvested_electrical_J"] == pytest.approx(
            single.metrics["harvested_electrical_J"], rel=1e-9
        )


def run_cli(*args):
    return main(["run", *map(str, args)])


def test_run_uncertainty_writes_the_study(tmp_path):
    out = tmp_path / "study"
    code = run_cli(
        short_toml(tmp_path, 0.3),
        "--out",
        out,
        "--uncertainty",
        "4",
        "--range",
        "load.resistance_ohm=20:200",
    )
    assert code == 0
    summary = json.loads((out / "uncertainty.json").read_text())
    assert summary["samples"] == 4 and summary["parameters"][0]["key"] == "load.resistance_ohm"
    table = (out / "uncertainty.csv").read_text().splitlines()
    assert len(table) == 5 and "harvested_electrical_J" in table[0]


def test_run_range_without_uncertainty_is_an_error(tmp_path):
    out = tmp_path / "x"
    assert run_cli(short_toml(tmp_path), "--out", out, "--range", "load.resistance_ohm=1:2") == 2
    assert not out.exists()


def test_budget_swings_are_the_terms_of_runs_at_the_range_ends():
    """Each listed swing is the ledger term of a single run at that end of the range, and only
    terms that move by more than 10 % are listed."""
    from cosim.uncertainty import CARRY_SHARE, _terms, budget_swings

    sc = dataclasses.replace(scenarios.load(None), duration_s=0.5)
    nominal = run(sc)
    load = UncertainParameter("load.resistance_ohm", 20.0, 200.0, "Ohm", "test")
    fixed_l = UncertainParameter("generator.inductance_H", 2.3e-3, 2.5e-3, "H", "test")
    table = budget_swings(sc, [load, fixed_l], nominal)
    assert set(table.parameter) == {"load.resistance_ohm"}  # +-4 % of L moves no term by 10 %
    ends = [_terms(run(sc, {"load.resistance_ohm": r}).balance) for r in (20.0, 200.0)]
    for row in table.itertuples():
        assert row.at_low_J == pytest.approx(ends[0][row.term], rel=1e-9)
        assert row.at_high_J == pytest.approx(ends[1][row.term], rel=1e-9)
        assert row.relative_swing > CARRY_SHARE
    assert "load.delivered_load" in set(table.term)


def test_survival_is_the_share_of_points_that_lived():
    def node(points):  # browns out when the drain exceeds 2 (a threshold on a known sample)
        return [
            {
                "tpms_brownout_s": max(0.0, p["toy.a"] - 2.0),
                "tpms_frames_sent_fraction": 1.0 if p["toy.a"] <= 2.5 else 0.5,
            }
            for p in points
        ]

    result = study([A], 40, seed=2, evaluate=node)
    a = result.samples["toy.a"]
    assert result.survival() == {
        "never_browned_out": pytest.approx(float((a <= 2.0).mean())),
        "all_frames_sent": pytest.approx(float((a <= 2.5).mean())),
    }
    assert 0.4 < result.survival()["never_browned_out"] < 0.6  # half the range, stratified


def test_run_report_lists_the_estimates_that_carry_a_term(tmp_path):
    """report.html of ``run --uncertainty`` has the study's bands and, in the parameter
    table, the budget terms an estimate moves by more than 10 % (here the load's)."""
    out = tmp_path / "study"
    args = [short_toml(tmp_path, 0.3), "--out", out, "--uncertainty", "4"]
    assert run_cli(*args, "--range", "load.resistance_ohm=20:200") == 0
    page = (out / "report.html").read_text()
    assert "<h2>Uncertainty</h2>" in page and "carries &gt; 10% of" in page
    swings = json.loads((out / "uncertainty.json").read_text())[
        "carrying_over_10_percent_of_a_term"
    ]
    carried = [s["term"] for s in swings if s["parameter"] == "load.resistance_ohm"]
    assert "load.delivered_load" in carried
    row = next(r for r in page.split("<tr>") if "<td>load</td><td>resistance_ohm</td>" in r)
    assert all(term in row for term in carried)  # the parameter's row names every term


BUDGET_CHAIN = "scenarios/chain_bridge_supercap_tpms.toml"


def test_budget_uncertainty_points_equal_single_budgets(tmp_path):
    """Each point of ``budget --uncertainty`` is the budget run alone with its values."""
    from cosim.budget.chain import parse_phases, run_budget

    hop = tmp_path / "hop.csv"
    hop.write_text("time_s,speed_kmh\n0,0\n2,40\n5,40\n6,0\n")
    out = tmp_path / "budget"
    sleep = "node.sleep_current_A"
    args = ["budget", BUDGET_CHAIN, "--profile", hop, "--profile", "park:40", "--out", out]
    assert main([*map(str, args), "--uncertainty", "3", "--range", f"{sleep}=1e-7:1e-5"]) == 0
    table = pd.read_csv(out / "uncertainty.csv", index_col="point")
    assert len(table) == 3 and (out / "budget.json").exists()
    sc = scenarios.load(BUDGET_CHAIN)
    for _, point in table.iterrows():
        budget = run_budget(
            sc, parse_phases([str(hop), "park:40"]), overrides={sleep: point[sleep]}
        )
        phases, series = budget.phases, budget.series
        assert point["storage_voltage_end_V"] == pytest.approx(
            series["storage.voltage_V"].iloc[-1], rel=1e-12
        )
        assert point["energy_surplus_J"] == pytest.approx(phases.energy_surplus_J.sum(), rel=1e-12)
    alive = ((table.tpms_brownout_s == 0) & (table.energy_surplus_J >= 0)).mean()
    banner = (out / "report.html").read_text().split('id="verdict"')[1].split("</div>")[0]
    assert f"energy-autonomous at {alive:.0%} of the 3 points" in banner
    spread = table["storage_voltage_end_V"]
    assert spread.max() - spread.min() > 1e-4  # 1e-7..1e-5 A over 46 s on 0.22 F: ~2 mV
    summary = json.loads((out / "uncertainty.json").read_text())
    assert summary["survival"]["never_browned_out"] == 1.0


def test_budget_uncertainty_needs_two_points(tmp_path):
    out = tmp_path / "b"
    args = ["budget", BUDGET_CHAIN, "--profile", "park:10", "--out", str(out)]
    assert main([*args, "--uncertainty", "1"]) == 2
    assert not out.exists()


def test_nothing_to_sample_is_refused_before_the_run(tmp_path, capsys):
    out = tmp_path / "none"
    assert main(["run", "--out", str(out), "--uncertainty", "4"]) == 2  # the default: no EST
    assert "--range" in capsys.readouterr().err and not out.exists()


def test_a_report_without_a_study_says_how_to_find_the_carrying_estimates(tmp_path):
    out = tmp_path / "plain"
    chain = "scenarios/chain_active_supercap_tpms.toml"
    assert main(["run", chain, "--duration", "0.2", "--out", str(out)]) == 0
    page = (out / "report.html").read_text()
    assert "--uncertainty N samples them" in page and "<h2>Uncertainty</h2>" not in page
