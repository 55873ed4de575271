"""System wiring and the fixed-step master, against exact discrete results."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from python_blocks import Integrator

from cosim import ledger, scenario
from cosim.block import Block, energy, inp, out, param
from cosim.errors import ConfigError, SimulationError
from cosim.master import Master
from cosim.run import run
from cosim.system import Connection, System

# -- test-only blocks -----------------------------------------------------------------


class Sine(Block):
    """y = sin(t), a closed form of the block's own time."""

    variables = (out("y", "1", "sin(t)"),)

    def outputs(self):
        return {"y": np.sin(self.time) + 0.0}

    def advance(self, t, h):
        pass


class Gain(Block):
    """y = k u, direct feedthrough."""

    variables = (param("k", 1.0, "1", "gain"), inp("u", "1", "input"), out("y", "1", "k u", ("u",)))

    def outputs(self):
        return {"y": self.params["k"] * self.inputs["u"]}

    def advance(self, t, h):
        pass


class NoStartGain(Gain):
    """A gain whose input has no start value: it must be connected."""

    variables = (
        param("k", 1.0, "1", "gain"),
        inp("u", "1", "input", start=None),
        out("y", "1", "k u", ("u",)),
    )


class SampledGain(Block):
    """y = -a u, but sampled: the output is the input held over the last step
    times -a, so it has no direct feedthrough (a controller with one step of latency)."""

    variables = (
        param("a", 1.0, "1", "gain"),
        param("y0", 0.0, "1", "initial output"),
        inp("u", "1", "input"),
        out("y", "1", "-a u(t - h)"),
    )

    def initial_state(self):
        return {"y": self.params["y0"]}

    def outputs(self):
        return {"y": self.state["y"]}

    def advance(self, t, h):
        self.state["y"] = -self.params["a"] * self.inputs["u"]


class Volts(Block):
    variables = (out("v", "V", "a voltage"),)

    def outputs(self):
        return {"v": np.asarray(1.0)}

    def advance(self, t, h):
        pass


class Amps(Block):
    variables = (inp("v", "A", "not a voltage"), out("i", "A", "current"))

    def outputs(self):
        return {"i": self.inputs["v"]}

    def advance(self, t, h):
        pass


class Multi(Block):
    variables = (out("x", "1", ""), out("y", "1", ""), out("z", "1", ""))

    def outputs(self):
        return {"x": np.asarray(1.0), "y": np.asarray(2.0), "z": np.asarray(3.0)}

    def advance(self, t, h):
        pass


class Sink(Block):
    variables = (
        inp("x", "1", ""),
        inp("y", "1", ""),
        inp("w", "1", "", start=5.0),
        out("s", "1", "", ("x", "y", "w")),
    )

    def outputs(self):
        return {"s": self.inputs["x"] + 10 * self.inputs["y"] + 100 * self.inputs["w"]}

    def advance(self, t, h):
        pass


class NaNAfter(Block):
    """Outputs 1 until t_bad, then NaN."""

    variables = (param("t_bad", 0.3, "s", ""), out("y", "1", ""))

    def outputs(self):
        return {"y": np.asarray(np.nan if self.time >= self.params["t_bad"] - 1e-12 else 1.0)}

    def advance(self, t, h):
        pass


class Exp(Block):
    """y = c exp(r t)."""

    variables = (param("r", 100.0, "1/s", ""), param("c", 1.0, "1", ""), out("y", "1", ""))

    def outputs(self):
        return {"y": self.params["c"] * np.exp(self.params["r"] * self.time)}

    def advance(self, t, h):
        pass


def sine_chain(*extra):
    return {"src": Sine("src"), "int": Integrator("int"), **{b.name: b for b in extra}}


