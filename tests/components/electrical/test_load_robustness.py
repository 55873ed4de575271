"""The load-robustness matrix: at the default macro step (1 ms), every load the
generator can be given stays stable and matches a monolithic reference of the
same circuit within 1 % on the harvested electrical energy.

* direct resistive loads on the thesis transient (3 s, pendulum + generator +
  resistor; reference: tests/monolithic.py with tolerances scaled to the load):
  a 1 uOhm resistor, 1, 59, 200, 1e4, 1e6 ohm and a 1 GOhm resistor; and the
  exact short (0 Ohm) and open (inf) circuits, at 1 ms and 20 ms, against their
  closed forms (no current / no voltage) and the 1 uOhm / 1 GOhm limits;
* each rectifier (passive BAT54 bridge, active bridge, PMIC) with each storage
  (1 mF capacitor from 0 V, 0.22 F supercapacitor at 2.5 V, thin-film cell at
  SoC 0.5) and a TPMS node in alert mode, the generator driven at a prescribed
  speed W sin(2 pi 2.5 Hz t) (1 s; reference: tests/electrical_reference.py).

``python tests/components/electrical/test_load_robustness.py`` prints the figures.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from electrical_reference import PMIC, Bridge, PrescribedDrive, chain, diode, switch  # noqa: E402
from monolithic import scenario_params, thesis_chain  # noqa: E402

from cosim import scenario  # noqa: E402
from cosim.components.electrical.active_rectifier import ActiveRectifier  # noqa: E402
from cosim.components.electrical.bridge import emission_voltage  # noqa: E402
from cosim.components.electrical.capacitor import Capacitor  # noqa: E402
from cosim.components.electrical.pmic import HarvestingPMIC, efficiency  # noqa: E402
from cosim.components.electrical.schottky_bridge import SchottkyBridge  # noqa: E402
from cosim.components.electrical.supercapacitor import Supercapacitor  # noqa: E402
from cosim.components.electrical.thin_film_cell import ThinFilmCell  # noqa: E402
from cosim.components.electrical.tpms_node import TPMSNode  # noqa: E402
from cosim.components.generator import DCGenerator  # noqa: E402
from cosim.master import Master  # noqa: E402
from cosim.run import run  # noqa: E402
from cosim.system import System  # noqa: E402

STEP_S = 1e-3
RESISTIVE_S = 3.0
ELECTRICAL_S = 1.0
LOADS_OHM = {
    "short (1 uOhm)": 1e-6,
    "1 ohm": 1.0,
    "59 ohm": 59.0,
    "200 ohm": 200.0,
    "10 kohm": 1e4,
    "1 Mohm": 1e6,
    "open (1 GOhm)": 1e9,
}
RECTIFIERS = {"bridge": SchottkyBridge, "active": ActiveRectifier, "pmic": HarvestingPMIC}
STORAGES = {
    "capacitor": (Capacitor, {}),
    "supercap": (Supercapacitor, {"initial_voltage_V": 2.5}),
    "cell": (ThinFilmCell, {}),
}
# speed amplitudes [rad/s]: emf peaks of 2 V (empty capacitor; PMIC), 4.4 V (2.5 V supercap),
# 5.8 V (cell)
AMPLITUDE = {"capacitor": 72.0, "supercap": 160.0, "cell": 210.0}
NODE = {
    "alert_mode": 1.0,
    "frame_phase_s": 0.5,
    "measurement_phase_s": 0.2,
    "initially_driving": 1.0,
}


def floats(block):
    return {k: float(v) for k, v in block.params.items()}


# -- resistive loads ------------------------------------------------------------------------------


def resistive_case(load_ohm):
    """(co-simulated, reference) harvested energy [J] of the thesis transient into ``load_ohm``."""
    sc = scenario.load("thesis_transient")
    sc.duration_s = RESISTIVE_S
    overrides = {"load.resistance_ohm": load_ohm}
    harvested = run(sc, overrides=overrides, step_s=STEP_S).metrics["harvested_electrical_J"]
    params = scenario_params(sc.build(overrides))
    r_total = params["generator"]["resistance_ohm"] + load_ohm
    atol = np.array([1e-12, 1e-10, 1e-12 / r_total, 1e-16 * min(1.0, load_ohm / r_total)])
    return harvested, thesis_chain(params, sc.duration_s, rtol=1e-10, atol=atol)[1]


@pytest.mark.parametrize("load", LOADS_OHM)
def test_resistive_load_matches_the_reference(load):
    harvested, reference = resistive_case(LOADS_OHM[load])
    assert np.isfinite(harvested) and reference > 0
    assert harvested == pytest.approx(reference, rel=0.01)


# -- rectifier x storage -----------------------------------------------------------------------


def cosimulate(rectifier, storage, amplitude):
    comps = {
        "drive": PrescribedDrive("drive", {"amplitude_rad_s": amplitude}),
        "generator": DCGenerator("generator"),
        "rectifier": rectifier,
        "storage": storage,
        "node": TPMSNode("node", NODE),
    }
    conns = [
        "drive -> generator",
        "generator -> drive",
        "generator -> rectifier",
        "rectifier -> generator",
        "rectifier -> storage",
        "storage -> rectifier",
        "storage -> node",
        "node -> storage",
        "drive -> node",
    ]
    if isinstance(rectifier, HarvestingPMIC):
        conns.append("rectifier.load_enable -> node.supply_enable")
    master = Master(System(comps, conns), STEP_S, iterate=[["generator", "rectifier"]])
    master.run(ELECTRICAL_S)
    v = master.values
    return {
        "harvested_J": -float(v[("generator", "E_port_terminal_J")]),
        "to_storage_J": float(v[("storage", "E_port_dc_J")]),
        "voltage_V": float(v[("storage", "voltage_V")]),
    }


def reference_rectifier(name, block, v0, amplitude):
    """The same rectifier for the reference, from the block's parameters."""
    p = floats(block)
    if name == "bridge":
        el = block.element()
        return Bridge(
            diode(
                float(el.saturation_A),
                float(el.emission_V),
                float(el.series_ohm),
                float(el.shunt_S),
            )
        )
    if name == "active":
        body = diode(
            p["body_saturation_current_A"],
            float(emission_voltage(p["body_ideality"], 25.0)),
            p["on_resistance_ohm"],
            1 / p["off_resistance_ohm"],
        )
        return Bridge(
            switch(p["on_resistance_ohm"], p["off_resistance_ohm"], p["threshold_V"]),
            (p["min_supply_V"], body, p["quiescent_current_A"]),
        )
    v_oc = (
        floats(DCGenerator("g"))["emf_constant_Vs_per_rad"] * amplitude
    )  # the sine's peak, sampled at t = 0.1 s
    return PMIC(
        {
            **p,
            "running": v0 >= p["chgen_voltage_V"],
            "v_oc": v_oc,
            "efficiency": lambda power, volts: float(efficiency(power, volts)),
        },
        switch(p["front_on_resistance_ohm"], p["open_resistance_ohm"], 0.0),
    )


