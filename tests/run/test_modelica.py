"""The Modelica package (modelica/TPMSHarvester.mo) simulated with rumoca: every model
is balanced, the generator matches its closed form, and the closed full chain agrees
with the independent scipy reference and with the co-simulation, which converges to
it at first order in the macro step."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import rumoca as rm
from monolithic import scenario_params, thesis_chain

from cosim import scenario as scenarios
from cosim.run import run

PACKAGE = Path(__file__).resolve().parents[2] / "modelica" / "TPMSHarvester.mo"
DURATION = 2.0
CONFIG = rm.SimConfig(solver="bdf", rtol=1e-9, atol=1e-12)
COMPONENTS = ("VehicleWheel", "SimplePendulum", "DCGenerator", "Resistor", "Ground", "SpeedSource")


@pytest.fixture(scope="module")
def session():
    return rm.Session()


def simulate(session, model, **kwargs):
    result = session.load(str(PACKAGE), model=f"TPMSHarvester.{model}").simulate(
        t=(0.0, DURATION), dt=1e-3, config=CONFIG, **kwargs
    )
    return np.asarray(result.time), result


def test_package_is_valid_and_every_model_balanced(session):
    assert [d.message for d in rm.validate(str(PACKAGE)) if d.level == "error"] == []
    for name in [f"Components.{c}" for c in COMPONENTS] + [
        "Systems.ThesisTransient",
        "Systems.GeneratorStep",
    ]:
        structure = session.load(str(PACKAGE), model=f"TPMSHarvester.{name}").structure()
        assert structure.is_balanced and structure.n_equations == structure.n_unknowns, name


def test_generator_step_matches_closed_form(session):
    """Constant shaft speed into a resistor: i = kE w/(R_G + R)(1 - exp(-t/tau)),
    tau = L/(R_G + R)."""
    t, result = simulate(session, "Systems.GeneratorStep")
    gen = scenarios.resolve_class("generator:DCGenerator", Path(".")).parameter_sets["datasheet"]
    r_total = gen["resistance_ohm"] + 59.0
    tau = gen["inductance_H"] / r_total
    i_inf = gen["emf_constant_Vs_per_rad"] * 100.0 / r_total
    np.testing.assert_allclose(
        np.asarray(result["generator.i"]), i_inf * -np.expm1(-t / tau), rtol=1e-6, atol=1e-9
    )
    energy = (
        59.0 * i_inf**2 * (t - 2 * tau * -np.expm1(-t / tau) + tau / 2 * -np.expm1(-2 * t / tau))
    )
    np.testing.assert_allclose(
        np.asarray(result["load.E_delivered"]), energy, rtol=1e-6, atol=1e-12
    )


@pytest.fixture(scope="module")
def chain(session):
    t, result = simulate(session, "Systems.ThesisTransient")
    return t, np.asarray(result["pendulum.alpha"]), np.asarray(result["harvested"])


def default_short():
    return dataclasses.replace(scenarios.load(None), duration_s=DURATION)


def test_closed_chain_matches_scipy_reference(chain):
    t, alpha, harvested = chain
    reference, energy = thesis_chain(scenario_params(default_short().build()), DURATION)
    assert np.max(np.abs(alpha - reference.sol(t)[0])) < 1e-6
    assert harvested[-1] == pytest.approx(energy, rel=1e-6)


def test_cosimulation_converges_to_the_modelica_model(chain):
    """Over the first 2 s: the joint angle within 0.05 rad and the harvested energy within 3e-3
    at the default 1 ms step, and both errors halve with the step (first-order coupling)."""
    t, alpha, harvested = chain
    errors = []
    for step in (1e-3, 5e-4):
        result = run(default_short(), step_s=step)
        angle = result.series["pendulum.shaft_angle_rad"]
        errors.append(
            (
                np.max(np.abs(angle.to_numpy() - np.interp(angle.index, t, alpha))),
                abs(result.metrics["harvested_electrical_J"] / harvested[-1] - 1),
            )
        )
    (angle_error, energy_error), (angle_half, energy_half) = errors
    assert angle_error < 0.05 and energy_error < 3e-3
    assert 1.6 < angle_error / angle_half < 2.5 and 1.6 < energy_error / energy_half < 2.5, errors
