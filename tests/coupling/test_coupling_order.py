"""Polynomial inputs (cosim.plan, ``input_order``): the coupling's order rises, on the
Python master and the compiled engine alike, against the closed form of a split oscillator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from kernel_blocks import KPolyIntegrator
from monolithic import scenario_params, thesis_chain

from cosim import scenario
from cosim.engine import CompiledMaster
from cosim.errors import ConfigError
from cosim.master import Master
from cosim.plan import AT_START, Write, make_plan
from cosim.run import run
from cosim.system import System

OMEGA, DURATION = 2.0, 3.0  # [rad/s], [s]
STEPS = (DURATION / 30, DURATION / 60, DURATION / 120, DURATION / 240)


def oscillator():
    """x' = v, v' = -omega^2 x in two blocks: x = cos(omega t), v = -omega sin(omega t)."""
    blocks = {
        "position": KPolyIntegrator("position", {"x0": 1.0, "g": 1.0}),
        "velocity": KPolyIntegrator("velocity", {"x0": 0.0, "g": -(OMEGA**2)}),
    }
    return System(blocks, ["position.y -> velocity.u", "velocity.y -> position.u"])


def final_error(series):
    """Largest deviation of x and v / omega from the closed form at the end [1]."""
    x, v = series["position.y"].iloc[-1], series["velocity.y"].iloc[-1]
    return max(abs(x - np.cos(OMEGA * DURATION)), abs(v / OMEGA + np.sin(OMEGA * DURATION)))


def slope(errors):
    return float(np.polyfit(np.log(STEPS), np.log(errors), 1)[0])


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_order_rises_with_the_input_order_on_both_engines(algorithm):
    slopes, tables = [], []
    for order in (0, 1, 2):
        errors = []
        for h in STEPS:
            runs = [
                cls(oscillator(), h, algorithm, input_order=order).run(
                    DURATION, record=["position.y", "velocity.y", "position.u_rate"]
                )
                for cls in (Master, CompiledMaster)
            ]
            np.testing.assert_array_equal(runs[0].to_numpy(), runs[1].to_numpy())
            errors.append(final_error(runs[1]))
        slopes.append(slope(errors))
        tables.append(errors)
    held, linear, _ = slopes
    assert 0.9 < held < 1.2, slopes
    assert 1.9 < linear < 2.1, slopes
    # quadratic: the first step, without history, holds the extrapolated input (an O(h^2)
    # error once), which bounds the order to two; the error is below the linear's throughout
    assert all(q < lin for q, lin in zip(tables[2], tables[1])), tables


def test_held_inputs_leave_the_plan_and_the_derivative_inputs_alone():
    plan = make_plan(oscillator(), "gauss-seidel")
    assert not plan.polynomial and not plan.history
    assert all(not op.polynomial for op in plan.step if isinstance(op, Write))
    series = Master(oscillator(), 0.1).run(1.0, record=["position.u_rate"])
    assert (series["position.u_rate"] == 0.0).all()


def test_a_polynomial_plan_interpolates_fresh_sources_and_extrapolates_the_others():
    plan = make_plan(oscillator(), "gauss-seidel", input_order=1)
    links = {link.input: link for ls in plan.polynomial.values() for link in ls}
    assert links[("position", "u")].weights == AT_START
    # position steps first: velocity's value is the one at t (extrapolated from t - h)...
    assert links[("position", "u_rate")].weights == ((), ((1.0, 1), (-1.0, 2)))
    # ...position's at t + h when velocity is written (interpolated)
    assert links[("velocity", "u_rate")].weights == (((1.0, 0), (-1.0, 1)),)
    assert ("position", "u_curvature") not in links  # beyond the order: left alone
    assert set(plan.history) == {("position", "y"), ("velocity", "y")}


def test_a_wrong_input_order_is_named():
    with pytest.raises(ConfigError, match=r"input_order = 3: not one of \(0, 1, 2\)"):
        make_plan(oscillator(), input_order=3)


def test_the_pendulum_takes_the_rim_at_the_steps_start_and_the_harvest_error_falls():
    """The default chain at 4 ms against the monolithic stiff solve: held, the pendulum sees
    the wheel one step ahead (the wheel steps first); with polynomial inputs at its start.
    Measured: 0.47 % -> 0.095 % (over 4 s with the shipped friction; 20 s pinned: 50x)."""
    default = dataclasses.replace(scenario.load(None), duration_s=4.0)
    _, reference = thesis_chain(scenario_params(default.build()), default.duration_s)
    errors = [
        abs(
            run(dataclasses.replace(default, coupling={"input_order": order}), step_s=4e-3).metrics[
                "harvested_electrical_J"
            ]
            / reference
            - 1
        )
        for order in (0, 1)
    ]
    held, polynomial = errors
    assert held > 3e-3 and polynomial < held / 4, errors


def oscillator_run(h, input_order=0):
    """The split oscillator at step ``h`` as a run whose one figure is x(T) (no ledger)."""
    from types import SimpleNamespace

    import pandas as pd

    series = Master(oscillator(), h, input_order=input_order).run(DURATION, record=["position.y"])
    return SimpleNamespace(
        macro_step_s=h,
        metrics={"harvested_electrical_J": float(series["position.y"].iloc[-1])},
        balance=SimpleNamespace(terms=pd.DataFrame(columns=["c", "k", "m", "e"]), sources_J=0.0),
        scenario=SimpleNamespace(duration_s=DURATION),
    )


@pytest.mark.parametrize(("input_order", "order"), [(0, 1), (1, 2)])  # held, linear inputs
def test_the_step_refine_predicts_for_a_tolerance_meets_it_at_once(input_order, order):
    """x(T) of the split oscillator from 60 steps (1.4 % off held, 0.85 % linear) to 0.2 %
    of the closed form: the checked estimate's order (the coupling's, or the observed one
    where it is slower: held inputs converge at 0.81 between 30 and 120 steps) predicts a
    step that meets the tolerance against cos(omega T) on the first try."""
    from cosim.error_estimate import refine

    steps = []

    def run_at(h):
        steps.append(h)
        return oscillator_run(h, input_order)

    tolerance, exact = 2e-3, np.cos(OMEGA * DURATION)
    result, found = refine(run_at, run_at, STEPS[1], DURATION, tolerance, order)
    x = result.metrics["harvested_electrical_J"]
    assert abs(x - exact) / abs(x) <= tolerance and not found.exceeds
    assert steps[:3] == [STEPS[1], STEPS[0], STEPS[2]]  # the checked estimate
    assert steps[3] == result.macro_step_s < STEPS[2]  # one prediction...
    assert len(steps) <= 5 and len(set(steps)) == len(steps)  # ...and its pair, made once


def test_refine_stops_on_a_chain_slower_than_half_the_order_it_is_told():
    """Held inputs (order 1) estimated as order 2: the observed order, 0.81 from 30, 60, 120
    steps and 0.93 from 60, 120, 240, is below the half of 2 that an estimate extrapolates
    at, so no step is predicted: refine halves once (in case the start was outside the
    asymptotic range), then returns that run, saying its estimate is not reliable and the
    tolerance not met (x is 0.71 % off)."""
    from cosim.error_estimate import refine

    steps = []

    def run_at(h):
        steps.append(h)
        return oscillator_run(h)

    result, found = refine(run_at, run_at, STEPS[1], DURATION, 2e-3, order=2)
    assert steps == [STEPS[1], STEPS[0], STEPS[2], STEPS[3]] and result.macro_step_s == STEPS[2]
    assert found.exceeds and found.figures["harvested_electrical_J"]["basis"] == "not reliable"
    assert "NOT met" in found.message() and "NOT RELIABLE" in found.message()
