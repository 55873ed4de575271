"""Three engines, one macro step (cosim.plan): the compiled engine and every component
exported as an FMU (stepped by the FMU loop, ``cosim.master._FMULoop``, or through the block
protocol where the loop does not go) equal the Python master on every shipped scenario: every
output of every component, every ledger term, the metrics."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from comparisons import assert_same, every_output
from conftest import loops_taken

from cosim import scenario
from cosim.errors import ConfigError
from cosim.export.as_fmus import with_fmus
from cosim.run import run, run_batch

pytestmark = pytest.mark.slow  # a compiled loop per shipped scenario, FMUs of every one

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))


def short(name, seconds=0.3):
    sc = scenario.load(str(ROOT / "scenarios" / f"{name}.toml"))
    return dataclasses.replace(sc, duration_s=seconds)


@pytest.mark.parametrize("name", SCENARIOS)
def test_compiled_equals_python_on_every_shipped_scenario(name):
    sc = short(name)
    python = run(sc, record=every_output(sc), engine="python")
    compiled = run(sc, record=every_output(sc), engine="auto")
    if compiled.engine == "python":  # a user's Python block: the fallback says why
        assert "has no compiled kernel" in compiled.engine_note and "load" in compiled.engine_note
        return
    assert compiled.engine == "compiled" and python.engine == "python"
    assert_same(python, compiled)


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_fmus_equal_python_on_every_shipped_scenario(name, tmp_path, monkeypatch):
    """Every component an FMU of its own class (``run --as-fmu all``): bit for bit the
    Python master.  A system of FMUs alone takes the FMU loop, unless it iterates a coupled
    group (the electrical chains): then the master steps the FMUs through the block protocol."""
    sc = short(name)
    python = run(sc, record=every_output(sc), engine="python")
    fmus = with_fmus(sc, "all", tmp_path)
    taken = loops_taken(monkeypatch)
    through_fmus = run(fmus, record=every_output(sc), engine="auto")
    assert through_fmus.engine == "python" and set(taken) == {not sc.coupling.get("iterate")}
    assert_same(python, through_fmus, tolerance=0.0)


def test_compiled_batch_equals_python_batch():
    sc = short("chain_active_supercap_tpms")
    variants = [
        {"storage.initial_voltage_V": v, "pendulum.mass_kg": m}
        for v, m in ((2.0, 0.01), (2.5, 0.02), (3.0, 0.04))
    ]
    python = run_batch(sc, variants, record=every_output(sc), engine="python")
    compiled = run_batch(sc, variants, record=every_output(sc), engine="compiled")
    for p, c in zip(python, compiled):
        assert_same(p, c)


def test_forcing_the_compiled_engine_on_a_python_block_is_an_error():
    with pytest.raises(ConfigError, match="--engine compiled: load has no compiled kernel"):
        run(short("chain_active_supercap_user"), engine="compiled")
