"""Every parameter of the electrical chain and the generator declares where its value comes from
(cosim.provenance: DS with its document, SEC, or EST with a range) or is a set-up choice of the
short documented list below; each estimate's range holds its default; a WLTC budget samples the
node's, the storage's and the rectifier's estimates."""

from pathlib import Path

import numpy as np
import pytest

from cosim import scenario as scenarios
from cosim.components.electrical.active_rectifier import ActiveRectifier
from cosim.components.electrical.capacitor import Capacitor
from cosim.components.electrical.pmic import BoostChargerPMIC, HarvestingPMIC
from cosim.components.electrical.resistor import Resistor
from cosim.components.electrical.schottky_bridge import SchottkyBridge
from cosim.components.electrical.supercapacitor import Supercapacitor
from cosim.components.electrical.supplied_active_rectifier import SuppliedActiveRectifier
from cosim.components.electrical.thin_film_cell import ThinFilmCell
from cosim.components.electrical.tpms_node import TPMSNode
from cosim.components.generator import DCGenerator
from cosim.run import parameter_rows
from cosim.uncertainty import estimated_parameters

ROOT = Path(__file__).resolve().parents[2]
TAGGED = (
    ActiveRectifier,
    SuppliedActiveRectifier,
    Capacitor,
    BoostChargerPMIC,
    HarvestingPMIC,
    Resistor,
    SchottkyBridge,
    Supercapacitor,
    ThinFilmCell,
    TPMSNode,
    DCGenerator,
)

SET_UP = {
    # the state at t0 and the first event times: how a run starts, not a property of a part
    "initial_voltage_V",
    "initial_current_A",
    "initial_state_of_charge",
    "initially_driving",
    "measurement_phase_s",
    "frame_phase_s",
    # a switch of the node's behaviour (alert mode after a pressure change)
    "alert_mode",
    # the part's temperature: a scenario input ([scenario] temperature_C)
    "temperature_C",
    # the PMIC's thresholds, set by the design's external resistors
    "overvoltage_V",
    "undervoltage_V",
    "undervoltage_hysteresis_V",
    # numerical: the speed over which the generator's Coulomb friction is smoothed
    "friction_smoothing_rad_s",
}
"""Parameters that are set-up choices and carry no source (by name, in any tagged block)."""


def declared(cls):
    return [v for v in cls.variables if v.causality == "parameter"]


@pytest.mark.parametrize("cls", TAGGED, ids=lambda c: c.__name__)
def test_every_parameter_has_a_source_or_is_a_set_up_choice(cls):
    unsourced = {v.name for v in declared(cls) if v.source is None}
    assert unsourced <= SET_UP, f"{cls.__name__}: parameters without source= {unsourced - SET_UP}"
    sourced_set_up = {v.name for v in declared(cls) if v.source is not None} & SET_UP
    assert not sourced_set_up  # a set-up choice is not given a source


@pytest.mark.parametrize("cls", TAGGED, ids=lambda c: c.__name__)
def test_every_estimate_holds_its_default_and_the_tag_left_the_description(cls):
    for v in declared(cls):
        assert not any(tag in v.description for tag in ("(EST", "(DS", "(SEC")), v.name
        if v.source is not None and v.source.kind == "EST":
            low, high = v.source.range
            assert low <= v.start <= high and low < high, (cls.__name__, v.name)
        if v.source is not None and v.source.kind == "DS":
            assert "datasheet" in v.source.reference or "Guide" in v.source.reference, v.name


def test_the_wltc_budget_samples_the_node_storage_and_rectifier_estimates():
    sc = scenarios.load(str(ROOT / "scenarios" / "wltc_budget.toml"))
    keys = {p.key for p in estimated_parameters(sc.build(), sc)}
    expected = {
        "node.sleep_current_A",
        "node.measurement_charge_C",
        "node.measurement_duration_s",
        "node.bursts_per_frame",
        "node.motion_detection_delay_s",
        "node.brownout_current_A",
        "storage.leakage_current_A",
        "rectifier.on_resistance_ohm",
        "rectifier.off_resistance_ohm",
        "rectifier.threshold_V",
        "rectifier.quiescent_current_A",
        "rectifier.min_supply_V",
        "rectifier.body_saturation_current_A",
        "rectifier.body_ideality",
    }
    assert keys >= expected
    # the generator's datasheet values and the node's sourced figures are not sampled
    assert not {k for k in keys if k.startswith("generator.")}
    assert "node.transmit_current_A" not in keys and "storage.capacitance_F" not in keys


def test_the_parameter_table_shows_tag_reference_and_range():
    sc = scenarios.load(str(ROOT / "scenarios" / "wltc_budget.toml"))
    rows = {(c, p): text for c, p, _, _, text in parameter_rows(sc, sc.build())}
    assert rows["storage", "leakage_current_A"].endswith(
        "EST 1e-06..7e-06 A: 0.1-0.47 F 5.5 V EDLC datasheets: 3-7 uA after 72 h at 25 degC, "
        "< 30 uA at 85 degC"
    )
    assert (
        "; DS SP37 ROM Library Function Guide rev. 1.0, Table 164"
        in rows["node", "burst_duration_s"]
    )
    assert rows["storage", "initial_voltage_V"].endswith("scenario value")


def test_a_sampled_burst_count_is_rounded_in_the_kernel():
    """bursts_per_frame is sampled over [1, 6] as a real number; the node's kernel rounds it:
    2.6 bursts cost what 3 do."""
    charges = []
    for bursts in (2.6, 3.0, 3.4):
        node = TPMSNode("node")
        node.set_parameters({"bursts_per_frame": bursts, "initially_driving": 1.0})
        node.initialize(0.0)
        node.set_inputs(
            {
                "supply_source_voltage_V": np.float64(2.5),
                "supply_resistance_ohm": np.float64(0.0),
                "vehicle_speed_kmh": np.float64(50.0),
            }
        )
        node.do_step(0.0, 0.1)  # the frame slot at t = 0
        charges.append(float(node.get_outputs()["E_delivered_transmit_J"]))
    assert charges[0] == charges[1] == charges[2] > 0
    assert charges[1] == pytest.approx(3 * 9e-3 * 9.1e-3 * 2.5, rel=1e-12)
