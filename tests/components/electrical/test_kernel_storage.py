"""The storages (capacitor, supercapacitor, thin-film cell) and the TPMS node as kernel
blocks: their layout, their Python helpers on the kernels' equations, batches, snapshots,
the node's event logic and the compiled engine against the Python master."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from cosim.block import inp, out, param
from cosim.components.electrical import capacitor, supercapacitor, thin_film_cell, tpms_node
from cosim.components.electrical.capacitor import Capacitor
from cosim.components.electrical.supercapacitor import Supercapacitor, temperature_parts
from cosim.components.electrical.thin_film_cell import OCV_SHAPE, OCV_SOC, ThinFilmCell
from cosim.components.electrical.tpms_node import TPMSNode
from cosim.engine import CompiledMaster
from cosim.kernel import Kernel, KernelBlock
from cosim.master import Master
from cosim.system import System

STORAGES = {
    "capacitor": (
        Capacitor,
        {"capacitance_F": 1e-3, "esr_ohm": 2.0, "leakage_conductance_S": 1e-5},
    ),
    "supercap": (
        Supercapacitor,
        {"capacitance_F": 0.01, "esr_ohm": 75.0, "temperature_C": -20.0, "initial_voltage_V": 2.5},
    ),
    "cell": (ThinFilmCell, {"initial_state_of_charge": 0.9995, "capacity_Ah": 1e-7}),
}
NODE = {
    "alert_mode": 1.0,
    "frame_phase_s": 0.5,
    "measurement_phase_s": 0.2,
    "alert_interval_s": 0.7,
    "measurement_interval_driving_s": 0.33,
    "measurement_interval_parked_s": 1.1,
    "initially_driving": 1.0,
}
# in the chains the node starts parked and switches mode on the charger's speed schedule
CHAIN_NODE = {
    **NODE,
    "initially_driving": 0.0,
    "motion_detection_delay_s": 0.4,
    "stop_detection_delay_s": 0.3,
}


def block(cls, params=None, batch_shape=()):
    b = cls("b", params or {}, batch_shape)
    b.initialize(0.0)
    return b


def step(b, inputs, h, n=1):
    b.set_inputs({k: np.asarray(v, dtype=float) for k, v in inputs.items()})
    for _ in range(n):
        b.do_step(b.time, h)
    return b.get_outputs()


# -- a kernel charger, so that a whole storage + node system runs in the compiled engine ---------


@njit(cache=True)
def _charger_outputs(p, x, u, y):
    t = x[0]
    y[0] = x[1]  # dc_current_A
    y[1] = 60.0 * abs(math.sin(2 * math.pi * 0.05 * t)) if t > 0.3 else 0.5  # vehicle_speed_kmh
    y[2] = 0.0 if 3.1 < t < 3.6 else 1.0  # supply_enable


@njit(cache=True)
def _charger_advance(p, x, u, t, h):
    x[0] = t + h
    emf = p[0] * abs(math.sin(2 * math.pi * p[1] * (t + h)))
    x[1] = max(0.0, (emf - u[0]) / (p[2] + u[1]))


class Charger(KernelBlock):
    """i_dc = max(0, (A |sin(2 pi f t)| - v_th)/(R + R_th)), with speed and load-switch
    schedules."""

    variables = (
        param("amplitude_V", 4.0, "V", "A"),
        param("frequency_Hz", 2.5, "Hz", "f"),
        param("resistance_ohm", 50.0, "Ohm", "R"),
        inp("dc_source_voltage_V", "V", "v_th"),
        inp("dc_resistance_ohm", "Ohm", "R_th"),
        out("dc_current_A", "A", "i_dc"),
        out("vehicle_speed_kmh", "km/h", "speed"),
        out("supply_enable", "1", "load switch"),
    )
    kernel = Kernel(_charger_outputs, _charger_advance)
    state_names = ("t", "i")

    def kernel_initial_state(self):
        return [self.time, 0.0]


def chain(storage, batch_shape=(), node=CHAIN_NODE, charger=None):
    cls, params = STORAGES[storage]
    comps = {
        "charger": Charger("charger", charger or {}, batch_shape),
        "storage": cls("storage", params, batch_shape),
        "node": TPMSNode("node", node, batch_shape),
    }
    conns = [
        "charger.dc_current_A -> storage.dc_current_A",
        "storage.dc_source_voltage_V -> charger.dc_source_voltage_V",
        "storage.dc_resistance_ohm -> charger.dc_resistance_ohm",
        "storage -> node",
        "node -> storage",
        "charger.vehicle_speed_kmh -> node.vehicle_speed_kmh",
        "charger.supply_enable -> node.supply_enable",
    ]
    return System(comps, conns)


def recorded(system):
    return [f"{c}.{v}" for c in ("storage", "node") for v in system.components[c].names("output")]


# -- layout ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [Capacitor, Supercapacitor, ThinFilmCell, TPMSNode])
def test_kernel_layout_matches_the_declarations(cls):
    b = block(cls)
    assert b.x.shape == (len(b.state_names),)
    y = np.full(len(b.names("output")), np.nan)
    b.kernel.outputs(b.p, b.x, b.input_vector(), y)
    assert np.isfinite(y).all()


def test_storage_port_outputs_come_first_in_every_storage():
    for cls in (Capacitor, Supercapacitor, ThinFilmCell):
        assert (
            cls("s").names("output")[: capacitor.N_PORT_OUTPUTS]
            == Capacitor("c").names("output")[:9]
        )
        assert cls.state_names[:7] == capacitor.STORAGE_STATE


# -- the Python helpers are the kernels' equations -------------------------------------------------


@pytest.mark.parametrize("temperature", [-60.0, -40.0, 0.0, 25.0, 60.0, 85.0, 125.0])
def test_supercapacitor_parts_are_the_ones_the_kernel_integrates_with(temperature):
    sc = block(Supercapacitor, {"temperature_C": temperature})
    cold = min(max((25.0 - temperature) / 65.0, 0.0), 1.0)
    assert sc.capacitance() == pytest.approx(0.22 * (1 - 0.3 * cold), rel=1e-15)
    assert sc.esr() == pytest.approx(0.1 * (1 + 4 * cold), rel=1e-15)
    assert sc.leakage_conductance() == pytest.approx(
        2e-6 * 10 ** ((temperature - 25) / 60) / 5.5, rel=1e-14
    )
    assert (sc.capacitance(), sc.esr(), sc.leakage_conductance()) == temperature_parts(
        0.22, 0.1, 2e-6, 5.5, temperature
    )
    # the kernel uses them: the supply port's resistance and the stored energy
    o = sc.get_outputs()
    assert o["supply_resistance_ohm"] == sc.esr()
    sc.set_parameters({"temperature_C": 85.0})  # a changed parameter reaches the kernel
    assert (
        sc.get_outputs()["supply_resistance_ohm"]
        == block(Supercapacitor, {"temperature_C": 85.0}).esr()
    )


def test_batched_helpers_give_one_value_per_variant():
    temps = np.array([-40.0, 25.0, 85.0])
    sc = block(Supercapacitor, {"temperature_C": temps}, (3,))
    for k, t in enumerate(temps):
        one = block(Supercapacitor, {"temperature_C": t})
        assert (
            sc.capacitance()[k] == one.capacitance()
            and sc.leakage_conductance()[k] == one.leakage_conductance()
        )
    cell = block(ThinFilmCell, {"charge_voltage_V": np.array([4.1, 4.2, 4.3])}, (3,))
    np.testing.assert_array_equal(cell.ocv(1.0), [4.1, 4.2, 4.3])


def test_cell_ocv_is_numpy_interp():
    cell = block(ThinFilmCell)
    socs = np.concatenate(
        [np.linspace(-0.3, 1.3, 1601), OCV_SOC, np.nextafter(OCV_SOC, 2), [-1e-300, 1e-300]]
    )
    expected = 3.0 + (4.1 - 3.0) * np.interp(socs, OCV_SOC, OCV_SHAPE)
    np.testing.assert_array_equal(cell.ocv(socs), expected)
    assert cell.ocv(0.37) == 3.0 + (4.1 - 3.0) * np.interp(0.37, OCV_SOC, OCV_SHAPE)


def _trapezoids(cell, soc):
    """The cell energy by NumPy (the pre-kernel implementation)."""
    knots = cell.ocv(OCV_SOC)
    cumulative = np.concatenate(
        [[0.0], np.cumsum(0.5 * (knots[1:] + knots[:-1]) * np.diff(OCV_SOC))]
    )
    inside = np.clip(soc, 0.0, 1.0)
    k = np.clip(np.searchsorted(OCV_SOC, inside, side="right") - 1, 0, len(OCV_SOC) - 2)
    partial = cumulative[k] + 0.5 * (knots[k] + cell.ocv(inside)) * (inside - OCV_SOC[k])
    beyond = np.where(soc > 1, (soc - 1) * knots[-1], np.where(soc < 0, soc * knots[0], 0.0))
    return cell.capacity_C() * (partial + beyond)


def test_cell_energy_is_the_integral_of_the_ocv_also_beyond_its_range():
    cell = block(ThinFilmCell)
    socs = np.concatenate([np.linspace(-0.5, 1.5, 2001), OCV_SOC])
    np.testing.assert_allclose(
        cell.cell_energy(socs), _trapezoids(cell, socs), rtol=1e-15, atol=1e-18
    )
    # continuous at the knots, slope OCV beyond the ends
    for s in OCV_SOC:
        assert cell.cell_energy(np.nextafter(s, -1)) == pytest.approx(
            cell.cell_energy(s), rel=1e-12, abs=1e-15
        )
    q = cell.capacity_C()
    assert cell.cell_energy(1.1) - cell.cell_energy(1.0) == pytest.approx(0.1 * q * 4.1, rel=1e-12)
    assert cell.cell_energy(-0.1) == pytest.approx(-0.1 * q * 3.0, rel=1e-12)


def test_linear_step_series_and_closed_form_agree_at_the_switch():
    """phi2 and psi switch from their series to the closed form at x = 1e-2: both sides agree."""
    below, above = np.nextafter(capacitor.SERIES_BELOW, 0), np.nextafter(capacitor.SERIES_BELOW, 1)
    for f in (capacitor.phi2, capacitor.psi):
        assert f(below) == pytest.approx(f(above), rel=1e-12)
    assert (
        capacitor.phi1(0.0) == 1
        and capacitor.phi2(0.0) == 0.5
        and capacitor.psi(0.0) == pytest.approx(1 / 3)
    )


# -- batches, snapshots ----------------------------------------------------------------------------


@pytest.mark.parametrize("storage", STORAGES)
def test_batched_storage_equals_its_scalar_variants(storage):
    cls, params = STORAGES[storage]
    key, values = {
        "capacitor": ("esr_ohm", [0.0, 2.0, 40.0]),
        "supercap": ("temperature_C", [-40.0, 25.0, 85.0]),
        "cell": ("initial_state_of_charge", [0.0, 0.5, 1.0]),
    }[storage]
    inputs = {"dc_current_A": [1e-3, 2e-3, 0.0], "supply_current_A": [0.0, 5e-3, 9e-3]}
    batch = block(cls, {**params, key: np.array(values)}, (3,))
    out_b = step(batch, inputs, 1e-3, 50)
    for k in range(3):
        one = block(cls, {**params, key: values[k]})
        out_1 = step(one, {n: v[k] for n, v in inputs.items()}, 1e-3, 50)
        for name in out_1:
            assert out_b[name][k] == out_1[name], name


def test_batched_node_mixes_powered_weak_and_browned_out_variants():
    v, r = np.array([2.5, 2.5, 1.8]), np.array([0.0, 75.0, 0.0])
    batch = block(TPMSNode, {**NODE, "bursts_per_frame": np.array([3.0, 2.0, 3.0])}, (3,))
    inputs = {
        "supply_source_voltage_V": v,
        "supply_resistance_ohm": r,
        "vehicle_speed_kmh": [50.0, 50.0, 0.0],
    }
    out_b = step(batch, inputs, 1e-3, 3000)
    for k in range(3):
        one = block(TPMSNode, {**NODE, "bursts_per_frame": [3.0, 2.0, 3.0][k]})
        out_1 = step(one, {n: np.asarray(x)[k] for n, x in inputs.items()}, 1e-3, 3000)
        for name in out_1:
            assert out_b[name][k] == out_1[name], name
    assert list(out_b["frames_sent"]) == [4, 0, 0] and out_b["brownout_time_s"][2] == pytest.approx(
        3.0
    )


@pytest.mark.parametrize("cls", [ThinFilmCell, TPMSNode])
def test_a_snapshot_rolls_the_block_back(cls):
    b = block(cls, NODE if cls is TPMSNode else {})
    inputs = (
        {"supply_source_voltage_V": 2.5, "vehicle_speed_kmh": 50.0}
        if cls is TPMSNode
        else {"dc_current_A": 1e-3, "supply_current_A": 9e-3}
    )
    step(b, inputs, 1e-3, 600)
    snapshot = b.get_state()
    first = step(b, inputs, 1e-3, 10)
    b.set_state(snapshot)
    assert step(b, inputs, 1e-3, 10) == first


# -- the node's event logic ------------------------------------------------------------------------


def test_node_decides_on_the_supply_it_saw_at_the_last_step_end():
    """v_prev/r_prev: the first step uses the inputs; later steps the previous step's inputs."""
    node = block(TPMSNode, NODE)
    supply = {"supply_resistance_ohm": 0.0, "vehicle_speed_kmh": 50.0}
    step(node, {**supply, "supply_source_voltage_V": 2.5}, 1e-3)
    assert node.get_outputs()["brownout_time_s"] == 0
    step(node, {**supply, "supply_source_voltage_V": 1.5}, 1e-3)  # decided on 2.5 V: powered
    assert node.get_outputs()["brownout_time_s"] == 0 and node.get_outputs()["supply_current_A"] > 0
    o = step(node, {**supply, "supply_source_voltage_V": 1.5}, 1e-3)  # now on 1.5 V: browned out
    assert o["brownout_time_s"] == pytest.approx(1e-3) and o["supply_current_A"] == 1e-6  # I_bo
    assert node.state_value("v_prev") == 1.5 and math.isnan(block(TPMSNode).state_value("v_prev"))


