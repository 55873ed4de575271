"""The error estimate of a run's own figures (step doubling) and the step chosen for a
tolerance: exact on closed-form convergence, checked against converged references on the
default chain, and the user errors of a bad tolerance."""

from __future__ import annotations

import dataclasses
import json
from types import SimpleNamespace

import pandas as pd
import pytest

from cosim import scenario
from cosim.cli import main
from cosim.error_estimate import NOT_RELIABLE, checked, estimate, figures, refine, with_estimate
from cosim.errors import ConfigError
from cosim.run import run

DEFAULT = "scenarios/thesis_transient.toml"
EXACT, C = 2.0e-3, 0.7  # a figure's converged value [J] and its error coefficient


def fake_run(step_s: float, order: int = 1, value: float | None = None) -> SimpleNamespace:
    """A run whose figures converge as F(h) = F* + C h^order exactly (or are ``value``)."""
    value = EXACT + C * step_s**order if value is None else value
    terms = pd.DataFrame(
        {"component": ["generator"], "kind": ["port"], "mechanism": ["terminal"]}
        | {"energy_J": [-value]}
    )
    return SimpleNamespace(
        macro_step_s=step_s,
        metrics={"harvested_electrical_J": value, "tpms_frames_sent": 7},
        balance=SimpleNamespace(terms=terms, sources_J=0.1),
        scenario=SimpleNamespace(duration_s=1.0),
    )


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("coarse_s", [2e-3, 2e-3 * 7 / 8])  # doubled, or an odd run's ceil(N/2)
def test_the_estimate_is_exact_on_convergence_of_its_order(order, coarse_s):
    fine = fake_run(1e-3, order)
    found = estimate(fine, fake_run(coarse_s, order), tolerance=1e-2, order=order)
    harvest = found.figures["harvested_electrical_J"]
    actual = C * 1e-3**order
    assert harvest["error"] == pytest.approx(actual, rel=1e-9)
    assert harvest["relative"] == pytest.approx(actual / fine.metrics["harvested_electrical_J"])
    # a ledger term is relative to the energy drawn on; the frames did not change
    term = found.figures["generator.E_port_terminal_J"]
    assert term["relative"] == pytest.approx(-actual / 0.1, rel=1e-9)
    assert found.figures["tpms_frames_sent"]["error"] == 0.0
    assert found.worst == ("harvested_electrical_J", harvest["relative"])


def recorded(runs, value=None, order=1):
    """A ``run_at`` that notes each step it is asked for."""

    def run_at(h):
        runs.append(h)
        return fake_run(h, order, None if value is None else value(h))

    return run_at


def test_refining_predicts_the_largest_step_within_the_tolerance_from_the_observed_order():
    """F* + C h: checked at h/2 (order 1 exactly), the error C h = 7e-4 J at 1 ms predicts
    1.03e-4 s for 0.9 of the 4 % tolerance on F*; the step is the next h / m below it,
    h / 10 (3.4 % high), estimated from its own pair at h / 5 and within the tolerance.
    Halving stopped at h / 16: h / 8 is 4.2 % high."""
    runs = []
    result, found = refine(recorded(runs), recorded(runs), 1e-3, 1.0, tolerance=4e-2)
    h = 1e-3 / 10
    assert result.macro_step_s == h and found.chosen and not found.exceeds
    assert runs == [1e-3, 2e-3, 5e-4, h, 2 * h]  # the candidate's pair, within: no check
    value = result.metrics["harvested_electrical_J"]
    assert harvest_of(found)["relative"] == pytest.approx(C * h / value, rel=1e-9)
    assert C * h / EXACT <= 0.9 * 4e-2 < C * (1e-3 / 9) / EXACT  # h / 9 is beyond the margin
    assert C * 1.25e-4 / (EXACT + C * 1.25e-4) > 4e-2  # the halving's h / 8
    assert found.tried_steps_s == sorted(set(runs), reverse=True)


