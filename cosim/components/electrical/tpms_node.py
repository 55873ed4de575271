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

Parameter sources (DESIGN.md 2.5): I_sleep 1 uA at 25 degC (~5 uA hot) (EST);
Q_m ~ 5 uC over ~3 ms every 4 s driving, 20 s parked (EST/SEC); I_tx = 9 mA at
+6 dBm (DS, UHF transmitter), 8 ms of chips + 1.1 ms overhead per burst, 3
bursts with 3 ms gaps, ~0.65 mJ per frame at 2.5 V (EST from DS timings); a
frame every 60 s above 25 km/h, alert mode every 4 s (SEC, OEM manuals);
V_bo = 1.9 V (DS, SP37 class); v_drive = 1 km/h (EST).
"""
from __future__ import annotations

import math

import numpy as np

from ...block import Block, energy, inp, out, param
from .arrays import ValueState

NEVER = -1.0  # first_frame_time_s before any frame was sent
STATE_KEYS = ("next_meas", "meas_start", "next_slot", "frame_start", "frame_ok", "frames_due", "frames_sent",
              "brownout", "first_frame", "v_prev", "r_prev", "mean_current", "E_sleep", "E_measure",
              "E_transmit", "measurements")


class TPMSNode(ValueState, Block):
    """TPMS node state machine (see module docstring)."""

    variables = (
        param("sleep_current_A", 1e-6, "A", "sleep current I_sleep (EST: 1 uA at 25 degC, ~5 uA hot)"),
        param("measurement_charge_C", 5e-6, "C", "charge of one measurement set Q_m (EST/SEC)"),
        param("measurement_duration_s", 3e-3, "s", "duration of a measurement t_m (EST/SEC)"),
        param("measurement_interval_driving_s", 4.0, "s", "T_m,drive (EST/SEC)"),
        param("measurement_interval_parked_s", 20.0, "s", "T_m,park (EST/SEC)"),
        param("measurement_phase_s", 0.0, "s", "time of the first measurement"),
        param("transmit_current_A", 9e-3, "A", "RF burst current I_tx at +6 dBm (DS)"),
        param("burst_duration_s", 9.1e-3, "s", "burst t_b: 8 ms chips + 1.1 ms overhead (EST from DS)"),
        param("burst_gap_s", 3e-3, "s", "gap t_g between bursts (EST from DS)"),
        param("bursts_per_frame", 3, "1", "bursts N per frame (EST from DS)"),
        param("frame_interval_s", 60.0, "s", "T_f while driving (SEC, OEM manuals)"),
        param("alert_interval_s", 4.0, "s", "T_alert after a pressure change (SEC)"),
        param("alert_mode", 0.0, "1", "1: frames every T_alert (alert mode), 0: every T_f"),
        param("frame_phase_s", 0.0, "s", "time t_f0 of the first frame slot"),
        param("transmit_min_speed_kmh", 25.0, "km/h", "v_tx: frames only above this speed (SEC)"),
        param("driving_min_speed_kmh", 1.0, "km/h", "v_drive: driving vs parked for measurements (EST)"),
        param("brownout_voltage_V", 1.9, "V", "brown-out threshold V_bo (DS, SP37 class)"),
        inp("supply_source_voltage_V", "V", "storage Thevenin voltage v_src (v = v_src - R_src*i)"),
        inp("supply_resistance_ohm", "Ohm", "storage Thevenin resistance R_src"),
        inp("vehicle_speed_kmh", "km/h", "vehicle speed (0: parked)"),
        inp("supply_enable", "1", "load switch from a PMIC: 1 closed (default), 0 open", start=1.0),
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

    def validate_parameters(self):
        self.require_positive("measurement_duration_s", "measurement_interval_driving_s",
                              "measurement_interval_parked_s", "burst_duration_s", "frame_interval_s",
                              "alert_interval_s", "bursts_per_frame")
        self.require_non_negative("sleep_current_A", "measurement_charge_C", "transmit_current_A", "burst_gap_s")

    def initial_state(self):
        p = self.params
        inf = math.inf
        start = {"next_meas": p["measurement_phase_s"], "meas_start": -inf, "next_slot": p["frame_phase_s"],
                 "frame_start": -inf, "frame_ok": 0.0, "first_frame": NEVER, "v_prev": math.nan, "r_prev": math.nan}
        return {k: np.broadcast_to(np.asarray(start.get(k, 0.0), dtype=float), self.batch_shape).copy()
                for k in STATE_KEYS}

    def outputs(self):
        s = self.state
        return {"supply_current_A": s["mean_current"], "frames_due": s["frames_due"],
                "frames_sent": s["frames_sent"], "measurements": s["measurements"], "brownout_time_s": s["brownout"],
                "first_frame_time_s": s["first_frame"],
                "E_port_supply_J": s["E_sleep"] + s["E_measure"] + s["E_transmit"],
                "E_delivered_sleep_J": s["E_sleep"], "E_delivered_measure_J": s["E_measure"],
                "E_delivered_transmit_J": s["E_transmit"]}

    def advance(self, t, h):
        names = ("supply_source_voltage_V", "supply_resistance_ohm", "vehicle_speed_kmh", "supply_enable")
        new = {k: np.array(self.state[k], dtype=float) for k in STATE_KEYS}  # the snapshot keeps the old ones
        for index in np.ndindex(self.batch_shape):
            p = {k: float(v[index]) if np.ndim(v) else float(v) for k, v in self.params.items()}
            x = {k: float(self.inputs[k][index]) if np.ndim(self.inputs[k]) else float(self.inputs[k])
                 for k in names}
            s = {k: float(new[k][index]) for k in STATE_KEYS}
            _Step(p, x, s, t, h).run()
            for k in STATE_KEYS:
                new[k][index] = s[k]
        self.state.update(new)

    @staticmethod
    def metrics(series):
        if series.empty:
            return {}
        last = series.iloc[-1]
        first = float(last["first_frame_time_s"])
        return {"tpms_frames_due": int(last["frames_due"]), "tpms_frames_sent": int(last["frames_sent"]),
                "tpms_brownout_s": float(last["brownout_time_s"]),
                "time_to_first_frame_s": None if first == NEVER else first}


class _Step:
    """One macro step [t, t + h] of one node (plain floats)."""

    def __init__(self, p, x, s, t, h):
        self.p, self.x, self.s, self.t0, self.t1, self.h = p, x, s, t, t + h, h
        self.v_src = s["v_prev"] if not math.isnan(s["v_prev"]) else x["supply_source_voltage_V"]
        self.r_src = s["r_prev"] if not math.isnan(s["r_prev"]) else x["supply_resistance_ohm"]
        self.charge = {"sleep": 0.0, "measure": 0.0, "transmit": 0.0}
        self.busy = 0.0

    def volts(self, current):
        """Supply voltage [V] while drawing ``current`` [A]."""
        return self.v_src - self.r_src * current

    def run(self):
        p, s, h = self.p, self.s, self.h
        powered = self.x["supply_enable"] >= 0.5 and self.volts(p["sleep_current_A"]) >= p["brownout_voltage_V"]
        if powered:
            self.measurements()
            self.frames()
            sleep_time = max(h - self.busy, 0.0)
            self.charge["sleep"] = p["sleep_current_A"] * sleep_time
        else:
            s["brownout"] += h
            s["frame_ok"] = 0.0
            self.skip_schedule()
        currents = {"sleep": p["sleep_current_A"], "measure": p["measurement_charge_C"] / p["measurement_duration_s"],
                    "transmit": p["transmit_current_A"]}
        for state, q in self.charge.items():
            s["E_" + state] += self.volts(currents[state]) * q
        s["mean_current"] = sum(self.charge.values()) / h
        s["v_prev"], s["r_prev"] = self.x["supply_source_voltage_V"], self.x["supply_resistance_ohm"]

    # -- schedules ---------------------------------------------------------------------
    def measurement_interval(self):
        p = self.p
        driving = self.x["vehicle_speed_kmh"] >= p["driving_min_speed_kmh"]
        return p["measurement_interval_driving_s"] if driving else p["measurement_interval_parked_s"]

    def frame_interval(self):
        return self.p["alert_interval_s"] if self.p["alert_mode"] >= 0.5 else self.p["frame_interval_s"]

    def frame_due(self):
        return self.x["vehicle_speed_kmh"] >= self.p["transmit_min_speed_kmh"]

    def skip_schedule(self):
        s = self.s
        while s["next_meas"] < self.t1:
            s["next_meas"] += self.measurement_interval()
        while s["next_slot"] < self.t1:
            s["frames_due"] += self.frame_due()
            s["next_slot"] += self.frame_interval()

    def measurements(self):
        p, s = self.p, self.s
        current = p["measurement_charge_C"] / p["measurement_duration_s"]
        ok = self.volts(current) >= p["brownout_voltage_V"]
        starts = [s["meas_start"]]
        while s["next_meas"] < self.t1:
            starts.append(s["next_meas"])
            s["measurements"] += ok
            s["next_meas"] += self.measurement_interval()
        s["meas_start"] = starts[-1]
        if ok:
            for start in starts:
                self.pulse("measure", current, start, p["measurement_duration_s"])

    def frames(self):
        p, s = self.p, self.s
        ok = self.volts(p["transmit_current_A"]) >= p["brownout_voltage_V"]
        s["frame_ok"] = float(s["frame_ok"] > 0 and ok)
        self.frame_bursts()
        while s["next_slot"] < self.t1:
            if self.frame_due():
                s["frames_due"] += 1
                s["frame_start"], s["frame_ok"] = s["next_slot"], float(ok)
                self.frame_bursts()
            s["next_slot"] += self.frame_interval()

    def frame_bursts(self):
        """Draw the active frame's bursts within the step; count it once it ends."""
        p, s = self.p, self.s
        if s["frame_ok"] <= 0:
            return
        period = p["burst_duration_s"] + p["burst_gap_s"]
        n = int(round(p["bursts_per_frame"]))
        for k in range(n):
            self.pulse("transmit", p["transmit_current_A"], s["frame_start"] + k * period, p["burst_duration_s"])
        end = s["frame_start"] + (n - 1) * period + p["burst_duration_s"]
        if end <= self.t1:
            s["frames_sent"] += 1
            s["frame_ok"] = 0.0
            if s["first_frame"] == NEVER:
                s["first_frame"] = end

    def pulse(self, state, current, start, duration):
        """Add the part of a pulse [start, start + duration] inside the step."""
        overlap = min(self.t1, start + duration) - max(self.t0, start)
        if overlap > 0:
            self.charge[state] += current * overlap
            self.busy += overlap