# -- Jacobi vs Gauss-Seidel: exact discrete sequences ---------------------------------


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_source_integrator_chain_exact(algorithm):
    h, n = 0.05, 60
    system = System(sine_chain(), ["src.y -> int.u"])
    df = Master(system, h, algorithm).run(n * h, record=["int.y", "src.y"])
    k = np.arange(n + 1)
    # Jacobi integrates the source's output at the start of each step (sin t_k),
    # Gauss-Seidel the fresh one at its end (sin t_{k+1}): the two closed sums
    #   h sum_{j=0}^{k-1} sin(j h)  and  h sum_{j=1}^{k} sin(j h)
    # with sum_{j=1}^{k} sin(j h) = sin(k h / 2) sin((k + 1) h / 2) / sin(h / 2).
    upto = np.sin(k * h / 2) * np.sin((k + 1) * h / 2) / math.sin(h / 2)
    expected = h * (upto - np.sin(k * h)) if algorithm == "jacobi" else h * upto
    np.testing.assert_allclose(df["int.y"].to_numpy(), expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(df["src.y"].to_numpy(), np.sin(k * h), rtol=0, atol=1e-15)


def test_progress_is_reported_about_a_thousand_times_up_to_the_last_step():
    calls = []
    Master(System(sine_chain(), ["src.y -> int.u"]), 1e-3).run(
        2.5, progress=lambda k, n: calls.append((k, n))
    )
    done = [k for k, _ in calls]
    assert {n for _, n in calls} == {2500} and done[-1] == 2500 and done == sorted(set(done))
    assert 900 <= len(calls) <= 1300


@pytest.mark.parametrize("first", ["plant", "ctrl"])
def test_split_linear_decay_amplification_factors(first):
    """x' = -a x split into an integrator (plant) and a sampled gain (ctrl).

    Gauss-Seidel: x_{n+1} = (1 - a h) x_n whichever block steps first.
    Jacobi: x_{n+1} = x_n - a h x_{n-1} (ctrl sees x one step late), whose
    amplification factors are the roots of l^2 - l + a h = 0."""
    a, h, x0, n = 2.0, 0.1, 1.5, 30
    blocks = {
        "plant": Integrator("plant", {"x0": x0}),
        "ctrl": SampledGain("ctrl", {"a": a, "y0": -a * x0}),
    }
    if first == "ctrl":
        blocks = dict(reversed(list(blocks.items())))
    conns = ["plant.y -> ctrl.u", "ctrl.y -> plant.u"]
    k = np.arange(n + 1)

    gs = (
        Master(System(blocks, conns), h, "gauss-seidel")
        .run(n * h, record=["plant.y"])["plant.y"]
        .to_numpy()
    )
    np.testing.assert_allclose(gs, x0 * (1 - a * h) ** k, rtol=1e-12)

    jac = (
        Master(System(blocks, conns), h, "jacobi")
        .run(n * h, record=["plant.y"])["plant.y"]
        .to_numpy()
    )
    disc = math.sqrt(1 - 4 * a * h)
    l1, l2 = (1 + disc) / 2, (1 - disc) / 2
    x1 = (1 - a * h) * x0  # first step: ctrl's initial output is -a x0
    c1 = (x1 - l2 * x0) / (l1 - l2)
    c2 = x0 - c1
    np.testing.assert_allclose(jac, c1 * l1**k + c2 * l2**k, rtol=1e-10)
    assert not np.allclose(jac, gs)  # the two schemes really differ


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_iterated_group_solves_the_coupling_implicitly(algorithm):
    """Iterating plant + ctrl with rollback until consistent makes x' = -a x
    backward Euler: x_{n+1} = x_n / (1 + a h)."""
    a, h, x0, n = 2.0, 0.1, 1.5, 30
    blocks = {
        "plant": Integrator("plant", {"x0": x0}),
        "ctrl": SampledGain("ctrl", {"a": a, "y0": -a * x0}),
    }
    master = Master(
        System(blocks, ["plant.y -> ctrl.u", "ctrl.y -> plant.u"]),
        h,
        algorithm,
        iterate=[["plant", "ctrl"]],
        tolerance=1e-13,
    )
    x = master.run(n * h, record=["plant.y"])["plant.y"].to_numpy()
    np.testing.assert_allclose(x[1:], x0 / (1 + a * h) ** np.arange(1, n + 1), rtol=1e-11)
    assert master.iterations > 10 * n  # contraction 0.2 per pass: it really iterated


def test_iterated_group_that_cannot_converge_is_an_error():
    blocks = {
        "plant": Integrator("plant", {"x0": 1.0}),
        "ctrl": SampledGain("ctrl", {"a": 30.0, "y0": -30.0}),
    }
    master = Master(
        System(blocks, ["plant.y -> ctrl.u", "ctrl.y -> plant.u"]), 0.1, iterate=[["plant", "ctrl"]]
    )
    with pytest.raises(
        SimulationError, match=r"iterate group \['plant', 'ctrl'\] did not converge"
    ):
        master.run(1.0)


def test_iterate_group_with_unknown_component():
    blocks = {"plant": Integrator("plant"), "ctrl": SampledGain("ctrl")}
    with pytest.raises(ConfigError, match="unknown component 'nope'"):
        Master(
            System(blocks, ["plant.y -> ctrl.u", "ctrl.y -> plant.u"]),
            0.1,
            iterate=[["plant", "nope"]],
        )


# -- Gauss-Seidel order ---------------------------------------------------------------


def test_gauss_seidel_order_upstream_first_whatever_the_declaration_order():
    log = []
    conns = ["src.y -> a.u", "a.y -> b.u", "b.y -> c.u"]
    for perm in itertools.permutations(["c", "a", "src", "b"]):
        blocks = {"src": Sine("src")}
        for name in "abc":
            blocks[name] = Integrator(name)
            blocks[name].log = log
        system = System({n: blocks[n] for n in perm}, conns)
        assert system.stepping_order == ["src", "a", "b", "c"], perm
        log.clear()
        master = Master(system, 0.1, "gauss-seidel")
        master.initialize()
        master.step()
        assert log == ["a", "b", "c"]
        # each integrator already saw its upstream's fresh value: after one GS step
        # a = h sin(h), b = h a, c = h b
        h = 0.1
        assert float(master.values[("c", "y")]) == pytest.approx(h**3 * math.sin(h), rel=1e-14)


def test_gauss_seidel_order_inside_a_loop_starts_where_the_loop_is_fed():
    blocks = {
        "ctrl": SampledGain("ctrl"),
        "plant": Integrator("plant"),
        "src": Sine("src"),
        "sum": Sink("sum"),
    }
    conns = ["src.y -> sum.x", "ctrl.y -> sum.y", "sum.s -> plant.u", "plant.y -> ctrl.u"]
    # the loop sum -> plant -> ctrl -> sum is entered from src at sum
    assert System(blocks, conns).stepping_order == ["src", "sum", "plant", "ctrl"]


def test_the_orders_kept_per_structure_are_the_ones_derived_afresh():
    from cosim import system as system_module

    def chain(conns):
        return System({"src": Sine("src"), **{n: Integrator(n) for n in "abc"}}, conns)

    forward = ["src.y -> a.u", "a.y -> b.u", "b.y -> c.u"]
    backward = ["src.y -> c.u", "c.y -> b.u", "b.y -> a.u"]
    first = chain(forward)
    kept = len(system_module._GRAPHS)
    again = chain(forward)  # new blocks, same structure: served from what was kept
    assert len(system_module._GRAPHS) == kept
    other = chain(backward)  # same blocks' classes, other wiring: derived anew
    for system in (first, again, other):
        assert system.stepping_order == system._gauss_seidel_order()
        assert system.feedthrough_order == system._feedthrough_order()
        assert system.bonds == system._bonds()
    assert again.stepping_order == ["src", "a", "b", "c"]
    assert other.stepping_order == ["src", "c", "b", "a"]
    again.stepping_order.reverse()  # a system's lists are its own
    assert chain(forward).stepping_order == ["src", "a", "b", "c"]


# -- direct feedthrough ---------------------------------------------------------------


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_feedthrough_outputs_and_recorded_inputs_are_consistent(algorithm):
    h, n, k = 0.1, 20, -3.0
    system = System(sine_chain(Gain("gain", {"k": k})), ["src.y -> gain.u", "gain.y -> int.u"])
    assert system.feedthrough_order == ["gain"]
    df = Master(system, h, algorithm).run(
        n * h, record=["src.y", "gain.u", "gain.y", "int.u", "int.y"]
    )
    t = np.arange(n + 1) * h
    np.testing.assert_allclose(
        df["gain.y"], k * np.sin(t), atol=1e-15
    )  # output at t sees its input at t
    np.testing.assert_array_equal(df["gain.u"], df["src.y"])  # recorded inputs are the values at t,
    np.testing.assert_array_equal(df["int.u"], df["gain.y"])  # not those held over the last step
    kk = np.arange(n + 1)
    upto = np.sin(kk * h / 2) * np.sin((kk + 1) * h / 2) / math.sin(h / 2)
    expected = k * h * (upto - np.sin(kk * h) if algorithm == "jacobi" else upto)
    np.testing.assert_allclose(df["int.y"], expected, rtol=1e-12, atol=1e-15)


def test_feedthrough_chain_of_gains_refreshed_in_dependency_order():
    blocks = {"g2": Gain("g2", {"k": 5.0}), "g1": Gain("g1", {"k": -2.0}), "src": Sine("src")}
    system = System(blocks, ["g1.y -> g2.u", "src.y -> g1.u"])
    assert system.feedthrough_order == ["g1", "g2"]
    df = Master(system, 0.25, "jacobi").run(1.0, record=["g2.y"])
    np.testing.assert_allclose(df["g2.y"], -10 * np.sin(np.arange(5) * 0.25), atol=1e-15)


def test_connected_input_without_start_value_is_initialised_from_its_source():
    system = System({"src": Sine("src"), "g": NoStartGain("g", {"k": 2.0})}, ["src.y -> g.u"])
    df = Master(system, 0.5, "gauss-seidel").run(1.0, record=["g.y"])
    np.testing.assert_allclose(df["g.y"], 2 * np.sin([0.0, 0.5, 1.0]), atol=1e-15)


def test_algebraic_loop_names_the_variables_of_the_loop():
    blocks = {"g1": Gain("g1"), "g2": Gain("g2"), "src": Sine("src"), "int": Integrator("int")}
    with pytest.raises(ConfigError, match="algebraic loop") as err:
        System(blocks, ["g1.y -> g2.u", "g2.y -> g1.u", "src.y -> int.u"])
    cycle = str(err.value).split(": ", 1)[1].split(" -> ")
    assert cycle[0] == cycle[-1]  # a closed path ...
    assert len(cycle) == 5  # ... of the four variables, each once
    assert set(cycle) == {"g1.u", "g1.y", "g2.u", "g2.y"}


def test_loop_through_a_block_without_feedthrough_is_not_algebraic():
    system = System({"g": Gain("g"), "i": Integrator("i")}, ["g.y -> i.u", "i.y -> g.u"])
    assert system.feedthrough_order == ["g"]


# -- wiring errors ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "conns, message",
    [
        (["nope.y -> int.u"], r"unknown component 'nope'; components: src, int"),
        (["src.nope -> int.u"], r"component 'src' has no variable 'nope'; valid: y"),
        (["src.y -> int.nope"], r"component 'int' has no variable 'nope'; valid: u, x0, y"),
        (["src.y -> int.y"], r"connection src\.y -> int\.y connects two outputs"),
        (["int.u -> int.u"], r"int\.u is a input, not an output"),
        (["src.y -> int.x0"], r"int\.x0 is a parameter, not an input"),
        (
            ["src.y -> int.u", "src.y -> int.u"],
            r"input int\.u is connected twice \(from src\.y and src\.y\)",
        ),
        (["src.y"], r"must look like 'a\.x -> b\.y' or 'a -> b'"),
        (["src.y -> int"], r"connection end 'int' must look like 'component\.variable'"),
    ],
)
def test_wiring_errors_name_the_culprit(conns, message):
    with pytest.raises(ConfigError, match=message):
        System(sine_chain(), conns)


