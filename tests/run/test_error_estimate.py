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
from cosim.error_estimate import estimate, figures, refine
from cosim.errors import ConfigError
from cosim.run import run

DEFAULT = "scenarios/thesis_transient.toml"
EXACT, C = 2.0e-3, 0.7  # a figure's converged value [J] and its error coefficient


def fake_run(step_s: float, order: int) -> SimpleNamespace:
    """A run whose figures converge as F(h) = F* + C h^order exactly."""
    value = EXACT + C * step_s**order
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


def test_refining_halves_to_the_first_step_within_the_tolerance():
    """F* + C h: the estimate is exact, so the chosen step is the largest h <= tol F / C."""
    runs = []

    def run_at(h):
        runs.append(h)
        return fake_run(h, 1)

    result, found = refine(run_at, run_at, 1e-3, 1.0, tolerance=5e-2)
    # C h / F <= 5 %: h <= 1.43e-4 s, the first halving below it 1.25e-4 s; each halving
    # pairs with the run before it, the first with one at twice the step
    assert result.macro_step_s == 1.25e-4 and found.chosen and not found.exceeds
    assert runs == found.tried_steps_s[1:2] + found.tried_steps_s[:1] + found.tried_steps_s[2:]
    assert found.tried_steps_s == [2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4]


def test_a_tolerance_out_of_reach_is_refused_before_running_it():
    with pytest.raises(ConfigError, match=r"--tolerance 1e-09: .* more than the cap of 1e\+06"):
        refine(lambda h: fake_run(h, 1), lambda h: fake_run(h, 1), 1e-3, 1.0, 1e-9, max_steps=1e6)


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


def test_a_tolerance_on_a_run_until_settled_is_refused_before_running(tmp_path, capsys):
    settling = "scenarios/bench_constant_simple_uncalibrated.toml"  # [analysis] until settled
    for args in ([settling], [DEFAULT, "--until-settled", "60"]):
        out = tmp_path / "out"
        assert main(["run", *args, "--tolerance", "0.01", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--tolerance" in err and "--until-settled" in err
        assert not out.exists()


def test_an_estimate_that_is_not_a_number_halves_until_the_cap_then_refuses():
    def broken(h):
        result = fake_run(h, 1)
        result.metrics["harvested_electrical_J"] = float("nan")
        return result

    runs = []

    def run_at(h):
        runs.append(h)
        return broken(h)

    with pytest.raises(ConfigError, match="more than the cap of 8000"):
        refine(run_at, run_at, 1e-3, 1.0, 1e-2, max_steps=8000)
    assert runs == [1e-3, 2e-3, 5e-4, 2.5e-4, 1.25e-4]  # 8000 steps at 1.25e-4 s: no further


def test_a_batch_estimates_each_variant_as_its_own_run_does():
    from cosim.run import run_batch

    sc = dataclasses.replace(scenario.load(DEFAULT), duration_s=2.0)
    variants = [{"load.resistance_ohm": r} for r in (59.0, 200.0)]
    batch = run_batch(sc, variants, estimate_error=True)
    for variant, result in zip(variants, batch):
        alone = run(sc, variant, estimate_error=True).error_estimate
        found = result.error_estimate
        assert found.coarse_step_s == alone.coarse_step_s == 2e-3
        for name, figure in alone.figures.items():
            assert found.figures[name]["error"] == pytest.approx(
                figure["error"], rel=1e-6, abs=1e-15
            )
    assert batch[0].error_estimate.worst != batch[1].error_estimate.worst
    assert run_batch(sc, variants)[0].error_estimate is None  # only when asked