def test_refining_keeps_a_step_whose_checked_estimate_meets_the_tolerance():
    """F* (1 + a h + b h^8), a coarse run outside the asymptotic range (WLTC at 1 ms): the
    pair (2, 1 ms) says +4.5 %, the check at 0.5 ms +0.53 %: 1 ms is kept, no halving."""
    a, b = 5.0, 0.04 / 2e-3**8
    runs = []
    run_at = recorded(runs, lambda h: EXACT * (1 + a * h + b * h**8))
    result, found = refine(run_at, run_at, 1e-3, 1.0, tolerance=1e-2)
    assert result.macro_step_s == 1e-3 and not found.exceeds and found.check_step_s == 5e-4
    assert runs == [1e-3, 2e-3, 5e-4]
    assert "Step: 0.001 s chosen for the tolerance 0.01 (runs at 0.002, 0.001, 0.0005 s)" in (
        found.line()
    )


def test_refining_predicts_from_the_observed_order_when_it_is_below_the_couplings():
    """F* (1 + c h^0.6), 10 % high at 1 ms (observed order 0.6, within the accepted half of
    order 1): the step predicted at 0.6 meets 2 % at once; predicted at order 1 it would have
    been 0.18 ms, 3.5 % high."""

    def value(h):
        return EXACT * (1 + 0.1 * (h / 1e-3) ** 0.6)

    runs = []
    result, found = refine(recorded(runs, value), recorded(runs, value), 1e-3, 1.0, 2e-2)
    h = result.macro_step_s
    assert runs[:3] == [1e-3, 2e-3, 5e-4] and runs[3] == h  # one prediction
    assert (value(h) - EXACT) / value(h) <= 2e-2 and not found.exceeds
    at_order_1 = 1e-3 * 0.9 * 2e-2 / 0.1  # 0.9 of 2 % of F*, from 10 % at 1 ms
    assert (value(at_order_1) - EXACT) / value(at_order_1) > 3e-2


def test_refining_stops_where_the_estimate_is_not_reliable_and_says_the_tolerance_is_unmet():
    """A harvest at 2, 1, 0.5, 0.25 ms that does not converge: no step can be predicted from
    it; halved once (the run at 0.5 ms is made: only its check at 0.25 ms is new), it still
    does not, and the run at 0.5 ms is returned, its estimate not reliable, saying so."""
    values = {2e-3: 0.95, 1e-3: 1.0, 5e-4: 0.98, 2.5e-4: 1.01}
    runs = []
    run_at = recorded(runs, lambda h: EXACT * values[h])
    result, found = refine(run_at, run_at, 1e-3, 1.0, tolerance=1e-2)
    assert runs == [1e-3, 2e-3, 5e-4, 2.5e-4] and result.macro_step_s == 5e-4
    assert found.exceeds and harvest_of(found)["basis"] == NOT_RELIABLE
    message = found.message()
    assert message.startswith(
        "the tolerance 0.01 asked for is NOT met: choosing the step stopped at 0.0005 s, its "
        "error estimate is not reliable (runs at 0.002, 0.001, 0.0005, 0.00025 s): error "
        "estimate NOT RELIABLE: harvested_electrical_J is "
    )
    assert "(NOT met; runs at 0.002, 0.001, 0.0005, 0.00025 s)" in found.line()


def test_a_tolerance_out_of_reach_is_refused_before_running_it():
    with pytest.raises(ConfigError, match=r"--tolerance 1e-09: .* more than the cap of 1e\+06"):
        refine(lambda h: fake_run(h, 1), lambda h: fake_run(h, 1), 1e-3, 1.0, 1e-9, max_steps=1e6)


# -- the check at half the step, when the estimate exceeds the tolerance ------------------
def harvest_of(found):
    return found.figures["harvested_electrical_J"]


