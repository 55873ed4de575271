"""Generic compiled helpers of the generated pendulum kernels (:mod:`.codegen`).

The generated module of a design holds its equations, the RK4 loop and the
stiff Radau IIA step; the pieces that do not depend on the design live here:
the Radau IIA (3 stages, order 5, L-stable; Hairer & Wanner, *Solving ODEs II*,
ch. IV.5) coefficients and a small dense LU solve with partial pivoting for
its simplified Newton iteration; and :func:`turn`, the sine and cosine of an
angle near one whose sine and cosine are known (the RK4 stages' angles near
the step's start), to rounding, without calling sin and cos.
"""

from __future__ import annotations

import math

from numba import njit

S6 = math.sqrt(6.0)
RADAU_C = ((4.0 - S6) / 10.0, (4.0 + S6) / 10.0, 1.0)
RADAU_A = (
    ((88.0 - 7.0 * S6) / 360.0, (296.0 - 169.0 * S6) / 1800.0, (-2.0 + 3.0 * S6) / 225.0),
    ((296.0 + 169.0 * S6) / 1800.0, (88.0 + 7.0 * S6) / 360.0, (-2.0 - 3.0 * S6) / 225.0),
    ((16.0 - S6) / 36.0, (16.0 + S6) / 36.0, 1.0 / 9.0),
)
RADAU_B = RADAU_A[2]  # stiffly accurate: the last stage is the new value


@njit(cache=True)
def lu_factor(a, piv):
    """LU factors of the square ``a`` in place (partial pivoting, row swaps in ``piv``).
    A singular matrix gives inf/NaN downstream, never an exception."""
    n = a.shape[0]
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inv
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]


@njit(cache=True)
def lu_solve(a, piv, b):
    """Solve with the factors of :func:`lu_factor`; ``b`` is overwritten by the solution."""
    n = a.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= a[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= a[i, j] * b[j]
        b[i] = acc / a[i, i]


# Taylor coefficients of sin(d) - d (d^3 .. d^13) and cos(d) - 1 (d^2 .. d^14): for
# |d| <= TURN_MAX the first omitted terms are below 1e-20 relative, far below the rounding of
# the sums
S3, S5, S7, S9, S11, S13 = (
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362880.0,
    -1.0 / 39916800.0,
    1.0 / 6227020800.0,
)
C2, C4, C6, C8, C10, C12, C14 = (
    -0.5,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40320.0,
    -1.0 / 3628800.0,
    1.0 / 479001600.0,
    -1.0 / 87178291200.0,
)
TURN_MAX = 0.25


@njit(cache=True)
def turn(s0, c0, angle, delta):
    """(sin(angle), cos(angle)) from s0 = sin(angle - delta), c0 = cos(angle - delta) by the
    addition theorem with the Taylor series of sin(delta), cos(delta) - 1 (``|delta|`` <= TURN_MAX;
    sin and cos of ``angle`` beyond)."""
    if not abs(delta) <= TURN_MAX:
        return math.sin(angle), math.cos(angle)
    d2 = delta * delta
    sd = delta + delta * d2 * (S3 + d2 * (S5 + d2 * (S7 + d2 * (S9 + d2 * (S11 + d2 * S13)))))
    cm = d2 * (C2 + d2 * (C4 + d2 * (C6 + d2 * (C8 + d2 * (C10 + d2 * (C12 + d2 * C14))))))
    return s0 + (s0 * cm + c0 * sd), c0 + (c0 * cm - s0 * sd)


@njit(cache=True)
def joint_spring(k, preload, neutral, lower, upper, k_stop, c_stop, q, w):
    """The elastic transducer joint (:mod:`.elastic`) at joint angle ``q`` [rad] and speed ``w``
    [rad/s]: (torque resisting the joint [N m], power lost in the end stops [W]).  Torsion
    spring preload + k (q - neutral); beyond a stop (penetration e) a stiff spring k_stop e with
    Hunt-Crossley damping c_stop |e| w, which is continuous at contact."""
    e = max(q - upper, 0.0) + min(q - lower, 0.0)
    damping = c_stop * abs(e)
    return preload + k * (q - neutral) + k_stop * e + damping * w, damping * w * w


@njit(cache=True)
def joint_spring_energy(k, preload, neutral, lower, upper, k_stop, q):
    """The elastic energy of :func:`joint_spring` at joint angle ``q`` [J] (zero at the neutral
    angle, inside the stops)."""
    e = max(q - upper, 0.0) + min(q - lower, 0.0)
    return preload * (q - neutral) + 0.5 * k * (q - neutral) ** 2 + 0.5 * k_stop * e * e
