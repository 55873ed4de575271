"""Double pendulum with parallel axes, point mass at the tip (thesis ch. 2.2.2).

Geometry (thesis eq. 2.10): the transducer joint A sits on the rim at OA = R*x1;
link 1 (angle alpha [rad] from x1, frame x2 at theta + alpha) carries the
elbow joint B at AB = (r/2)*x2; link 2 (angle beta [rad] relative to link 1,
x3 at theta + alpha + beta) carries the mass m [kg] at BM = (r/2)*x3, so

    OM = R*x1 + (r/2)*x2 + (r/2)*x3.

Joint torques: viscous c1 [N m s/rad] and the transducer torque on alpha' at A,
viscous c2 on beta' at B.  The equations of motion are Lagrange's, derived by
:mod:`.derive` with sympy.physics.mechanics (the thesis' printed eq. 2.11-2.12
carry typos, see docs/physics.md §Double pendulum); with the wheel at rest and small angles
about the hanging position the frequencies are those of a double pendulum of
equal lengths l = r/2 and masses m_B (elbow), m (tip):

    omega^2 = (g/l) (m_B + m)/m_B (1 -+ sqrt(m/(m_B + m))).

Regularisation: with the mass only at M the mass matrix
(m r^2/4) [[2 + 2 cos(beta), 1 + cos(beta)], [1 + cos(beta), 1]] has the
determinant (m r^2/4)^2 sin(beta)^2: singular at beta = 0, the start and the
stretched steady state.  The elbow carries a small mass m_B
(``elbow_mass_kg``, default 1 % of m); as m_B -> 0 the results converge
(tests/components/pendulum/test_pendulums.py shows the RMS joint speed of the thesis transient
does not move with m_B), the stiff elbow mode being integrated by the
L-stable Radau IIA (:mod:`.base`).  The generator rotor, when connected, regularises it too.
Defaults: thesis Table 2.1 (r = 0.02 m, m = 0.01 kg, R = 0.1905 m), c2 = 1e-4.
"""

from __future__ import annotations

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
    ShaftLawDesign,
    coordinate_variables,
    me,
    relative_links,
    shaft_law_variables,
    shaft_rotor,
)


class DoublePendulum(ChainPendulum):
    """Point-mass double pendulum, parallel axes, transducer at the first joint."""

    shaft_law_variant = "pendulum.double:ShaftLawDoublePendulum"  # [coupling] shaft_law (below)

    symbols = {**COMMON_SYMBOLS, "r": "length_m", "m": "mass_kg", "m_B": "elbow_mass_kg"}
    positive_parameters = ("length_m", "mass_kg", "elbow_mass_kg")
    variables = (
        *COMMON_PARAMETERS,
        param("length_m", 0.02, "m", "total length r = AB + BM (thesis Table 2.1)"),
        param("mass_kg", 0.01, "kg", "tip mass m (thesis Table 2.1)"),
        param("elbow_mass_kg", 1e-4, "kg", "regularising point mass m_B at the elbow B"),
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
        elbow = pivot.locatenew("B", p["r"] / 2 * link1.x)
        return [
            me.Particle("elbow", elbow, p["m_B"]),
            me.Particle("tip", elbow.locatenew("M", p["r"] / 2 * link2.x), p["m"]),
            shaft_rotor(rim, rim.z, pivot, q[0], p),
        ]


class ShaftLawDoublePendulum(ShaftLawDesign, DoublePendulum):
    """:class:`DoublePendulum` whose stages evaluate the load's torque law (``[coupling]
    shaft_law = true`` runs it in place of a DoublePendulum: :class:`.base.ShaftLawDesign`)."""

    variables = (*DoublePendulum.variables, *shaft_law_variables())
