"""The electrical components against datasheet points, closed forms, brute-force
solutions of their circuits and their own energy balances."""

import copy
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from python_blocks import step_block
from scipy.integrate import quad
from scipy.optimize import fsolve

from cosim import scenario
from cosim.components.electrical.active_rectifier import ActiveRectifier
from cosim.components.electrical.bridge import Switch, operating_point
from cosim.components.electrical.capacitor import Capacitor, linear_step
from cosim.components.electrical.pmic import (
    COLD,
    OPEN,
    REGULATED,
    BoostChargerPMIC,
    HarvestingPMIC,
    efficiency,
)
from cosim.components.electrical.schottky_bridge import SchottkyBridge
from cosim.components.electrical.supercapacitor import Supercapacitor
from cosim.components.electrical.thin_film_cell import ThinFilmCell
from cosim.components.electrical.tpms_node import TPMSNode
from cosim.run import run

ROOT = Path(__file__).resolve().parents[3]
BAT54_POINTS = [
    (1e-4, 0.22),
    (1e-3, 0.29),
    (1e-2, 0.35),
    (3e-2, 0.41),
    (1e-1, 0.52),
]  # (A, V) typ., DS


def block(cls, name="b", **params):
    b = cls(name, params)
    b.initialize(0.0)
    return b


steps = step_block  # (block, inputs, h, n) -> outputs after n steps with the inputs held


# -- diode bridge ---------------------------------------------------------------------------------


def bat54():
    return block(SchottkyBridge).element()


@pytest.mark.parametrize("current, volts", BAT54_POINTS)
def test_bat54_forward_voltage_matches_the_datasheet(current, volts):
    assert float(bat54().voltage(current)[0]) == pytest.approx(volts, abs=0.006)


def test_bat54_reverse_leakage_at_25_V_and_its_rise_with_temperature():
    assert -float(bat54().current(-25.0)[0]) == pytest.approx(0.5e-6, rel=1e-3)
    hot = block(SchottkyBridge, temperature_C=85.0).element()
    assert -float(hot.current(-25.0)[0]) == pytest.approx(0.5e-6 * 2**6, rel=1e-3)
    assert (
        float(hot.voltage(1e-3)[0]) < float(bat54().voltage(1e-3)[0]) - 0.05
    )  # forward drop falls when hot


ELEMENTS = {"diode": bat54, "switch": lambda: Switch(1.0, 1e7, 5e-3)}
CASES = [
    (3.0, 0.0, 0.0),
    (3.0, 2.0, 0.1),
    (3.0, 2.0, 75.0),
    (0.3, 0.0, 0.0),
    (1.0, 2.0, 0.1),
    (0.0, 2.0, 0.1),
    (-2.0, 0.0, 0.0),
    (-4.0, 2.5, 75.0),
]


@pytest.mark.parametrize("kind", ELEMENTS)
@pytest.mark.parametrize("emf, v_dc, r_dc", CASES)
def test_bridge_operating_point_solves_the_circuit(kind, emf, v_dc, r_dc):
    """Against Kirchhoff's laws at the four-element bridge, solved by fsolve (node voltages
    a, b, p over n, every element on its own), for a source (emf, 60.5 ohm) and a storage."""
    element, r_s = ELEMENTS[kind](), 60.5
    p = operating_point(element, emf, r_s, v_dc, r_dc)
    current = lambda u: float(element.current(u)[0])

    def kcl(z):
        a, b, vp = z
        i = (emf - (a - b)) / r_s
        i_dc = current(a - vp) + current(b - vp)
        return [
            i + current(-a) - current(a - vp),
            -i + current(-b) - current(b - vp),
            vp - v_dc - r_dc * i_dc,
        ]

    v0 = float(p.voltage_V)
    start = [
        (v0 + float(p.dc_voltage_V)) / 2 + 1e-3,
        (float(p.dc_voltage_V) - v0) / 2,
        float(p.dc_voltage_V),
    ]
    (a, b, vp), *_ = fsolve(kcl, start, xtol=1e-14, full_output=True)
    assert max(abs(x) for x in kcl([a, b, vp])) < 1e-12  # the brute force converged
    assert float(p.voltage_V) == pytest.approx(a - b, abs=1e-9)
    assert float(p.current_A) == pytest.approx((emf - (a - b)) / r_s, rel=1e-6, abs=1e-13)
    assert float(p.dc_voltage_V) == pytest.approx(vp, abs=1e-9)
    assert float(p.loss_W) >= 0