def test_input_connected_twice_from_different_sources():
    blocks = sine_chain(Sine("src2"))
    with pytest.raises(
        ConfigError, match=r"input int\.u is connected twice \(from src\.y and src2\.y\)"
    ):
        System(blocks, ["src.y -> int.u", Connection(("src2", "y"), ("int", "u"))])


def test_unconnected_input_without_start_value():
    with pytest.raises(ConfigError, match=r"input g\.u is not connected and has no start value"):
        System({"g": NoStartGain("g")}, [])
    # an input with a start value may stay unconnected
    System({"g": Gain("g")}, [])


def test_unit_mismatch():
    with pytest.raises(ConfigError, match=r"volts\.v -> amps\.v: unit mismatch, 'V' -> 'A'"):
        System({"volts": Volts("volts"), "amps": Amps("amps")}, ["volts -> amps"])


# -- a -> b expansion -------------------------------------------------------------------


def test_same_name_expansion():
    system = System({"m": Multi("m"), "s": Sink("s")}, ["m -> s"])
    assert system.connections == [
        Connection(("m", "x"), ("s", "x")),
        Connection(("m", "y"), ("s", "y")),
    ]
    master = Master(system, 1.0)
    master.initialize()
    assert float(master.values[("s", "s")]) == 1 + 10 * 2 + 100 * 5  # w keeps its start value


