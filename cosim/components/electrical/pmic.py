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

Kernel layout: p = the fifteen parameters in declaration order; x = (running,
period start [s], V_oc [V], largest |emf| of the window [V], load switch,
E_terminal, E_dc, E_frontend, E_conversion, E_quiescent [J], time [s]) where
running and load switch are 1/0, NaN before the first step (then decided from
the storage voltage: a pre-charged storage starts running), and time is the
step's start (the outputs need it for the MPPT window); u = (e, R_s, v_s, R_dc);
y = the outputs in declaration order.  In OPEN mode the front end is not solved.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...block import energy, out, param
from ...kernel import Kernel, KernelBlock
from .bridge import RECTIFIER_PORTS, SWITCH, bridge_point_limited, port_outputs

EFFICIENCY_LOG10_W = np.array([-6.0, -5.0, -4.0, -3.0])
EFFICIENCY = np.array([0.30, 0.50, 0.75, 0.85])
OPEN, COLD, REGULATED = 0, 1, 2

# p: the parameters in declaration order
(
    V_CS,
    P_CS,
    ETA_CS,
    V_CHGEN,
    V_IN_MIN,
    I_Q,
    K_MPPT,
    T_MPPT,
    T_SAMPLE,
    V_OV,
    V_UV,
    V_HYST,
    R_FRONT,
    R_OPEN,
    V_FLOOR,
) = range(15)
# x
(
    RUNNING,
    PERIOD_START,
    V_OC,
    V_OC_MAX,
    LOAD_ON,
    E_TERMINAL,
    E_DC,
    E_FRONTEND,
    E_CONVERSION,
    E_QUIESCENT,
    TIME,
) = range(11)


@njit(cache=True)
def _efficiency(power_W, input_V):
    """eta(P, V) of the module docstring: np.interp on log10 P, clamped at the table's ends."""
    lg = math.log10(power_W if not power_W < 1e-30 else 1e-30)
    xs, ys = EFFICIENCY_LOG10_W, EFFICIENCY
    last = len(xs) - 1
    if lg != lg:
        eta = lg
    elif lg < xs[0]:
        eta = ys[0]
    elif lg >= xs[last]:
        eta = ys[last]
    else:
        j = 0
        while lg >= xs[j + 1]:
            j += 1
        eta = (
            ys[j]
            if lg == xs[j]
            else (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j]) * (lg - xs[j]) + ys[j]
        )
    low = (0.5 - input_V) / 0.3
    low = 0.0 if low < 0.0 else (1.0 if low > 1.0 else low)
    eta = eta - 0.15 * low
    return 0.0 if eta < 0.0 else eta


@njit(cache=True)
def _flags(p, x, v_s):
    """(boost running, load switch closed); before the first step both follow the storage
    voltage (thresholds V_chgen and V_uv)."""
    running = v_s >= p[V_CHGEN] if math.isnan(x[RUNNING]) else x[RUNNING] > 0
    load_on = v_s >= p[V_UV] if math.isnan(x[LOAD_ON]) else x[LOAD_ON] > 0
    return running, load_on


@njit(cache=True)
def _mode(p, x, v_s):
    """(mode OPEN/COLD/REGULATED, V_reg [V]) for the step starting at x[TIME]."""
    running = _flags(p, x, v_s)[0]
    sampling = running and (x[TIME] - x[PERIOD_START] < p[T_SAMPLE])
    v_mpp = p[K_MPPT] * x[V_OC]
    if v_s >= p[V_OV]:
        return OPEN, 0.0
    if not running:
        return COLD, p[V_CS]
    if not sampling and v_mpp >= p[V_IN_MIN]:
        return REGULATED, v_mpp
    return OPEN, 0.0


