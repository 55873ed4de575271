"""Batched runs (cosim.run.run_batch): N variants stepped as one NumPy batch give,
variant by variant, what N single runs give; the sweep's --batch uses them."""

from pathlib import Path

import pytest
from comparisons import assert_same_result

from cosim import scenario, sweep
from cosim.errors import ConfigError
from cosim.run import run, run_batch

ROOT = Path(__file__).resolve().parents[2]


def shortened(name, duration):
    sc = scenario.load(str(ROOT / "scenarios" / f"{name}.toml"))
    sc.duration_s = duration
    return sc


@pytest.mark.parametrize(
    "name,key,values",
    [
        ("thesis_transient", "load.resistance_ohm", [1.0, 59.0, 1e4]),  # generator + resistor
        (
            "chain_active_supercap_tpms",
            "storage.initial_voltage_V",
            [0.0, 2.5],
        ),  # iterate group, node
        ("bench_constant_double", "wheel.speed_rpm", [45.0, 120.0]),  # bench command per variant
    ],
)
def test_each_variant_of_a_batch_is_its_single_run(name, key, values):
    sc = shortened(name, 0.5)
    batch = run_batch(sc, [{key: v} for v in values])
    assert [b.variant for b in batch] == list(range(len(values)))
    for value, batched in zip(values, batch):
        single = run(sc, {key: value})
        assert_same_result(batched, single, rtol=1e-12)
        assert (
            dict(((c, p), v) for c, p, v, *_ in batched.parameters)[tuple(key.split("."))] == value
        )
    assert len({b.metrics["harvested_electrical_J"] for b in batch}) == len(
        values
    )  # the variants differ


def test_batch_errors():
    sc = shortened("thesis_transient", 0.01)
    with pytest.raises(ConfigError, match="same parameters"):
        run_batch(sc, [{"load.resistance_ohm": 1.0}, {"pendulum.mass_kg": 0.01}])
    with pytest.raises(ConfigError, match="at least one"):
        run_batch(sc, [])
    with pytest.raises(ConfigError, match="no states of its own"):
        run_batch(sc, [{"load.resistance_ohm": 1.0}, {"load.resistance_ohm": 2.0}])[0].final_states(
            ["load"]
        )
    wltc = shortened("wltc_budget", 0.01)
    with pytest.raises(ConfigError, match="one value for the whole batch"):
        run_batch(wltc, [{"wheel.mass_kg": 1000.0}, {"wheel.mass_kg": 1500.0}])


@pytest.mark.slow
def test_batched_sweep_equals_the_single_runs_and_isolates_failures():
    sc = shortened("thesis_transient", 0.2)
    vary = {"load.resistance_ohm": [10.0, -1.0, 59.0, 200.0, 1e3]}
    table = sweep.run_sweep(sc, vary, jobs=1, progress=False, batch=2)
    assert list(table["load.resistance_ohm"]) == vary["load.resistance_ohm"]
    assert list(table["status"]) == [
        "ok",
        "failed",
        "ok",
        "ok",
        "ok",
    ]  # the bad point's batch was rerun alone
    assert "resistance_ohm" in table.loc[1, "error"]
    for i in (0, 2, 3, 4):
        alone = sweep.run_one(sc, {"load.resistance_ohm": vary["load.resistance_ohm"][i]})
        assert table.loc[i, "harvested_electrical_J"] == pytest.approx(
            alone["harvested_electrical_J"], rel=1e-12
        )
