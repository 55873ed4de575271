"""A run continued from an earlier run's states (``run(..., t0, states)``)."""

import dataclasses

import pytest

from cosim import scenario
from cosim.errors import ConfigError
from cosim.run import run


def test_an_override_a_continued_component_would_drop_is_named():
    """A component continued from a snapshot keeps the snapshot's parameters: an override
    that differs from them is an error naming it, not silently replaced; an equal one, or one
    of a component started afresh, runs, and the equal one continues the first run exactly
    (its harvest over both halves is the harvest of one run over the whole)."""
    sc = dataclasses.replace(scenario.load("builtin:thesis_transient"), duration_s=0.05)
    whole = run(dataclasses.replace(sc, duration_s=0.1), {"generator.resistance_ohm": 30.0})
    first = run(sc, {"generator.resistance_ohm": 30.0})
    states = first.final_states(list(first.system.components))
    with pytest.raises(ConfigError, match=r"generator\.resistance_ohm = 40\.0.*is 30\.0"):
        run(sc, {"generator.resistance_ohm": 40.0}, t0=0.05, states=states)
    second = run(sc, {"generator.resistance_ohm": 30.0}, t0=0.05, states=states)
    halves = sum(r.metrics["harvested_electrical_J"] for r in (first, second))
    assert halves == pytest.approx(whole.metrics["harvested_electrical_J"], rel=1e-9)
    fresh = {n: s for n, s in states.items() if n != "load"}
    run(sc, {"load.resistance_ohm": 80.0}, t0=0.05, states=fresh)  # the load starts afresh