@pytest.mark.parametrize("kind", ELEMENTS)
@pytest.mark.parametrize("emf", [3.0, 2.3, 0.5, -3.0])
def test_bridge_tangent_is_the_slope_of_its_characteristic(kind, emf):
    """Operating points at neighbouring emfs lie on the bridge's characteristic: their
    chord is its slope, which the tangent handed to the generator must equal."""
    element = ELEMENTS[kind]()
    p, d = operating_point(element, emf, 60.5, 2.0, 0.1), 1e-6 * abs(emf)
    a, b = (operating_point(element, emf + s * d, 60.5, 2.0, 0.1) for s in (-1, 1))
    chord = float((b.voltage_V - a.voltage_V) / (b.current_A - a.current_A))
    assert float(p.resistance_ohm) == pytest.approx(chord, rel=1e-4)
    # the tangent passes through the operating point
    assert float(p.source_voltage_V + p.resistance_ohm * p.current_A) == pytest.approx(
        float(p.voltage_V), rel=1e-12
    )


def test_ideal_active_bridge_is_a_closed_form():
    """R_on -> small, R_off -> large, no offset: i = (e - V)/(R_s + 2 R_on) when conducting."""
    element = Switch(1e-3, 1e12, 0.0)
    p = operating_point(element, 3.0, 60.0, 2.0, 0.0)
    assert float(p.current_A) == pytest.approx(1.0 / 60.002, rel=1e-9)
    assert float(p.dc_current_A) == pytest.approx(1.0 / 60.002, rel=1e-9)
    assert float(operating_point(element, 1.9, 60.0, 2.0, 0.0).current_A) == pytest.approx(
        1.9 / (60 + 2e12), rel=1e-6
    )


def test_batched_operating_points_equal_the_scalar_ones():
    emf = np.array([3.0, 0.3, -2.0, 0.0])
    batch = operating_point(bat54(), emf, 60.5, np.array([0.0, 0.0, 2.0, 1.0]), 0.1)
    for k, e in enumerate(emf):
        one = operating_point(bat54(), e, 60.5, [0.0, 0.0, 2.0, 1.0][k], 0.1)
        assert batch.voltage_V[k] == pytest.approx(float(one.voltage_V), rel=1e-12, abs=1e-15)
        assert batch.resistance_ohm[k] == pytest.approx(float(one.resistance_ohm), rel=1e-9)


@pytest.mark.parametrize("cls", [SchottkyBridge, ActiveRectifier])
def test_rectifier_ledger_closes_and_books_the_operating_point(cls):
    r = block(cls)
    rng = np.random.default_rng(3)
    for e, v in zip(rng.normal(0, 3, 200), rng.uniform(0, 3, 200)):
        steps(r, {"emf_V": e, "dc_source_voltage_V": v, "dc_resistance_ohm": 0.1}, 1e-3, 1)
    o = r.get_outputs()
    losses = sum(float(o[k]) for k in o if k.startswith("E_loss_"))
    assert float(o["E_port_terminal_J"] + o["E_port_dc_J"]) == pytest.approx(losses, rel=1e-12)
    assert losses > 0


def test_active_rectifier_runs_on_its_body_diodes_below_its_minimum_supply():
    r = block(ActiveRectifier)
    low = steps(r, {"emf_V": 2.0, "dc_source_voltage_V": 0.2}, 1e-3, 1)
    high = steps(r, {"emf_V": 2.0, "dc_source_voltage_V": 0.6}, 1e-3, 1)
    # body diodes drop ~0.5 V each; the switches 2 R_on i
    assert float(low["terminal_voltage_V"]) > 0.2 + 0.8
    assert float(high["terminal_voltage_V"]) == pytest.approx(
        0.6 + 0.01 + 2 * 1.0 * float(high["terminal_current_A"]), rel=1e-3
    )
    leak = (
        (high["terminal_voltage_V"] + high["dc_voltage_V"]) / 2 / 1e7
    )  # each reverse switch, R_off
    assert float(high["dc_current_A"]) == pytest.approx(
        float(high["terminal_current_A"] - 2 * leak) - 1e-6, rel=1e-9
    )