def test_a_coarse_run_outside_the_asymptotic_range_is_checked_at_half_the_step():
    """F = F* (1 + a h + b h^8): at 2 ms the h^8 term dominates (+4 %, a burst the coarse
    run gets wrong), so the pair (2 ms, 1 ms) puts the error at +4.5 % where it is +0.52 %;
    the run at 0.5 ms shows the faster convergence (observed order above 1), and the pair
    (1, 0.5 ms) gives +0.53 %, within 1 %: no warning, as on WLTC at 1 ms."""
    a, b = 5.0, 0.04 / 2e-3**8

    def value(h):
        return EXACT * (1 + a * h + b * h**8)

    runs = []

    def run_at(h):
        runs.append(h)
        return fake_run(h, value=value(h))

    found = with_estimate(fake_run(1e-3, value=value(1e-3)), run_at, tolerance=1e-2)
    assert runs == [2e-3, 5e-4] and found.check_step_s == 5e-4
    harvest, actual = harvest_of(found), a * 1e-3 + b * 1e-3**8
    assert harvest["basis"] == "runs at h and h/2" and harvest["observed_order"] > 2
    assert harvest["relative"] == pytest.approx(2 * (value(1e-3) - value(5e-4)) / value(1e-3))
    assert 0.9 < harvest["relative"] / actual < 1.1 and not found.exceeds
    unchecked = estimate(fake_run(1e-3, value=value(1e-3)), run_at(2e-3))
    assert harvest_of(unchecked)["relative"] > 0.04 and unchecked.exceeds  # the old warning
    assert "checked against 0.002 s" in found.line()


def test_an_estimate_within_the_tolerance_makes_no_third_run():
    runs = []

    def run_at(h):
        runs.append(h)
        return fake_run(h)

    found = with_estimate(fake_run(1e-3), run_at, tolerance=0.5)  # C h / F = 35 %
    assert runs == [2e-3] and found.check_step_s is None and not found.exceeds


def test_a_system_that_refuses_half_the_step_keeps_the_unchecked_estimate_and_says_why():
    """The bench drive steps its speed loop on a 1 ms grid: the check at h/2 is refused
    before running, so the (2h, h) estimate stands, exact for F* + C h, and says so."""

    def run_at(h):
        if h < 1e-3:
            raise ConfigError("wheel: macro step 0.0005 s is not a multiple of 0.001 s")
        return fake_run(h)

    found = with_estimate(fake_run(1e-3), run_at, tolerance=1e-2)
    assert found.check_step_s is None and found.exceeds
    assert harvest_of(found)["error"] == pytest.approx(C * 1e-3, rel=1e-9)
    assert "not checked at half the step: wheel: macro step 0.0005 s" in found.message()
    assert found.as_dict()["unchecked_because"].startswith("wheel: macro step")


def test_a_first_order_error_above_the_tolerance_still_warns_with_its_size():
    """F* + C h: the check confirms order 1, the error is exact, and the run warns."""
    found = with_estimate(fake_run(1e-3), fake_run, tolerance=1e-2)
    harvest = harvest_of(found)
    assert harvest["observed_order"] == pytest.approx(1.0)
    assert harvest["error"] == pytest.approx(C * 1e-3, rel=1e-9) and found.exceeds
    assert "from the runs at 0.001 and 0.0005 s, order 1, checked against 0.002 s" in (
        found.message()
    )


@pytest.mark.parametrize(
    "values",
    [
        (0.95, 1.0, 0.98),  # oscillating, its change shrinking by 2.5x only
        (1.0, 1.02, 1.06),  # the differences grow as the step falls
        (1.0, 1.0, 1.05),  # 2h and h agree, h/2 moves: the pair (2h, h) says 0
    ],
)
def test_a_figure_that_does_not_converge_at_the_order_is_not_reliable(values):
    """Runs at 2, 1, 0.5 ms whose harvest does not converge at order 1: no number is given
    for its error, the run warns that the estimate is not reliable."""
    from cosim.accuracy import assess

    coarse, fine, finer = (fake_run(h, value=EXACT * v) for h, v in zip((2e-3, 1e-3, 5e-4), values))
    found = checked(estimate(fine, coarse), fine, finer)
    harvest = harvest_of(found)
    assert harvest["basis"] == NOT_RELIABLE and found.worst[0] == "harvested_electrical_J"
    assert found.exceeds and "NOT RELIABLE" in found.line()
    message = found.message()
    assert message.startswith("error estimate NOT RELIABLE: harvested_electrical_J is ")
    assert "at the steps 0.002, 0.001, 0.0005 s, not converging at order 1" in message
    balance = SimpleNamespace(relative_residual=1e-5, residual_J=0.0, terms=fine.balance.terms)
    accuracy = assess(balance, 1e-3, estimate=found)
    assert accuracy.status == "warn" and accuracy.causes == [{"check": "step", "message": message}]


