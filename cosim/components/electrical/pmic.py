"""Harvesting power-management IC, BQ25570 class: boost charger with cold start and MPPT, SI.

Input: the generator's AC voltage goes through a low-loss switch bridge (the
front end, :class:`.bridge.Switch`) into the boost's input, which the
converter regulates at V_reg; the operating point, its tangent for the
generator and the input power P_in = V_reg*i_in come from :mod:`.bridge` with
the DC side held at (V_reg, 0).  An open input (the boost stopped) is a
resistance R_open across the terminals.  Modes, from the storage voltage v_s
(``dc_source_voltage_V``) and the state at each step's start:

* storage full, v_s >= V_ov: input open;
* cold start while the boost is not running (v_s < V_chgen): V_reg = V_cs and
  P_out = eta_cs*P_in if P_in >= P_cs, else 0 (the charge pump does not start);
* running (set once v_s >= V_chgen, cleared below it): fractional open-circuit
  MPPT.  Every T_mppt, starting when the boost starts, the input is opened for
  T_sample and V_oc is the largest |emf| seen in that window (the input
  capacitor holds the peak); then V_reg = k*V_oc, and the input stays open
  while V_reg < V_in,min.  P_out = eta(P_in, V_reg)*P_in::

      eta(P, V) = interp(log10 P; EFFICIENCY_LOG10_W -> EFFICIENCY) - 0.15*clip((0.5 V - V)/0.3 V, 0, 1)

Output: P_out reaches the storage at V = v_s + R_dc*(i_ch - I_q), with
i_ch = P_out/max(V, V_floor) (a charge current limit near an empty storage);
the quiescent current I_q is drawn from the storage while the boost runs.
Load switch (VBAT_OK-like): ``load_enable`` opens when the storage falls below
V_uv and closes above V_uv + hysteresis.  Ledger: front-end loss v*i - P_in,
conversion loss P_in - V*i_ch, quiescent V*I_q.

Parameter sources: V_cs = 0.33 V and P_cs = 5 uW, eta_cs ~5 %, V_chgen = 1.73 V,
V_in,min = 0.1 V, I_q = 0.49 uA (DS, BQ25570); 256 ms sampling every 16 s
(DS, BQ25504); k = 0.5 for a coil generator, the efficiency points (50 % at
10 uW, 75 % at 100 uW, 85 % at >= 1 mW, 15 points lower at 0.1-0.2 V), V_ov =
5.0 V (5.5 V supercap; 4.2 V for a cell), V_uv = 2.2 V (EST, from DS plots and
application notes); front end R_on = 1 ohm, R_off = R_open = 10 Mohm,
V_floor = 0.1 V, hysteresis 0.1 V and 30 % at 1 uW (EST).
"""
from __future__ import annotations

import numpy as np

from ...block import Block, energy, out, param
from .arrays import ValueState, value, where
from .bridge import RECTIFIER_PORTS, Switch, cached, operating_point

EFFICIENCY_LOG10_W = np.array([-6.0, -5.0, -4.0, -3.0])
EFFICIENCY = np.array([0.30, 0.50, 0.75, 0.85])
OPEN, COLD, REGULATED = 0, 1, 2


def efficiency(power_W, input_V):
    """Boost efficiency [1] at the input power [W] and input voltage [V] (EST curve)."""
    eta = np.interp(np.log10(np.maximum(power_W, 1e-30)), EFFICIENCY_LOG10_W, EFFICIENCY)
    return np.maximum(eta - 0.15 * np.clip((0.5 - input_V) / 0.3, 0.0, 1.0), 0.0)


