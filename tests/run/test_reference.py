"""The co-simulation against the monolithic reference (tests/monolithic.py)."""

import numpy as np
import pytest
from monolithic import chain_constants, fixed_step_chain, scenario_params, thesis_chain

from cosim import scenario
from cosim.run import run


@pytest.fixture(scope="module")
def default():
    return scenario.load(None)


@pytest.mark.slow
def test_default_scenario_matches_the_monolithic_reference(default):
    result = run(default)
    _, reference = thesis_chain(scenario_params(default.build()), default.duration_s)
    harvested = result.metrics["harvested_electrical_J"]
    assert harvested == pytest.approx(reference, rel=0.01)
    assert abs(result.balance.relative_residual) < 0.01


def test_cosimulation_converges_at_first_order(default):
    short = scenario.parse(open(default.source).read(), default.source)
    short.duration_s = 4.0
    _, reference = thesis_chain(scenario_params(short.build()), short.duration_s)
    steps = [4e-3, 2e-3, 1e-3]
    errors = [
        abs(run(short, step_s=h).metrics["harvested_electrical_J"] - reference) for h in steps
    ]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 0.8) & (orders < 1.4)), (errors, orders)


def test_compiled_loop_equations_match_the_reference(default):
    """The fixed-step loop the benchmark compiles solves the reference's equations:
    RK4 converges (4 ms vs 1 ms agree to 2e-6) to within the quasi-static-current
    approximation (~(w L/R)^2 ~ 1e-5) of LSODA."""
    params = scenario_params(default.build())
    _, reference = thesis_chain(params, 4.0)
    coarse, fine = (fixed_step_chain(chain_constants(params), 4.0, h) for h in (4e-3, 1e-3))
    assert abs(coarse / fine - 1) < 2e-6
    assert abs(fine / reference - 1) < 3e-5
