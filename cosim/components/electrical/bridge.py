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
V_dc = v_dc + R_dc*i_dc.  With E = ``|e|`` the forward element carries I_f, the
reverse one I_r = I(r) at its voltage r <= 0, and the two loops give::

    2*u(I_f) + (R_s + R_dc)*I_f = E - v_dc - (R_dc - R_s)*I_r       (I_f explicit in r)
    D(r) = 2*r + v_dc + E + (R_dc - R_s)*I_f + (R_dc + R_s)*I_r = 0,  D'(r) >= 2

so one unknown r.  Below its knee the reverse element is a line,
I(r) = alpha + beta*r (a switch below V_on: alpha = 0, beta = 1/R_off; a diode
whose junction has v_j/a < t_lin: alpha = -I_s/k, beta = G/k, k = 1 + R_s*G,
where exp(v_j/a) adds less than 1e-16 to its current and conductance,
:func:`junction_limit`).  Then D(r) = 0 gives I_r = gamma - delta*I_f with
m = 1 + beta*(R_dc + R_s)/2, gamma = (alpha - beta*(v_dc + E)/2)/m,
delta = beta*(R_dc - R_s)/(2m), and the forward loop is one element in series
with (R_s + R_dc)/2 - (R_dc - R_s)*delta/2 at (E - v_dc - (R_dc - R_s)*gamma)/2:
I_f in closed form (one Wright omega for a conducting diode, none for a linear
one).  That is the point if the resulting r is below the knee (the usual case:
v_dc + E above ~2.2 V for a BAT54, always for the switches); else r is found by
Newton's method from the r of I_r = 0, safeguarded by the bracket
[r0, r0 - D(r0)/2] (D' >= 2 bounds the root's distance): it converges for every
input (after 100 iterations without convergence the point is NaN).  Then
i_ac = sign(e)*(I_f - I_r), v = e - R_s*i_ac, i_dc = I_f + I_r, and the tangent
of the bridge's own characteristic there, R_th = dv/di_ac, by implicit
differentiation (the interface Jacobian the generator integrates against).
The armature's inductance is left to the generator (its current reaches this
point within L/(R_s + R_th) ~ 20 us).

A diode's current at a voltage (and its voltage at a current) solves
k*x + b*exp(x/a) = c, in closed form with the Wright omega function
omega(z) (omega + ln(omega) = z): x = c/k - a*omega(ln(b/(k a)) + c/(k a)).
:func:`wright_omega` evaluates it for real z to full double precision: an
initial guess per interval (exp(z) below -2, exp(2(z - 1)/3) on [-2, 1),
z - ln z + ln z/z above) and one or two Fritsch-Shafer-Crowley steps (fourth
order), exp(z) below -50 and z above 1e20 (Lawrence, Corless & Jeffrey,
ACM TOMS 38 (2012), algorithm 917: the method of scipy.special.wrightomega).

Kernel form
-----------
An element is a 5-tuple of floats for the compiled functions:
``(DIODE, I_s, n*kT/q, R_s, G)`` or ``(SWITCH, R_on, R_off, V_on, 0)``.
:func:`bridge_point` returns the operating point as
``(i_ac, v, R_th, i_dc, V_dc)``; :class:`BridgeRectifier` keeps
x = (E_terminal, E_dc, E_loss, E_quiescent) [J], and its subclasses'
kernels evaluate the point (:func:`rectifier_point`, with the element's t_lin
from p) in both ``outputs`` and ``advance`` (~0.1 us).  Their staged form
(:class:`cosim.kernel.Staged`) evaluates it once per change of the inputs into
``w = (*point, i_q)`` (:func:`store_point`), which :func:`staged_outputs` and
:func:`staged_advance` read: the compiled engine's iterated generator-rectifier
group asks for the same point three times a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ...block import energy, inp, out
from ...errors import SimulationError
from ...kernel import KernelBlock

BOLTZMANN_OVER_Q = 8.617333262e-5  # V/K
KELVIN = 273.15
MAX_ITERATIONS = 100
TOLERANCE_V = 1e-13  # Newton step [V] (relative to 1 + |r|) at which the point is converged
DIODE, SWITCH = 0.0, 1.0  # element kinds (first entry of an element tuple)
_EPSILON = 2.220446049250313e-16
LINEAR_SHARE = 1e-16  # a diode is taken as linear where exp(v_j/a) adds less than this (relative)
LOG_LINEAR_SHARE = math.log(LINEAR_SHARE)