# -- storage ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("g, h", [(0.0, 1e-3), (2e-3, 1e-3), (2e-3, 10.0), (1e-9, 0.5)])
def test_linear_step_is_the_exact_solution(g, h):
    c, v0, j = 1e-3, 1.5, 2e-3
    v_inf, tau = (j / g, c / g) if g else (None, None)
    exact = (
        (lambda s: v0 * math.exp(-s / tau) - v_inf * math.expm1(-s / tau))
        if g
        else (lambda s: v0 + j * s / c)
    )
    v1, int_v, int_v2 = linear_step(v0, j, g, c, h)
    assert v1 == pytest.approx(exact(h), rel=1e-12)
    assert int_v == pytest.approx(quad(exact, 0, h, epsabs=0, epsrel=1e-13)[0], rel=1e-11)
    assert int_v2 == pytest.approx(
        quad(lambda s: exact(s) ** 2, 0, h, epsabs=0, epsrel=1e-13)[0], rel=1e-11
    )


def test_capacitor_self_discharge_loses_its_energy_to_leakage():
    c, g, v0, t = 1e-3, 1e-4, 2.0, 7.0
    cap = block(Capacitor, capacitance_F=c, leakage_conductance_S=g, initial_voltage_V=v0)
    o = steps(cap, {}, 1e-3, 7000)
    assert float(o["voltage_V"]) == pytest.approx(v0 * math.exp(-g * t / c), rel=1e-9)
    assert float(o["E_loss_leakage_J"]) == pytest.approx(
        0.5 * c * v0**2 * (1 - math.exp(-2 * g * t / c)), rel=1e-9
    )


def test_capacitor_result_does_not_depend_on_the_step_for_held_currents():
    runs = []
    for h, n in [(1.0, 2), (1e-3, 2000)]:
        cap = block(Supercapacitor, initial_voltage_V=1.0, temperature_C=60.0)
        runs.append(steps(cap, {"dc_current_A": 2e-3, "supply_current_A": 5e-4}, h, n))
    for key in ("voltage_V", "E_port_dc_J", "E_port_supply_J", "E_loss_leakage_J", "E_loss_esr_J"):
        assert float(runs[0][key]) == pytest.approx(float(runs[1][key]), rel=1e-9), key


def test_storage_ledger_closes_and_its_ports_see_the_esr():
    cap = block(Supercapacitor, esr_ohm=75.0, initial_voltage_V=3.0)
    stored0 = float(cap.get_outputs()["E_stored_electric_J"])
    o = steps(cap, {"dc_current_A": 1e-3, "supply_current_A": 9e-3}, 1e-3, 30)
    balance = o["E_port_dc_J"] + o["E_port_supply_J"] - o["E_loss_esr_J"] - o["E_loss_leakage_J"]
    assert float(balance) == pytest.approx(float(o["E_stored_electric_J"]) - stored0, rel=1e-9)
    v = float(o["voltage_V"])
    assert float(o["supply_source_voltage_V"] - 75.0 * 9e-3) == pytest.approx(v, rel=1e-12)
    assert float(o["dc_source_voltage_V"] + 75.0 * 1e-3) == pytest.approx(v, rel=1e-12)


def test_supercapacitor_temperature_laws():
    cold, hot, room = (block(Supercapacitor, temperature_C=t) for t in (-40.0, 85.0, 25.0))
    assert float(cold.capacitance()) == pytest.approx(0.7 * 0.22)
    assert float(cold.esr()) == pytest.approx(5 * 0.1)
    assert float(room.leakage_conductance() * 5.5) == pytest.approx(2e-6)
    assert float(hot.leakage_conductance() / room.leakage_conductance()) == pytest.approx(10.0)


# -- thin-film cell --------------------------------------------------------------------------------


def test_cell_ocv_and_its_energy_integral():
    cell = block(ThinFilmCell)
    assert float(cell.ocv(0.0)) == pytest.approx(3.0) and float(cell.ocv(1.0)) == pytest.approx(4.1)
    capacity = 50e-6 * 3600
    exact = quad(lambda s: float(cell.ocv(s)), 0, 0.63, points=[0.02, 0.1, 0.5])[0] * capacity
    assert float(cell.cell_energy(0.63)) == pytest.approx(exact, rel=1e-12)