def reference_storage(block):
    v0 = float(block.state_value("v"))
    if isinstance(block, ThinFilmCell):
        p = floats(block)
        return {
            "capacitance_F": p["buffer_capacitance_F"],
            "esr_ohm": p["buffer_esr_ohm"],
            "leakage_conductance_S": p["buffer_leakage_conductance_S"],
            "initial_voltage_V": v0,
            "cell": (
                lambda soc: float(block.ocv(soc)),
                p["capacity_Ah"] * 3600,
                p["internal_resistance_ohm"],
                p["initial_state_of_charge"],
            ),
        }
    return {
        "capacitance_F": float(block.capacitance()),
        "esr_ohm": float(block.esr()),
        "leakage_conductance_S": float(block.leakage_conductance()),
        "initial_voltage_V": v0,
    }


def electrical_case(rect_name, storage_name):
    """(co-simulated, reference) figures of one rectifier with one storage."""
    amplitude = 72.0 if rect_name == "pmic" else AMPLITUDE[storage_name]
    cls, params = STORAGES[storage_name]
    co = cosimulate(RECTIFIERS[rect_name]("rectifier"), cls("storage", params), amplitude)
    rect, store = RECTIFIERS[rect_name]("r"), cls("s", params)
    rect.initialize()
    store.initialize()
    storage = reference_storage(store)
    node = (
        floats(TPMSNode("n", NODE)) if storage["initial_voltage_V"] >= 1.9 else None
    )  # else browned out
    ref = chain(
        {"amplitude_rad_s": amplitude, "frequency_Hz": 2.5},
        floats(DCGenerator("g")),
        reference_rectifier(rect_name, rect, storage["initial_voltage_V"], amplitude),
        storage,
        ELECTRICAL_S,
        node=node,
    )
    return co, ref