@njit(cache=True)
def _point(p, x, u):
    """(V_reg, i_ac, v, R_th, P_in, V_store, i_ch, I_q) of the held inputs and the mode."""
    emf, r_s, v_s, r_dc = u[0], u[1], u[2], u[3]
    mode, v_reg = _mode(p, x, v_s)
    if mode == OPEN:
        current, tangent, p_in = emf / (r_s + p[R_OPEN]), p[R_OPEN], 0.0
    else:
        current, _, tangent, i_in, v_in = bridge_point_limited(
            (SWITCH, p[R_FRONT], p[R_OPEN], 0.0, 0.0), 0.0, emf, r_s, v_reg, 0.0
        )
        p_in = v_in * i_in
    if mode == COLD:
        eta = p[ETA_CS] if p_in >= p[P_CS] else 0.0
    else:
        eta = _efficiency(p_in, v_reg)
    i_q = p[I_Q] if _flags(p, x, v_s)[0] else 0.0
    # the storage voltage V = v_s + R*(P_out/max(V, V_floor) - I_q) and the charge current
    p_out, floor = eta * p_in, p[V_FLOOR]
    b = v_s - r_dc * i_q
    v_store = 0.5 * (b + math.sqrt(b * b + 4 * r_dc * p_out))
    if not v_store >= floor:
        v_store = v_s + r_dc * (p_out / floor - i_q)
    i_charge = p_out / (v_store if not v_store < floor else floor)
    return v_reg, current, emf - r_s * current, tangent, p_in, v_store, i_charge, i_q


@njit(cache=True)
def _outputs(p, x, u, y):
    v_reg, current, voltage, tangent, p_in, v_store, i_charge, i_q = _point(p, x, u)
    port_outputs(voltage, tangent, current, i_charge - i_q, v_store, x[E_TERMINAL], x[E_DC], y)
    y[8] = v_reg  # input_regulation_V
    y[9] = 1.0 if _flags(p, x, u[2])[1] else 0.0  # load_enable
    y[10] = x[E_FRONTEND]
    y[11] = x[E_CONVERSION]
    y[12] = x[E_QUIESCENT]


@njit(cache=True)
def _advance(p, x, u, t, h):
    v_reg, current, voltage, tangent, p_in, v_store, i_charge, i_q = _point(p, x, u)
    p_ac = voltage * current
    p_store = v_store * i_charge
    x[E_TERMINAL] = x[E_TERMINAL] + p_ac * h
    x[E_DC] = x[E_DC] - v_store * (i_charge - i_q) * h
    x[E_FRONTEND] = x[E_FRONTEND] + (p_ac - p_in) * h
    x[E_CONVERSION] = x[E_CONVERSION] + (p_in - p_store) * h
    x[E_QUIESCENT] = x[E_QUIESCENT] + v_store * i_q * h
    was_running, load_on = _flags(p, x, u[2])
    # MPPT: the window's largest |emf|, V_oc when it closes, a new period every T_mppt
    if was_running and t - x[PERIOD_START] < p[T_SAMPLE]:
        peak, e = x[V_OC_MAX], abs(u[0])
        x[V_OC_MAX] = math.nan if (peak != peak or e != e) else max(peak, e)
        if t + h - x[PERIOD_START] >= p[T_SAMPLE]:
            x[V_OC] = x[V_OC_MAX]
    if was_running and t + h - x[PERIOD_START] >= p[T_MPPT]:
        x[PERIOD_START] = x[PERIOD_START] + p[T_MPPT]
        x[V_OC_MAX] = 0.0
    # thresholds at the step's end
    running = v_store >= p[V_CHGEN]
    x[RUNNING] = 1.0 if running else 0.0
    if running and not was_running:
        x[PERIOD_START] = t + h
        x[V_OC_MAX] = 0.0
    if v_store < p[V_UV]:
        x[LOAD_ON] = 0.0
    elif v_store >= p[V_UV] + p[V_HYST]:
        x[LOAD_ON] = 1.0
    else:
        x[LOAD_ON] = 1.0 if load_on else 0.0
    x[TIME] = t + h


def efficiency(power_W, input_V):
    """Boost efficiency [1] at the input power [W] and input voltage [V] (EST curve)."""
    if np.ndim(power_W) == 0 and np.ndim(input_V) == 0:
        return _efficiency(float(power_W), float(input_V))
    return np.vectorize(_efficiency, otypes=[float])(power_W, input_V)