def test_a_figure_slower_than_the_order_is_extrapolated_at_its_observed_order():
    """F* + C h^0.6: the observed order is 0.6 and the error at it exact (order 1 would say
    60 % of it); at order 0.4, below half the coupling's, the estimate is not reliable."""
    coarse, fine, finer = (fake_run(h, order=0.6) for h in (2e-3, 1e-3, 5e-4))
    harvest = harvest_of(checked(estimate(fine, coarse), fine, finer))
    assert harvest["observed_order"] == pytest.approx(0.6, rel=1e-9)
    assert harvest["error"] == pytest.approx(C * 1e-3**0.6, rel=1e-9)
    coarse, fine, finer = (fake_run(h, order=0.4) for h in (2e-3, 1e-3, 5e-4))
    assert harvest_of(checked(estimate(fine, coarse), fine, finer))["basis"] == NOT_RELIABLE


def test_a_harvest_of_round_off_is_judged_on_the_energy_drawn_on():
    """A bridge below its threshold: 1.39e-40, 1.02e-40, 1.07e-40 J at 2, 1, 0.5 ms (a
    250 km/h hop into the BAT54 chain), not monotone; on its own value that was a warning,
    on a millionth of the 0.1 J drawn on it is none."""
    coarse, fine, finer = (
        fake_run(h, value=v) for h, v in zip((2e-3, 1e-3, 5e-4), (1.39e-40, 1.02e-40, 1.07e-40))
    )
    harvest = harvest_of(estimate(fine, coarse))
    assert harvest["relative_to"] == "1e-06 of the energy drawn on" and harvest["size"] == 1e-7
    found = checked(estimate(fine, coarse), fine, finer)
    assert not found.exceeds and abs(harvest_of(found)["relative"]) < 1e-30
    # a harvest above the floor keeps its own value as the scale
    assert harvest_of(estimate(fake_run(1e-3), fake_run(2e-3)))["relative_to"] == "its value"


def test_a_figure_that_oscillates_into_agreement_at_h_and_h_over_2_is_not_flagged():
    """A parked phase at 1, 0.5, 0.25 s: the stored energy -2.080e-4, -2.205e-4 J and the
    same to round-off (of the other sign): converged at h, its error is that round-off."""
    coarse, fine, finer = (
        fake_run(h, value=v)
        for h, v in zip((2.0, 1.0, 0.5), (2.080e-4, 2.205e-4, 2.205e-4 - 1e-19))
    )
    harvest = harvest_of(checked(estimate(fine, coarse), fine, finer))
    assert harvest["ratio"] < 0 and harvest["basis"] == "runs at h and h/2"
    assert harvest["error"] == pytest.approx(2e-19, rel=0.2)  # the round-off, 2 d2


def test_a_slow_figure_whose_pairs_are_both_within_the_tolerance_is_not_flagged():
    """Not converging at order 1, but both pairs put its error under 1 %: no warning on
    noise (the figure keeps the larger of the two estimates)."""
    coarse, fine, finer = (
        fake_run(h, value=EXACT * v) for h, v in zip((2e-3, 1e-3, 5e-4), (0.995, 1.0, 0.998))
    )
    found = checked(estimate(fine, coarse), fine, finer)
    harvest = harvest_of(found)
    assert harvest["relative"] == pytest.approx(-0.005) and not found.exceeds


