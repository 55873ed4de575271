"""Temperature as a scenario input: it reaches every block with a temperature, a component's
own value wins, and a part's laws are refused outside its rated range."""

from pathlib import Path

import numpy as np
import pytest
from conftest import short_toml

from cosim import scenario as scenarios
from cosim.components.electrical.supercapacitor import Supercapacitor
from cosim.errors import ConfigError

CHAIN = "scenarios/chain_bridge_supercap_tpms.toml"


def load_with(tmp_path, head="", storage=""):
    """The chain scenario extended by a file of the test's with ``head`` in its [scenario]."""
    path = tmp_path / "chain.toml"
    path.write_text(f'[scenario]\nextends = "{Path(CHAIN).resolve()}"\n{head}\n{storage}')
    return scenarios.load(str(path))


def temperatures(system):
    return {
        name: float(c.params["temperature_C"])
        for name, c in system.components.items()
        if "temperature_C" in c.names("parameter")
    }


def test_scenario_temperature_reaches_every_block_that_has_one(tmp_path):
    system = load_with(tmp_path, "temperature_C = 60.0").build()
    found = temperatures(system)
    assert len(found) >= 2 and set(found.values()) == {60.0}  # the bridge and the supercap
    storage = next(c for c in system.components.values() if isinstance(c, Supercapacitor))
    p = storage.params
    # the module docstring's laws at 60 degC: warm, so C and ESR as at 25 degC, G x 10^(35/60)
    leak = float(p["leakage_current_A"]) * 10 ** (35 / 60) / float(p["rated_voltage_V"])
    parts = storage.kernel_parameters()[6:9]
    np.testing.assert_allclose(parts, [p["capacitance_F"], p["esr_ohm"], leak], rtol=1e-14)


def test_a_components_own_temperature_wins(tmp_path):
    base = load_with(tmp_path, "temperature_C = 60.0").build()
    name = next(n for n, c in base.components.items() if isinstance(c, Supercapacitor))
    system = load_with(
        tmp_path, "temperature_C = 60.0", f"\n[components.{name}.parameters]\ntemperature_C = 5.0\n"
    ).build()
    assert temperatures(system)[name] == 5.0
    assert set(v for n, v in temperatures(system).items() if n != name) == {60.0}


@pytest.mark.parametrize("value", [-30.0, 71.0])
def test_a_temperature_outside_the_rated_range_is_refused(tmp_path, value):
    sc = load_with(tmp_path, f"temperature_C = {value}")
    with pytest.raises(ConfigError, match=r"outside the rated range -25\.\.70 degC"):
        sc.build()


def test_a_text_temperature_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"\[scenario\] temperature_C must be a finite number"):
        scenarios.load(
            str(
                short_toml(
                    tmp_path, 0.2, None, **{"[scenario]": '[scenario]\ntemperature_C = "hot"'}
                )
            )
        )