def test_expansion_errors():
    with pytest.raises(ConfigError, match=r"unknown component 'q'"):
        System({"m": Multi("m"), "s": Sink("s")}, ["m -> q"])
    with pytest.raises(ConfigError, match=r"no output of 's' has the name of an input of 'm'"):
        System({"m": Multi("m"), "s": Sink("s")}, ["s -> m"])


# -- run-time errors --------------------------------------------------------------------


def test_nan_output_names_variable_and_time():
    system = System(
        {"bad": NaNAfter("bad", {"t_bad": 0.3}), "int": Integrator("int")}, ["bad.y -> int.u"]
    )
    with pytest.raises(SimulationError, match=r"^bad\.y is not finite at t = 0\.3 s"):
        Master(system, 0.1).run(1.0)


def test_divergence_beyond_the_limit():
    # exp(100 t) passes 1e9 between t = 0.20 and 0.21
    system = System({"blow": Exp("blow")}, [])
    with pytest.raises(SimulationError, match=r"^blow\.y diverged beyond 1e\+09 at t = 0\.21 s"):
        Master(system, 0.01).run(1.0)
    with pytest.raises(SimulationError, match=r"^blow\.y diverged beyond 1000 at t = 0\.07 s"):
        Master(System({"blow": Exp("blow")}, []), 0.01, divergence_limit=1e3).run(1.0)