# -- on the default chain, against a converged reference -----------------------------------
@pytest.fixture(scope="module")
def default_chain():
    """The default scenario (5 s) and its figures converged: first-order Richardson of
    runs at 62.5 and 31.25 us (their difference is the remaining error, ~1e-5)."""
    sc = dataclasses.replace(scenario.load(DEFAULT), duration_s=5.0)
    fine, finer = (figures(run(sc, step_s=h)) for h in (6.25e-5, 3.125e-5))
    return sc, {k: (2 * finer[k][0] - fine[k][0], scale) for k, (_, scale) in finer.items()}


def actual_errors(result, reference):
    """The run's figures' relative errors against the converged ones."""
    return {
        k: (value - reference[k][0]) / (reference[k][1] or abs(reference[k][0]))
        for k, (value, _) in figures(result).items()
    }


@pytest.mark.parametrize("step_s", [1e-3, 5e-4, 2.5e-4])
def test_the_estimate_is_within_a_factor_of_two_of_the_actual_error(default_chain, step_s):
    sc, reference = default_chain
    result = run(sc, step_s=step_s, estimate_error=True)
    found, actual = result.error_estimate, actual_errors(result, reference)
    harvest = found.figures["harvested_electrical_J"]["relative"]
    truth = actual["harvested_electrical_J"]
    assert 0.5 < harvest / truth < 2.0, (harvest, truth)
    # the run's estimate (its largest figure) bounds the actual error of every figure
    assert max(abs(e) for e in actual.values()) <= 2 * found.relative


@pytest.mark.parametrize("step_s", [1e-3, 5e-4])
def test_the_checked_estimate_is_within_a_factor_of_two_of_the_actual_error(default_chain, step_s):
    """A tolerance below the estimate makes the check run (at h/2); its estimate of the
    harvest, from the pair (h, h/2), against the converged one."""
    sc, reference = default_chain
    result = run(sc, step_s=step_s)
    found = with_estimate(result, lambda h: run(sc, step_s=h), tolerance=1e-5)
    harvest = found.figures["harvested_electrical_J"]
    truth = actual_errors(result, reference)["harvested_electrical_J"]
    assert found.check_step_s == step_s / 2 and harvest["basis"] == "runs at h and h/2"
    assert 0.5 < harvest["relative"] / truth < 2.0, (harvest, truth)
    assert 0.5 < harvest["observed_order"] < 1.5


def test_the_step_chosen_for_a_tolerance_meets_it(default_chain):
    sc, reference = default_chain
    result = run(sc, tolerance=3e-4)
    found = result.error_estimate
    assert found.chosen and result.macro_step_s < sc.macro_step_s and found.relative <= 3e-4
    assert max(abs(e) for e in actual_errors(result, reference).values()) <= 3e-4
    # a tolerance the scenario's step already meets keeps it
    assert run(sc, tolerance=0.05).macro_step_s == sc.macro_step_s


