"""PROTOTYPE blocks of the load's torque law (issue 25; :mod:`.shaft_law`, design in
docs/design_notes/load_torque_law.md), underscored: not shipped blocks, no FMU export.

They wire the law into the ``wltc_budget`` chain: :class:`_LawGenerator` outputs its
constants, :class:`_LawRectifier` its lines, :class:`_LawDoublePendulum` takes both and
integrates the split of its shaft power along its stages (:func:`.shaft_law.law_rates`: outputs
:data:`BOOKED`), from which the generator books its ledger: the shaft bond closes exactly and
the generator's ledger to rounding.  Not done: the rectifier and the storage still book at the
held operating point, so the terminal bond shows the difference (4.5 % of the WLTC harvest at
2 ms); the design says how they would book from the same integrals.
"""

from __future__ import annotations

import math

from numba import njit

from ..block import inp, out
from ..kernel import Kernel, Staged
from .electrical.active_rectifier import (
    ActiveRectifier,
    _advance,
    _outputs,
    _stage,
    _staged_outputs,
)
from .electrical.bridge import STAGE_SIZE, staged_advance
from .generator import (
    E_CONVERSION,
    E_COPPER,
    E_FRICTION,
    E_SHAFT,
    E_TERMINAL,
    KE,
    KT,
    RG,
    TC,
    WS,
    B,
    DCGenerator,
)
from .generator import _advance as _generator_advance
from .generator import _outputs as _generator_outputs
from .pendulum.double import DoublePendulum
from .shaft_law import LAW_INPUTS, LAW_UNITS, active_bridge_lines

# -- the prototype blocks ----------------------------------------------------------------------
_RECTIFIER_Y = 10  # the active rectifier's outputs before the lines (y[0:10])
_GENERATOR_Y = 13  # the generator's outputs before its constants (y[0:13])


@njit(cache=True)
def _rectifier_outputs(p, x, u, y):
    _outputs(p, x, u, y)
    y[_RECTIFIER_Y], y[_RECTIFIER_Y + 1], y[_RECTIFIER_Y + 2], y[_RECTIFIER_Y + 3] = (
        active_bridge_lines(p, u)
    )


@njit(cache=True)
def _rectifier_stage(p, u, w):
    """The active rectifier's stage (its point), then its lines: once per change of u."""
    _stage(p, u, w)
    w[STAGE_SIZE], w[STAGE_SIZE + 1], w[STAGE_SIZE + 2], w[STAGE_SIZE + 3] = active_bridge_lines(
        p, u
    )


@njit(cache=True)
def _rectifier_staged_outputs(p, x, u, w, y):
    _staged_outputs(p, x, u, w, y)
    for j in range(4):
        y[_RECTIFIER_Y + j] = w[STAGE_SIZE + j]


@njit(cache=True)
def _law_generator_outputs(p, x, u, y):
    _generator_outputs(p, x, u, y)
    for j, k in enumerate((KE, KT, RG, TC, WS, B)):
        y[_GENERATOR_Y + j] = p[k]


# the pendulum's law inputs before they are connected: no friction, an open circuit
_LAW_START = {"law_friction_smoothing_rad_s": 1.0, "law_line0_resistance_ohm": math.inf}
# the pendulum's integrals the generator books from (cumulative [J]), in the order of its books
# E_SHAFT, E_TERMINAL (delivered: subtracted), E_FRICTION, E_COPPER, E_CONVERSION
BOOKED = (
    "law_shaft_work_J",
    "law_terminal_work_J",
    "law_friction_work_J",
    "law_copper_J",
    "law_conversion_J",
)
_U_BOOKED = 3  # u of the generator: speed, v_th, R_th, then BOOKED
_X_SEEN = 9  # x of the generator: its own, then the BOOKED inputs at its last advance
_LINE_DEPENDS = ("source_resistance_ohm", "dc_source_voltage_V", "dc_resistance_ohm")


@njit(cache=True)
def _law_generator_advance(p, x, u, t, h):
    """The armature's current and the load's last line as before; the ledger booked from the
    pendulum's stage integrals since the last step, not at the held speed."""
    books = (x[E_SHAFT], x[E_TERMINAL], x[E_FRICTION], x[E_COPPER], x[E_CONVERSION])
    _generator_advance(p, x, u, t, h)
    delta = [u[_U_BOOKED + j] - x[_X_SEEN + j] for j in range(len(BOOKED))]
    x[E_SHAFT] = books[0] + delta[0]
    x[E_TERMINAL] = books[1] - delta[1]
    x[E_FRICTION] = books[2] + delta[2]
    x[E_COPPER] = books[3] + delta[3]
    x[E_CONVERSION] = books[4] + delta[4]
    for j in range(len(BOOKED)):
        x[_X_SEEN + j] = u[_U_BOOKED + j]


class _LawRectifier(ActiveRectifier):
    """PROTOTYPE: the active rectifier, also outputting its off and on lines (the law's)."""

    variables = (
        *ActiveRectifier.variables,
        *(
            out(name, unit, f"load line for the shaft law: {name}", _LINE_DEPENDS)
            for name, unit in zip(LAW_INPUTS[6:], LAW_UNITS[6:], strict=True)
        ),
    )
    kernel = Kernel(
        _rectifier_outputs,
        _advance,
        Staged(STAGE_SIZE + 4, _rectifier_stage, _rectifier_staged_outputs, staged_advance),
    )


class _LawGenerator(DCGenerator):
    """PROTOTYPE: the DC generator, also outputting its constants (the law's), and booking its
    ledger from the driving pendulum's stage integrals (inputs ``BOOKED``)."""

    variables = (
        *DCGenerator.variables,
        *(inp(name, "J", f"the shaft law's integral {name}") for name in BOOKED),
        *(
            out(name, unit, f"generator constant for the shaft law: {name}")
            for name, unit in zip(LAW_INPUTS[:6], LAW_UNITS[:6], strict=True)
        ),
    )
    kernel = Kernel(_law_generator_outputs, _law_generator_advance)
    state_names = (*DCGenerator.state_names, *(f"{name}_seen" for name in BOOKED))

    def kernel_initial_state(self):
        return [*super().kernel_initial_state(), *[0.0] * len(BOOKED)]


class _LawDoublePendulum(DoublePendulum):
    """PROTOTYPE: the double pendulum, its RK4 stages evaluating the shaft law (inputs
    ``law_*``) and integrating the split of its shaft power (outputs :data:`BOOKED` [J])."""

    shaft_law = True
    variables = (
        *DoublePendulum.variables,
        *(
            inp(name, unit, f"shaft law: {name}", start=_LAW_START.get(name, 0.0))
            for name, unit in zip(LAW_INPUTS, LAW_UNITS, strict=True)
        ),
        *(out(name, "J", f"the shaft law's {name} integrated along the stages") for name in BOOKED),
    )

    def kernel_initial_state(self):
        return [*super().kernel_initial_state(), *[0.0] * (len(BOOKED) - 1)]


_LawDoublePendulum.state_names = (
    *_LawDoublePendulum.state_names,
    *(f"E_{name.removesuffix('_J')}" for name in BOOKED[1:]),
)
