"""Rott's pendulum with parallel axes, two equal point masses (thesis ch. 2.2.4).

Geometry (thesis eq. 2.15-2.16, with the pitfall of docs/physics.md §Rott's pendulum fixed):
link 1 (angle alpha [rad] from the rim's radial axis x1; x2 at theta + alpha)
pivots at A (OA = R*x1) and carries the joint B at AB = r1*y2 and the mass M2
at AM2 = -r1*y2 + r2*x2; link 2 (angle beta [rad] relative to link 1; x3 at
theta + alpha + beta) hangs from B with the mass M1 at BM1 = r2*x3:

    OM1 = R*x1 + r1*y2 + r2*x3,     OM2 = R*x1 - r1*y2 + r2*x2.

(As printed, OM2 ends in r2*x3: both masses would then ride on link 2, link 1
would be massless and one mode would have no stiffness.)  Equations: Lagrange's,
derived by :mod:`.derive` (sympy.physics.mechanics); joint torques c1 and the
transducer on alpha' at A, c2 on beta' at B.

Small oscillations about the hanging position, wheel at rest (x1 down): with
M = m [[2(r1^2 + r2^2), r2^2], [r2^2, r2^2]] and K = m g r2 [[2, 1], [1, 1]],
det(K - w^2 M) = (g r2 - r2^2 w^2)(g r2 - (2 r1^2 + r2^2) w^2), so the modes
are exactly Rott's two partial pendulums::

    omega_R1 = sqrt(g / r2)                     (link 2 alone, link 1 at rest)
    omega_R2 = sqrt(g r2 / (2 r1^2 + r2^2))     (link 1 with M1 lumped at B,
                                                 link 2 translating)

The thesis' eq. 2.22 prints omega_R2 = sqrt(g r2 / (r1^2 + r2^2)), which leaves
out the lumped mass' m r1^2, and from it r1 = sqrt(3) r2 (eq. 2.23) for the
2:1 ratio; with the correct omega_R2 that geometry gives omega_R1/omega_R2 =
sqrt(7) = 2.65, and the ratio 2 needs r1 = sqrt(3/2) r2.  Defaults: the
thesis' set-up (r1 = r/2 = 0.01 m, r2 = r1/sqrt(3), m = 0.01 kg, c2 = 1e-4);
the parameter set ``rott_2to1`` has r2 = r1 sqrt(2/3), for which the ratio is 2.
"""

from __future__ import annotations

import math

from ...block import param
from .base import (
    COMMON_PARAMETERS,
    COMMON_SYMBOLS,
    KINEMATIC_VARIABLES,
    LEDGER_VARIABLES,
    SECOND_DAMPING,
    SHAFT_VARIABLES,
    TRANSDUCER_DAMPING,
    ChainPendulum,
    coordinate_variables,
    me,
    relative_links,
    shaft_rotor,
)

ARM_M = 0.01  # r1 = r/2 with r = 0.02 m (thesis Table 2.1)


class RottPendulum(ChainPendulum):
    """Point-mass Rott's pendulum: an L-shaped link 1 and a simple pendulum at its arm's end."""

    parameter_sets = {
        "rott_2to1": {
            "source": "r2 = r1 sqrt(2/3): omega_R1 = 2 omega_R2 with the corrected eq. 2.22",
            "length_m": ARM_M * math.sqrt(2 / 3),
        },
    }
    symbols = {**COMMON_SYMBOLS, "r1": "arm_m", "r2": "length_m", "m": "mass_kg"}
    positive_parameters = ("arm_m", "length_m", "mass_kg")
    variables = (
        *COMMON_PARAMETERS,
        param("arm_m", ARM_M, "m", "arm r1 = AB (thesis: r/2)"),
        param(
            "length_m",
            ARM_M / math.sqrt(3),
            "m",
            "pendulum length r2 = BM1 (thesis eq. 2.23: r1/sqrt(3))",
        ),
        param("mass_kg", 0.01, "kg", "each of the two masses m (thesis Table 2.1)"),
        TRANSDUCER_DAMPING,
        SECOND_DAMPING,
        *coordinate_variables({"alpha": -1.5707963267948966, "beta": 0.0}),
        *KINEMATIC_VARIABLES,
        *SHAFT_VARIABLES,
        *LEDGER_VARIABLES,
    )

    @staticmethod
    def bodies(rim, pivot, q, p):
        _, link1, link2 = relative_links(rim, q)
        joint = pivot.locatenew("B", p["r1"] * link1.y)
        return [
            me.Particle("M1", joint.locatenew("M1", p["r2"] * link2.x), p["m"]),
            me.Particle(
                "M2", pivot.locatenew("M2", -p["r1"] * link1.y + p["r2"] * link1.x), p["m"]
            ),
            shaft_rotor(rim, rim.z, pivot, q[0], p),
        ]