@pytest.mark.slow
@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("rectifier", RECTIFIERS)
def test_rectifier_with_storage_matches_the_reference(rectifier, storage):
    co, ref = electrical_case(rectifier, storage)
    assert co["harvested_J"] == pytest.approx(ref["harvested_J"], rel=0.01)
    assert co["to_storage_J"] == pytest.approx(ref["to_storage_J"], rel=0.01)
    assert co["voltage_V"] == pytest.approx(ref["voltage_V"], rel=0.01)


# -- a bridge switching on and off within a few steps ---------------------------------------------
# An EMF of 5 V peak at 94 Hz into the 0.22 F supercapacitor at 2.5 V: each half-wave conducts for
# 3.5 ms, as the WLTC double pendulum's whips do (docs/coupling.md), so a 1 or 2 ms step samples
# each pulse two to four times.  47 whole periods (0.5 s): the run ends at a zero of the EMF,
# with no pulse cut short.
FAST_DRIVE = {"amplitude_rad_s": 180.0, "frequency_Hz": 94.0}
FAST_S = 0.5
FAST_RTOL = {"active": 1e-8, "bridge": 1e-9}  # LSODA fails on the BAT54 bridge's pulses at 1e-8


@functools.cache
def fast_reference(name):
    """The reference's harvested energy [J] of rectifier ``name`` on the fast drive."""
    rect, store = RECTIFIERS[name]("r"), Supercapacitor("s", {"initial_voltage_V": 2.5})
    rect.initialize()
    store.initialize()
    return chain(
        {**FAST_DRIVE},
        floats(DCGenerator("g")),
        reference_rectifier(name, rect, 2.5, FAST_DRIVE["amplitude_rad_s"]),
        reference_storage(store),
        FAST_S,
        rtol=FAST_RTOL[name],
    )["harvested_J"]


def fast_ledger(name, step_s):
    """The generator's ledger [J] co-simulated at ``step_s`` with rectifier ``name``."""
    comps = {
        "drive": PrescribedDrive("drive", FAST_DRIVE),
        "generator": DCGenerator("generator"),
        "rectifier": RECTIFIERS[name]("rectifier"),
        "storage": Supercapacitor("storage", {"initial_voltage_V": 2.5}),
    }
    conns = [
        "drive -> generator",
        "generator -> drive",
        "generator -> rectifier",
        "rectifier -> generator",
        "rectifier -> storage",
        "storage -> rectifier",
    ]
    master = Master(System(comps, conns), step_s, iterate=[["generator", "rectifier"]])
    master.run(FAST_S)
    return {k: float(v) for (c, k), v in master.values.items() if c == "generator" and "_J" in k}


@pytest.mark.parametrize(
    "name, step_s, rel",
    [
        ("active", 2e-3, 1e-3),
        ("active", 1e-3, 1e-3),
        ("bridge", 2e-3, 2e-3),
        ("bridge", 1e-3, 2e-3),
    ],
)
def test_a_bridge_switching_within_a_step_harvests_what_the_reference_does(name, step_s, rel):
    """The armature's current, lagging the EMF by L/(R_G + R_on) ~ 40 us, runs down through the
    bridge as it conducted when the bridge turns off: booked against the held EMF below the
    threshold instead, the lag's charge was lost once per pulse (-0.52 % at 1 ms for the active
    bridge, -0.78 % for the BAT54 one, halving with the step; docs/coupling.md)."""
    ledger, reference = fast_ledger(name, step_s), fast_reference(name)
    assert -ledger["E_port_terminal_J"] == pytest.approx(reference, rel=rel)
    # the generator's own balance closes to rounding also where the load turned off
    received = ledger["E_port_shaft_J"] + ledger["E_port_terminal_J"]
    spent = sum(ledger[f"E_loss_{m}_J"] for m in ("copper", "friction", "conversion"))
    assert received == pytest.approx(spent + ledger["E_stored_magnetic_J"], abs=1e-12 * reference)