def emission_voltage(ideality, temperature_C):
    """n*kT/q [V] of a junction of ideality ``n`` at ``temperature_C`` [degC]."""
    return (
        np.asarray(ideality, dtype=float)[()]
        * BOLTZMANN_OVER_Q
        * (np.asarray(temperature_C, dtype=float)[()] + KELVIN)
    )


# -- compiled element and bridge functions ----------------------------------------------------


@njit(cache=True)
def _fsc_step(z, w):
    """One Fritsch-Shafer-Crowley step for w + ln(w) = z: (new w, residual, w + 1)."""
    r = z - w - math.log(w)
    wp1 = w + 1.0
    q = 2.0 * wp1 * (wp1 + 2.0 / 3.0 * r)
    return w * (1.0 + r / wp1 * (q - r) / (q - 2.0 * r)), r, wp1


@njit(cache=True)
def wright_omega(z):
    """Wright omega of a real z: the w > 0 with w + ln(w) = z (see the module docstring)."""
    if z != z:
        return z
    if z > 1e20:  # omega = z to double precision (and +inf)
        return z
    if z < -50.0:  # omega = exp(z) to double precision (and 0 at -inf)
        return math.exp(z)
    if z < -2.0:
        w = math.exp(z)
    elif z < 1.0:
        w = math.exp(2.0 * (z - 1.0) / 3.0)
    else:
        w = math.log(z)
        w = z - w + w / z
    w, r, wp1 = _fsc_step(z, w)
    # a second step unless the first one's error estimate is below the rounding
    if abs((2.0 * w * w - 8.0 * w - 1.0) * abs(r) ** 4) >= _EPSILON * 72.0 * abs(wp1) ** 6:
        w = _fsc_step(z, w)[0]
    return w


@njit(cache=True)
def solve_exp_linear(k, b, c, a):
    """x with k*x + b*exp(x/a) = c (k, b, a > 0), and exp(x/a); Wright omega, no overflow.

    x = c/k - a*w = a*ln(w*k*a/b) with w = omega(ln(b/(k a)) + c/(k a)); the first
    form is used for w < 1, the second for w >= 1, so neither cancels."""
    w = wright_omega(math.log(b / (k * a)) + c / (k * a))
    e = w * k * a / b
    if w < 1:
        return c / k - a * w, e
    return a * math.log(e), e


@njit(cache=True)
def element_current(element, u, extra_ohm):
    """(I [A], du/dI of the element [Ohm]) at voltage ``u`` [V] across the element in
    series with ``extra_ohm`` [Ohm]; ``element`` is a diode's or a switch's tuple."""
    kind, q0, q1, q2, q3 = element
    if kind == SWITCH:
        on, off, threshold = q0, q1, q2
        knee = threshold / off
        if u > threshold + extra_ohm * knee:
            return knee + (u - threshold - extra_ohm * knee) / (on + extra_ohm), on
        return u / (off + extra_ohm), off
    i_s, a, series, g = q0, q1, q2, q3
    r = series + extra_ohm
    v_j, e = solve_exp_linear(1 + r * g, r * i_s, u + r * i_s, a)
    return i_s * (e - 1) + g * v_j, series + 1 / (i_s * e / a + g)


@njit(cache=True)
def diode_voltage(element, current):
    """(u [V], du/dI [Ohm]) of a diode's tuple at the element current ``current`` [A]."""
    i_s, a, series, g = element[1], element[2], element[3], element[4]
    v_j, e = solve_exp_linear(g, i_s, current + i_s, a)
    return v_j + series * current, series + 1 / (i_s * e / a + g)


@njit(cache=True)
def junction_limit(element):
    """t_lin of a diode's tuple: where v_j/a < t_lin the junction's exponential adds less than
    LINEAR_SHARE to the element's current and to its conductance (0 for a switch)."""
    if element[0] == SWITCH:
        return 0.0
    i_s, a, g = element[1], element[2], element[4]
    share = math.log(a * g / i_s)
    return LOG_LINEAR_SHARE + (share if share < 0.0 else 0.0)