def test_divergence_limit_applies_to_each_value_not_their_sum():
    blocks = {"a": Exp("a", {"r": 0.0, "c": 0.6e9}), "b": Exp("b", {"r": 0.0, "c": -0.6e9})}
    df = Master(System(blocks, []), 0.1).run(0.3, record=["a.y", "b.y"])
    assert list(df["a.y"]) == [0.6e9] * 4


def test_master_argument_errors():
    system = System(sine_chain(), ["src.y -> int.u"])
    with pytest.raises(ConfigError, match="algorithm 'euler'"):
        Master(system, 0.1, "euler")
    with pytest.raises(ConfigError, match="macro step must be > 0 s"):
        Master(system, 0.0)
    with pytest.raises(
        ConfigError, match=r"duration 1\.05 s is not a multiple of the macro step 0\.1 s"
    ):
        Master(system, 0.1).run(1.05)
    with pytest.raises(ConfigError, match=r"cannot record parameter int\.x0"):
        Master(system, 0.1).run(1.0, record=["int.x0"])
    with pytest.raises(ConfigError, match=r"component 'int' has no variable 'z'"):
        Master(system, 0.1).run(1.0, record=["int.z"])
    with pytest.raises(ConfigError, match=r"unknown component 'nope'"):
        Master(system, 0.1).run(1.0, record=["nope.y"])


# -- recording ----------------------------------------------------------------------------


def test_recording_times_and_columns():
    h, n = 0.1, 25
    master = Master(System(sine_chain(), ["src.y -> int.u"]), h)
    df = master.run(n * h, record=["src.y", "int.u"], record_every=4)
    steps = [0, 4, 8, 12, 16, 20, 24, 25]  # every 4th step and the last one
    assert df.index.name == "time_s" and list(df.columns) == ["src.y", "int.u"]
    np.testing.assert_array_equal(
        df.index.to_numpy(), np.array(steps) * h
    )  # k h, no summed round-off
    np.testing.assert_allclose(
        df["src.y"].to_numpy(), np.sin(np.array(steps) * h), rtol=0, atol=1e-15
    )
    assert master.steps == n and master.time == n * h


# -- the ledger -----------------------------------------------------------------------------


class Pusher(Block):
    """Drives a port 'shaft' at constant speed against a torque input; its
    cumulative port energy starts at an offset (e.g. a block resumed from a saved state)."""

    variables = (
        inp("shaft_torque_Nm", "N.m", ""),
        out("shaft_speed_rad_s", "rad/s", ""),
        energy("port", "shaft", ""),
        energy("in", "motor", ""),
    )

    def initial_state(self):
        return {"E": 7.0, "W": 3.0}

    def outputs(self):
        return {
            "shaft_speed_rad_s": np.asarray(2.0),
            "E_port_shaft_J": self.state["E"],
            "E_in_motor_J": self.state["W"],
        }

    def advance(self, t, h):
        work = 2.0 * self.inputs["shaft_torque_Nm"] * h
        self.state["E"] = self.state["E"] - work
        self.state["W"] = self.state["W"] + work


