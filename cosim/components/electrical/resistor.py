"""Resistive load: Ohm's law, v = R*i  [V = Ohm * A].

The load is the generator's downstream: it takes the current ``terminal_current_A``
flowing into it and answers its Thevenin equivalent v = v_th + R_th*i, here
exactly (0, R), which the generator uses to integrate its stiff armature
implicitly (see ``generator.py`` and docs/coupling.md).
The energy it absorbs is the harvest delivered to the end load::

    E_load(t + h) = E_load(t) + R*i^2*h        (i held over the step)  [J]

A short circuit (R = 0, or ``"short"``) and an open circuit (R = inf, or
``"open"``) are ordinary values: the generator solves its armature exactly for
both.  An open circuit carries no current, and its voltage is not R*i but the
source's terminal voltage, which it reads from the input ``terminal_voltage_V``.
"""

from __future__ import annotations

import math

from numba import njit

from ...block import energy, inp, out, param
from ...kernel import Kernel, KernelBlock
from ...provenance import sec


@njit(cache=True)
def _outputs(p, x, u, y):
    r, i = p[0], u[0]
    y[0] = r * i if r < math.inf else u[1]  # voltage_V
    y[1] = 0.0  # terminal_source_voltage_V
    y[2] = r  # terminal_resistance_ohm
    y[3] = x[0]  # E_port_terminal_J
    y[4] = x[0]  # E_delivered_load_J


@njit(cache=True)
def _advance(p, x, u, t, h):
    if u[0] != 0.0:  # an open circuit (R = inf) carries none: no inf * 0
        x[0] += p[0] * u[0] * u[0] * h


class Resistor(KernelBlock):
    """Ohmic load R [Ohm]; dissipation integrated with the held input current."""

    variables = (
        param(
            "resistance_ohm",
            59.0,
            "Ohm",
            "load resistance",
            "tunable",
            source=sec("thesis ch. 3.2.3: bench optimum load R_opt = 59 ohm"),
        ),
        inp("terminal_current_A", "A", "current flowing into the load"),
        inp(
            "terminal_voltage_V",
            "V",
            "the source's terminal voltage (the voltage of an open circuit)",
            optional=True,
        ),
        out(
            "voltage_V",
            "V",
            "voltage across the load",
            ("terminal_current_A", "terminal_voltage_V"),
        ),
        out("terminal_source_voltage_V", "V", "Thevenin voltage v_th (0 for a resistor)"),
        out(
            "terminal_resistance_ohm",
            "Ohm",
            "Thevenin resistance R_th = dv/di = R (inf: open circuit)",
            limit=math.inf,
        ),
        energy("port", "terminal", "electrical energy received at the terminals"),
        energy("delivered", "load", "energy dissipated in the load resistor"),
    )
    kernel = Kernel(_outputs, _advance)
    state_names = ("E",)

    NAMED_VALUES = {"short": 0.0, "open": math.inf}

    def set_parameters(self, values):
        named = {
            k: self.NAMED_VALUES.get(v, v) if k == "resistance_ohm" and isinstance(v, str) else v
            for k, v in values.items()
        }
        super().set_parameters(named)

    def validate_parameters(self):
        self.require_non_negative("resistance_ohm")

    def kernel_initial_state(self):
        return [0.0]
