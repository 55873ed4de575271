"""Rigid-body Rott's pendulum on the rim (thesis ch. 4, Table 4.1).

Geometry (thesis eq. 4.1-4.8): body P1 (mass m1 [kg], inertia I1 [kg m2]
about its centre G1) pivots at the transducer joint A (OA = R*x1) with the
angle alpha [rad] from x1 (x2 at theta + alpha); body P2 (m2, I2 about G2)
pivots at B on P1 with the angle beta [rad] *from the rim* (x3 at
theta + beta, as in the thesis' (beta' + theta')^2 terms):

    AG1 = a_G1*x2 + y_G1*y2,   AB = b*y2,   BG2 = c*x3.

Table 4.1 prints b_G1 = -0.86 mm (-2.33 mm) for AG1 = a_G1 x2 - b_G1 y2, but
eq. 4.4 gives b_G1 = (m2/m1) b = +0.86 mm (+2.33 mm): the condition that the
centre of P1 plus m2 lumped at B lies on x2.  The table's value is read as
the y2 coordinate of G1, y_G1 = -0.86 mm (-2.33 mm), which satisfies it.

Joints: viscous c1 and the transducer at A on alpha'; viscous c2 at B on the
joints' relative speed beta' - alpha' (the thesis applies c2 to beta').
Equations: Lagrange's, from :mod:`.derive` (sympy.physics.mechanics), with
rotary inertia (1/2) I (theta' + angle')^2 per body.

Radial equilibrium (constant wheel speed W, no gravity): the thesis' eq.
4.16-4.17 are independent of W and it prints alpha0 = -beta0 = -3.04 deg
(design 1), -24.73 deg (design 2) -- the values that eq. 4.17 alone gives with
alpha0 = -beta0 imposed; :func:`radial_equilibrium` solves the derived
equations instead (tests/components/pendulum/test_pendulums.py compares both).
Parameter sets ``design1``, ``design2``: Table 4.1 (c_em = 4.7e-6 N m s/rad
is the generator's, added by the generator block when one is connected).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import fsolve

from ...block import param
from .base import (
    COMMON_PARAMETERS,
    COMMON_SYMBOLS,
    KINEMATIC_VARIABLES,
    LEDGER_VARIABLES,
    SHAFT_VARIABLES,
    TRANSDUCER_DAMPING,
    ChainPendulum,
    RimPendulum,
    coordinate_variables,
    me,
    shaft_rotor,
    with_defaults,
)

GRAM_MM2 = 1e-9  # kg m2 per g mm2
DESIGNS = {
    "design1": {
        "source": "thesis Table 4.1, design 1 (y_G1: sign read from eq. 4.4)",
        "g1_x_m": 0.06e-3,
        "g1_y_m": -0.86e-3,
        "joint_offset_m": 6e-3,
        "body1_mass_kg": 0.103,
        "body1_inertia_kgm2": 10955 * GRAM_MM2,
        "g2_m": 5.7e-3,
        "body2_mass_kg": 0.0147,
        "body2_inertia_kgm2": 2888 * GRAM_MM2,
        "pivot_radius_m": 0.11257,
        "damping_Nms_per_rad": 1e-6,
        "second_damping_Nms_per_rad": 1e-6,
    },
    "design2": {
        "source": "thesis Table 4.1, design 2 (y_G1: sign read from eq. 4.4)",
        "g1_x_m": 0.89e-3,
        "g1_y_m": -2.33e-3,
        "joint_offset_m": 11.33e-3,
        "body1_mass_kg": 0.190,
        "body1_inertia_kgm2": 60804 * GRAM_MM2,
        "g2_m": 4.35e-3,
        "body2_mass_kg": 0.03914,
        "body2_inertia_kgm2": 160.13 * GRAM_MM2,
        "pivot_radius_m": 0.0176,
        "damping_Nms_per_rad": 1e-6,
        "second_damping_Nms_per_rad": 1e-6,
    },
}
D1 = DESIGNS["design1"]


def links(rim, q):
    """Rim, P1 (alpha from the rim), P2 (beta from the rim)."""
    return [
        rim,
        rim.orientnew("P1", "Axis", (q[0], rim.z)),
        rim.orientnew("P2", "Axis", (q[1], rim.z)),
    ]


def planar_body(name, frame, centre, mass, inertia):
    """A rigid body turning about z in ``frame`` with its centre at ``centre``."""
    return me.RigidBody(name, centre, frame, mass, (me.inertia(frame, 0, 0, inertia), centre))


class RigidRottPendulum(ChainPendulum):
    """Two rigid bodies in series, P2 pivoting at B = A + b*y2 on P1 (thesis ch. 4)."""

    parameter_sets = DESIGNS
    links = staticmethod(links)
    symbols = {
        **COMMON_SYMBOLS,
        "a_G1": "g1_x_m",
        "y_G1": "g1_y_m",
        "b": "joint_offset_m",
        "m1": "body1_mass_kg",
        "I1": "body1_inertia_kgm2",
        "c": "g2_m",
        "m2": "body2_mass_kg",
        "I2": "body2_inertia_kgm2",
    }
    positive_parameters = (
        "body1_mass_kg",
        "body2_mass_kg",
        "body1_inertia_kgm2",
        "body2_inertia_kgm2",
    )
    variables = (
        *with_defaults(COMMON_PARAMETERS, pivot_radius_m=D1["pivot_radius_m"]),
        param("g1_x_m", D1["g1_x_m"], "m", "a_G1: centre of P1 along x2 from A"),
        param("g1_y_m", D1["g1_y_m"], "m", "y_G1: centre of P1 along y2 from A"),
        param("joint_offset_m", D1["joint_offset_m"], "m", "b: joint B along y2 from A"),
        param("body1_mass_kg", D1["body1_mass_kg"], "kg", "m1: mass of P1"),
        param(
            "body1_inertia_kgm2", D1["body1_inertia_kgm2"], "kg.m2", "I1: inertia of P1 about G1"
        ),
        param("g2_m", D1["g2_m"], "m", "c: centre of P2 along x3 from B"),
        param("body2_mass_kg", D1["body2_mass_kg"], "kg", "m2: mass of P2"),
        param(
            "body2_inertia_kgm2", D1["body2_inertia_kgm2"], "kg.m2", "I2: inertia of P2 about G2"
        ),
        with_defaults((TRANSDUCER_DAMPING,), damping_Nms_per_rad=D1["damping_Nms_per_rad"])[0],
        param(
            "second_damping_Nms_per_rad",
            D1["second_damping_Nms_per_rad"],
            "N.m.s/rad",
            "c2: viscous damping of joint B",
            "tunable",
        ),
        *coordinate_variables({"alpha": 0.0, "beta": 0.0}),
        *KINEMATIC_VARIABLES,
        *SHAFT_VARIABLES,
        *LEDGER_VARIABLES,
    )

    @staticmethod
    def bodies(rim, pivot, q, p):
        _, body1, body2 = links(rim, q)
        joint = pivot.locatenew("B", p["b"] * body1.y)
        return [
            planar_body(
                "P1",
                body1,
                pivot.locatenew("G1", p["a_G1"] * body1.x + p["y_G1"] * body1.y),
                p["m1"],
                p["I1"],
            ),
            planar_body("P2", body2, joint.locatenew("G2", p["c"] * body2.x), p["m2"], p["I2"]),
            shaft_rotor(rim, rim.z, pivot, q[0], p),
        ]


def _relative_forcing(pendulum: RimPendulum, speed_rad_s: float, gravity: bool):
    """q -> (M(q), F(q, q' = 0)) at constant wheel speed [rad/s], wheel angle 0
    (the generated, compiled equations of the design)."""
    values = pendulum._symbol_values(float)
    if not gravity:
        values[list(pendulum.symbols).index("g")] = 0.0
    n = len(pendulum.coordinates)

    def evaluate(q):
        mass, force, _, _ = pendulum.evaluate_model(
            q, [0.0] * n, (0.0, speed_rad_s, 0.0, 0.0, 0.0), symbol_values=values
        )
        return mass, force

    return evaluate


def radial_equilibrium(pendulum: RimPendulum, speed_rad_s: float, guess_rad=(0.0, 0.0)):
    """Relative equilibrium angles [rad] of an initialised pendulum at constant wheel
    speed [rad/s] without gravity: the root of its derived forcing F(q, q' = 0)."""
    evaluate = _relative_forcing(pendulum, speed_rad_s, gravity=False)
    q, _, ok, message = fsolve(lambda x: evaluate(x)[1], guess_rad, full_output=True, xtol=1e-13)
    if ok != 1:
        raise RuntimeError(f"no radial equilibrium found: {message}")
    return q


def linearised_frequencies(
    pendulum: RimPendulum, speed_rad_s: float, q_rad, gravity=False, step_rad=1e-6
):
    """Angular frequencies [rad/s] of small motions about ``q_rad`` at constant wheel
    speed: sqrt(eig(M^-1 K)) with K = -dF/dq (central differences), ascending."""
    evaluate = _relative_forcing(pendulum, speed_rad_s, gravity)
    q = np.asarray(q_rad, dtype=float)
    columns = [
        (evaluate(q - step_rad * e)[1] - evaluate(q + step_rad * e)[1]) / (2 * step_rad)
        for e in np.eye(len(q))
    ]
    stiffness = np.array(columns).T
    return np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(evaluate(q)[0], stiffness)).real))