@njit(cache=True)
def element_current_limited(element, t_lin, u, extra_ohm):
    """:func:`element_current`, without the Wright omega where the diode is linear (see
    :func:`junction_limit`): I = (G*c/k - I_s), du/dI = R_s + 1/G with k = 1 + R*G,
    c = u + R*I_s, R = R_s + ``extra_ohm``."""
    if element[0] == DIODE:
        i_s, a, series, g = element[1], element[2], element[3], element[4]
        r = series + extra_ohm
        k = 1 + r * g
        c = u + r * i_s
        if c < k * a * t_lin:
            return g * (c / k) - i_s, series + 1 / g
    return element_current(element, u, extra_ohm)


@njit(cache=True)
def _residual(element, r, big_e, v_dc, half_loop, r_diff, r_sum):
    """D(r), D'(r) and (I_r, z_r, I_f, z_f) at the reverse element's voltage r."""
    i_r, z_r = element_current(element, r, 0.0)
    i_f, z_f = element_current(element, 0.5 * (big_e - v_dc - r_diff * i_r), half_loop)
    value = 2 * r + v_dc + big_e + r_diff * i_f + r_sum * i_r
    slope = 2 + (r_sum - r_diff * r_diff / (2 * z_f + r_sum)) / z_r
    return value, slope, i_r, z_r, i_f, z_f


@njit(cache=True)
def bridge_point(element, emf, source_ohm, dc_source_V, dc_resistance_ohm):
    """The bridge of four ``element`` between a source (emf [V], R_s [Ohm]) and a storage
    V_dc = dc_source_V + dc_resistance_ohm*i_dc: (i_ac [A], v [V], R_th [Ohm], i_dc [A],
    V_dc [V]), NaN if Newton's method did not converge (see the module docstring)."""
    return bridge_point_limited(
        element, junction_limit(element), emf, source_ohm, dc_source_V, dc_resistance_ohm
    )


@njit(cache=True)
def bridge_point_limited(element, t_lin, emf, source_ohm, dc_source_V, dc_resistance_ohm):
    """:func:`bridge_point` with the element's :func:`junction_limit` ``t_lin`` given.

    Below its knee (a switch's V_on, a diode's t_lin) the reverse element is a line
    I_r = alpha + beta*r, so with D(r) = 0, I_r = gamma - delta*I_f, and the forward
    element alone in series with half_loop - r_diff*delta/2 at 0.5*(E - v_dc - r_diff*gamma)
    gives I_f in closed form (one Wright omega); if the reverse element's voltage r ends up
    past the knee, Newton's method on D(r) as above."""
    if element[0] == SWITCH:
        return _switch_point(element, emf, source_ohm, dc_source_V, dc_resistance_ohm)
    return _diode_point(element, t_lin, emf, source_ohm, dc_source_V, dc_resistance_ohm)


@njit(cache=True)
def _switch_point(element, emf, r_s, v_dc, r_dc):
    on, off, threshold = element[1], element[2], element[3]
    big_e = abs(emf)
    half_loop, r_diff, r_sum = 0.5 * (r_s + r_dc), r_dc - r_s, r_dc + r_s
    beta = 1 / off
    m = 1 / (1 + 0.5 * beta * r_sum)
    gamma = -0.5 * beta * (v_dc + big_e) * m  # I_r = gamma - delta*I_f
    delta = 0.5 * beta * r_diff * m
    u = 0.5 * (big_e - v_dc - r_diff * gamma)
    extra = half_loop - 0.5 * r_diff * delta
    knee = threshold * beta
    if u > threshold + extra * knee:
        i_f, z_f = knee + (u - threshold - extra * knee) / (on + extra), on
    else:
        i_f, z_f = u / (off + extra), off
    i_r = gamma - delta * i_f
    r = -0.5 * (v_dc + big_e + r_diff * i_f + r_sum * i_r)
    if r <= threshold:
        return _bridge_result(emf, r_s, r_dc, v_dc, i_f, z_f, i_r, off)
    return _newton_point(element, emf, r_s, v_dc, r_dc)