# -- the command line ---------------------------------------------------------------------
@pytest.mark.parametrize("bad", ["0", "-0.01", "nan", "1.5", "inf", "tenth"])
def test_a_bad_tolerance_is_a_one_line_error_naming_it(bad, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", DEFAULT, "--tolerance", bad, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--tolerance must be a relative error" in err
    assert repr(float(bad)) in err if bad != "tenth" else "'tenth'" in err
    assert not out.exists()


@pytest.mark.parametrize("bad", ["0.0", "-1", "2", '"a tenth"', "true"])
def test_a_bad_scenario_tolerance_names_the_file_and_value(bad, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(f'[scenario]\nextends = "builtin:thesis_transient"\nerror_tolerance = {bad}\n')
    with pytest.raises(ConfigError, match=r"bad.toml: \[scenario\] error_tolerance must be"):
        scenario.load(str(path))


def test_a_tolerance_out_of_reach_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["run", DEFAULT, "--duration", "2", "--tolerance", "1e-9", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "more than the cap" in err and "1e-09" in err
    assert not out.exists()


def test_the_run_says_which_step_it_chose_and_its_estimate(tmp_path, capsys):
    path = tmp_path / "tolerant.toml"
    path.write_text(
        '[scenario]\nextends = "builtin:thesis_transient"\nduration_s = 5.0\n'
        "error_tolerance = 3e-4\n"
    )
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    chosen = summary["error_estimate"]
    assert chosen["step_chosen_for_tolerance"] and chosen["tolerance"] == 3e-4
    assert summary["macro_step_s"] == chosen["step_s"] < 1e-3
    assert abs(chosen["relative_error"]) <= 3e-4
    assert f"Step: {chosen['step_s']:g} s chosen for the tolerance 0.0003" in printed
    # --tolerance wins over the scenario's
    assert main(["run", str(path), "--tolerance", "0.05", "--out", str(tmp_path / "o2")]) == 0
    assert json.loads((tmp_path / "o2" / "summary.json").read_text())["macro_step_s"] == 1e-3


def converges(figure, order=1):
    """Whether a figure's values at 2h, h, h/2 converge monotonically at half the order or
    faster, or shrink 2^(order + 1)x oscillating (what an estimate extrapolates)."""
    d1, d2 = figure["coarse"] - figure["value"], figure["value"] - figure["finer"]
    if d1 * d2 > 0:
        return abs(d1 / d2) >= 2 ** (order / 2)
    return abs(d2) <= abs(d1) / 2 ** (order + 1)


NOT_MET = ["--duration", "2", "--step", "0.04"]
"""The default chain from 40 ms over 2 s: a figure's estimate is not reliable from 80, 40,
20 ms, nor (halved once) from 40, 20, 10 ms, so no step can be predicted for a tolerance."""


def test_a_run_that_cannot_meet_the_tolerance_asked_for_writes_its_results_and_exits_4(
    tmp_path, capsys
):
    out = tmp_path / "out"
    assert main(["run", DEFAULT, *NOT_MET, "--tolerance", "0.01", "--out", str(out)]) == 4
    err = capsys.readouterr().err.strip().splitlines()
    summary = json.loads((out / "summary.json").read_text())
    found = summary["error_estimate"]
    worst = found["figures"][found["worst_figure"]]
    assert found["step_chosen_for_tolerance"] and found["tried_steps_s"] == [0.08, 0.04, 0.02, 0.01]
    assert found["step_s"] == 0.02 and not converges(worst)  # the reason: checked by hand
    assert any("the tolerance 0.01 asked for is NOT met" in line for line in err)
    assert err[-1] == (
        "tpms-cosim: run does NOT meet the tolerance 0.01 asked for: the error estimate of "
        f"{found['worst_figure']} is not reliable at the 0.02 s step (results written; exit 4)"
    )
    # without a tolerance the same estimate is a warning, as before: exit 0
    assert main(["run", DEFAULT, *NOT_MET, "--out", str(tmp_path / "o2")]) == 0
    err = capsys.readouterr().err
    assert "NOT RELIABLE" in err and "exit 4" not in err and "NOT met" not in err


def test_a_scenarios_own_tolerance_unmet_exits_4_and_one_met_exits_0(tmp_path, capsys):
    path = tmp_path / "tolerant.toml"
    path.write_text('[scenario]\nextends = "builtin:thesis_transient"\nerror_tolerance = 0.01\n')
    assert main(["run", str(path), *NOT_MET, "--out", str(tmp_path / "out")]) == 4
    assert capsys.readouterr().err.strip().endswith("(results written; exit 4)")
    assert (tmp_path / "out" / "summary.json").exists()
    # from 10 ms the same chain converges: the step predicted meets the tolerance
    args = ["run", str(path), "--duration", "2", "--step", "0.01", "--out", str(tmp_path / "o2")]
    assert main(args) == 0
    found = json.loads((tmp_path / "o2" / "summary.json").read_text())["error_estimate"]
    assert abs(found["relative_error"]) <= 0.01 and found["step_s"] < 0.01


def test_a_tolerance_on_a_run_until_settled_is_refused_before_running(tmp_path, capsys):
    settling = "scenarios/bench_constant_simple_uncalibrated.toml"  # [analysis] until settled
    for args in ([settling], [DEFAULT, "--until-settled", "60"]):
        out = tmp_path / "out"
        assert main(["run", *args, "--tolerance", "0.01", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--tolerance" in err and "--until-settled" in err
        assert not out.exists()


def test_an_estimate_that_is_not_a_number_stops_refining_after_one_halving():
    def broken(h):
        result = fake_run(h, 1)
        result.metrics["harvested_electrical_J"] = float("nan")
        return result

    runs = []

    def run_at(h):
        runs.append(h)
        return broken(h)

    result, found = refine(run_at, run_at, 1e-3, 1.0, 1e-2, max_steps=8000)
    assert runs == [1e-3, 2e-3, 5e-4, 2.5e-4] and found.exceeds and "NOT met" in found.message()


def test_a_batch_estimates_each_variant_as_its_own_run_does(monkeypatch):
    """The default chain at 4 ms, three loads: 20 and 59 ohm are within 1 % at (8, 4 ms);
    200 ohm is not, and only that variant is checked at 2 ms, in a batch of its own; every
    variant's estimate, checked or not, is its own run's, figure by figure."""
    import cosim.run as runs
    from cosim.run import run_batch

    sc = dataclasses.replace(scenario.load(DEFAULT), duration_s=2.0)
    variants = [{"load.resistance_ohm": r} for r in (20.0, 59.0, 200.0)]
    batches, simulate = [], runs._simulate

    def counted(sc, system, h, *args, **kwargs):
        made = simulate(sc, system, h, *args, **kwargs)
        batches.append((h, len(made)))
        return made

    monkeypatch.setattr(runs, "_simulate", counted)
    batch = run_batch(sc, variants, step_s=4e-3, estimate_error=True)
    assert batches == [(4e-3, 3), (8e-3, 3), (2e-3, 1)]
    for variant, result in zip(variants, batch):
        alone = run(sc, variant, step_s=4e-3, estimate_error=True).error_estimate
        found = result.error_estimate
        assert (found.coarse_step_s, found.check_step_s) == (
            alone.coarse_step_s,
            alone.check_step_s,
        )
        for name, figure in alone.figures.items():
            assert found.figures[name].get("basis") == figure.get("basis")
            assert found.figures[name]["error"] == pytest.approx(
                figure["error"], rel=1e-6, abs=1e-15, nan_ok=True
            )
        assert result.accuracy.status == ("warn" if found.exceeds else "ok")
    assert [r.error_estimate.check_step_s for r in batch] == [None, None, 2e-3]
    assert run_batch(sc, variants[:2])[0].error_estimate is None  # only when asked


@pytest.mark.slow
def test_on_wltc_at_1_ms_the_checked_estimate_is_near_the_actual_error_and_does_not_warn():
    """wltc_budget at its shipped 1 ms step, the whole cycle, against first-order Richardson
    of runs at 0.25 and 0.125 ms: the pair (2, 1 ms) puts the harvest's error at -2.6 % (a
    warning) where it is -0.41 %; checked at 0.5 ms it is -0.54 %, within 1 % and on the safe
    side. Since the generator's turn-off rule the harvest converges faster than the order 1
    the estimate assumes (~1.6-1.9 between 1 and 0.25 ms), so the checked estimate may
    overstate the error (1.33x here; before the rule -0.71 % against -0.65 %), but not by
    more than 1.5x, and must not understate it by more than 0.8x."""
    sc = scenario.load("scenarios/wltc_budget.toml")
    result = run(sc, estimate_error=True)
    found = result.error_estimate
    harvest = found.figures["harvested_electrical_J"]
    fine, finer = (run(sc, step_s=h).metrics["harvested_electrical_J"] for h in (2.5e-4, 1.25e-4))
    reference = 2 * finer - fine
    truth = (harvest["value"] - reference) / reference
    assert (harvest["coarse"] - harvest["value"]) / harvest["value"] < -0.02  # the old estimate
    assert found.check_step_s == 5e-4 and harvest["basis"] == "runs at h and h/2"
    assert 0.8 < harvest["relative"] / truth < 1.5, (harvest["relative"], truth)
    assert not found.exceeds and result.accuracy.status == "ok"
