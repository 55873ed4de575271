"""Passive full-bridge rectifier of four Schottky diodes (BAT54 class), SI.

Each diode (see :class:`.bridge.Diode`)::

    I = I_s(T)*(exp(V_j/(n*k*T/q)) - 1) + G(T)*V_j,    u = V_j + R_s*I      [A, V]
    I_s(T) = I_s*2**((T - 25 degC)/10 K),   G(T) = G*2**((T - 25 degC)/10 K)

The bridge's equations, its operating point between the generator and the
storage and its tangent are in :mod:`.bridge`.  Two diodes conduct in series,
so the harvest needs ``|e|`` > V_dc + 2*V_f: at the tenths of a volt a pendulum
generator makes, the drops swallow most of it.

Parameter sources: I_s, n, R_s are a least-squares fit (DS fit) of the BAT54
datasheet's typical forward voltages 0.22 / 0.29 / 0.35 / 0.41 / 0.52 V at
0.1 / 1 / 10 / 30 / 100 mA (25 degC; fit within 6 mV); the shunt G gives the
datasheet's typical reverse leakage 0.5 uA at 25 V together with I_s (DS); the
doubling of I_s and G every 10 K is an estimate (EST, DS: leakage "rising
steeply at 85-125 degC").

Kernel layout: p = the six parameters in declaration order, then the diode
at the temperature (I_s(T), n*kT/q, R_s, G(T)) and its linear limit t_lin
(:func:`.bridge.junction_limit`); x as :class:`.bridge.BridgeRectifier`;
u = (e, R_s, v_dc, R_dc); y = the outputs in declaration order.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...block import energy, param
from ...errors import ConfigError
from ...kernel import Kernel, Staged
from ...provenance import ds
from .bridge import (
    DIODE,
    RECTIFIER_PORTS,
    STAGE_SIZE,
    BridgeRectifier,
    Diode,
    _elementwise,
    emission_voltage,
    junction_limit,
    rectifier_advance,
    rectifier_outputs,
    rectifier_point,
    staged_advance,
    staged_outputs,
    store_point,
)

N_PARAMETERS = 6  # the diode's tuple follows the declared parameters in p
T_LIN = N_PARAMETERS + 4  # then its junction_limit


@njit(cache=True)
def _diode(p):
    return (DIODE, p[N_PARAMETERS], p[N_PARAMETERS + 1], p[N_PARAMETERS + 2], p[N_PARAMETERS + 3])


@njit(cache=True)
def _outputs(p, x, u, y):
    rectifier_outputs(rectifier_point(_diode(p), p[T_LIN], 0.0, u[0], u[1], u[2], u[3]), 0.0, x, y)


@njit(cache=True)
def _advance(p, x, u, t, h):
    rectifier_advance(rectifier_point(_diode(p), p[T_LIN], 0.0, u[0], u[1], u[2], u[3]), 0.0, x, h)


@njit(cache=True)
def _stage(p, u, w):
    """The staged kernel's w (:func:`.bridge.store_point`): _outputs' and _advance's point."""
    store_point(rectifier_point(_diode(p), p[T_LIN], 0.0, u[0], u[1], u[2], u[3]), 0.0, w)


BAT54 = {
    "saturation_current_A": 2.2177e-8,
    "ideality": 1.0283,
    "series_resistance_ohm": 1.1544,
    "reverse_current_A": 0.5e-6,
    "reverse_voltage_V": 25.0,
}

FIT = (
    "BAT54 datasheet, typical forward voltage 0.22/0.29/0.35/0.41/0.52 V at "
    "0.1/1/10/30/100 mA, 25 degC: least-squares fit"
)
LEAKAGE = "BAT54 datasheet: typical reverse current 0.5 uA at 25 V, 25 degC"


class SchottkyBridge(BridgeRectifier):
    """Four Schottky diodes in a full bridge (see module docstring)."""

    # a scenario refuses temperatures outside it (cosim.scenario.check_rated_temperature)
    rated_temperature_C = (-65.0, 125.0, "BAT54 datasheet: operating temperature range")

    parameter_sets = {
        "BAT54": {
            "source": "BAT54 datasheet typical values (forward fit, leakage at 25 V)",
            **BAT54,
        }
    }
    variables = (
        param(
            "saturation_current_A",
            BAT54["saturation_current_A"],
            "A",
            "diode saturation current I_s at 25 degC",
            source=ds(FIT),
        ),
        param("ideality", BAT54["ideality"], "1", "emission coefficient n", source=ds(FIT)),
        param(
            "series_resistance_ohm",
            BAT54["series_resistance_ohm"],
            "Ohm",
            "diode series resistance R_s",
            source=ds(FIT),
        ),
        param(
            "reverse_current_A",
            BAT54["reverse_current_A"],
            "A",
            "typical reverse leakage at reverse_voltage_V, 25 degC",
            source=ds(LEAKAGE),
        ),
        param(
            "reverse_voltage_V",
            BAT54["reverse_voltage_V"],
            "V",
            "voltage of the leakage figure",
            source=ds(LEAKAGE),
        ),
        param(
            "temperature_C",
            25.0,
            "degC",
            "diode temperature (tyre interior: -40 to 125 degC)",
            "tunable",
        ),
        *RECTIFIER_PORTS,
        energy("loss", "diodes", "conduction and leakage loss of the four diodes"),
    )
    kernel = Kernel(_outputs, _advance, Staged(STAGE_SIZE, _stage, staged_outputs, staged_advance))

    def validate_parameters(self):
        self.require_positive(
            "saturation_current_A", "ideality", "series_resistance_ohm", "reverse_voltage_V"
        )
        p = self.params
        if not np.all(p["reverse_current_A"] > p["saturation_current_A"]):
            raise ConfigError(
                f"{self.name}.reverse_current_A must exceed saturation_current_A "
                "(the leakage shunt adds to I_s)"
            )

    def kernel_parameters(self):
        p = {k: np.asarray(v, dtype=float)[()] for k, v in self.params.items()}
        scale = 2.0 ** ((p["temperature_C"] - 25.0) / 10.0)
        shunt = (p["reverse_current_A"] - p["saturation_current_A"]) / p["reverse_voltage_V"]
        diode = [
            p["saturation_current_A"] * scale,
            emission_voltage(p["ideality"], p["temperature_C"]),
            p["series_resistance_ohm"],
            shunt * scale,
        ]
        limit = _elementwise(lambda *d: (junction_limit((DIODE, *d)),), *diode)[0]
        return [*super().kernel_parameters(), *diode, limit]

    def element(self):
        """The diode at the present temperature (fields are arrays for a batch)."""
        return Diode(*(self.p[..., N_PARAMETERS + k] for k in range(4)))
