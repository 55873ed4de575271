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
