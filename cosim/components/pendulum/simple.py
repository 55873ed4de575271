"""Simple pendulum with its axis parallel to the wheel axis (thesis ch. 2.2.1).

A point mass m [kg] on a massless rod of length r [m], pivoting at A on the
rim (OA = R along the rim's radial axis x1); alpha [rad] is the rod's angle
from x1, so OM = R*x1 + r*x2 with x2 at theta + alpha (thesis eq. 2.4).
Derived with sympy.physics.mechanics (:mod:`.derive`); the equation is

    (m r^2 + J) alpha'' = - m r R (theta'^2 sin(alpha) + theta'' cos(alpha))
                          - (m r^2 + J) theta''
                          - m r (g + a_y) cos(theta + alpha) + m r a_x sin(theta + alpha)
                          - c alpha' - tau

(tau: transducer torque input [N m], c: viscous joint damping [N m s/rad],
J: inertia turning with the transducer shaft, the generator's rotor [kg m2];
the equation is for gear ratio n = 1, see :mod:`.base` for the gear).
This corrects the thesis' printed eq. 2.8 (its sin(R x0) means sin(theta),
theta = -x0/R0, and it uses one radius for the pivot and the rolling radius).
Small oscillations about the vertical with the wheel at rest have the
frequency sqrt(g/r); at constant wheel speed W the centrifugal field pins
the rod radially (alpha = 0) with frequency W sqrt(R/r) for large W.
Defaults: thesis Table 2.1 (r = 0.02 m, m = 0.01 kg, R = 0.1905 m).
"""

from __future__ import annotations

from ...block import param
from .base import (
    COMMON_PARAMETERS,
    COMMON_SYMBOLS,
    KINEMATIC_VARIABLES,
    LEDGER_VARIABLES,
    SHAFT_VARIABLES,
    TRANSDUCER_DAMPING,
    RimPendulum,
    coordinate_variables,
    joint_torque_pairs,
    me,
    shaft_rotor,
)


class SimplePendulum(RimPendulum):
    """Point-mass simple pendulum, axis parallel to the wheel axis."""

    coordinates = ("alpha",)
    symbols = {**COMMON_SYMBOLS, "r": "length_m", "m": "mass_kg"}
    torque_names = ("T",)
    positive_parameters = ("length_m", "mass_kg")
    variables = (
        *COMMON_PARAMETERS,
        param("length_m", 0.02, "m", "rod length r (thesis Table 2.1)"),
        param("mass_kg", 0.01, "kg", "tip mass m (thesis Table 2.1)"),
        TRANSDUCER_DAMPING,
        *coordinate_variables({"alpha": -1.5707963267948966}),  # thesis: alpha(0) = -pi/2
        *KINEMATIC_VARIABLES,
        *SHAFT_VARIABLES,
        *LEDGER_VARIABLES,
    )

    @staticmethod
    def bodies(rim, pivot, q, p):
        rod = rim.orientnew("rod", "Axis", (q[0], rim.z))
        return [
            me.Particle("tip", pivot.locatenew("M", p["r"] * rod.x), p["m"]),
            shaft_rotor(rim, rim.z, pivot, q[0], p),
        ]

    @staticmethod
    def torque_forcelist(rim, q, tq):
        return joint_torque_pairs([rim, rim.orientnew("rod", "Axis", (q[0], rim.z))], tq)
