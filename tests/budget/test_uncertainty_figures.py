"""The ranks of an uncertainty study against closed forms (a monotone input's rank correlation
and rank regression are 1, an input that moves nothing gets 0 however the sample correlates
it), the 95 % null threshold against a Monte Carlo, and the report's figures and notes."""

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from cosim.budget.html import study_parts
from cosim.budget.uncertainty_figures import band_sentences, distinct
from cosim.uncertainty import (
    UncertainParameter,
    UncertaintyResult,
    correlated_inputs,
    influence,
    is_constant,
    moves_alone,
    null_threshold,
    rank_regression,
    ranking_note,
)

A, B, C = (UncertainParameter(f"toy.{k}", 0.0, 1.0, "1", "toy") for k in "abc")


def sample(n=200, seed=0):
    """a and c independent; b correlated with both (rho about 0.82 with a + c), moving nothing."""
    rng = np.random.default_rng(seed)
    a, c = rng.uniform(size=n), rng.uniform(size=n)
    b = (a + c + rng.uniform(size=n)) / 3
    return pd.DataFrame({"toy.a": a, "toy.b": b, "toy.c": c})


def test_a_monotone_input_has_rank_correlation_and_rank_regression_one():
    x = sample()
    y = np.exp(5 * x["toy.a"])  # monotone in a alone: rank(y) == rank(a)
    table = influence(x, pd.Series(y), [A, B, C])
    assert table.index[0] == "toy.a"
    assert table.at["toy.a", "rank_correlation"] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(rank_regression(x, y.to_numpy()), [1.0, 0.0, 0.0], atol=1e-12)


def test_an_input_the_sample_correlates_with_the_drivers_does_not_rank_first():
    """y = a + c; b moves nothing but correlates with a + c.  Spearman ranks b first (the
    check can fail); the rank regression, which the table ranks by, does not."""
    x = sample()
    y = pd.Series(x["toy.a"] + x["toy.c"])
    table = influence(x, y, [A, B, C])
    spearman = table["rank_correlation"].abs()
    assert spearman.idxmax() == "toy.b"  # the trap is real
    assert table.index[0] != "toy.b" and table.index[-1] == "toy.b"
    assert abs(table.at["toy.b", "rank_regression"]) < 0.1  # 0 for a linear y; 0.02-0.06


def test_a_parameter_that_moves_nothing_alone_ranks_last_whatever_its_correlation():
    x = sample()
    y = pd.Series(x["toy.a"] + x["toy.c"])
    moves = pd.Series({"toy.a": True, "toy.b": False, "toy.c": True})
    table = influence(x.head(4), y.head(4), [A, B, C], moves)  # < k + 2: Spearman only
    assert table["rank_regression"].isna().all()
    assert table.index[-1] == "toy.b" and not table.at["toy.b", "moves_alone"]


def test_moves_alone_compares_the_range_ends_with_the_nominal_run():
    nominal = SimpleNamespace(metrics={"y": 2.0, "z": 1.0})
    ends = [SimpleNamespace(metrics=m) for m in ({"y": 1.0}, {"y": 3.0}, {"y": 2.0}, {"y": 2.0})]
    table = moves_alone([A, B], nominal, ends, ["y", "missing"])
    assert list(table.columns) == ["y"]
    assert table["y"].to_dict() == {"toy.a": True, "toy.b": False}


def test_the_null_threshold_is_the_95_percent_quantile_of_independent_ranks():
    n = 30
    rng = np.random.default_rng(1)
    rho = np.array(
        [stats.spearmanr(rng.uniform(size=n), rng.uniform(size=n))[0] for _ in range(4000)]
    )
    share = float((np.abs(rho) > null_threshold(n)).mean())
    assert null_threshold(n) == pytest.approx(1.96 / np.sqrt(29))
    assert 0.04 < share < 0.065  # 5 %, within the normal approximation and sampling noise


def test_the_ranking_note_names_the_rule_and_is_silent_with_enough_points():
    note = ranking_note(8, 12)
    assert "120" in note and "0.74" in note and "k + 2 = 14" in note
    assert "k + 2" not in ranking_note(20, 12)
    assert ranking_note(120, 12) == ""


def test_correlated_inputs_are_named_largest_first():
    x = sample()
    x["toy.d"] = x["toy.a"] ** 3  # the same ranks as a: rho exactly 1
    pairs = correlated_inputs(x)
    assert pairs[0][:2] == ("toy.d", "toy.a") and pairs[0][2] == pytest.approx(1.0)
    assert all(abs(rho) > 0.3 for *_, rho in pairs)
    assert not any({"toy.a", "toy.c"} == {p, q} for p, q, _ in pairs)  # independent: ~0


def test_round_off_is_constant_and_a_real_spread_is_not():
    assert is_constant([2.312848903580070e-07, 2.312848903580071e-07])  # a budget's 4.6e-16
    assert is_constant([0.0, 0.0]) and is_constant([1.0, np.nan])
    assert not is_constant([2.5, 2.5 * (1 + 1e-6)])


def toy_study(n=40):
    x = sample(n)
    y = x["toy.a"] ** 2 + 0.1 * x["toy.c"]
    outcomes = pd.DataFrame({"energy_surplus_J": y, "tpms_brownout_s": 0.0 * y})
    return UncertaintyResult(parameters=[A, B, C], samples=x, outcomes=outcomes, seed=0)