@njit(cache=True)
def _diode_point(element, t_lin, emf, r_s, v_dc, r_dc):
    i_s, a, series, g = element[1], element[2], element[3], element[4]
    big_e = abs(emf)
    half_loop, r_diff, r_sum = 0.5 * (r_s + r_dc), r_dc - r_s, r_dc + r_s
    k = 1 + series * g
    alpha, beta = -i_s / k, g / k
    m = 1 / (1 + 0.5 * beta * r_sum)
    gamma = (alpha - 0.5 * beta * (v_dc + big_e)) * m  # I_r = gamma - delta*I_f
    delta = 0.5 * beta * r_diff * m
    i_f, z_f = element_current_limited(
        element, t_lin, 0.5 * (big_e - v_dc - r_diff * gamma), half_loop - 0.5 * r_diff * delta
    )
    i_r = gamma - delta * i_f
    r = -0.5 * (v_dc + big_e + r_diff * i_f + r_sum * i_r)
    if r <= k * a * t_lin - series * i_s:
        return _bridge_result(emf, r_s, r_dc, v_dc, i_f, z_f, i_r, series + 1 / g)
    return _newton_point(element, emf, r_s, v_dc, r_dc)


@njit(cache=True)
def _bridge_result(emf, r_s, r_dc, v_dc, i_f, z_f, i_r, z_r):
    """(i_ac, v, R_th, i_dc, V_dc) from the elements' currents and du/dI."""
    sign = 1.0 if emf > 0 else (-1.0 if emf < 0 else 0.0)
    current = sign * (i_f - i_r)
    y_r = 1 / z_r
    tangent = z_f + (z_f + r_dc) * (1 - z_f * y_r) / (1 + y_r * (z_f + 2 * r_dc))
    i_dc = i_f + i_r
    return current, emf - r_s * current, tangent, i_dc, v_dc + r_dc * i_dc


@njit(cache=True)
def _newton_point(element, emf, r_s, v_dc, r_dc):
    """The operating point by Newton's method on D(r), from I_r = 0 (see the module docstring)."""
    big_e = abs(emf)
    half_loop, r_diff, r_sum = 0.5 * (r_s + r_dc), r_dc - r_s, r_dc + r_s
    i_f0 = element_current(element, 0.5 * (big_e - v_dc), half_loop)[0]
    r = -0.5 * (v_dc + big_e + r_diff * i_f0)
    g, slope, i_r, z_r, i_f, z_f = _residual(element, r, big_e, v_dc, half_loop, r_diff, r_sum)
    if g > 0:
        lo, hi = r - g / 2, r
    else:
        lo, hi = r, r - g / 2
    for _ in range(MAX_ITERATIONS):
        step = g / slope
        if abs(step) <= TOLERANCE_V * (1 + abs(r)):
            return _bridge_result(emf, r_s, r_dc, v_dc, i_f, z_f, i_r, z_r)
        newton = r - step
        r = newton if (newton > lo) and (newton < hi) else 0.5 * (lo + hi)
        g, slope, i_r, z_r, i_f, z_f = _residual(element, r, big_e, v_dc, half_loop, r_diff, r_sum)
        if g < 0:
            lo = r
        if g > 0:
            hi = r
    return math.nan, math.nan, math.nan, math.nan, math.nan


@njit(cache=True)
def port_outputs(voltage, tangent, current, dc_current, dc_voltage, e_terminal, e_dc, y):
    """y[0:8] (:data:`RECTIFIER_PORTS`) of a converter at the terminal operating point
    (``voltage`` [V], its tangent dv/di [Ohm], ``current`` [A]) and the DC side."""
    y[0] = voltage - tangent * current  # terminal_source_voltage_V
    y[1] = tangent  # terminal_resistance_ohm
    y[2] = voltage  # terminal_voltage_V
    y[3] = current  # terminal_current_A
    y[4] = dc_current  # dc_current_A
    y[5] = dc_voltage  # dc_voltage_V
    y[6] = e_terminal  # E_port_terminal_J
    y[7] = e_dc  # E_port_dc_J


@njit(cache=True)
def rectifier_point(element, t_lin, i_q, emf, source_ohm, dc_source_V, dc_resistance_ohm):
    """The bridge's operating point (as :func:`bridge_point`) for a rectifier with ``element``
    (its :func:`junction_limit` ``t_lin``) drawing ``i_q`` [A] from the storage, at the inputs
    u = (e, R_s, v_dc, R_dc).  The kernels call this once and hand the point to
    :func:`rectifier_outputs` or :func:`rectifier_advance` (a call per mode and array-passing
    wrappers cost more than the closed-form point itself)."""
    return bridge_point_limited(
        element, t_lin, emf, source_ohm, dc_source_V - dc_resistance_ohm * i_q, dc_resistance_ohm
    )