class HarvestingPMIC(ValueState, Block):
    """Boost charger with cold start, FOCV MPPT and storage thresholds (see module docstring)."""

    parameter_sets = {
        "supercap": {"source": "BQ25570 DS thresholds; V_ov 5.0 V for a 5.5 V supercap (EST)", "overvoltage_V": 5.0},
        "cell": {"source": "BQ25570 DS thresholds; V_ov 4.2 V for a Li thin-film cell (EST)", "overvoltage_V": 4.2},
    }
    variables = (
        param("coldstart_voltage_V", 0.33, "V", "cold-start input voltage V_cs (DS)"),
        param("coldstart_power_W", 5e-6, "W", "cold-start minimum input power P_cs (DS)"),
        param("coldstart_efficiency", 0.05, "1", "cold-start efficiency eta_cs (DS)"),
        param("chgen_voltage_V", 1.73, "V", "storage voltage that starts the main boost V_chgen (DS)"),
        param("min_input_voltage_V", 0.1, "V", "lowest regulated input V_in,min (DS)"),
        param("quiescent_current_A", 0.49e-6, "A", "quiescent current I_q (DS)"),
        param("mppt_ratio", 0.5, "1", "fractional open-circuit ratio k (EST, coil generator)"),
        param("mppt_period_s", 16.0, "s", "MPPT sampling period T_mppt (DS, BQ25504)"),
        param("mppt_sample_s", 0.256, "s", "open-circuit sampling window T_sample (DS, BQ25504)"),
        param("overvoltage_V", 5.0, "V", "storage overvoltage V_ov (EST: 5.0 supercap, 4.2 cell)"),
        param("undervoltage_V", 2.2, "V", "load switch opens below V_uv (EST)"),
        param("undervoltage_hysteresis_V", 0.1, "V", "load switch closes above V_uv + this (EST)"),
        param("front_on_resistance_ohm", 1.0, "Ohm", "front-end bridge switch on-resistance (EST)"),
        param("open_resistance_ohm", 1e7, "Ohm", "input resistance when open, and switch off-resistance (EST)"),
        param("floor_voltage_V", 0.1, "V", "charge current limit P_out/V_floor near an empty storage (EST)"),
        *RECTIFIER_PORTS,
        out("input_regulation_V", "V", "regulated input voltage V_reg (0: input open)"),
        out("load_enable", "1", "load switch: 1 closed, 0 open (undervoltage)"),
        energy("loss", "frontend", "front-end bridge loss"),
        energy("loss", "conversion", "boost (and cold-start) conversion loss"),
        energy("loss", "quiescent", "quiescent supply I_q*V"),
    )

    def validate_parameters(self):
        self.require_positive("coldstart_voltage_V", "mppt_period_s", "mppt_sample_s", "front_on_resistance_ohm",
                              "open_resistance_ohm", "floor_voltage_V")
        self.require_non_negative("coldstart_power_W", "coldstart_efficiency", "quiescent_current_A",
                                  "min_input_voltage_V", "mppt_ratio", "undervoltage_hysteresis_V")

    def initial_state(self):
        z = 0.0 * self.params["mppt_ratio"]
        unset = z + np.nan  # decided from the storage voltage seen first (a pre-charged storage starts running)
        return {"running": unset, "period_start": z, "v_oc": z, "v_oc_max": z, "load_on": unset,
                "E_terminal": z, "E_dc": z, "E_frontend": z, "E_conversion": z, "E_quiescent": z}

    # -- mode and operating point -----------------------------------------------------
    def flags(self):
        """(boost running, load switch closed) [bool arrays]; before the first step
        both follow the storage voltage (thresholds V_chgen and V_uv)."""
        p, s, v_s = self.params, self.state, value(self.inputs["dc_source_voltage_V"])
        running = where(np.isnan(s["running"]), v_s >= p["chgen_voltage_V"], s["running"] > 0)
        load_on = where(np.isnan(s["load_on"]), v_s >= p["undervoltage_V"], s["load_on"] > 0)
        return running, load_on

    def mode(self):
        """(mode OPEN/COLD/REGULATED, V_reg [V]) for the step starting now."""
        p, s, v_s = self.params, self.state, self.inputs["dc_source_voltage_V"]
        running = self.flags()[0]
        sampling = running & (self.time - s["period_start"] < p["mppt_sample_s"])
        v_mpp = p["mppt_ratio"] * s["v_oc"]
        regulated = running & ~sampling & (v_mpp >= p["min_input_voltage_V"])
        mode = where(v_s >= p["overvoltage_V"], OPEN,
                        where(~running, COLD, where(regulated, REGULATED, OPEN)))
        return mode, where(mode == COLD, p["coldstart_voltage_V"], where(mode == REGULATED, v_mpp, 0.0))

    def point(self):
        mode, v_reg = self.mode()
        return cached(self, np.asarray(mode).tobytes() + np.asarray(v_reg).tobytes(), lambda: self._solve(mode, v_reg))

    def _solve(self, mode, v_reg):
        p, x = self.params, self.inputs
        front = Switch(p["front_on_resistance_ohm"], p["open_resistance_ohm"], 0.0)
        bridge = operating_point(front, x["emf_V"], x["source_resistance_ohm"], v_reg, 0.0)
        is_open = mode == OPEN
        i_open = x["emf_V"] / (x["source_resistance_ohm"] + p["open_resistance_ohm"])
        current = where(is_open, i_open, bridge.current_A)
        p_in = where(is_open, 0.0, bridge.dc_voltage_V * bridge.dc_current_A)
        eta = where(mode == COLD, where(p_in >= p["coldstart_power_W"], p["coldstart_efficiency"], 0.0),
                       efficiency(p_in, v_reg))
        i_q = where(self.flags()[0], p["quiescent_current_A"], 0.0)
        v_store, i_charge = self._output(eta * p_in, i_q)
        return {"mode": mode, "v_reg": v_reg, "current": current,
                "voltage": x["emf_V"] - x["source_resistance_ohm"] * current,
                "tangent": where(is_open, p["open_resistance_ohm"], bridge.resistance_ohm),
                "p_in": p_in, "v_store": v_store, "i_charge": i_charge, "i_q": i_q}

    def _output(self, p_out, i_q):
        """Storage voltage [V] and charge current [A] for the output power [W]:
        V = v_s + R*(P/max(V, V_floor) - I_q)."""
        v_th, r = self.inputs["dc_source_voltage_V"], self.inputs["dc_resistance_ohm"]
        floor = self.params["floor_voltage_V"]
        b = v_th - r * i_q
        v = 0.5 * (b + np.sqrt(b * b + 4 * r * p_out))
        v = where(v >= floor, v, v_th + r * (p_out / floor - i_q))
        return v, p_out / np.maximum(v, floor)

    # -- block protocol -----------------------------------------------------------------
    def outputs(self):
        op, s = self.point(), self.state
        return {"terminal_source_voltage_V": op["voltage"] - op["tangent"] * op["current"],
                "terminal_resistance_ohm": op["tangent"], "terminal_voltage_V": op["voltage"],
                "terminal_current_A": op["current"], "dc_current_A": op["i_charge"] - op["i_q"],
                "dc_voltage_V": op["v_store"], "input_regulation_V": op["v_reg"],
                "load_enable": value(self.flags()[1]),
                "E_port_terminal_J": s["E_terminal"], "E_port_dc_J": s["E_dc"], "E_loss_frontend_J": s["E_frontend"],
                "E_loss_conversion_J": s["E_conversion"], "E_loss_quiescent_J": s["E_quiescent"]}

    def advance(self, t, h):
        op, s = self.point(), self.state
        p_ac = op["voltage"] * op["current"]
        p_store = op["v_store"] * op["i_charge"]
        s["E_terminal"] = s["E_terminal"] + p_ac * h
        s["E_dc"] = s["E_dc"] - op["v_store"] * (op["i_charge"] - op["i_q"]) * h
        s["E_frontend"] = s["E_frontend"] + (p_ac - op["p_in"]) * h
        s["E_conversion"] = s["E_conversion"] + (op["p_in"] - p_store) * h
        s["E_quiescent"] = s["E_quiescent"] + op["v_store"] * op["i_q"] * h
        self._update_mppt(t, h)
        self._update_thresholds(t + h, op["v_store"])

    def _update_mppt(self, t, h):
        p, s = self.params, self.state
        running = self.flags()[0]
        in_window = running & (t - s["period_start"] < p["mppt_sample_s"])
        s["v_oc_max"] = where(in_window, np.maximum(s["v_oc_max"], np.abs(self.inputs["emf_V"])), s["v_oc_max"])
        closes = in_window & (t + h - s["period_start"] >= p["mppt_sample_s"])
        s["v_oc"] = where(closes, s["v_oc_max"], s["v_oc"])
        new_period = running & (t + h - s["period_start"] >= p["mppt_period_s"])
        s["period_start"] = where(new_period, s["period_start"] + p["mppt_period_s"], s["period_start"])
        s["v_oc_max"] = where(new_period, 0.0, s["v_oc_max"])

    def _update_thresholds(self, t_next, v_store):
        p, s = self.params, self.state
        was_running, load_on = self.flags()
        running = v_store >= p["chgen_voltage_V"]
        starts = ~was_running & running
        s["running"] = np.asarray(running, dtype=float)
        s["period_start"] = where(starts, t_next, s["period_start"])
        s["v_oc_max"] = where(starts, 0.0, s["v_oc_max"])
        s["load_on"] = where(v_store < p["undervoltage_V"], 0.0,
                                where(v_store >= p["undervoltage_V"] + p["undervoltage_hysteresis_V"],
                                         1.0, np.asarray(load_on, dtype=float)))