@pytest.mark.parametrize("h", [0.25, 1.0, 3.0])
def test_several_events_inside_one_step_are_drawn_for_their_true_durations(h):
    """Measurements every 0.33 s and frames every 0.7 s in steps longer than both: the
    charge per state is a closed form (each pulse counted once, clipped to the run)."""
    duration = round(6.0 / h) * h
    node = block(TPMSNode, NODE)
    inputs = {
        "supply_source_voltage_V": 3.0,
        "supply_resistance_ohm": 0.0,
        "vehicle_speed_kmh": 50.0,
    }
    step(node, inputs, h, round(duration / h))
    o = node.get_outputs()
    meas = np.arange(0.2, duration, 0.33)
    frames = np.arange(0.5, duration, 0.7)
    burst_starts = (frames[:, None] + np.arange(3) * 12.1e-3).ravel()
    q_measure = 5e-6 / 3e-3 * np.clip(duration - meas, 0, 3e-3).sum()
    t_tx = np.clip(duration - burst_starts, 0, 9.1e-3).sum()
    assert o["measurements"] == len(meas) and o["frames_due"] == len(frames)
    assert o["frames_sent"] == np.sum(frames + 2 * 12.1e-3 + 9.1e-3 <= duration + 1e-12)
    assert o["E_delivered_measure_J"] == pytest.approx(3.0 * q_measure, rel=1e-12)
    assert o["E_delivered_transmit_J"] == pytest.approx(3.0 * 9e-3 * t_tx, rel=1e-12)
    busy = np.clip(duration - meas, 0, 3e-3).sum() + t_tx
    assert o["E_delivered_sleep_J"] == pytest.approx(3.0 * 1e-6 * (duration - busy), rel=1e-12)
    assert o["first_frame_time_s"] == pytest.approx(0.5 + 2 * 12.1e-3 + 9.1e-3, rel=1e-12)