def test_cell_charges_through_its_internal_resistance_and_its_ledger_closes():
    cell = block(ThinFilmCell, initial_state_of_charge=0.5)
    start = cell.get_outputs()
    o = steps(cell, {"dc_current_A": 100e-6}, 1e-2, 2000)  # 20 s at 100 uA, 13 R_int*C_b
    # charge is conserved between buffer and cell; the buffer settles at OCV + R_int*i
    cell_charge = float(o["state_of_charge"] - start["state_of_charge"]) * 50e-6 * 3600
    buffer_charge = 1e-3 * float(o["voltage_V"] - 0.1 * 100e-6 - start["voltage_V"])
    assert cell_charge + buffer_charge == pytest.approx(100e-6 * 20, rel=1e-12)
    # less the buffer's lag behind the rising OCV, R_int*C_b*dOCV/dt ~ 0.2 mV
    assert float(o["voltage_V"]) == pytest.approx(
        float(cell.ocv(o["state_of_charge"])) + (1500 + 0.1) * 100e-6, abs=3e-4
    )
    stored = sum(float(o[k] - start[k]) for k in ("E_stored_cell_J", "E_stored_buffer_J"))
    losses = sum(float(o[k]) for k in ("E_loss_internal_J", "E_loss_esr_J", "E_loss_leakage_J"))
    assert float(o["E_port_dc_J"]) == pytest.approx(
        stored + losses, rel=1e-6
    )  # OCV held per step: 2nd order


def test_full_cell_takes_no_more_charge():
    cell = block(ThinFilmCell, initial_state_of_charge=1.0)
    o = steps(cell, {"dc_current_A": 1e-3}, 1e-3, 100)
    assert float(o["state_of_charge"]) == pytest.approx(1.0, abs=1e-12)
    assert float(o["voltage_V"]) == pytest.approx(
        4.1 + 1e-3 * 0.1 / 1e-3 + 0.1 * 1e-3, rel=1e-9
    )  # the buffer takes it all


# -- PMIC ----------------------------------------------------------------------------------------


def test_pmic_efficiency_curve_through_its_points():
    assert float(efficiency(1e-5, 1.0)) == pytest.approx(0.50)
    assert float(efficiency(1e-4, 1.0)) == pytest.approx(0.75)
    assert float(efficiency(1e-2, 1.0)) == pytest.approx(0.85)
    assert float(efficiency(1e-3, 0.2)) == pytest.approx(0.70)


def pmic_step(pmic, emf, v_store, n=1):
    return steps(pmic, {"emf_V": emf, "dc_source_voltage_V": v_store}, 1e-3, n)


def test_pmic_cold_start_needs_voltage_and_power():
    pmic = block(HarvestingPMIC)
    assert float(pmic.mode()[0]) == COLD
    weak = pmic_step(pmic, 0.3305, 0.0)  # conducts 8 uA at 0.33 V: below 5 uW
    assert float(weak["terminal_current_A"]) > 0 and float(weak["dc_current_A"]) == 0
    strong = pmic_step(pmic, 1.0, 0.5)
    p_in = 0.33 * float(strong["terminal_current_A"])
    i_q = 0.49e-6  # drawn in cold start too (at 0 V the storage gives nothing)
    assert (float(strong["dc_current_A"]) + i_q) * 0.5 == pytest.approx(0.05 * p_in, rel=1e-3)


def test_pmic_mppt_samples_the_open_circuit_voltage_then_regulates_at_the_ratio():
    pmic = block(HarvestingPMIC)
    o = pmic_step(pmic, 2.0, 3.0)  # a charged storage: the boost runs, samples
    assert float(o["input_regulation_V"]) == 0 and abs(float(o["terminal_current_A"])) < 1e-6
    o = pmic_step(pmic, 2.0, 3.0, 300)  # past the 256 ms window
    assert float(o["input_regulation_V"]) == pytest.approx(1.0)
    assert float(pmic.mode()[0]) == REGULATED
    pmic_step(pmic, 2.0, 3.0, 16000 - 301 + 10)  # next period: sampling again
    assert float(pmic.mode()[0]) == OPEN


@pytest.mark.parametrize(
    "cls, source",  # the ideal block's emf, the DC block's rectifier output (its V_oc)
    [
        (HarvestingPMIC, {"emf_V": 2.0}),
        (BoostChargerPMIC, {"input_voltage_V": 2.0, "input_current_A": 1e-3}),
    ],
)
@pytest.mark.parametrize("h, window_start", [(1e-3, 336.0), (5e-4, 336.0), (2.5e-4, 256.0)])
def test_pmic_mppt_window_closes_where_the_masters_time_rounds_past_its_end(
    cls, source, h, window_start
):
    # the master steps t = k*h; at these steps and windows the last sampling step's end
    # t + h rounds below the window's end and the next t = (k + 1)*h above it (WLTC: 16 of
    # the 113 windows at 1 ms).  The block starts its periods at 0 s and catches up one a step.
    pmic = cls("b", {})
    pmic.initialize(window_start)
    pmic.set_inputs({k: np.asarray(v) for k, v in {**source, "dc_source_voltage_V": 3.0}.items()})
    k0 = round(window_start / h)
    for k in range(k0, k0 + round(0.3 / h)):  # past the 256 ms window
        pmic.do_step(k * h, h)
    mode, v_reg = pmic.mode()
    assert (float(mode), float(v_reg)) == (REGULATED, pytest.approx(1.0))  # k*V_oc


