"""Full-wave bridge of four identical monotone elements, and the rectifier block built on it (SI).

Topology: AC terminals a, b (the source's + and -), DC rails p (storage +) and
n (storage -); elements a->p, b->p, n->a, n->b.  With identical elements the AC
nodes sit symmetrically about the rails' mid-point (KCL at a and b holds with
v_a = (V_dc + v)/2, v_b = (V_dc - v)/2), so each element of the pair that
conducts forward sees x = (v - V_dc)/2 and each of the other pair y = -(v + V_dc)/2::

    i_ac = I(x) - I(y)        current into terminal a               [A]
    i_dc = I(x) + I(y)        current out of rail p into the storage [A]
    v*i_ac - V_dc*i_dc = 2*(x*I(x) + y*I(y)) >= 0    the elements' loss [W]

``I(u)`` is one element's current at its voltage u [V] (monotone, I(0) = 0):
:class:`Diode` (Shockley junction, leakage shunt, series resistance) or
:class:`Switch` (piecewise-linear ideal diode).

Operating point
---------------
The bridge sits between a source of open-circuit voltage e and resistance R_s
(the generator's ``emf_V``, ``source_resistance_ohm``) and a storage seen as
V_dc = v_dc + R_dc*i_dc.  With E = |e| the forward element carries I_f, the
reverse one I_r = I(r) at its voltage r <= 0, and the two loops give::

    2*u(I_f) + (R_s + R_dc)*I_f = E - v_dc - (R_dc - R_s)*I_r       (I_f explicit in r)
    D(r) = 2*r + v_dc + E + (R_dc - R_s)*I_f + (R_dc + R_s)*I_r = 0,  D'(r) >= 2

so one unknown r, found by Newton's method safeguarded by the bracket
[r0, r0 - D(r0)/2] (D' >= 2 bounds the root's distance): it converges for every
input, vectorised.  Then i_ac = sign(e)*(I_f - I_r), v = e - R_s*i_ac,
i_dc = I_f + I_r, and the tangent of the bridge's own characteristic there,
R_th = dv/di_ac, by implicit differentiation (the interface Jacobian the
generator integrates against).  The armature's inductance is left to the
generator (its current reaches this point within L/(R_s + R_th) ~ 20 us).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import wrightomega

from ...block import Block, energy, inp, out
from ...errors import SimulationError
from .arrays import ValueState, every, value, where

BOLTZMANN_OVER_Q = 8.617333262e-5  # V/K
KELVIN = 273.15
MAX_ITERATIONS = 100
TOLERANCE_V = 1e-13  # Newton step [V] (relative to 1 + |r|) at which the point is converged


def emission_voltage(ideality, temperature_C):
    """n*kT/q [V] of a junction of ideality ``n`` at ``temperature_C`` [degC]."""
    return value(ideality) * BOLTZMANN_OVER_Q * (value(temperature_C) + KELVIN)


def _solve_exp_linear(k, b, c, a):
    """x with k*x + b*exp(x/a) = c (k, b, a > 0), and exp(x/a); Wright omega, no overflow.

    x = c/k - a*w = a*ln(w*k*a/b) with w = omega(ln(b/(k a)) + c/(k a)); the first
    form is used for w < 1, the second for w >= 1, so neither cancels."""
    w = wrightomega(np.log(b / (k * a)) + c / (k * a)).real
    e = w * k * a / b
    return where(w < 1, c / k - a * w, a * np.log(where(w < 1, 1.0, e))), e


@dataclass(frozen=True)
class Diode:
    """Shockley junction with a shunt (leakage) conductance, behind a series resistance::

        I = I_s*(exp(V_j/(n*V_T)) - 1) + G*V_j,   u = V_j + R_s*I     [A, V]
    """

    saturation_A: float
    emission_V: float    # n*kT/q [V]
    series_ohm: float    # R_s > 0
    shunt_S: float       # G > 0

    def current(self, u, extra_ohm=0.0):
        """(I [A], du/dI of the element [Ohm]) at voltage ``u`` [V] across the
        element in series with ``extra_ohm``."""
        i_s, a, g = self.saturation_A, self.emission_V, self.shunt_S
        r = self.series_ohm + extra_ohm
        v_j, e = _solve_exp_linear(1 + r * g, r * i_s, u + r * i_s, a)
        return i_s * (e - 1) + g * v_j, self.series_ohm + 1 / (i_s * e / a + g)

    def voltage(self, current):
        """(u [V], du/dI [Ohm]) at the element current ``current`` [A]."""
        i_s, a, g = self.saturation_A, self.emission_V, self.shunt_S
        v_j, e = _solve_exp_linear(g, i_s, current + i_s, a)
        return v_j + self.series_ohm * current, self.series_ohm + 1 / (i_s * e / a + g)


@dataclass(frozen=True)
class Switch:
    """Comparator-driven MOSFET as an ideal diode, piecewise linear::

        I = u/R_off                              for u <= V_on
        I = V_on/R_off + (u - V_on)/R_on         for u >  V_on      [A, V]
    """

    on_ohm: float
    off_ohm: float
    threshold_V: float

    def current(self, u, extra_ohm=0.0):
        """(I [A], du/dI of the element [Ohm]) at voltage ``u`` [V] across the
        element in series with ``extra_ohm``."""
        knee = self.threshold_V / self.off_ohm
        on = u > self.threshold_V + extra_ohm * knee
        return (where(on, knee + (u - self.threshold_V - extra_ohm * knee) / (self.on_ohm + extra_ohm),
                      u / (self.off_ohm + extra_ohm)),
                where(on, self.on_ohm, self.off_ohm))


@dataclass(frozen=True)
class BridgePoint:
    """The bridge at its operating point."""

    current_A: float         # i_ac into terminal a
    voltage_V: float         # v across the AC terminals
    resistance_ohm: float    # R_th = dv/di_ac, tangent of the bridge's characteristic
    dc_current_A: float      # i_dc into the storage
    dc_voltage_V: float      # V_dc at the storage terminals

    @property
    def source_voltage_V(self):
        """v_th of the tangent v = v_th + R_th*i_ac [V]."""
        return self.voltage_V - self.resistance_ohm * self.current_A

    @property
    def loss_W(self):
        """Power dissipated in the four elements [W]."""
        return self.voltage_V * self.current_A - self.dc_voltage_V * self.dc_current_A


def operating_point(element, emf_V, source_ohm, dc_source_V, dc_resistance_ohm) -> BridgePoint:
    """The bridge of four ``element`` between a source (emf [V], R_s [Ohm]) and a
    storage V_dc = dc_source_V + dc_resistance_ohm*i_dc (see the module docstring)."""
    emf, r_s, v_dc, r_dc = (value(x) for x in (emf_V, source_ohm, dc_source_V, dc_resistance_ohm))
    big_e = abs(emf)
    half_loop, r_diff, r_sum = 0.5 * (r_s + r_dc), r_dc - r_s, r_dc + r_s

    def d(r):
        i_r, z_r = element.current(r)
        i_f, z_f = element.current(0.5 * (big_e - v_dc - r_diff * i_r), half_loop)
        value_ = 2 * r + v_dc + big_e + r_diff * i_f + r_sum * i_r
        slope = 2 + (r_sum - r_diff * r_diff / (2 * z_f + r_sum)) / z_r
        return value_, slope, (i_r, z_r, i_f, z_f)

    i_f0 = element.current(0.5 * (big_e - v_dc), half_loop)[0]
    r = -0.5 * (v_dc + big_e + r_diff * i_f0)
    g, slope, parts = d(r)
    lo, hi = where(g > 0, r - g / 2, r), where(g > 0, r, r - g / 2)
    for _ in range(MAX_ITERATIONS):
        step = g / slope
        if every(abs(step) <= TOLERANCE_V * (1 + abs(r))):
            break
        newton = r - step
        r = where((newton > lo) & (newton < hi), newton, 0.5 * (lo + hi))
        g, slope, parts = d(r)
        lo, hi = where(g < 0, r, lo), where(g > 0, r, hi)
    else:
        raise SimulationError(f"full bridge: no operating point found for emf {emf_V} V, "
                              f"storage {dc_source_V} V + {dc_resistance_ohm} ohm")
    return _point(emf, r_s, v_dc, r_dc, *parts)


def _point(emf, r_s, v_dc, r_dc, i_r, z_r, i_f, z_f):
    current = np.sign(emf) * (i_f - i_r)
    y_r = 1 / z_r
    tangent = z_f + (z_f + r_dc) * (1 - z_f * y_r) / (1 + y_r * (z_f + 2 * r_dc))
    i_dc = i_f + i_r
    return BridgePoint(current, emf - r_s * current, tangent, i_dc, v_dc + r_dc * i_dc)


# -- the rectifier block ----------------------------------------------------------------------

SOURCE_INPUTS = ("emf_V", "source_resistance_ohm")
STORAGE_INPUTS = ("dc_source_voltage_V", "dc_resistance_ohm")
FEEDTHROUGH = SOURCE_INPUTS + STORAGE_INPUTS


def cached(block, extra_key: bytes, compute):
    """``compute()`` for the block's present parameters, feedthrough inputs and
    ``extra_key``, computed once: a step evaluates the same point in ``outputs``
    and ``advance``.  Parameters are compared by identity (setting one binds a
    new value; the entry keeps them alive, so an identity is never reused)."""
    params = tuple(block.params.values())
    key = tuple(value(block.inputs[k]).tobytes() for k in FEEDTHROUGH) + (extra_key,)
    entry = getattr(block, "_cached", None)
    if entry is None or entry[1] != key or any(a is not b for a, b in zip(entry[0], params)):
        entry = block._cached = (params, key, compute())
    return entry[2]


RECTIFIER_PORTS = (
    inp("emf_V", "V", "source open-circuit voltage e (the generator's back-EMF)"),
    inp("source_resistance_ohm", "Ohm", "source resistance R_s behind the terminals (generator armature)",
        start=60.5),
    inp("dc_source_voltage_V", "V", "storage Thevenin voltage v_dc (V_dc = v_dc + R_dc*i_dc)"),
    inp("dc_resistance_ohm", "Ohm", "storage Thevenin resistance R_dc (its ESR)"),
    out("terminal_source_voltage_V", "V", "Thevenin voltage v_th of the tangent at the operating point",
        FEEDTHROUGH),
    out("terminal_resistance_ohm", "Ohm", "tangent R_th = dv/di at the operating point (interface Jacobian)",
        FEEDTHROUGH),
    out("terminal_voltage_V", "V", "AC voltage at the operating point", FEEDTHROUGH),
    out("terminal_current_A", "A", "AC current at the operating point", FEEDTHROUGH),
    out("dc_current_A", "A", "net current into the storage", FEEDTHROUGH),
    out("dc_voltage_V", "V", "storage terminal voltage at the operating point", FEEDTHROUGH),
    energy("port", "terminal", "energy received from the source at the AC terminals"),
    energy("port", "dc", "energy received at the DC terminals (negative: delivered to the storage)"),
)


class BridgeRectifier(ValueState, Block):
    """Base of the full-bridge rectifiers: a subclass gives :meth:`element` and,
    optionally, a quiescent draw from the storage (:meth:`quiescent_current`).

    Algebraic: each step is integrated at the operating point of the held
    inputs (source pair and storage pair), which is also where the tangent
    handed to the source is taken; in an ``[coupling] iterate`` group with the
    generator the two agree at the end of each step."""

    loss_mechanism = "elements"

    def element(self):
        raise NotImplementedError

    def quiescent_current(self):
        """Current the rectifier's own circuit draws from the storage [A]."""
        return 0.0

    def initial_state(self):
        return {"E_terminal": 0.0, "E_dc": 0.0, "E_loss": 0.0, "E_quiescent": 0.0}

    def point(self):
        """(BridgePoint, quiescent current [A]) of the held inputs."""
        return cached(self, self._mode_key(), self._solve)

    def _solve(self):
        i_q, x = self.quiescent_current(), self.inputs
        return operating_point(self.element(), x["emf_V"], x["source_resistance_ohm"],
                               x["dc_source_voltage_V"] - x["dc_resistance_ohm"] * i_q,
                               x["dc_resistance_ohm"]), i_q

    def _mode_key(self):
        return b""

    def outputs(self):
        p, i_q = self.point()
        s = self.state
        return {"terminal_source_voltage_V": p.source_voltage_V, "terminal_resistance_ohm": p.resistance_ohm,
                "terminal_voltage_V": p.voltage_V, "terminal_current_A": p.current_A,
                "dc_current_A": p.dc_current_A - i_q, "dc_voltage_V": p.dc_voltage_V,
                "E_port_terminal_J": s["E_terminal"], "E_port_dc_J": s["E_dc"],
                f"E_loss_{self.loss_mechanism}_J": s["E_loss"], **self._extra_ledger()}

    def _extra_ledger(self):
        return {}

    def advance(self, t, h):
        p, i_q = self.point()
        s = self.state
        s["E_terminal"] = s["E_terminal"] + p.voltage_V * p.current_A * h
        s["E_dc"] = s["E_dc"] - p.dc_voltage_V * (p.dc_current_A - i_q) * h
        s["E_loss"] = s["E_loss"] + p.loss_W * h
        s["E_quiescent"] = s["E_quiescent"] + p.dc_voltage_V * i_q * h
