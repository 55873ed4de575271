"""Array helpers of the electrical blocks: NumPy semantics, without NumPy's
per-call overhead on scalars.

The electrical blocks are evaluated several times per macro step (1000 steps
per simulated second at the default step), mostly unbatched: 0-d arrays cost
~10x more per arithmetic operation than NumPy scalars, and ``np.where`` on
scalars ~20x more than a conditional expression.  Values are therefore taken
as NumPy scalars when unbatched (:func:`value`) and :func:`where` picks
without ``np.where`` when the condition is a scalar; batched arrays go through
NumPy unchanged.
"""
from __future__ import annotations

import numpy as np


def value(x):
    """A float64 NumPy scalar for a scalar or 0-d array, else a float64 array."""
    return np.asarray(x, dtype=float)[()]


def every(condition) -> bool:
    """``np.all(condition)``, without a reduction for a scalar condition."""
    return bool(condition) if isinstance(condition, (bool, np.bool_)) else bool(condition.all())


def where(condition, a, b):
    """``np.where(condition, a, b)``; a conditional expression for a scalar condition."""
    if isinstance(condition, (bool, np.bool_)):
        return a if condition else b
    return np.where(condition, a, b)


class ValueState:
    """Mixin for blocks that never modify a state, input or parameter value in
    place (every update binds a new value): a snapshot is then a copy of the
    dictionaries, not of the values, and costs a few microseconds instead of a
    deep copy's tens (a coupling group snapshots its members every step)."""

    def get_state(self):
        return self.time, dict(self.state), dict(self.inputs), dict(self.params)

    def set_state(self, snapshot):
        time, state, inputs, params = snapshot
        self.time, self.state, self.inputs, self.params = time, dict(state), dict(inputs), dict(params)
