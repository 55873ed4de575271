"""Monolithic references of the electrical chains: one ODE system, tight-tolerance scipy (LSODA).

Written independently of the blocks: a generator driven at a prescribed speed
w(t) = W sin(2 pi f t) (its armature inductance integrated, not relaxed), the
bridge solved from Kirchhoff's laws for the armature current with the diodes'
junction voltages as unknowns (not the blocks' source-coupled operating point
with Wright omega), the storage by its ODE, the PMIC's and the active bridge's
decisions switched at the exact roots of their indicators, the TPMS node's
pulses as a schedule.  SI units throughout::

    L di/dt  = kE w(t) - R_G i - v(i, V_p)                  armature
    i        = I(x) - I(y),  V_p = -(u(x) + u(y)) = v_C + ESR (I(x) + I(y) - i_load(t))
    C dv_C/dt = I(x) + I(y) - i_load(t) - G v_C              capacitor (or cell + buffer)

with v = u(x) - u(y) the bridge's AC voltage (x, y the forward and reverse
elements' internal voltages).  Also the prescribed drive as a block
(:class:`PrescribedDrive`), to run the same circuit co-simulated.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from cosim.block import Block, energy, inp, out, param

KMH = 1 / 3.6
METHOD = "LSODA"


class PrescribedDrive(Block):
    """Shaft speed W sin(2 pi f t) [rad/s] and a constant vehicle speed; books the work it does."""

    variables = (
        param("amplitude_rad_s", 60.0, "rad/s", "speed amplitude W"),
        param("frequency_Hz", 2.5, "Hz", "swing frequency f"),
        param("vehicle_speed_kmh", 50.0, "km/h", "vehicle speed reported to the node"),
        inp("shaft_torque_Nm", "N.m", "torque the generator opposes"),
        out("shaft_speed_rad_s", "rad/s", "prescribed shaft speed"),
        out("vehicle_speed_kmh", "km/h", "vehicle speed"),
        energy("in", "drive", "work done by the prescribed drive"),
        energy("port", "shaft", "energy received through the shaft (negative: delivered)"),
    )

    def initial_state(self):
        return {"E": 0.0}

    def outputs(self):
        p = self.params
        w = p["amplitude_rad_s"] * np.sin(2 * np.pi * p["frequency_Hz"] * self.time)
        return {
            "shaft_speed_rad_s": w,
            "vehicle_speed_kmh": p["vehicle_speed_kmh"] + 0 * w,
            "E_in_drive_J": self.state["E"],
            "E_port_shaft_J": -self.state["E"],
        }

    def advance(self, t, h):
        p = self.params
        k = 2 * np.pi * p["frequency_Hz"]
        angle = (
            p["amplitude_rad_s"] / k * (np.cos(k * t) - np.cos(k * (t + h)))
        )  # integral of w [rad]
        self.state["E"] = self.state["E"] + self.inputs["shaft_torque_Nm"] * angle


# -- elements ---------------------------------------------------------------------------------
# An element is a function of an internal voltage z: (I, dI/dz, u, du/dz), current and terminal
# voltage.  The diode's z is its junction voltage (everything explicit, no Lambert W needed);
# the switch's z is its terminal voltage.


def diode(i_s, n_vt, r_s, g):
    """Shockley junction at z = V_j, leakage shunt G across it, series R_s."""

    def element(z):
        e = math.exp(z / n_vt)
        current, slope = i_s * (e - 1) + g * z, i_s * e / n_vt + g
        return current, slope, z + r_s * current, 1 + r_s * slope

    return element


def switch(r_on, r_off, v_on):
    """Piecewise-linear ideal-diode switch at its terminal voltage z."""

    def element(z):
        if z > v_on:
            return v_on / r_off + (z - v_on) / r_on, 1 / r_on, z, 1.0
        return z / r_off, 1 / r_off, z, 1.0

    return element


class Bridge:
    """Four identical elements; solves Kirchhoff's laws for the internal voltages (x, y)
    of the forward and reverse pairs given the armature current, by Newton's method
    (junction-voltage limiting, Cramer's rule), warm-started from the last call.

    An active bridge passes ``switched`` = (min_supply_V, element below it, quiescent
    current above it): its mode is a decision of the chain."""

    def __init__(self, element, switched=None):
        self.element, self.switched, self.x, self.y = element, switched, 0.0, 0.0

    def edges(self, duration):
        return []

    def indicators(self, t, e, i, v_c, esr, i_load):
        return {"active": v_c - self.switched[0]} if self.switched else {}

    def solve(self, t, e, i, v_th, esr, i_load, mode):
        """(AC voltage v, DC current i_dc into the storage, DC voltage V_p) for the
        armature current i [A] and a storage v_th + ESR*(i_dc - i_load)."""
        element, i_q = self.element, 0.0
        if self.switched and not mode["active"]:
            element = self.switched[1]
        elif self.switched:
            i_q = self.switched[2]
        x, y = self.x, self.y
        for _ in range(300):
            (ix, gx, ux, dux), (iy, gy, uy, duy) = element(x), element(y)
            f1 = ix - iy - i
            f2 = -(ux + uy) - v_th - esr * (ix + iy - i_q - i_load)
            a, b, c, d = gx, -gy, -dux - esr * gx, -duy - esr * gy
            det = a * d - b * c
            dx, dy = (-f1 * d + b * f2) / det, (-a * f2 + c * f1) / det
            x, y = x + max(-0.05, min(0.05, dx)), y + max(-0.05, min(0.05, dy))
            if abs(dx) < 1e-13 * (1 + abs(x)) and abs(dy) < 1e-13 * (1 + abs(y)):
                break
        else:
            raise RuntimeError(f"reference bridge: no convergence at i = {i}")
        self.x, self.y = x, y
        (ix, _, ux, _), (iy, _, uy, _) = element(x), element(y)
        return ux - uy, ix + iy - i_q, -(ux + uy)


# -- node schedule ------------------------------------------------------------------------------


def node_pulses(p, duration):
    """[(start, end, current)] of a driving TPMS node's measurements and RF bursts (alert mode
    or not, vehicle above the transmit speed), and its sleep current."""
    pulses = []
    t = p["measurement_phase_s"]
    while t < duration:
        pulses.append(
            (
                t,
                t + p["measurement_duration_s"],
                p["measurement_charge_C"] / p["measurement_duration_s"],
            )
        )
        t += p["measurement_interval_driving_s"]
    interval = p["alert_interval_s"] if p["alert_mode"] else p["frame_interval_s"]
    t = p["frame_phase_s"]
    while t < duration:
        for k in range(int(p["bursts_per_frame"])):
            start = t + k * (p["burst_duration_s"] + p["burst_gap_s"])
            pulses.append((start, start + p["burst_duration_s"], p["transmit_current_A"]))
        t += interval
    return pulses, p["sleep_current_A"]


def load_current(pulses, sleep, t):
    """Node current [A] at time t (pulses replace the sleep current)."""
    busy = [current for start, end, current in pulses if start <= t < end]
    return sum(busy) if busy else sleep


# -- the chain ----------------------------------------------------------------------------------


def chain(drive, generator, rectifier, storage, duration, node=None, rtol=1e-8):
    """Integrate the circuit; returns the harvested energy (out of the generator's
    terminals), the energy into the storage and the storage's final voltage.

    ``rectifier``: a :class:`Bridge` or :class:`PMIC`; ``storage``: dict with
    ``capacitance_F, esr_ohm, leakage_conductance_S, initial_voltage_V`` and, for a
    cell behind its buffer, ``cell`` = (OCV(soc) function, capacity [C], R_int, soc0);
    ``node``: TPMS node parameters (driving, powered throughout).  A rectifier's
    discrete decisions (``indicators``: mode m is on while its indicator >= 0) are
    frozen between the roots of the indicators, which end each integration segment."""
    ke, r_g, ind = (
        generator["emf_constant_Vs_per_rad"],
        generator["resistance_ohm"],
        generator["inductance_H"],
    )
    w_amp, f = drive["amplitude_rad_s"], drive["frequency_Hz"]
    c, esr, g_leak = storage["capacitance_F"], storage["esr_ohm"], storage["leakage_conductance_S"]
    cell = storage.get("cell")
    pulses, sleep = node_pulses(node, duration) if node else ([], 0.0)

    def inputs(t, y):
        e = ke * w_amp * math.sin(2 * math.pi * f * t)
        return e, y[0], y[1], esr, load_current(pulses, sleep, t) if node else 0.0

    def rhs(t, y, mode):
        e, i, v_c, _, i_load = inputs(t, y)
        v_ac, i_dc, v_p = rectifier.solve(t, e, i, v_c, esr, i_load, mode)
        i_cell = 0.0
        if cell:
            ocv, capacity, r_int, _ = cell
            i_cell = (v_c - ocv(y[2] / capacity)) / r_int
        dv = (i_dc - i_load - g_leak * v_c - i_cell) / c
        return [(e - r_g * i - v_ac) / ind, dv, i_cell, v_ac * i, v_p * i_dc]

    y = [0.0, storage["initial_voltage_V"], cell[1] * cell[3] if cell else 0.0, 0.0, 0.0]
    edges = sorted(
        {
            0.0,
            duration,
            *(t for p_ in pulses for t in p_[:2] if 0 < t < duration),
            *rectifier.edges(duration),
        }
    )
    for t0, t1 in zip(edges[:-1], edges[1:]):
        y = _segment(rhs, rectifier, inputs, t0, t1, y, rtol)
    return {"harvested_J": float(y[3]), "to_storage_J": float(y[4]), "voltage_V": float(y[1])}


def _segment(rhs, rectifier, inputs, t0, t1, y, rtol):
    """Integrate [t0, t1], restarting with the decision flipped at each indicator root."""
    names = list(rectifier.indicators(t0, *inputs(t0, y)))
    mode = {n: v >= 0 for n, v in rectifier.indicators(t0, *inputs(t0, y)).items()}
    while True:
        events = [_event(rectifier, inputs, n, mode[n]) for n in names]
        sol = solve_ivp(
            rhs,
            (t0, t1),
            y,
            method=METHOD,
            rtol=rtol,
            args=(mode,),
            events=events or None,
            atol=[1e-13, 1e-11, 1e-13, 1e-15, 1e-15],
        )
        if not sol.success:
            raise RuntimeError(sol.message)
        y = sol.y[:, -1]
        if sol.status == 0:
            return y
        t0 = sol.t[-1]
        for name, times in zip(names, sol.t_events):
            if len(times):
                mode[name] = not mode[name]


def _event(rectifier, inputs, name, on):
    """The root of indicator ``name`` that ends the decision ``on`` (falling if on, rising if
    off)."""

    def crossing(t, y, mode):
        return rectifier.indicators(t, *inputs(t, y))[name]

    crossing.terminal, crossing.direction = True, -1 if on else 1
    return crossing


# -- PMIC (main mode from t = 0, or cold start throughout: the tests stay in one) ---------------


class PMIC:
    """The PMIC's front-end bridge into its regulated input, boost efficiency, output to the
    storage.
    ``p``: the PMIC's parameters plus ``running`` (main mode throughout, else cold start),
    ``v_oc`` (the open-circuit voltage its samples find) and ``efficiency(P, V)``."""

    def __init__(self, p, front_element):
        self.p, self.front = p, front_element

    def edges(self, duration):
        """Mode change times: the MPPT sampling windows' edges (main mode only)."""
        p = self.p
        if not p["running"]:
            return []
        starts = np.arange(0.0, duration, p["mppt_period_s"])
        return [t for s in starts for t in (s, s + p["mppt_sample_s"]) if 0 < t < duration]

    def regulation(self, t):
        """Regulated input voltage [V] at time t, None while the input is open."""
        p = self.p
        if not p["running"]:
            return p["coldstart_voltage_V"]
        v_reg = p["mppt_ratio"] * p["v_oc"]
        sampling = t % p["mppt_period_s"] < p["mppt_sample_s"]
        return None if sampling or v_reg < p["min_input_voltage_V"] else v_reg

    def input_power(self, t, i):
        """(AC voltage, DC power into the boost) at time t for the armature current i."""
        v_reg = self.regulation(t)
        if v_reg is None:
            return self.p["open_resistance_ohm"] * i, 0.0
        r_on, r_off = self.p["front_on_resistance_ohm"], self.p["open_resistance_ohm"]
        # the bridge's piecewise-linear characteristic, switch threshold 0: off while |v| <= v_reg,
        # else one switch pair on: |i| = (|v| - v_reg)/(2 r_on) + (|v| + v_reg)/(2 r_off)
        v_ac = i * r_off
        if abs(v_ac) > v_reg:
            v_ac = math.copysign(
                (abs(i) + v_reg / (2 * r_on) - v_reg / (2 * r_off))
                / (1 / (2 * r_on) + 1 / (2 * r_off)),
                i,
            )
        front = self.front
        return v_ac, v_reg * (front((v_ac - v_reg) / 2)[0] + front(-(v_ac + v_reg) / 2)[0])

    def indicators(self, t, e, i, v_c, esr, i_load):
        full = {"full": v_c - esr * i_load - self.p["overvoltage_V"]}
        return (
            full
            if self.p["running"]
            else {**full, "started": self.input_power(t, i)[1] - self.p["coldstart_power_W"]}
        )

    def solve(self, t, e, i, v_c, esr, i_load, mode):
        p = self.p
        v_ac, p_in = (p["open_resistance_ohm"] * i, 0.0) if mode["full"] else self.input_power(t, i)
        if p["running"]:
            eta = p["efficiency"](p_in, self.regulation(t) or 0.0)
        else:
            eta = p["coldstart_efficiency"] if mode["started"] else 0.0
        # the chip's supply current in every mode, a resistor below V_floor
        i_q = p["quiescent_current_A"] * min(max(v_c / p["floor_voltage_V"], 0.0), 1.0)
        p_out = eta * p_in
        b = v_c - esr * (i_q + i_load)
        v_p = 0.5 * (b + math.sqrt(b * b + 4 * esr * p_out))
        if v_p < p["floor_voltage_V"]:
            v_p = v_c + esr * (p_out / p["floor_voltage_V"] - i_q - i_load)
        return v_ac, p_out / max(v_p, p["floor_voltage_V"]) - i_q, v_p
