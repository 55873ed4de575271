"""The TPMS node's parked and driving modes (switched on motion after a detection delay,
back after a stop delay), its brown-out current, and its ledger against the storage's,
on prescribed speed traces with schedules computed by hand from the rules."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from cosim.block import out
from cosim.components.electrical.capacitor import Capacitor
from cosim.components.electrical.tpms_node import TPMSNode
from cosim.engine import CompiledMaster
from cosim.kernel import Kernel, KernelBlock
from cosim.master import Master
from cosim.system import System

V = 2.5  # supply [V], behind no resistance unless a test says otherwise
Q_M, T_M = 5e-6, 3e-3  # measurement charge [C] and duration [s] (defaults)
I_TX, T_B, PERIOD = 9e-3, 9.1e-3, 12.1e-3  # burst current [A], duration and period [s]
I_SLEEP, I_BO = 1e-6, 1e-6  # sleep and brown-out currents [A]
FRAME_Q = 3 * I_TX * T_B  # 0.2457 mC per frame: 0.614 mJ at 2.5 V


# -- the drive-park-drive trace ------------------------------------------------------------------
# 0 km/h for 60 s, 50 km/h for 60 s, parked 900 s, 50 km/h for 60 s (1080 s)
TRACE_S = 1080.0


@njit(cache=True)
def trace_speed(t):
    """Vehicle speed [km/h] of the drive-park-drive trace at t [s]."""
    return 50.0 if 60.0 <= t < 120.0 or 1020.0 <= t < 1080.0 else 0.0


def trace_measurements():
    """Measurement starts [s] on the trace with the defaults (t_detect 2 s, t_stop 300 s,
    every 20 s parked, 4 s driving), by hand: parked from 0; motion from 60 is detected at
    62 (the parked measurement due at 60 still runs); standing from 120 is detected at 420;
    motion from 1020 at 1022.  Each switch starts the new mode's schedule at once."""
    return np.concatenate(
        [
            np.arange(0.0, 60.0, 20.0),  # parked: 0, 20, 40
            [60.0],  # parked schedule, motion not yet detected
            np.arange(62.0, 420.0, 4.0),  # driving from 62, through the stop until 420
            np.arange(420.0, 1020.0, 20.0),  # parked from 420
            [1020.0],
            np.arange(1022.0, TRACE_S, 4.0),  # driving from 1022
        ]
    )


def run_node(speed, duration, h, v=V, r=0.0, enable=lambda t: 1.0, **params):
    """Step a node alone on prescribed inputs; returns it and the charge it drew [C]."""
    node = TPMSNode("node", params)
    node.initialize(0.0)
    charge = 0.0
    for k in range(round(duration / h)):
        t = k * h
        node.set_inputs(
            {
                "supply_source_voltage_V": np.asarray(v(t) if callable(v) else v),
                "supply_resistance_ohm": np.asarray(r),
                "vehicle_speed_kmh": np.asarray(speed(t)),
                "supply_enable": np.asarray(enable(t)),
            }
        )
        node.do_step(t, h)
        charge += float(node.get_outputs()["supply_current_A"]) * h
    return node, charge


def outputs(node):
    return {k: float(v) for k, v in node.get_outputs().items()}


def test_hand_schedule_has_the_expected_counts():
    """3 parked + 1 + 15 driving + 75 driving while standing + 30 parked + 1 + 15 driving."""
    assert len(trace_measurements()) == 140


@pytest.mark.parametrize("h", [0.125, 0.5, 4.0])
def test_drive_park_drive_measurements_follow_the_mode_from_the_switch(h):
    node, charge = run_node(trace_speed, TRACE_S, h, frame_phase_s=2.5)
    o = outputs(node)
    starts = trace_measurements()
    assert o["measurements"] == len(starts)
    assert o["E_delivered_measure_J"] == pytest.approx(V * Q_M * len(starts), rel=1e-12)
    # slots at 62.5 and 1022.5 (just after each detection) are due and sent
    assert (o["frames_due"], o["frames_sent"]) == (2, 2)
    assert o["first_frame_time_s"] == pytest.approx(62.5 + 2 * PERIOD + T_B, rel=1e-12)
    busy = len(starts) * T_M + 2 * 3 * T_B
    expected = Q_M * len(starts) + 2 * FRAME_Q + I_SLEEP * (TRACE_S - busy)
    assert charge == pytest.approx(expected, rel=1e-12)
    assert o["E_delivered_sleep_J"] == pytest.approx(V * I_SLEEP * (TRACE_S - busy), rel=1e-12)
    assert o["driving_mode"] == 1.0