def test_pmic_stops_at_overvoltage_and_switches_the_load_with_hysteresis():
    pmic = block(HarvestingPMIC)
    pmic_step(pmic, 2.0, 5.1, 300)
    assert float(pmic.mode()[0]) == OPEN
    assert float(pmic_step(pmic, 2.0, 2.25)["load_enable"]) == 1.0
    assert float(pmic_step(pmic, 2.0, 2.1)["load_enable"]) == 0.0
    assert float(pmic_step(pmic, 2.0, 2.25)["load_enable"]) == 0.0  # inside the hysteresis
    assert float(pmic_step(pmic, 2.0, 2.35)["load_enable"]) == 1.0


def test_pmic_ledger_closes():
    pmic = block(HarvestingPMIC)
    rng = np.random.default_rng(5)
    for e in rng.normal(0, 2, 3000):
        pmic_step(pmic, e, 3.0)
    o = pmic.get_outputs()
    losses = sum(float(o[k]) for k in o if k.startswith("E_loss_"))
    assert float(o["E_port_terminal_J"] + o["E_port_dc_J"]) == pytest.approx(losses, rel=1e-12)
    assert float(o["E_port_dc_J"]) < 0  # it charged the storage


# -- TPMS node -----------------------------------------------------------------------------------


def node_run(h, duration, v=2.5, r=0.0, speed=50.0, **params):
    node = block(TPMSNode, **params)
    n = int(round(duration / h))
    charge = 0.0
    node.set_inputs(
        {
            "supply_source_voltage_V": np.asarray(v),
            "supply_resistance_ohm": np.asarray(r),
            "vehicle_speed_kmh": np.asarray(speed),
        }
    )
    for _ in range(n):
        node.do_step(node.time, h)
        charge += float(node.get_outputs()["supply_current_A"]) * h
    return node, charge


@pytest.mark.parametrize("h", [2.5e-4, 1e-3, 7.3e-3, 0.05, 1.0])
def test_frame_charge_is_exact_whatever_the_step(h):
    """A frame (3 bursts of 9 mA for 9.1 ms) and a measurement (5 uC) at t = 0.2 s and
    0.1 s, sleep 1 uA otherwise: the charge over ~2 s is a closed form at any step."""
    duration = round(2.0 / h) * h
    node, charge = node_run(
        h,
        duration,
        frame_phase_s=0.2,
        measurement_phase_s=0.1,
        measurement_interval_driving_s=10.0,
        initially_driving=1.0,
    )
    busy = 3 * 9.1e-3 + 3e-3
    expected = 3 * 9.1e-3 * 9e-3 + 5e-6 + 1e-6 * (duration - busy)
    assert charge == pytest.approx(expected, rel=1e-12)
    o = node.get_outputs()
    assert float(o["E_delivered_transmit_J"]) == pytest.approx(
        2.5 * 3 * 9.1e-3 * 9e-3, rel=1e-12
    )  # 0.614 mJ
    assert float(o["frames_sent"]) == 1 and float(o["first_frame_time_s"]) == pytest.approx(
        0.2 + 2 * 12.1e-3 + 9.1e-3
    )


def test_frames_due_every_minute_above_25_kmh_and_none_parked():
    node, _ = node_run(0.05, 130.0, frame_phase_s=5.0, initially_driving=1.0)
    o = node.get_outputs()
    assert (float(o["frames_due"]), float(o["frames_sent"]), float(o["measurements"])) == (3, 3, 33)
    node, _ = node_run(0.05, 130.0, speed=0.0, frame_phase_s=5.0)
    o = node.get_outputs()
    assert (float(o["frames_due"]), float(o["frames_sent"]), float(o["measurements"])) == (
        0,
        0,
        7,
    )  # every 20 s
    node, _ = node_run(0.05, 130.0, speed=20.0, frame_phase_s=5.0)
    assert float(node.get_outputs()["frames_due"]) == 0  # below 25 km/h