def test_load_switch_open_skips_the_schedule_and_counts_the_frames_due():
    node = block(TPMSNode, NODE)
    o = step(
        node,
        {"supply_source_voltage_V": 3.0, "vehicle_speed_kmh": 50.0, "supply_enable": 0.0},
        0.01,
        300,
    )
    assert (o["frames_due"], o["frames_sent"], o["measurements"], o["supply_current_A"]) == (
        4,
        0,
        0,
        0,
    )
    assert o["brownout_time_s"] == pytest.approx(3.0)


# -- the compiled engine ---------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("storage", STORAGES)
def test_compiled_engine_equals_the_python_master(storage):
    runs = []
    for cls in (Master, CompiledMaster):
        system = chain(storage)
        master = cls(system, 1e-3)
        runs.append((master.run(4.0, record=recorded(system)), master))
    (a, ma), (b, mb) = runs
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    assert ma.values == mb.values
    assert a["node.frames_due"].iloc[-1] > 0 and a["node.brownout_time_s"].iloc[-1] > 0


@pytest.mark.slow
def test_compiled_batch_equals_the_python_batch():
    runs = []
    for cls in (Master, CompiledMaster):
        system = chain("supercap", (3,), charger={"amplitude_V": np.array([0.0, 4.0, 8.0])})
        runs.append(cls(system, 1e-3).run(2.0, record=recorded(system)))
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())


def test_kernel_modules_are_the_blocks_own():
    """The engine imports each kernel by module and name."""
    for module, cls in (
        (capacitor, Capacitor),
        (supercapacitor, Supercapacitor),
        (thin_film_cell, ThinFilmCell),
        (tpms_node, TPMSNode),
    ):
        assert cls.kernel.outputs is module._outputs and cls.kernel.advance is module._advance