if __name__ == "__main__":
    print("| load | harvested [J] | reference [J] | error |\n|---|---|---|---|")
    for name, ohm in LOADS_OHM.items():
        h, r = resistive_case(ohm)
        print(f"| {name} | {h:.5e} | {r:.5e} | {(h - r) / r:+.2e} |")
    print(
        "\n| rectifier | storage | harvested [J] | reference [J] | error "
        "| to storage [J] | reference [J] | error |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for rect in RECTIFIERS:
        for store in STORAGES:
            co, ref = electrical_case(rect, store)
            cells = [rect, store]
            for key in ("harvested_J", "to_storage_J"):
                error = (co[key] - ref[key]) / ref[key]
                cells += [f"{co[key]:.5e}", f"{ref[key]:.5e}", f"{error:+.2e}"]
            print("| " + " | ".join(cells) + " |")


# -- exact short and open circuits ----------------------------------------------------------------


@pytest.mark.parametrize("step_s", [STEP_S, 0.02])
def test_exact_short_circuit_is_stable_and_takes_the_copper_loss(step_s):
    """R = 0: no energy reaches the load, the armature dissipates what the shaft gives (at any
    step)."""
    sc = scenario.load("thesis_transient")
    sc.duration_s = RESISTIVE_S
    shorted = run(
        sc, overrides={"load.resistance_ohm": 0.0}, step_s=step_s, record=["load.voltage_V"]
    )
    assert shorted.series["load.voltage_V"].abs().max() == 0.0
    assert shorted.metrics["harvested_electrical_J"] == 0.0
    # stable at any step; accurate at the default one (20 ms leaves a 1.3 % coupling error)
    assert abs(shorted.balance.relative_residual) < (5e-3 if step_s == STEP_S else 5e-2)
    if step_s == STEP_S:  # the limit of a vanishing resistor
        tiny = run(sc, overrides={"load.resistance_ohm": 1e-6}, step_s=step_s)
        copper = {
            r: float(x.balance.terms.set_index("mechanism").loc["copper", "energy_J"])
            for r, x in (("short", shorted), ("tiny", tiny))
        }
        assert copper["short"] == pytest.approx(copper["tiny"], rel=1e-6)


@pytest.mark.parametrize("step_s", [STEP_S, 0.02])
def test_exact_open_circuit_carries_no_current_and_shows_the_emf(step_s):
    """R = inf ("open"): i = 0 exactly, the terminals show the EMF kE w, nothing is harvested."""
    sc = scenario.load("thesis_transient")
    sc.duration_s = RESISTIVE_S
    opened = run(
        sc,
        overrides={"load.resistance_ohm": np.inf},
        step_s=step_s,
        record=["generator.emf_V", "load.voltage_V"],
    )
    s = opened.series
    assert s["generator.terminal_current_A"].abs().max() == 0.0
    np.testing.assert_array_equal(s["generator.terminal_voltage_V"], s["generator.emf_V"])
    np.testing.assert_array_equal(s["load.voltage_V"], s["generator.emf_V"])
    assert (
        opened.metrics["harvested_electrical_J"] == 0.0 and s["generator.emf_V"].abs().max() > 0.05
    )
    # stable at any step; accurate at the default one (20 ms: the held friction torque's 2 % bond
    # error)
    assert abs(opened.balance.relative_residual) < (5e-3 if step_s == STEP_S else 5e-2)
    if step_s == STEP_S:  # the limit of a huge resistor
        huge = run(sc, overrides={"load.resistance_ohm": 1e9}, step_s=step_s)
        assert opened.metrics["transducer_speed_rms_rad_s"] == pytest.approx(
            huge.metrics["transducer_speed_rms_rad_s"], rel=1e-6
        )


def test_open_and_short_by_name_in_a_scenario():
    from cosim.components.electrical.resistor import Resistor

    assert float(Resistor("r", {"resistance_ohm": "open"}).params["resistance_ohm"]) == np.inf
    assert float(Resistor("r", {"resistance_ohm": "short"}).params["resistance_ohm"]) == 0.0
