"""Battery-free TPMS sensor node: a state machine drawing current from the storage, SI.

States: *sleep* (I_sleep), *measure* (pressure, temperature, voltage,
acceleration: charge Q_m over t_m, I_m = Q_m/t_m), *transmit* (an RF frame of
N bursts of I_tx for t_b with gaps t_g), *reset* (brown-out or load switch
open: no current, nothing scheduled runs).  Schedule, on absolute time:

* a measurement every T_m,drive while the vehicle drives faster than v_drive,
  every T_m,park otherwise (the next one is set when one starts);
* frame slots every T_f (T_alert in alert mode) from t_f0; a slot is *due* when
  the vehicle drives at >= v_tx (parked: transmitter off), *sent* when all its
  bursts complete.

The supply is the storage's Thevenin pair (v_src, R_src): in a state drawing
I the node sees v = v_src - R_src*I.  At each step's start the node is powered
when the load switch is closed and v(I_sleep) >= V_bo; an event (measurement,
burst) runs only while v(I_event) >= V_bo, else it is aborted (a frame is then
not sent).  Decisions use the pair the node saw at the step's start (the end
of the previous step), so they do not change while a coupling group iterates.
Within a step the current is piecewise constant and its charge is integrated
exactly, whatever the step: a burst that falls inside a step is drawn for its
true duration.  The output ``supply_current_A`` is the step's mean current
(charge / h); energy by state: integral of v(I)*I over the state's time.

Kernel layout (:mod:`cosim.kernel`): p = the parameters in declaration order,
then N rounded to an integer; u = (v_src, R_src, vehicle speed, load switch);
x = (next_meas, meas_start, next_slot, frame_start, frame_ok, frames_due,
frames_sent, brownout, first_frame, v_prev, r_prev, mean_current, E_sleep,
E_measure, E_transmit, measurements): the next measurement and frame slot
times, the start of the last measurement and of the active frame, whether that
frame still runs, the counters, the supply pair seen at the last step's end
(NaN before the first step: the inputs are used), the last step's mean
current and the energies by state; y = the outputs in declaration order.

Parameter sources (docs/physics.md §TPMS node): I_sleep 1 uA at 25 degC (~5 uA hot) (EST);
Q_m ~ 5 uC over ~3 ms every 4 s driving, 20 s parked (EST/SEC); I_tx = 9 mA at
+6 dBm (DS, UHF transmitter), 8 ms of chips + 1.1 ms overhead per burst, 3
bursts with 3 ms gaps, ~0.65 mJ per frame at 2.5 V (EST from DS timings); a
frame every 60 s above 25 km/h, alert mode every 4 s (SEC, OEM manuals);
V_bo = 1.9 V (DS, SP37 class); v_drive = 1 km/h (EST).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...block import energy, inp, out, param
from ...kernel import Kernel, KernelBlock

NEVER = -1.0  # first_frame_time_s before any frame was sent
STATE_KEYS = (
    "next_meas",
    "meas_start",
    "next_slot",
    "frame_start",
    "frame_ok",
    "frames_due",
    "frames_sent",
    "brownout",
    "first_frame",
    "v_prev",
    "r_prev",
    "mean_current",
    "E_sleep",
    "E_measure",
    "E_transmit",
    "measurements",
)
(
    NEXT_MEAS,
    MEAS_START,
    NEXT_SLOT,
    FRAME_START,
    FRAME_OK,
    FRAMES_DUE,
    FRAMES_SENT,
    BROWNOUT,
    FIRST_FRAME,
    V_PREV,
    R_PREV,
    MEAN_CURRENT,
    E_SLEEP,
    E_MEASURE,
    E_TRANSMIT,
    MEASUREMENTS,
) = range(len(STATE_KEYS))
(
    I_SLEEP,
    Q_MEAS,
    T_MEAS,
    T_MEAS_DRIVE,
    T_MEAS_PARK,
    MEAS_PHASE,
    I_TX,
    T_BURST,
    T_GAP,
    BURSTS,
    T_FRAME,
    T_ALERT,
    ALERT,
    FRAME_PHASE,
    V_TX,
    V_DRIVE,
    V_BO,
    N_BURSTS,
) = range(18)
SOURCE_V, SOURCE_R, SPEED, ENABLE = range(4)


@njit(cache=True)
def _overlap(t0, t1, start, duration):
    """Time [s] of the pulse [start, start + duration] inside the step [t0, t1] (<= 0: none)."""
    return min(t1, start + duration) - max(t0, start)


@njit(cache=True)
def _measurement_interval(p, speed):
    return p[T_MEAS_DRIVE] if speed >= p[V_DRIVE] else p[T_MEAS_PARK]


@njit(cache=True)
def _frame_interval(p):
    return p[T_ALERT] if p[ALERT] >= 0.5 else p[T_FRAME]


@njit(cache=True)
def _frame_bursts(p, x, t0, t1, charge, busy):
    """Add the active frame's bursts within the step [t0, t1] to the step's transmit
    ``charge`` [C] and ``busy`` time [s] (returned); count the frame once it ends."""
    if x[FRAME_OK] <= 0:
        return charge, busy
    period = p[T_BURST] + p[T_GAP]
    n = int(p[N_BURSTS])
    for k in range(n):
        overlap = _overlap(t0, t1, x[FRAME_START] + k * period, p[T_BURST])
        if overlap > 0:
            charge += p[I_TX] * overlap
            busy += overlap
    end = x[FRAME_START] + (n - 1) * period + p[T_BURST]
    if end <= t1:
        x[FRAMES_SENT] += 1
        x[FRAME_OK] = 0.0
        if x[FIRST_FRAME] == NEVER:
            x[FIRST_FRAME] = end
    return charge, busy


@njit(cache=True)
def _advance(p, x, u, t, h):
    """One macro step [t, t + h] (see the module docstring)."""
    t0, t1 = t, t + h
    v_src = x[V_PREV] if not math.isnan(x[V_PREV]) else u[SOURCE_V]
    r_src = x[R_PREV] if not math.isnan(x[R_PREV]) else u[SOURCE_R]
    speed = u[SPEED]
    i_measure = p[Q_MEAS] / p[T_MEAS]
    q_sleep, q_measure, q_transmit, busy = 0.0, 0.0, 0.0, 0.0
    powered = u[ENABLE] >= 0.5 and v_src - r_src * p[I_SLEEP] >= p[V_BO]
    if powered:
        # measurements: the last one started (it may run into this step), then the new ones
        ok = v_src - r_src * i_measure >= p[V_BO]
        if ok:
            overlap = _overlap(t0, t1, x[MEAS_START], p[T_MEAS])
            if overlap > 0:
                q_measure += i_measure * overlap
                busy += overlap
        while x[NEXT_MEAS] < t1:
            start = x[NEXT_MEAS]
            x[MEAS_START] = start
            x[MEASUREMENTS] += ok
            x[NEXT_MEAS] += _measurement_interval(p, speed)
            if ok:
                overlap = _overlap(t0, t1, start, p[T_MEAS])
                if overlap > 0:
                    q_measure += i_measure * overlap
                    busy += overlap
        # frames: the active one, then the slots due in this step
        ok = v_src - r_src * p[I_TX] >= p[V_BO]
        x[FRAME_OK] = 1.0 if x[FRAME_OK] > 0 and ok else 0.0
        q_transmit, busy = _frame_bursts(p, x, t0, t1, q_transmit, busy)
        while x[NEXT_SLOT] < t1:
            if speed >= p[V_TX]:
                x[FRAMES_DUE] += 1
                x[FRAME_START], x[FRAME_OK] = x[NEXT_SLOT], 1.0 if ok else 0.0
                q_transmit, busy = _frame_bursts(p, x, t0, t1, q_transmit, busy)
            x[NEXT_SLOT] += _frame_interval(p)
        q_sleep = p[I_SLEEP] * max(h - busy, 0.0)
    else:
        x[BROWNOUT] += h
        x[FRAME_OK] = 0.0
        while x[NEXT_MEAS] < t1:
            x[NEXT_MEAS] += _measurement_interval(p, speed)
        while x[NEXT_SLOT] < t1:
            x[FRAMES_DUE] += speed >= p[V_TX]
            x[NEXT_SLOT] += _frame_interval(p)
    x[E_SLEEP] += (v_src - r_src * p[I_SLEEP]) * q_sleep
    x[E_MEASURE] += (v_src - r_src * i_measure) * q_measure
    x[E_TRANSMIT] += (v_src - r_src * p[I_TX]) * q_transmit
    x[MEAN_CURRENT] = (q_sleep + q_measure + q_transmit) / h
    x[V_PREV], x[R_PREV] = u[SOURCE_V], u[SOURCE_R]


@njit(cache=True)
def _outputs(p, x, u, y):
    y[0] = x[MEAN_CURRENT]  # supply_current_A
    y[1] = x[FRAMES_DUE]
    y[2] = x[FRAMES_SENT]
    y[3] = x[MEASUREMENTS]
    y[4] = x[BROWNOUT]  # brownout_time_s
    y[5] = x[FIRST_FRAME]  # first_frame_time_s
    y[6] = x[E_SLEEP] + x[E_MEASURE] + x[E_TRANSMIT]  # E_port_supply_J
    y[7], y[8], y[9] = x[E_SLEEP], x[E_MEASURE], x[E_TRANSMIT]


class TPMSNode(KernelBlock):
    """TPMS node state machine (see module docstring)."""

    variables = (
        param(
            "sleep_current_A", 1e-6, "A", "sleep current I_sleep (EST: 1 uA at 25 degC, ~5 uA hot)"
        ),
        param("measurement_charge_C", 5e-6, "C", "charge of one measurement set Q_m (EST/SEC)"),
        param("measurement_duration_s", 3e-3, "s", "duration of a measurement t_m (EST/SEC)"),
        param("measurement_interval_driving_s", 4.0, "s", "T_m,drive (EST/SEC)"),
        param("measurement_interval_parked_s", 20.0, "s", "T_m,park (EST/SEC)"),
        param("measurement_phase_s", 0.0, "s", "time of the first measurement"),
        param("transmit_current_A", 9e-3, "A", "RF burst current I_tx at +6 dBm (DS)"),
        param(
            "burst_duration_s", 9.1e-3, "s", "burst t_b: 8 ms chips + 1.1 ms overhead (EST from DS)"
        ),
        param("burst_gap_s", 3e-3, "s", "gap t_g between bursts (EST from DS)"),
        param("bursts_per_frame", 3, "1", "bursts N per frame (EST from DS)"),
        param("frame_interval_s", 60.0, "s", "T_f while driving (SEC, OEM manuals)"),
        param("alert_interval_s", 4.0, "s", "T_alert after a pressure change (SEC)"),
        param("alert_mode", 0.0, "1", "1: frames every T_alert (alert mode), 0: every T_f"),
        param("frame_phase_s", 0.0, "s", "time t_f0 of the first frame slot"),
        param("transmit_min_speed_kmh", 25.0, "km/h", "v_tx: frames only above this speed (SEC)"),
        param(
            "driving_min_speed_kmh",
            1.0,
            "km/h",
            "v_drive: driving vs parked for measurements (EST)",
        ),
        param("brownout_voltage_V", 1.9, "V", "brown-out threshold V_bo (DS, SP37 class)"),
        inp("supply_source_voltage_V", "V", "storage Thevenin voltage v_src (v = v_src - R_src*i)"),
        inp("supply_resistance_ohm", "Ohm", "storage Thevenin resistance R_src"),
        inp("vehicle_speed_kmh", "km/h", "vehicle speed (0: parked)"),
        inp(
            "supply_enable",
            "1",
            "load switch from a PMIC: 1 closed (default), 0 open",
            start=1.0,
            optional=True,
        ),
        out("supply_current_A", "A", "mean current drawn over the last step"),
        out("frames_due", "1", "frame slots due so far"),
        out("frames_sent", "1", "frames sent completely so far"),
        out("measurements", "1", "measurement sets completed or started so far"),
        out("brownout_time_s", "s", "time spent unpowered (brown-out or load switch open)"),
        out("first_frame_time_s", "s", "end time of the first frame sent (-1: none yet)"),
        energy("port", "supply", "energy received from the storage"),
        energy("delivered", "sleep", "energy used in sleep"),
        energy("delivered", "measure", "energy used by measurements"),
        energy("delivered", "transmit", "energy used by RF bursts"),
    )
    metric_variables = ("frames_due", "frames_sent", "brownout_time_s", "first_frame_time_s")
    kernel = Kernel(_outputs, _advance)
    state_names = STATE_KEYS

    def validate_parameters(self):
        self.require_positive(
            "measurement_duration_s",
            "measurement_interval_driving_s",
            "measurement_interval_parked_s",
            "burst_duration_s",
            "frame_interval_s",
            "alert_interval_s",
            "bursts_per_frame",
        )
        self.require_non_negative(
            "sleep_current_A", "measurement_charge_C", "transmit_current_A", "burst_gap_s"
        )

    def kernel_parameters(self):
        return [*super().kernel_parameters(), np.round(self.params["bursts_per_frame"])]

    def kernel_initial_state(self):
        p = self.params
        start = {
            "next_meas": p["measurement_phase_s"],
            "meas_start": -math.inf,
            "next_slot": p["frame_phase_s"],
            "frame_start": -math.inf,
            "first_frame": NEVER,
            "v_prev": math.nan,
            "r_prev": math.nan,
        }
        return [start.get(k, 0.0) for k in STATE_KEYS]

    @staticmethod
    def metrics(series):
        if series.empty:
            return {}
        last = series.iloc[-1]
        first = float(last["first_frame_time_s"])
        return {
            "tpms_frames_due": int(last["frames_due"]),
            "tpms_frames_sent": int(last["frames_sent"]),
            "tpms_brownout_s": float(last["brownout_time_s"]),
            "time_to_first_frame_s": None if first == NEVER else first,
        }
