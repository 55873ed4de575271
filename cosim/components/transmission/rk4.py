"""The integrator the transmission kernels share (:mod:`.gear`'s output side, :mod:`.freewheel`'s
released spring and rotor): one classical RK4 step on a state held as a tuple of floats, so that
the hot loops allocate nothing, for any number of states.
"""

from __future__ import annotations

from numba import types
from numba.extending import overload

from ...cache import owned_njit


def axpy(y, a, k):
    """y + a k, element by element, for two tuples of floats of one length (compiled: one
    overload per length, written out element by element, so it costs what hand-written
    tuples cost)."""
    return tuple(yi + a * ki for yi, ki in zip(y, k))


@overload(axpy)
def _axpy_compiled(y, a, k):
    """The head's y[0] + a k[0] before the tail's: recursion on the tuple's type, resolved when
    compiling (each call is for a tuple one shorter), none left at run time."""
    if not isinstance(y, types.BaseTuple) or len(y) == 0:
        return None
    if len(y) == 1:
        return lambda y, a, k: (y[0] + a * k[0],)
    return lambda y, a, k: (y[0] + a * k[0],) + axpy(y[1:], a, k[1:])


def rk4(rates, owner: str):
    """``step(p, y, dt, *args) -> y after dt``: one classical RK4 step of dy/dt =
    ``rates(p, y, *args)`` (a tuple of y's length; ``args`` held over the step), the weights
    summed as ((k1 + 2 k2) + 2 k3) + k4.  One compiled closure per ``rates``, inside the kernel
    that calls it, not cached itself, its name carrying ``owner``, as :func:`.locate.illinois`'s
    and for the same reasons."""
    jit = owned_njit(owner)

    @jit
    def step(p, y, dt, *args):
        k1 = rates(p, y, *args)
        k2 = rates(p, axpy(y, 0.5 * dt, k1), *args)
        k3 = rates(p, axpy(y, 0.5 * dt, k2), *args)
        k4 = rates(p, axpy(y, dt, k3), *args)
        return axpy(y, dt / 6.0, axpy(axpy(axpy(k1, 2.0, k2), 2.0, k3), 1.0, k4))

    return step
