"""Connections are explicit: a scenario whose input is left unconnected is refused, naming it,
unless the block declares the input optional or the scenario sets it as a constant."""

from __future__ import annotations

import importlib.resources

import pytest
from conftest import with_duration

from cosim import scenario
from cosim.cli import main
from cosim.errors import ConfigError

DEFAULT = (importlib.resources.files("cosim.scenarios") / "thesis_transient.toml").read_text()


def parsed(text):
    return scenario.parse(text, "test.toml")


def test_dropping_load_to_generator_is_an_error_not_a_short_circuit():
    text = DEFAULT.replace('  "load -> generator",\n', "")
    assert text != DEFAULT
    with pytest.raises(
        ConfigError, match=r"input generator\.terminal_source_voltage_V .* is not connected"
    ):
        parsed(text).build()


def test_the_message_says_how_to_set_a_constant(tmp_path, capsys):
    path = tmp_path / "open.toml"
    path.write_text(with_duration(DEFAULT.replace('  "load -> generator",\n', ""), 0.01))
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "[components.generator] inputs = { terminal_source_voltage_V = VALUE }" in err
    assert not (tmp_path / "out").exists()


def test_constants_set_the_input_and_satisfy_the_check():
    """A generator into a constant Thevenin source (0 V behind 59 Ohm) is the 59-Ohm load itself."""
    text = DEFAULT.replace('  "generator -> load",\n', "").replace('  "load -> generator",\n', "")
    text = text.replace(
        'type = "generator:DCGenerator"',
        'type = "generator:DCGenerator"\n'
        "inputs = { terminal_source_voltage_V = 0.0, terminal_resistance_ohm = 59.0 }",
    )
    text = text.replace(
        '[components.load]\ntype = "electrical.resistor:Resistor"\n'
        "parameters = { resistance_ohm = 59.0 }\n",
        "",
    )
    short = parsed(text)
    short.duration_s = 0.5
    from cosim.run import run

    constant = run(short)
    full = parsed(DEFAULT)
    full.duration_s = 0.5
    wired = run(full)
    assert constant.metrics["harvested_electrical_J"] == pytest.approx(
        wired.metrics["harvested_electrical_J"], rel=1e-12
    )


@pytest.mark.parametrize(
    "inputs, message",
    [
        ("{ nosuch = 1.0 }", "has no variable 'nosuch'"),
        ("{ emf_V = 1.0 }", "emf_V is an output, not an input"),
        ('{ shaft_speed_rad_s = "fast" }', "must be a number"),
    ],
)
def test_bad_constants_are_named(inputs, message):
    text = DEFAULT.replace(
        'type = "generator:DCGenerator"', f'type = "generator:DCGenerator"\ninputs = {inputs}'
    )
    with pytest.raises(ConfigError, match=message):
        parsed(text).build()


def test_optional_inputs_may_stay_unconnected():
    # the node's PMIC load switch and the resistor's open-circuit voltage are declared optional
    sc = scenario.load("scenarios/chain_active_supercap_tpms.toml")
    system = sc.build()
    assert ("node", "supply_enable") not in system.source_of
