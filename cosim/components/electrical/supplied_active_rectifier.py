"""Active full bridge whose comparators are supplied from the storage, not from its DC side, SI.

In front of a boost charger (:class:`.pmic.BoostChargerPMIC`) the bridge's DC side is the
charger's input, regulated at a few tenths of a volt: below the comparators' minimum supply
V_min, so an :class:`.active_rectifier.ActiveRectifier` supplied from it would stay on its
body diodes.  This bridge takes its controller supply from the storage instead, through a
``controller`` port (the PMIC's ``vstor`` port)::

    controller_supply_voltage_V >= V_min:  switches (R_on, R_off, V_on),
                                           controller_current_A = I_q drawn at that voltage
    below:                                 body diodes, no draw

The bridge itself is the active rectifier's (:mod:`.bridge`, :mod:`.active_rectifier`: same
parameters and sources, all EST); its DC side carries no quiescent current.  The mode is
chosen from the controller supply input of the step.  Ledger: E_loss_switches as the active
rectifier's, E_loss_quiescent = V_supply*I_q, received through ``E_port_controller_J``.

Kernel layout: p as :class:`.active_rectifier.ActiveRectifier`; x as
:class:`.bridge.BridgeRectifier`; u = (e, R_s, v_dc, R_dc, V_supply); y = the outputs in
declaration order.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from ...block import energy, inp, out
from ...kernel import Kernel
from .active_rectifier import BODY_LIMIT, I_Q, V_MIN, ActiveRectifier, _body_diode, _switch
from .bridge import rectifier_advance, rectifier_outputs, rectifier_point

SUPPLY = 4  # the controller supply voltage in u
SUPPLY_INPUT = "controller_supply_voltage_V"


@njit(cache=True)
def _mode(p, u):
    """(element, its junction limit, controller current [A]) at the controller supply u[4]."""
    if u[SUPPLY] >= p[V_MIN]:
        return _switch(p), 0.0, p[I_Q]
    return _body_diode(p), p[BODY_LIMIT], 0.0


@njit(cache=True)
def _outputs(p, x, u, y):
    element, t_lin, i_q = _mode(p, u)
    rectifier_outputs(rectifier_point(element, t_lin, 0.0, u[0], u[1], u[2], u[3]), 0.0, x, y)
    y[9] = x[3]  # E_loss_quiescent_J
    y[10] = i_q  # controller_current_A
    y[11] = x[3]  # E_port_controller_J: what the controller received, it dissipated


@njit(cache=True)
def _advance(p, x, u, t, h):
    element, t_lin, i_q = _mode(p, u)
    rectifier_advance(rectifier_point(element, t_lin, 0.0, u[0], u[1], u[2], u[3]), 0.0, x, h)
    x[3] = x[3] + u[SUPPLY] * i_q * h


def _with_supply(variable):
    """The active rectifier's ``variable``; its feedthrough outputs also depend on the
    controller supply (it picks the switches or the body diodes)."""
    if variable.causality == "output" and variable.depends_on:
        return dataclasses.replace(variable, depends_on=(*variable.depends_on, SUPPLY_INPUT))
    return variable


class SuppliedActiveRectifier(ActiveRectifier):
    """Active bridge with its comparators supplied from the storage (see module docstring)."""

    variables = (
        *(_with_supply(v) for v in ActiveRectifier.variables),
        inp(
            SUPPLY_INPUT,
            "V",
            "supply of the comparators and gate drivers (the storage, e.g. the PMIC's "
            "vstor_voltage_V)",
        ),
        out(
            "controller_current_A",
            "A",
            "current the controller draws from its supply",
            (SUPPLY_INPUT,),
        ),
        energy("port", "controller", "energy received from the controller supply"),
    )
    kernel = Kernel(_outputs, _advance)

    def active(self):
        """True where the controller supply reaches V_min [bool array]."""
        return np.asarray(self.inputs[SUPPLY_INPUT] >= self.params["min_supply_V"])