@pytest.mark.parametrize(
    ("phase_s", "delay_s", "sent"),
    [
        (0.0, 2.0, 0),  # slots at 60 and 1020: motion not yet detected
        (1.5, 2.0, 0),  # 61.5 and 1021.5: still inside the detection delay
        (2.5, 2.0, 2),  # 62.5 and 1022.5: detected at 62 and 1022
        (0.0, 0.0, 2),  # no delay: the mode switches at 60 and 1020, with the slots
    ],
)
def test_frames_due_while_driving_are_sent_only_once_motion_is_detected(phase_s, delay_s, sent):
    node, _ = run_node(
        trace_speed, TRACE_S, 0.5, frame_phase_s=phase_s, motion_detection_delay_s=delay_s
    )
    o = outputs(node)
    assert (o["frames_due"], o["frames_sent"]) == (2, sent)
    assert o["E_delivered_transmit_J"] == pytest.approx(V * FRAME_Q * sent, rel=1e-12)


@pytest.mark.parametrize(("delay_s", "count"), [(2.0, 6), (0.0, 5)])
def test_a_car_driving_off_at_t0_measures_from_the_detection(delay_s, count):
    """Driving from t = 0 in parked mode: the parked measurement at 0, then every 4 s from
    the detection (2, 6, 10, 14, 18: 6 in 20 s; without delay 0, 4, ..., 16: 5), not one
    measurement and the next at the old parked deadline of 20 s."""
    node, _ = run_node(lambda t: 50.0, 20.0, 0.25, motion_detection_delay_s=delay_s)
    assert outputs(node)["measurements"] == count


def test_motion_shorter_than_the_delay_and_stops_shorter_than_the_stop_delay_switch_nothing():
    blip = lambda t: 50.0 if 10.0 <= t < 11.5 else 0.0  # 1.5 s < 2 s
    node, _ = run_node(blip, 60.0, 0.5)
    assert outputs(node)["measurements"] == 3 and outputs(node)["driving_mode"] == 0.0
    stop = lambda t: 0.0 if 20.0 <= t < 300.0 else 50.0  # 280 s standing < 300 s
    node, _ = run_node(stop, 400.0, 0.5, initially_driving=1.0)
    assert outputs(node)["measurements"] == 100 and outputs(node)["driving_mode"] == 1.0


# -- brown-out ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("v", "r", "params", "current"),
    [
        (1.5, 10.0, {}, I_BO),  # the supervisor's current
        (1.5, 0.0, {"brownout_current_A": 3e-6}, 3e-6),
        (0.45, 1e5, {}, 0.45 / (1e5 + 0.9 / I_BO)),  # below V_min = 0.9 V: the resistor
        (0.0, 0.0, {}, 0.0),  # an empty store
    ],
)
def test_brownout_draws_its_current_for_the_whole_time(v, r, params, current):
    duration = 500.0
    node, charge = run_node(trace_speed, duration, 0.5, v=v, r=r, frame_phase_s=2.5, **params)
    o = outputs(node)
    assert charge == pytest.approx(current * duration, rel=1e-12, abs=1e-300)
    assert o["supply_current_A"] == pytest.approx(current, rel=1e-12, abs=1e-300)
    assert o["E_delivered_brownout_J"] == pytest.approx(
        (v - r * current) * current * duration, rel=1e-12, abs=1e-300
    )
    assert o["brownout_time_s"] == pytest.approx(duration)
    assert (o["measurements"], o["frames_due"], o["frames_sent"]) == (0, 1, 0)
    assert o["E_port_supply_J"] == o["E_delivered_brownout_J"]


def test_an_open_load_switch_draws_nothing():
    node, charge = run_node(trace_speed, 100.0, 0.5, v=1.5, enable=lambda t: 0.0)
    assert charge == 0.0 and outputs(node)["brownout_time_s"] == pytest.approx(100.0)


def test_after_a_brownout_the_node_is_parked_and_detects_motion_again():
    """Driving at 50 km/h, the supply at 1.5 V over [10, 15): the node decides on the supply
    seen at the last step's end, so it is browned out over [10.5, 15.5), reset and parked;
    powered again, it detects motion at 17.5: measurements 0, 4, 8, then 17.5, 21.5, 25.5,
    29.5 (the one due at 12 is skipped)."""
    supply = lambda t: 1.5 if 10.0 <= t < 15.0 else V
    node, _ = run_node(lambda t: 50.0, 16.0, 0.5, v=supply, initially_driving=1.0)
    assert outputs(node)["driving_mode"] == 0.0  # powered again, motion not yet detected
    node, _ = run_node(lambda t: 50.0, 30.0, 0.5, v=supply, initially_driving=1.0)
    o = outputs(node)
    assert o["driving_mode"] == 1.0 and o["measurements"] == 7
    assert o["brownout_time_s"] == pytest.approx(5.0)