@njit(cache=True)
def rectifier_outputs(point, i_q, x, y):
    """The ports (y[0:6]) and the ledger (y[6:9]) of a rectifier at its ``point``
    (:func:`rectifier_point`), x as :class:`BridgeRectifier`."""
    current, v, tangent, i_dc, v_dc = point
    port_outputs(v, tangent, current, i_dc - i_q, v_dc, x[0], x[1], y)
    y[8] = x[2]  # E_loss_<elements>_J


@njit(cache=True)
def rectifier_advance(point, i_q, x, h):
    """Integrate the ledger at the operating point of the held inputs over the step h [s]."""
    current, v, tangent, i_dc, v_dc = point
    x[0] = x[0] + v * current * h
    x[1] = x[1] - v_dc * (i_dc - i_q) * h
    x[2] = x[2] + (v * current - v_dc * i_dc) * h
    x[3] = x[3] + v_dc * i_q * h


STAGE_SIZE = 6  # w of a rectifier's staged kernel: its point (5 floats), then i_q


@njit(cache=True)
def store_point(point, i_q, w):
    """A rectifier's stage: its ``point`` (:func:`rectifier_point`) and ``i_q`` [A] into w."""
    w[0], w[1], w[2], w[3], w[4] = point
    w[5] = i_q


@njit(cache=True)
def stored_point(w):
    """(point, i_q) from a stage w (:func:`store_point`)."""
    return (w[0], w[1], w[2], w[3], w[4]), w[5]


@njit(cache=True)
def staged_outputs(p, x, u, w, y):
    """:func:`rectifier_outputs` at the stage's point (a staged kernel's outputs)."""
    point, i_q = stored_point(w)
    rectifier_outputs(point, i_q, x, y)


@njit(cache=True)
def staged_advance(p, x, u, w, t, h):
    """:func:`rectifier_advance` at the stage's point (a staged kernel's advance)."""
    point, i_q = stored_point(w)
    rectifier_advance(point, i_q, x, h)


# -- the Python side: elements and operating points for set-up, tests and references ------------


def _elementwise(function, *args):
    """``function`` of float arguments returning a tuple, over broadcast arrays: a tuple of
    floats for scalars, else a tuple of arrays of the broadcast shape."""
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in args))
    if arrays[0].ndim == 0:
        return function(*(float(a) for a in arrays))
    results = [function(*(float(a[k]) for a in arrays)) for k in np.ndindex(arrays[0].shape)]
    return tuple(np.array(column).reshape(arrays[0].shape) for column in zip(*results))


@dataclass(frozen=True)
class Diode:
    """Shockley junction with a shunt (leakage) conductance, behind a series resistance:

    ::

        I = I_s*(exp(V_j/(n*V_T)) - 1) + G*V_j,   u = V_j + R_s*I     [A, V]
    """

    saturation_A: float
    emission_V: float  # n*kT/q [V]
    series_ohm: float  # R_s > 0
    shunt_S: float  # G > 0

    def parts(self):
        return (self.saturation_A, self.emission_V, self.series_ohm, self.shunt_S)

    @staticmethod
    def tuple_of(*values):
        return (DIODE, *values)

    def current(self, u, extra_ohm=0.0):
        """(I [A], du/dI of the element [Ohm]) at voltage ``u`` [V] across the
        element in series with ``extra_ohm``."""
        return _elementwise(
            lambda *a: element_current((DIODE, *a[:4]), a[4], a[5]), *self.parts(), u, extra_ohm
        )

    def voltage(self, current):
        """(u [V], du/dI [Ohm]) at the element current ``current`` [A]."""
        return _elementwise(lambda *a: diode_voltage((DIODE, *a[:4]), a[4]), *self.parts(), current)


@dataclass(frozen=True)
class Switch:
    """Comparator-driven MOSFET as an ideal diode, piecewise linear:

    ::

        I = u/R_off                              for u <= V_on
        I = V_on/R_off + (u - V_on)/R_on         for u >  V_on      [A, V]
    """

    on_ohm: float
    off_ohm: float
    threshold_V: float

    def parts(self):
        return (self.on_ohm, self.off_ohm, self.threshold_V, 0.0)

    @staticmethod
    def tuple_of(*values):
        return (SWITCH, *values)

    def current(self, u, extra_ohm=0.0):
        """(I [A], du/dI of the element [Ohm]) at voltage ``u`` [V] across the
        element in series with ``extra_ohm``."""
        return _elementwise(
            lambda *a: element_current((SWITCH, *a[:4]), a[4], a[5]), *self.parts(), u, extra_ohm
        )