class HarvestingPMIC(KernelBlock):
    """Boost charger with cold start, FOCV MPPT and storage thresholds (see module docstring)."""

    parameter_sets = {
        "supercap": {
            "source": "BQ25570 DS thresholds; V_ov 5.0 V for a 5.5 V supercap (EST)",
            "overvoltage_V": 5.0,
        },
        "cell": {
            "source": "BQ25570 DS thresholds; V_ov 4.2 V for a Li thin-film cell (EST)",
            "overvoltage_V": 4.2,
        },
    }
    variables = (
        param("coldstart_voltage_V", 0.33, "V", "cold-start input voltage V_cs (DS)"),
        param("coldstart_power_W", 5e-6, "W", "cold-start minimum input power P_cs (DS)"),
        param("coldstart_efficiency", 0.05, "1", "cold-start efficiency eta_cs (DS)"),
        param(
            "chgen_voltage_V", 1.73, "V", "storage voltage that starts the main boost V_chgen (DS)"
        ),
        param("min_input_voltage_V", 0.1, "V", "lowest regulated input V_in,min (DS)"),
        param("quiescent_current_A", 0.49e-6, "A", "quiescent current I_q (DS)"),
        param("mppt_ratio", 0.5, "1", "fractional open-circuit ratio k (EST, coil generator)"),
        param("mppt_period_s", 16.0, "s", "MPPT sampling period T_mppt (DS, BQ25504)"),
        param("mppt_sample_s", 0.256, "s", "open-circuit sampling window T_sample (DS, BQ25504)"),
        param("overvoltage_V", 5.0, "V", "storage overvoltage V_ov (EST: 5.0 supercap, 4.2 cell)"),
        param("undervoltage_V", 2.2, "V", "load switch opens below V_uv (EST)"),
        param("undervoltage_hysteresis_V", 0.1, "V", "load switch closes above V_uv + this (EST)"),
        param("front_on_resistance_ohm", 1.0, "Ohm", "front-end bridge switch on-resistance (EST)"),
        param(
            "open_resistance_ohm",
            1e7,
            "Ohm",
            "input resistance when open, and switch off-resistance (EST)",
        ),
        param(
            "floor_voltage_V",
            0.1,
            "V",
            "charge current limit P_out/V_floor near an empty storage (EST)",
        ),
        *RECTIFIER_PORTS,
        out("input_regulation_V", "V", "regulated input voltage V_reg (0: input open)"),
        out("load_enable", "1", "load switch: 1 closed, 0 open (undervoltage)"),
        energy("loss", "frontend", "front-end bridge loss"),
        energy("loss", "conversion", "boost (and cold-start) conversion loss"),
        energy("loss", "quiescent", "quiescent supply I_q*V"),
    )
    kernel = Kernel(_outputs, _advance)
    state_names = (
        "running",
        "period_start",
        "v_oc",
        "v_oc_max",
        "load_on",
        "E_terminal",
        "E_dc",
        "E_frontend",
        "E_conversion",
        "E_quiescent",
        "time",
    )

    def validate_parameters(self):
        self.require_positive(
            "coldstart_voltage_V",
            "mppt_period_s",
            "mppt_sample_s",
            "front_on_resistance_ohm",
            "open_resistance_ohm",
            "floor_voltage_V",
        )
        self.require_non_negative(
            "coldstart_power_W",
            "coldstart_efficiency",
            "quiescent_current_A",
            "min_input_voltage_V",
            "mppt_ratio",
            "undervoltage_hysteresis_V",
        )

    def kernel_initial_state(self):
        return [np.nan, 0.0, 0.0, 0.0, np.nan, 0.0, 0.0, 0.0, 0.0, 0.0, self.time]

    def mode(self):
        """(mode OPEN/COLD/REGULATED, V_reg [V]) for the step starting now."""
        p, x, v_s = self.p, self.x, self.input_vector()[..., 2]
        if not self.batch_shape:
            return _mode(p, x, float(v_s))
        modes = [_mode(p[k], x[k], float(v_s[k])) for k in range(len(p))]
        return tuple(np.array(column).reshape(self.batch_shape) for column in zip(*modes))