# -- in a system: both engines, the ledger ------------------------------------------------------


@njit(cache=True)
def _speed_outputs(p, x, u, y):
    y[0] = trace_speed(x[0])


@njit(cache=True)
def _speed_advance(p, x, u, t, h):
    x[0] = t + h


class TraceSpeed(KernelBlock):
    """The drive-park-drive vehicle speed, at each step's start."""

    variables = (out("vehicle_speed_kmh", "km/h", "vehicle speed"),)
    kernel = Kernel(_speed_outputs, _speed_advance)
    state_names = ("t",)

    def kernel_initial_state(self):
        return [self.time]


C_STORE = 0.22  # capacitance [F] of the store in the system tests


def trace_system(initial_voltage_V, esr_ohm=0.0):
    """The node on a 0.22 F capacitor (no leakage, no charger) on the trace."""
    storage = {
        "capacitance_F": C_STORE,
        "esr_ohm": esr_ohm,
        "initial_voltage_V": initial_voltage_V,
    }
    comps = {
        "speed": TraceSpeed("speed", {}),
        "storage": Capacitor("storage", storage),
        "node": TPMSNode("node", {"frame_phase_s": 2.5}),
    }
    return System(comps, ["speed -> node", "storage -> node", "node -> storage"])


@pytest.mark.slow
def test_compiled_engine_equals_the_python_master_on_the_trace():
    runs = []
    for cls in (Master, CompiledMaster):
        system = trace_system(1.905, esr_ohm=0.5)
        record = [f"node.{v}" for v in system.components["node"].names("output")]
        master = cls(system, 0.05)
        runs.append((master.run(TRACE_S, record=record, record_every=100), master))
    (a, ma), (b, mb) = runs
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    assert ma.values == mb.values
    assert a["node.brownout_time_s"].iloc[-1] > 0 and a["node.measurements"].iloc[-1] > 0
    assert set(a["node.driving_mode"]) == {0.0, 1.0}


@pytest.mark.parametrize("initial_voltage_V", [2.5, 1.905])
def test_energy_drawn_from_the_storage_is_the_nodes_ledger(initial_voltage_V):
    """What the storage delivers (its supply port) is the node's frames + measurements +
    sleep + brown-out but for the coupling's step error, in closed form: the node prices a
    step's charge q_k at the voltage v_seen it saw (the pair held from the previous step),
    the store delivers it while its voltage falls from v_k by q_k/C:

        drawn = ledger + sum q_k (v_k - v_seen_k) - sum q_k^2 / (2 C)

    1.905 V browns out during the trace (at about 405 s), 2.5 V does not."""
    h = 0.05
    master = CompiledMaster(trace_system(initial_voltage_V), h)
    series = master.run(
        TRACE_S, record=["storage.supply_current_A", "storage.supply_source_voltage_V"]
    )
    node = {k[1]: float(v) for k, v in master.values.items() if k[0] == "node"}
    parts = ("sleep", "measure", "transmit", "brownout")
    ledger = sum(node[f"E_delivered_{p}_J"] for p in parts)
    assert node["E_port_supply_J"] == pytest.approx(ledger, rel=1e-14)
    q = series["storage.supply_current_A"].to_numpy()[1:] * h  # row k + 1: step k's mean
    v = series["storage.supply_source_voltage_V"].to_numpy()[:-1]  # row k: step k's start
    seen = np.concatenate([v[:1], v[:-1]])
    coupling = np.sum(q * (v - seen)) - np.sum(q**2) / (2 * C_STORE)
    drawn = -float(master.values[("storage", "E_port_supply_J")])
    assert drawn == pytest.approx(ledger + coupling, rel=1e-12)
    assert abs(coupling) < 1e-4 * ledger  # 3e-5 to 5e-5 here, mostly the frames' q^2/(2C)
    browned_out = node["brownout_time_s"] > 0
    assert browned_out == (initial_voltage_V < 2.0)
    assert (node["E_delivered_brownout_J"] > 0) == browned_out