def test_brownout_draws_the_supervisor_current_and_counts_the_frames_missed():
    node, charge = node_run(1e-3, 10.0, v=1.8, alert_mode=1.0, initially_driving=1.0)
    o = node.get_outputs()
    assert charge == pytest.approx(1e-6 * 10.0, rel=1e-12)  # I_bo = 1 uA at 1.8 V >= 0.9 V
    assert float(o["E_delivered_brownout_J"]) == pytest.approx(1.8 * 1e-6 * 10.0, rel=1e-12)
    assert float(o["brownout_time_s"]) == pytest.approx(10.0)
    assert float(o["frames_due"]) == 3 and float(o["frames_sent"]) == 0
    assert node.metrics(_series(o))["time_to_first_frame_s"] is None


def test_a_supply_too_weak_for_the_rf_burst_aborts_the_frame():
    """2.5 V behind 75 ohm: 2.5 - 75*9 mA = 1.83 V < 1.9 V during a burst; sleep is fine."""
    node, charge = node_run(1e-3, 10.0, v=2.5, r=75.0, alert_mode=1.0, initially_driving=1.0)
    o = node.get_outputs()
    assert (
        float(o["frames_due"]) == 3
        and float(o["frames_sent"]) == 0
        and float(o["brownout_time_s"]) == 0
    )
    assert float(o["E_delivered_transmit_J"]) == 0 and charge > 0


def _series(outputs):
    import pandas as pd

    return pd.DataFrame([{k: float(v) for k, v in outputs.items()}])


# -- swapping by scenario --------------------------------------------------------------------------


def short(path, duration=0.5):
    sc = scenario.load(str(ROOT / "scenarios" / path))
    sc.duration_s = duration
    return sc


def test_user_block_replaces_the_load_without_changing_the_package():
    result = run(short("chain_active_supercap_user.toml"))
    delivered = result.balance.terms.set_index(["component", "kind", "mechanism"])["energy_J"]
    assert delivered[("load", "delivered", "load")] == pytest.approx(
        20e-6 * 0.5, rel=1e-3
    )  # 20 uW for 0.5 s
    assert result.metrics["storage_final_voltage_V"] < 2.5


def test_chain_summary_has_the_tpms_metrics():
    result = run(short("chain_pmic_cell_tpms.toml"))
    m = result.metrics
    assert {
        "tpms_frames_due",
        "tpms_frames_sent",
        "tpms_brownout_s",
        "storage_final_voltage_V",
        "time_to_first_frame_s",
    } <= set(m)
    assert m["time_to_first_frame_s"] is None and m["tpms_frames_due"] == 0
    assert 3.0 < m["storage_final_voltage_V"] < 4.2


def test_user_fmu_replaces_the_load(tmp_path):
    export = pytest.importorskip("cosim.export.fmu")
    pytest.importorskip("pythonfmu3")
    pytest.importorskip("fmpy")
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import constant_power_load

        fmu = export.build_fmu(constant_power_load.ConstantPowerLoad, tmp_path, fmi_version=3)
    finally:
        sys.path.remove(str(ROOT / "examples"))
    block_run = run(short("chain_active_supercap_user.toml"))
    sc = short("chain_active_supercap_user.toml")
    sc.components = copy.deepcopy(sc.components)
    sc.components["load"]["type"] = str(fmu)
    fmu_run = run(sc)
    for key in ("load.E_delivered_load_J", "storage.E_port_supply_J"):
        assert fmu_run.summary()["energy_J"][key] == pytest.approx(
            block_run.summary()["energy_J"][key], rel=1e-9
        )


def test_batched_active_rectifier_mixes_its_modes_per_variant():
    """Variants in body-diode and in switching mode in one batch equal the scalar blocks."""
    inputs = {
        "emf_V": [2.0, 2.0, -1.0],
        "dc_source_voltage_V": [0.2, 0.6, 1.0],
        "dc_resistance_ohm": [0.1] * 3,
    }
    batch = ActiveRectifier("r", batch_shape=(3,))
    batch.initialize(0.0)
    out = steps(batch, {**inputs, "source_resistance_ohm": [60.5] * 3}, 1e-3, 1)
    for k in range(3):
        one = steps(block(ActiveRectifier), {n: v[k] for n, v in inputs.items()}, 1e-3, 1)
        for name in ("terminal_voltage_V", "dc_current_A", "E_loss_quiescent_J", "E_port_dc_J"):
            assert out[name][k] == pytest.approx(float(one[name]), rel=1e-12, abs=1e-18), name