def test_the_nominal_run_outside_its_band_is_said_with_digits_that_tell_apart():
    study = toy_study()
    band = study.distribution().loc["energy_surplus_J"]
    outside = band_sentences(study, {"energy_surplus_J": band["p95"] * 1.0001})
    assert len(outside) == 1 and "above" in outside[0] and "nonlinearly" in outside[0]
    assert band_sentences(study, {"energy_surplus_J": band["p50"]}) == []
    assert distinct([2.5, 2.5004], "V") == ["2.5 V", "2.5004 V"]


def test_the_report_parts_draw_the_figures_and_leave_out_a_constant_outcome():
    study = toy_study(20)  # < 10 points per parameter
    text = "".join(study_parts(study, {"energy_surplus_J": 0.3}))
    assert text.count('data-figure="uncertainty_tornado"') == 1
    assert text.count('data-figure="uncertainty_histograms"') == 1
    assert "Too few points" in text and "time the node was unpowered" in text  # constant
    assert "toy.a and toy.b" in text or "toy.b and toy.a" in text  # correlated in the sample


@pytest.mark.parametrize("n", [40, 41, 42])
def test_s1_is_left_out_below_the_points_its_bootstrap_needs(n):
    """SALib's bootstrap draws half the points and divides by zero at 2 M of them (n = 40, 41)."""
    from cosim.uncertainty import RBD_MIN_POINTS

    x = sample(n)
    table = influence(x, pd.Series(x["toy.a"] + 0.1 * x["toy.c"]), [A, B, C])
    assert np.isfinite(table["first_order_index"]).all() == (n >= RBD_MIN_POINTS == 42)


CHAIN = "scenarios/chain_pmic_supercap_tpms.toml"
IMAGES_PROBE = """<!doctype html><html><body><iframe id="f" src="{src}" style="width:{w}px;
height:{h}px"></iframe><script>document.getElementById('f').addEventListener('load', function
() {{ var seen = {{}}; this.contentDocument.querySelectorAll('img[data-figure]').forEach(
function (i) {{ seen[i.dataset.figure] = [i.naturalWidth, i.getBoundingClientRect().width]; }});
document.body.setAttribute('data-probe', JSON.stringify(seen)); }});</script></body></html>"""


@pytest.mark.slow
def test_the_brownout_current_never_ranks_first_when_no_point_browned_out(tmp_path):
    """The issue's case: the node never browns out, so its brown-out current moves nothing;
    the sample correlates it with the sleep current.  It ranks last for every outcome, the
    report draws the study's figures, and Chromium shows them, and the page, within a 420 px
    screen."""
    import json

    from browser import chromium, measure

    from cosim.cli import main

    out = tmp_path / "study"
    ranges = ["node.sleep_current_A=5e-7:5e-6", "node.brownout_current_A=1.5e-7:5e-6"]
    args = ["run", CHAIN, "--duration", "1", "--uncertainty", "6", "--out", str(out)]
    assert main([*args, *(f"--range={r}" for r in ranges)]) == 0
    summary = json.loads((out / "uncertainty.json").read_text())
    assert summary["survival"]["never_browned_out"] == 1.0
    ranked = [
        list(o["influence"])
        for o in summary["outcomes"].values()
        if o["influence"]["node.sleep_current_A"]["rank_correlation"] is not None
    ]
    assert ranked and all(order[-1] == "node.brownout_current_A" for order in ranked)
    assert all(
        not o["influence"]["node.brownout_current_A"]["moves_alone"]
        for o in summary["outcomes"].values()
    )
    page = out / "report.html"
    assert "uncertainty_tornado" in page.read_text()
    chromium()
    for width in (1400, 420):
        seen = measure(page, width, 900, IMAGES_PROBE)
        for key in ("uncertainty_tornado", "uncertainty_histograms"):
            natural, shown = seen[key]
            assert natural > 0 and 0 < shown <= width, (key, seen)
        fits = measure(page, width, 900)  # the whole page, its study's notes and tables too
        assert fits["page_width"] <= width and not fits["wide"], fits


def test_the_sampler_decorrelates_its_columns_and_keeps_their_strata():
    """Iman-Conover's reordering: each column keeps its values (one per stratum); the largest
    rank correlation between 5 columns of 50 points falls from 0.29 on average (the plain
    Latin hypercube) to 0.07 (measured over 20 seeds: at most 0.14)."""
    from scipy.stats import qmc

    from cosim.uncertainty import decorrelated

    def largest(x):
        rho = pd.DataFrame(x).rank().corr().to_numpy()
        return np.abs(rho[np.triu_indices(x.shape[1], 1)]).max()

    for seed in range(5):
        plain = qmc.LatinHypercube(d=5, seed=np.random.default_rng(seed)).random(50)
        mixed = decorrelated(plain)
        np.testing.assert_array_equal(np.sort(mixed, axis=0), np.sort(plain, axis=0))
        assert largest(mixed) < 0.2 < largest(plain) or largest(mixed) < 0.5 * largest(plain)
    few = qmc.LatinHypercube(d=12, seed=np.random.default_rng(0)).random(8)
    assert decorrelated(few) is few  # 8 points cannot hold 12 uncorrelated columns
