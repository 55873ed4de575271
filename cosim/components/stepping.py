"""The integrator and the event locator that the event kernels share: the gear's touch-downs and
lift-offs (:mod:`.transmission.gear`), the freewheel's lock (:mod:`.transmission.freewheel`) and
the quarter car's lift-offs and touch-downs (:mod:`.road.quarter_car`).  The RK4 step serves
the gear and the freewheel; the quarter car keeps its own, because its road moves under the tyre
within the step and its stages 2 and 3 share one evaluation of it: through this step (a fourth
evaluation) its kernel took 27 ms instead of 18 ms CPU for 20 s on a class G road.

The states are tuples of floats, so the hot loops allocate nothing.  Both helpers are factories:
they return a compiled closure over the kernel's own functions, compiled inside the kernel that
calls it.  Its caller is cached, the closure itself is not: numba keys a closure's cache on its
captured functions, which pickle differently in every process, so a cached closure would never
be found again.  ``owner`` names the kernel, and the compiled closure carries it in its name
(:func:`cosim.cache.owned_njit`), so that two kernels' closures never share a compiled name.
"""

from __future__ import annotations

from numba import types
from numba.extending import overload

from ..cache import owned_njit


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
    summed as ((k1 + 2 k2) + 2 k3) + k4."""
    jit = owned_njit(owner)

    @jit
    def step(p, y, dt, *args):
        k1 = rates(p, y, *args)
        k2 = rates(p, axpy(y, 0.5 * dt, k1), *args)
        k3 = rates(p, axpy(y, 0.5 * dt, k2), *args)
        k4 = rates(p, axpy(y, dt, k3), *args)
        return axpy(y, dt / 6.0, axpy(axpy(axpy(k1, 2.0, k2), 2.0, k3), 1.0, k4))

    return step


def illinois(step, event, max_iterations: int, owner: str):
    """``locate(p, y, dt, args, event_args, tol, width) -> (length, state there)``: the length
    of the integrator's step from y at which the event function crosses 0, by Illinois regula
    falsi (Dowell & Jarratt 1971) on that length, so the state there is the integrator's own, to
    rounding.  ``step(p, y, length, *args)`` is the integrator step, ``event(p, y,
    *event_args)`` the event function, f(0) > 0 >= f(dt); the state returned is just past the
    event (f <= 0).  The search stops when |f| <= ``tol`` (in f's units), when the bracket is
    at most ``width`` long (in the step's units: for an f without a natural scale) or after
    ``max_iterations``.  A trial point that rounding puts outside the bracket is replaced by
    its midpoint."""
    jit = owned_njit(owner)

    @jit
    def locate(p, y, dt, args, event_args, tol, width):
        lo, f_lo, hi = 0.0, event(p, y, *event_args), dt
        end = step(p, y, hi, *args)
        f_hi = event(p, end, *event_args)
        side = 0
        for _ in range(max_iterations):
            if abs(f_hi) <= tol or hi - lo <= width or f_lo - f_hi == 0.0:
                break
            s = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
            if not lo < s < hi:  # rounding: bisect
                s = 0.5 * (lo + hi)
            trial = step(p, y, s, *args)
            f = event(p, trial, *event_args)
            if f > 0.0:
                lo, f_lo = s, f
                if side == 1:  # the same end kept twice: halve the other's weight
                    f_hi *= 0.5
                side = 1
            else:
                hi, f_hi, end = s, f, trial
                if side == -1:
                    f_lo *= 0.5
                side = -1
        return hi, end

    return locate
