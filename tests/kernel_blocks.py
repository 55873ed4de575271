"""Test-only kernel blocks (cosim.kernel): small systems with exact discrete results."""

from __future__ import annotations

import math

from numba import njit

from cosim.block import energy, inp, out, param
from cosim.kernel import Kernel, KernelBlock


@njit(cache=True)
def _sine_out(p, x, u, y):
    y[0] = math.sin(x[0])


@njit(cache=True)
def _clock_adv(p, x, u, t, h):
    x[0] = t + h


class KSine(KernelBlock):
    """y = sin(t)."""

    variables = (out("y", "1", "sin(t)"),)
    kernel = Kernel(_sine_out, _clock_adv)
    state_names = ("t",)

    def kernel_initial_state(self):
        return [self.time]


@njit(cache=True)
def _integrator_out(p, x, u, y):
    y[0] = x[0]
    y[1] = 0.5 * x[0] * x[0]


@njit(cache=True)
def _integrator_adv(p, x, u, t, h):
    x[0] += h * u[0]


class KIntegrator(KernelBlock):
    """x' = u with u held: x(t + h) = x(t) + h u exactly; y = x (no feedthrough)."""

    variables = (
        param("x0", 0.0, "1", "initial value"),
        inp("u", "1", "rate"),
        out("y", "1", "x"),
        energy("stored", "x", "x^2/2"),
    )
    kernel = Kernel(_integrator_out, _integrator_adv)
    state_names = ("x",)

    def kernel_initial_state(self):
        return [self.params["x0"]]


@njit(cache=True)
def _gain_out(p, x, u, y):
    y[0] = p[0] * u[0]


@njit(cache=True)
def _nothing(p, x, u, t, h):
    pass


class KGain(KernelBlock):
    """y = k u, direct feedthrough."""

    variables = (param("k", 1.0, "1", "gain"), inp("u", "1", "input"), out("y", "1", "k u", ("u",)))
    kernel = Kernel(_gain_out, _nothing)

    def kernel_initial_state(self):
        return []


@njit(cache=True)
def _sampled_out(p, x, u, y):
    y[0] = x[0]


@njit(cache=True)
def _sampled_adv(p, x, u, t, h):
    x[0] = -p[0] * u[0]


class KSampledGain(KernelBlock):
    """y = -a u(t - h): the held input times -a, no direct feedthrough."""

    variables = (
        param("a", 1.0, "1", "gain"),
        param("y0", 0.0, "1", "initial output"),
        inp("u", "1", "input"),
        out("y", "1", "-a u(t - h)"),
    )
    kernel = Kernel(_sampled_out, _sampled_adv)
    state_names = ("y",)

    def kernel_initial_state(self):
        return [self.params["y0"]]


@njit(cache=True)
def _exp_out(p, x, u, y):
    y[0] = p[1] * math.exp(p[0] * x[0])


class KExp(KernelBlock):
    """y = c exp(r t): diverges."""

    variables = (param("r", 100.0, "1/s", ""), param("c", 1.0, "1", ""), out("y", "1", ""))
    kernel = Kernel(_exp_out, _clock_adv)
    state_names = ("t",)

    def kernel_initial_state(self):
        return [self.time]
