"""Simple pendulum with a non-parallel axis (thesis ch. 2.2.3).

Geometry (interpretation of thesis eq. 2.13, OM = R*x1 + r*y2): the frame
(x2, y2, z0) is the rim frame turned by the fixed design angle alpha
(``axis_angle_rad``) about the wheel axis z0, so the joint axis x2 lies in the
wheel plane at alpha from the radial direction x1 (alpha = 0: radial axis,
alpha = pi/2: tangential axis).  The pendulum turns by the swing angle beta
[rad] about x2, and the mass m [kg] sits at r [m] along the turned y2:

    OM = R*x1 + r*(cos(beta)*y2 + sin(beta)*z0),

beta = 0 putting the mass in the wheel plane.  This reading reproduces the
structure of the thesis' eq. 2.14 (the gravity term in cos(theta + alpha) sin(beta),
the centrifugal term theta'^2 (r^2 sin(2 beta)/2 - R r sin(alpha) sin(beta))); the
printed gravity sign is wrong (with the axis horizontal the mass is stable
hanging at beta = pi, not at beta = 0), and the equations used here are
Lagrange's from :mod:`.derive` (sympy.physics.mechanics).  Closed forms:
wheel at rest, small swings about the hanging position, omega^2 =
g ``|cos(theta + alpha)|`` / r; at constant wheel speed W without gravity the
equilibria are beta = 0, pi and cos(beta) = R sin(alpha)/r, and about beta = pi
omega^2 = W^2 (r + R sin(alpha)) / r.
The transducer (and the generator rotor, inertia J about x2) sits on the joint
axis x2; viscous damping c [N m s/rad] acts on beta'.
Defaults: thesis Table 2.1 (r = 0.02 m, m = 0.01 kg, R = 0.1905 m); the
design angle is not printed in the thesis excerpt: alpha = pi/4 (EST).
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
    me,
    shaft_rotor,
    sp,
)


def frames(rim, q, p):
    """The joint-axis frame (rim turned by alpha about z) and the pendulum frame."""
    axis = rim.orientnew("axis", "Axis", (p["alpha"], rim.z))
    return axis, axis.orientnew("swing", "Axis", (q[0], axis.x))


class TiltedPendulum(RimPendulum):
    """Point-mass simple pendulum whose joint axis lies in the wheel plane."""

    coordinates = ("beta",)
    symbols = {**COMMON_SYMBOLS, "r": "length_m", "m": "mass_kg", "alpha": "axis_angle_rad"}
    torque_names = ("T",)
    positive_parameters = ("length_m", "mass_kg")
    variables = (
        *COMMON_PARAMETERS,
        param("length_m", 0.02, "m", "rod length r (thesis Table 2.1)"),
        param("mass_kg", 0.01, "kg", "tip mass m (thesis Table 2.1)"),
        param(
            "axis_angle_rad",
            0.7853981633974483,
            "rad",
            "design angle alpha of the joint axis from x1",
        ),
        TRANSDUCER_DAMPING,
        *coordinate_variables({"beta": -1.5707963267948966}),
        *KINEMATIC_VARIABLES,
        *SHAFT_VARIABLES,
        *LEDGER_VARIABLES,
    )

    @staticmethod
    def bodies(rim, pivot, q, p):
        axis, swing = frames(rim, q, p)
        return [
            me.Particle("tip", pivot.locatenew("M", p["r"] * swing.y), p["m"]),
            shaft_rotor(axis, axis.x, pivot, q[0], p),
        ]

    @staticmethod
    def torque_forcelist(rim, q, tq):
        axis, swing = frames(rim, q, {"alpha": sp.Symbol("alpha")})  # the same symbol as derive's
        return [(swing, tq[0] * axis.x), (rim, -tq[0] * axis.x)]
