"""The block protocol (cosim.block) with small test-only blocks and exact expectations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.block import Block, Variable, energy, inp, out, param, parse_ledger_name
from cosim.errors import ConfigError


class Integrator(Block):
    """y' = u with the input held over the step: x(t + h) = x(t) + h*u, exactly."""

    variables = (
        param("x0", 0.0, "m", "initial value"),
        inp("u", "m/s", "rate"),
        out("y", "m", "integral"),
        energy("stored", "x", "a made-up ledger term"),
    )

    def initial_state(self):
        return {"x": self.params["x0"]}

    def outputs(self):
        return {"y": self.state["x"], "E_stored_x_J": 0.5 * self.state["x"] ** 2}

    def advance(self, t, h):
        self.state["x"] = self.state["x"] + h * self.inputs["u"]


class Gain(Block):
    """y = k*u: direct feedthrough."""

    variables = (
        param("k", 2.0, "1", "gain", "tunable"),
        param("offset", 0.0, "1", "added to the output"),
        inp("u", "1", "input", start=1.5),
        out("y", "1", "k*u + offset", depends_on=("u",)),
    )

    def outputs(self):
        return {"y": self.params["k"] * self.inputs["u"] + self.params["offset"]}

    def advance(self, t, h):
        pass


class Sine(Block):
    """y = sin(w t): a closed form of the block's own time."""

    variables = (param("omega_rad_s", 1.0, "rad/s", "angular frequency"), out("y", "1", "sin(w t)"))

    def outputs(self):
        return {"y": np.sin(self.params["omega_rad_s"] * self.time)}

    def advance(self, t, h):
        pass


class Leaky(Block):
    """x' = -a x + u, integrated exactly with u held: x+ = e x + (1 - e) u / a, e = exp(-a h)."""

    variables = (
        param("a_per_s", 1.0, "1/s", "decay rate"),
        param("x0", 1.0, "1", "initial value"),
        inp("u", "1/s", "forcing"),
        out("x", "1", "state"),
    )

    def validate_parameters(self):
        self.require_positive("a_per_s")

    def initial_state(self):
        return {"x": self.params["x0"]}

    def outputs(self):
        return {"x": self.state["x"]}

    def advance(self, t, h):
        a = self.params["a_per_s"]
        e = np.exp(-a * h)
        self.state["x"] = e * self.state["x"] + (1 - e) * self.inputs["u"] / a


# -- declarations -----------------------------------------------------------------


def test_declarations_causality_start_and_units():
    g = Gain("g")
    assert g.names("parameter") == ["k", "offset"]
    assert g.names("input") == ["u"]
    assert g.names("output") == ["y"]
    assert g.variable("u").start == 1.5 and g.variable("u").unit == "1"
    assert g.variable("y").start is None and g.variable("y").depends_on == ("u",)
    assert g.variable("k").variability == "tunable" and g.variable("offset").variability == "fixed"
    assert inp("v", "V", "").start == 0.0  # inputs default to a zero start value
    # parameters and inputs start at their declared start values, as float64 NumPy scalars
    assert isinstance(g.params["k"], np.float64) and float(g.params["k"]) == 2.0
    assert float(g.inputs["u"]) == 1.5


def test_energy_declaration_and_bad_declarations():
    v = energy("loss", "copper", "R i^2")
    assert (v.name, v.causality, v.unit) == ("E_loss_copper_J", "output", "J")
    with pytest.raises(ValueError, match="ledger kind 'heat'"):
        energy("heat", "copper", "")
    with pytest.raises(ValueError, match="causality 'state'"):
        Variable("x", "state")


def test_unknown_variable_lists_valid_names():
    with pytest.raises(
        ConfigError, match=r"component 'g' has no variable 'z'; valid: k, offset, u, y"
    ):
        Gain("g").variable("z")


# -- parameters --------------------------------------------------------------------


def test_parameters_override_defaults():
    g = Gain("g", {"k": 3.0})
    assert float(g.params["k"]) == 3.0 and float(g.params["offset"]) == 0.0
    g.set_parameters({"offset": -1.0})
    g.initialize()
    assert float(g.get_outputs()["y"]) == 3.0 * 1.5 - 1.0


def test_unknown_parameter_is_config_error_listing_valid_names():
    with pytest.raises(
        ConfigError, match=r"component 'g' has no parameter 'gain'; valid: k, offset$"
    ):
        Gain("g", {"gain": 3.0})
    # an input is not a parameter either
    with pytest.raises(ConfigError, match="has no parameter 'u'"):
        Gain("g").set_parameters({"u": 1.0})


def test_validate_parameters_runs_at_initialize():
    leaky = Leaky("leaky", {"a_per_s": -2.0})  # accepted when set ...
    with pytest.raises(ConfigError, match=r"leaky\.a_per_s must be > 0"):
        leaky.initialize()  # ... rejected when the block enters initialisation


# -- inputs and outputs ---------------------------------------------------------------


def test_set_inputs_get_outputs_with_direct_feedthrough():
    g = Gain("g", {"k": -4.0, "offset": 0.5})
    g.initialize()
    assert float(g.get_outputs()["y"]) == -4.0 * 1.5 + 0.5  # start value of u
    g.set_inputs({"u": np.asarray(2.0)})
    assert g.get_outputs() == {"y": -4.0 * 2.0 + 0.5}  # seen at once, no step needed
    assert list(g.get_outputs(["y"])) == ["y"]


