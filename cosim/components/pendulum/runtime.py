"""Generic compiled helpers of the generated pendulum kernels (:mod:`.codegen`).

The generated module of a design holds its equations, the RK4 loop and the
stiff Radau IIA step; the pieces that do not depend on the design live here:
the Radau IIA (3 stages, order 5, L-stable; Hairer & Wanner, *Solving ODEs II*,
ch. IV.5) coefficients and a small dense LU solve with partial pivoting for
its simplified Newton iteration.
"""
from __future__ import annotations

import math

from numba import njit

S6 = math.sqrt(6.0)
RADAU_C = ((4.0 - S6) / 10.0, (4.0 + S6) / 10.0, 1.0)
RADAU_A = (((88.0 - 7.0 * S6) / 360.0, (296.0 - 169.0 * S6) / 1800.0, (-2.0 + 3.0 * S6) / 225.0),
           ((296.0 + 169.0 * S6) / 1800.0, (88.0 + 7.0 * S6) / 360.0, (-2.0 - 3.0 * S6) / 225.0),
           ((16.0 - S6) / 36.0, (16.0 + S6) / 36.0, 1.0 / 9.0))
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