@dataclass(frozen=True)
class BridgePoint:
    """The bridge at its operating point."""

    current_A: float  # i_ac into terminal a
    voltage_V: float  # v across the AC terminals
    resistance_ohm: float  # R_th = dv/di_ac, tangent of the bridge's characteristic
    dc_current_A: float  # i_dc into the storage
    dc_voltage_V: float  # V_dc at the storage terminals

    @property
    def source_voltage_V(self):
        """v_th of the tangent v = v_th + R_th*i_ac [V]."""
        return self.voltage_V - self.resistance_ohm * self.current_A

    @property
    def loss_W(self):
        """Power dissipated in the four elements [W]."""
        return self.voltage_V * self.current_A - self.dc_voltage_V * self.dc_current_A


def operating_point(element, emf_V, source_ohm, dc_source_V, dc_resistance_ohm) -> BridgePoint:
    """The bridge of four ``element`` (a :class:`Diode` or :class:`Switch`) between a source
    (emf [V], R_s [Ohm]) and a storage V_dc = dc_source_V + dc_resistance_ohm*i_dc (see the
    module docstring); arrays broadcast, one solve per entry."""
    kind = type(element)
    point = _elementwise(
        lambda *a: bridge_point(kind.tuple_of(*a[:4]), *a[4:]),
        *element.parts(),
        emf_V,
        source_ohm,
        dc_source_V,
        dc_resistance_ohm,
    )
    if np.any(np.isnan(point[0])):
        raise SimulationError(
            f"full bridge: no operating point found for emf {emf_V} V, "
            f"storage {dc_source_V} V + {dc_resistance_ohm} ohm"
        )
    return BridgePoint(*point)


# -- the rectifier block ----------------------------------------------------------------------

SOURCE_INPUTS = ("emf_V", "source_resistance_ohm")
STORAGE_INPUTS = ("dc_source_voltage_V", "dc_resistance_ohm")
FEEDTHROUGH = SOURCE_INPUTS + STORAGE_INPUTS

RECTIFIER_PORTS = (
    inp("emf_V", "V", "source open-circuit voltage e (the generator's back-EMF)"),
    inp(
        "source_resistance_ohm",
        "Ohm",
        "source resistance R_s behind the terminals (generator armature)",
        start=60.5,
    ),
    inp("dc_source_voltage_V", "V", "storage Thevenin voltage v_dc (V_dc = v_dc + R_dc*i_dc)"),
    inp("dc_resistance_ohm", "Ohm", "storage Thevenin resistance R_dc (its ESR)"),
    out(
        "terminal_source_voltage_V",
        "V",
        "Thevenin voltage v_th of the tangent at the operating point",
        FEEDTHROUGH,
    ),
    out(
        "terminal_resistance_ohm",
        "Ohm",
        "tangent R_th = dv/di at the operating point (interface Jacobian)",
        FEEDTHROUGH,
    ),
    out("terminal_voltage_V", "V", "AC voltage at the operating point", FEEDTHROUGH),
    out("terminal_current_A", "A", "AC current at the operating point", FEEDTHROUGH),
    out("dc_current_A", "A", "net current into the storage", FEEDTHROUGH),
    out("dc_voltage_V", "V", "storage terminal voltage at the operating point", FEEDTHROUGH),
    energy("port", "terminal", "energy received from the source at the AC terminals"),
    energy(
        "port", "dc", "energy received at the DC terminals (negative: delivered to the storage)"
    ),
)


class BridgeRectifier(KernelBlock):
    """Base of the full-bridge rectifiers: a subclass gives its kernel (built on
    :func:`rectifier_outputs` and :func:`rectifier_advance` with its element and
    quiescent draw from the storage) and :meth:`element`.

    Algebraic: each step is integrated at the operating point of the held
    inputs (source pair and storage pair), which is also where the tangent
    handed to the source is taken; in an ``[coupling] iterate`` group with the
    generator the two agree at the end of each step.
    x = (E_terminal, E_dc, E_loss, E_quiescent) [J]."""

    state_names = ("E_terminal", "E_dc", "E_loss", "E_quiescent")

    def element(self):
        """The bridge's element (:class:`Diode` or :class:`Switch`) at the present inputs."""
        raise NotImplementedError

    def kernel_initial_state(self):
        return [0.0, 0.0, 0.0, 0.0]