def test_set_inputs_rejects_outputs_and_unknown_names():
    g = Gain("g")
    with pytest.raises(ConfigError, match=r"g\.y is not an input"):
        g.set_inputs({"y": np.asarray(1.0)})
    with pytest.raises(ConfigError, match="has no variable 'w'"):
        g.set_inputs({"w": np.asarray(1.0)})


def test_integrator_exact_discrete_solution_and_time():
    integ = Integrator("i", {"x0": 0.25})
    integ.initialize(t0=1.0)
    h, us = 0.1, [1.0, -2.0, 0.5, 4.0]
    t = 1.0
    for u in us:
        integ.set_inputs({"u": np.asarray(u)})
        integ.do_step(t, h)
        t += h
    assert integ.get_outputs()["y"] == pytest.approx(0.25 + h * sum(us), abs=1e-15)
    assert integ.time == pytest.approx(1.4, abs=1e-15)


def test_output_dependencies():
    assert Gain("g").output_dependencies() == {"y": ("u",)}
    assert Integrator("i").output_dependencies() == {"y": (), "E_stored_x_J": ()}
    assert Sine("s").output_dependencies() == {"y": ()}


# -- state rollback -------------------------------------------------------------------


def test_get_set_state_rolls_a_step_back_exactly():
    integ = Leaky("l", {"a_per_s": 3.0, "x0": 2.0})
    integ.initialize()
    for k in range(3):
        integ.set_inputs({"u": np.asarray(float(k))})
        integ.do_step(0.1 * k, 0.1)
    snapshot = integ.get_state()
    x_before, t_before = float(integ.get_outputs()["x"]), integ.time

    integ.set_inputs({"u": np.asarray(7.0)})
    integ.do_step(t_before, 0.1)
    first = float(integ.get_outputs()["x"])
    assert first != x_before

    # mutating the block after the snapshot must not touch the snapshot
    integ.set_inputs({"u": np.asarray(-100.0)})
    integ.do_step(integ.time, 0.1)

    integ.set_state(snapshot)
    assert integ.time == t_before and float(integ.get_outputs()["x"]) == x_before
    assert float(integ.inputs["u"]) == 2.0  # the inputs are part of the snapshot
    integ.set_inputs({"u": np.asarray(7.0)})
    integ.do_step(t_before, 0.1)
    assert float(integ.get_outputs()["x"]) == first  # bit-for-bit the same step
    e = math.exp(-0.3)
    assert first == pytest.approx(e * x_before + (1 - e) * 7.0 / 3.0, rel=1e-14)

    # a snapshot can be restored more than once
    integ.set_state(snapshot)
    assert float(integ.get_outputs()["x"]) == x_before


# -- ledger names ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, expected",
    [
        ("E_loss_copper_J", ("loss", "copper")),
        ("E_port_terminal_J", ("port", "terminal")),
        ("E_stored_kinetic_rotor_J", ("stored", "kinetic_rotor")),
        ("E_in_drive_J", ("in", "drive")),
        ("E_delivered_load_J", ("delivered", "load")),
        ("E_heat_copper_J", None),  # unknown kind
        ("E_loss_J", None),  # no mechanism
        ("E_loss__J", None),  # empty mechanism
        ("E_loss_copper", None),  # no _J suffix
        ("loss_copper_J", None),  # no E_ prefix
        ("terminal_voltage_V", None),
    ],
)
def test_parse_ledger_name(name, expected):
    assert parse_ledger_name(name) == expected


def test_ledger_names_of_a_block():
    assert Integrator("i").ledger_names() == ["E_stored_x_J"]
    assert Gain("g").ledger_names() == []


# -- batches --------------------------------------------------------------------------


def test_batch_block_matches_scalar_runs_and_closed_form():
    a, x0, u, h, n = np.array([0.5, 1.0, 4.0]), np.array([1.0, -2.0, 3.0]), 0.75, 0.05, 40
    batch = Leaky("l", {"a_per_s": a, "x0": x0}, batch_shape=(3,))
    scalars = [Leaky("l", {"a_per_s": a[j], "x0": x0[j]}) for j in range(3)]
    for b in (batch, *scalars):
        b.initialize()
    for k in range(n):
        for b in (batch, *scalars):
            b.set_inputs({"u": np.full(b.batch_shape, u)})
            b.do_step(k * h, h)
    xb = batch.get_outputs()["x"]
    assert xb.shape == (3,)
    np.testing.assert_array_equal(xb, [float(s.get_outputs()["x"]) for s in scalars])
    # closed form of the exact discretisation: x_n = e^n x0 + (1 - e^n) u / a
    en = np.exp(-a * h) ** n
    np.testing.assert_allclose(xb, en * x0 + (1 - en) * u / a, rtol=1e-12)


def test_batch_broadcasts_scalar_parameters_and_inputs():
    g = Gain("g", {"k": np.array([1.0, 2.0, 3.0])}, batch_shape=(3,))
    assert g.params["offset"].shape == (3,) and g.inputs["u"].shape == (3,)
    g.initialize()
    np.testing.assert_array_equal(g.get_outputs()["y"], [1.5, 3.0, 4.5])