class Brake(Block):
    """Dissipates what enters its 'shaft' port: torque = c * speed."""

    variables = (
        inp("shaft_speed_rad_s", "rad/s", ""),
        out("shaft_torque_Nm", "N.m", "", ("shaft_speed_rad_s",)),
        energy("port", "shaft", ""),
        energy("loss", "brake", ""),
    )

    def initial_state(self):
        return {"E": 0.0}

    def outputs(self):
        return {
            "shaft_torque_Nm": 0.5 * self.inputs["shaft_speed_rad_s"],
            "E_port_shaft_J": self.state["E"],
            "E_loss_brake_J": self.state["E"],
        }

    def advance(self, t, h):
        self.state["E"] = self.state["E"] + 0.5 * self.inputs["shaft_speed_rad_s"] ** 2 * h


def test_ledger_balance_from_changes_over_the_run():
    system = System(
        {"motor": Pusher("motor"), "brake": Brake("brake")}, ["motor -> brake", "brake -> motor"]
    )
    assert system.bonds == [(("brake", "shaft"), ("motor", "shaft"))]
    master = Master(system, 0.1)
    start = {}
    master.run(1.0, on_start=lambda m: start.update(ledger.snapshot(m)))
    b = ledger.balance(system, start, ledger.snapshot(master))
    # torque 0.5 * 2 = 1 N m at 2 rad/s for 1 s: 2 J in, 2 J dissipated, no coupling error
    assert b.input_J == pytest.approx(2.0, rel=1e-12)
    assert b.losses_J == pytest.approx(2.0, rel=1e-12)
    assert b.coupling_J == pytest.approx(0.0, abs=1e-12)
    assert b.residual_J == pytest.approx(0.0, abs=1e-12)
    energies = dict(zip(b.terms["component"] + "." + b.terms["kind"], b.terms["energy_J"]))
    assert energies["motor.port"] == pytest.approx(-2.0, rel=1e-12)


# -- the real harvester chain -----------------------------------------------------------------


@pytest.fixture(scope="module")
def thesis():
    sc = scenario.load("thesis_transient")
    # 1 s: the coupling's O(h) error of the first swing is still ~1.2e-3 of the
    # input at 0.5 s; by 1 s the input has grown enough for 1e-3 to hold
    sc.duration_s = 1.0
    return sc


def test_thesis_chain_wiring(thesis):
    system = thesis.build()
    assert system.stepping_order == ["wheel", "pendulum", "generator", "load"]
    assert system.feedthrough_order == ["load", "generator"]
    assert system.bonds == [
        (("generator", "shaft"), ("pendulum", "shaft")),
        (("generator", "terminal"), ("load", "terminal")),
    ]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_thesis_chain_energy_balance_closes(thesis, algorithm):
    result = run(
        thesis,
        algorithm=algorithm,
        record=[
            "pendulum.shaft_torque_Nm",
            "generator.shaft_torque_Nm",
            "generator.terminal_voltage_V",
            "generator.terminal_current_A",
        ],
    )
    assert result.algorithm == algorithm and result.steps == 1000
    assert result.series.index[-1] == 1.0
    b = result.balance.as_dict()
    assert b["input_J"] > 1e-4
    assert abs(b["relative_residual"]) < 1e-3
    assert abs(b["unexplained_J"]) < 1e-9
    assert b["unexplained_J"] == pytest.approx(b["residual_J"] - b["coupling_J"], abs=1e-18)
    s = result.series
    # the torque the pendulum receives is the generator's torque at the same time
    np.testing.assert_array_equal(s["pendulum.shaft_torque_Nm"], s["generator.shaft_torque_Nm"])
    # the load's Ohm's law, seen from the generator's terminals
    np.testing.assert_allclose(
        s["generator.terminal_voltage_V"],
        59.0 * s["generator.terminal_current_A"],
        rtol=1e-12,
        atol=0,
    )
