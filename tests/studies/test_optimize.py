"""Design optimisation (cosim/optimize.py, tpms-cosim optimize).

The known optimum: a DC generator turned at a constant speed (EMF E = k_E w) behind its
armature resistance R_G delivers E^2 R / (R_G + R)^2 into a load R, largest at R = R_G
(the inductance plays no part at DC), E^2 / (4 R_G).  Bounded Brent must find it; differential
evolution over (R, R_G) with R >= 50 ohm must find the smallest R_G and the constraint's R.
The shaft speed is a constant input, so the shaft's work is outside the ledger: the runs'
energy check fails by design and is accepted here."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from cosim import scenario
from cosim.cli import main
from cosim.optimize import Constraint, _pareto, optimize, scenario_values

SHAFT_SPEED_RAD_S = 300.0
DC_SCENARIO = f"""
[scenario]
name = "dc_matched_load"
duration_s = 0.05
macro_step_s = 1e-4
algorithm = "gauss-seidel"
connections = ["generator -> load", "load -> generator"]

[components.generator]
type = "generator:DCGenerator"
parameter_set = "datasheet"
inputs = {{ shaft_speed_rad_s = {SHAFT_SPEED_RAD_S} }}

[components.load]
type = "electrical.resistor:Resistor"
parameters = {{ resistance_ohm = 59.0 }}
"""


@pytest.fixture(scope="module")
def dc(tmp_path_factory):
    path = tmp_path_factory.mktemp("dc") / "dc.toml"
    path.write_text(DC_SCENARIO)
    return path


def power_into_load(emf_V, source_ohm, load_ohm):
    return emf_V**2 * load_ohm / (source_ohm + load_ohm) ** 2


def emf(sc):
    k_e = scenario_values(sc, ["generator.emf_constant_Vs_per_rad"])
    return k_e["generator.emf_constant_Vs_per_rad"] * SHAFT_SPEED_RAD_S


def test_bounded_search_finds_the_matched_load(dc):
    sc = scenario.load(str(dc))
    r_g = scenario_values(sc, ["generator.resistance_ohm"])["generator.resistance_ohm"]
    study = optimize(
        sc,
        {"load.resistance_ohm": (5.0, 300.0)},
        "mean_harvested_power_W",
        accept_inaccurate=True,
    )
    assert study.method == "bounded"
    assert study.optimum["load.resistance_ohm"] == pytest.approx(r_g, rel=5e-3)
    assert study.optimum_value == pytest.approx(emf(sc) ** 2 / (4 * r_g), rel=2e-3)
    assert study.baseline_value == pytest.approx(power_into_load(emf(sc), r_g, 59.0), rel=2e-3)
    assert (study.sensitivity.change_percent < 0).all()  # a maximum: both sides lower


@pytest.mark.slow
def test_evolution_respects_bounds_and_constraint(dc):
    sc = scenario.load(str(dc))
    study = optimize(
        sc,
        {"load.resistance_ohm": (5.0, 300.0), "generator.resistance_ohm": (30.0, 100.0)},
        "mean_harvested_power_W",
        constraints=["load.resistance_ohm >= 50"],
        max_generations=40,
        accept_inaccurate=True,
    )
    assert study.method == "differential-evolution"
    assert study.optimum["generator.resistance_ohm"] == pytest.approx(30.0, rel=1e-2)
    assert study.optimum["load.resistance_ohm"] == pytest.approx(50.0, rel=2e-2)
    assert study.optimum_value == pytest.approx(power_into_load(emf(sc), 30.0, 50.0), rel=5e-3)
    search = study.history[study.history.phase == "search"]
    assert search["load.resistance_ohm"].between(5.0, 300.0).all()
    assert study.gain == pytest.approx(study.optimum_value / study.baseline_value - 1)


def test_the_command_writes_its_folder_and_names_bad_input(dc, tmp_path, capsys):
    out = tmp_path / "opt"
    code = main(
        [
            "optimize",
            str(dc),
            "--vary",
            "load.resistance_ohm=20:200",
            "--objective",
            "mean_harvested_power_W",
            "--accept-inaccurate",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    summary = json.loads((out / "optimize.json").read_text())
    assert summary["optimum"]["load.resistance_ohm"] == pytest.approx(60.5, rel=5e-3)
    assert {"history.csv", "sensitivity.csv", "optimize.png"} <= {p.name for p in out.iterdir()}
    history = pd.read_csv(out / "history.csv")
    assert len(history) == summary["evaluations"] + 1 + 2  # the baseline, the sensitivity
    capsys.readouterr()
    base = ["optimize", str(dc), "--accept-inaccurate", "--out", str(tmp_path / "x")]
    for extra, message in [
        (["--vary", "load.resistance_ohm=200:20", "--objective", "x"], "LOW < HIGH"),
        (["--vary", "load.nothing=1:2", "--objective", "x"], "no numeric parameter 'nothing'"),
        (["--vary", "load.resistance_ohm=20:200", "--objective", "energy"], "metrics: "),
        (
            ["--vary", "load.resistance_ohm=20:200", "--objective", "x", "--constraint", "1"],
            "expected 'EXPRESSION <= EXPRESSION'",
        ),
    ]:
        assert main(base + extra) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and len(err.splitlines()) == 1


def test_constraint_expressions():
    fits = Constraint.parse("pendulum.length_m + 0.01 <= pendulum.pivot_radius_m")
    values = {"pendulum.length_m": np.array([0.05, 0.2]), "pendulum.pivot_radius_m": 0.19}
    np.testing.assert_allclose(fits.violation(values), [-0.13, 0.02])
    assert fits.names() == {"pendulum.length_m", "pendulum.pivot_radius_m"}
    area = Constraint.parse("sqrt(a.x) * pi >= 2")
    assert float(area.violation({"a.x": 4.0})) == pytest.approx(2 - 2 * math.pi)
    with pytest.raises(Exception, match="is not a parameter"):
        Constraint.parse("__import__('os') <= 1")


def test_pareto_front_keeps_what_no_lighter_design_beats():
    history = pd.DataFrame(
        {
            "pend.mass_kg": [0.01, 0.02, 0.015, 0.03, 0.025],
            "energy": [1.0, 3.0, 0.5, 2.5, 4.0],
            "feasible": [True, True, True, True, False],
        }
    )
    front = _pareto(history, "energy", maximize=True, mass="pend.mass_kg")
    assert front["pend.mass_kg"].tolist() == [0.01, 0.02]  # 0.025 is infeasible, 0.03 is beaten


@pytest.mark.slow
def test_dask_workers_give_the_search_of_one_process(dc):
    """The same seeded evolution on two Dask workers (tasks of 5 variants) evaluates the same
    points to the same values as in process: the workers change where, not what."""
    sc = scenario.load(str(dc))
    settings = dict(
        bounds={"load.resistance_ohm": (5.0, 300.0), "generator.resistance_ohm": (30.0, 100.0)},
        objective="mean_harvested_power_W",
        max_generations=3,
        population=6,
        accept_inaccurate=True,
    )
    alone = optimize(sc, **settings)
    shared = optimize(sc, **settings, jobs=2, batch=5)
    columns = ["load.resistance_ohm", "generator.resistance_ohm", "mean_harvested_power_W"]
    assert len(shared.history) == len(alone.history) > 12
    np.testing.assert_allclose(shared.history[columns], alone.history[columns], rtol=1e-12)
    assert shared.optimum == alone.optimum


def toy_study(baseline_value, optimum_value, maximize=True, objective="energy_surplus_J"):
    """A Study of one parameter, ``x.a`` in [0, 1], with the given objective values."""
    from cosim.optimize import Study

    history = pd.DataFrame(
        {
            "evaluation": [0, 1],
            "phase": ["baseline", "search"],
            "x.a": [0.2, 0.5],
            objective: [baseline_value, optimum_value],
            "feasible": True,
            "error": "",
        }
    )
    sensitivity = pd.DataFrame(
        {
            "parameter": ["x.a"] * 2,
            "factor": [0.9, 1.1],
            "value": [0.45, 0.55],
            objective: [optimum_value] * 2,
            "change_percent": [0.0, 0.0],
            "admissible": True,
        }
    )
    return Study(
        objective,
        maximize,
        {"x.a": (0.0, 1.0)},
        [],
        [],
        "bounded",
        "converged",
        {"x.a": 0.5},
        optimum_value,
        {"x.a": 0.2},
        baseline_value,
        history,
        sensitivity,
        None,
    )


def test_a_deficit_turned_into_a_surplus_is_an_absolute_change_not_a_percentage():
    study = toy_study(-35.23e-6, 178.7e-6)
    assert study.gain is None and study.change == pytest.approx(213.93e-6)
    text = study.gain_text()
    assert "+213.9 µJ" in text and "from -35.23 µJ to 178.7 µJ" in text and "%" not in text
    assert study.summary()["change_over_baseline"] == pytest.approx(213.93e-6)


def test_the_gain_is_a_share_of_the_baseline_s_size_whatever_its_sign():
    assert toy_study(-4.0, -1.0).gain == pytest.approx(0.75)  # a deficit made 4x smaller
    assert toy_study(2.0, 3.0).gain == pytest.approx(0.5)
    assert toy_study(2.0, 1.0, maximize=False).gain == pytest.approx(-0.5)
    assert "+75.0 % over the scenario's design (+3 J)" in toy_study(-4.0, -1.0).gain_text()


def test_the_pareto_front_leaves_out_a_probe_beyond_the_mass_bound():
    """The x1.10 sensitivity probe of an optimum at the upper bound lies outside it: however
    good, it is no design (the issue's case)."""
    history = pd.DataFrame(
        {
            "pend.mass_kg": [0.01, 0.02, 0.022],  # bound 0.02; 0.022 = the x1.10 probe
            "energy": [1.0, 3.0, 4.0],
            "feasible": [True, True, True],
        }
    )
    bounds = {"pend.mass_kg": (0.005, 0.02)}
    front = _pareto(history, "energy", maximize=True, mass="pend.mass_kg", bounds=bounds)
    assert front["pend.mass_kg"].tolist() == [0.01, 0.02]
    assert _pareto(history, "energy", True, "pend.mass_kg")["pend.mass_kg"].iloc[-1] == 0.022


def test_design_parameters_are_labelled_in_words_with_their_unit():
    from cosim.optimize import parameter_label

    assert parameter_label("pendulum.mass_kg") == ("pendulum mass", "kg")
    assert parameter_label("pendulum.length_m") == ("pendulum length", "m")
    assert parameter_label("load.resistance_ohm") == ("load resistance", "Ohm")


def test_the_report_states_the_verdict_and_report_reads_the_folder(dc, tmp_path):
    """report.html: the verdict first (the matched load, its gain in %), the figure; and
    ``tpms-cosim report`` shows that verdict and figure for the folder."""
    out = tmp_path / "opt"
    args = ["optimize", str(dc), "--vary", "load.resistance_ohm=20:200"]
    args += ["--objective", "mean_harvested_power_W", "--accept-inaccurate", "--out", str(out)]
    assert main(args) == 0
    page = (out / "report.html").read_text()
    verdict = page[page.index('id="verdict"') : page.index("</div>")]
    assert "Best design found for the largest mean harvested power: load resistance" in verdict
    assert "% over the scenario&#x27;s design" in verdict
    assert page.index('id="verdict"') < page.index('data-figure="optimize"')
    compare = tmp_path / "compare.html"
    assert main(["report", str(out), "--out", str(compare)]) == 0
    text = compare.read_text()
    assert "<h2>Optimization opt</h2>" in text and verdict in text
    assert 'data-figure="optimize"' in text


@pytest.mark.slow
def test_the_optimize_report_fits_a_phone_with_the_verdict_above_the_fold(dc, tmp_path):
    from browser import SCREENS, chromium, measure

    chromium()
    out = tmp_path / "opt"
    args = ["optimize", str(dc), "--vary", "load.resistance_ohm=20:200"]
    args += ["--objective", "mean_harvested_power_W", "--accept-inaccurate", "--out", str(out)]
    assert main(args) == 0
    for width, height in SCREENS:
        seen = measure(out / "report.html", width, height)
        assert seen["page_width"] <= width and not seen["wide"], seen
        assert seen["banner_bottom"] is not None and seen["banner_bottom"] < height, seen
