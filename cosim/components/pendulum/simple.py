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
J: inertia turning with the transducer shaft, the generator's rotor [kg m2]).
This corrects the thesis' printed eq. 2.8 (its sin(R x0) means sin(theta),
theta = -x0/R0, and it uses one radius for the pivot and the rolling radius).
Small oscillations about the vertical with the wheel at rest have the
frequency sqrt(g/r); at constant wheel speed W the centrifugal field pins
the rod radially (alpha = 0) with frequency W sqrt(R/r) for large W.
Defaults: thesis Table 2.1 (r = 0.02 m, m = 0.01 kg, R = 0.1905 m).
"""
from __future__ import annotations

import sympy.physics.mechanics as me

from ...block import param
from .base import COMMON_PARAMETERS, KINEMATIC_VARIABLES, LEDGER_VARIABLES, SHAFT_VARIABLES, RimPendulum, shaft_rotor


class SimplePendulum(RimPendulum):
    """Point-mass simple pendulum, axis parallel to the wheel axis."""

    coordinates = ("alpha",)
    symbols = {"R": "pivot_radius_m", "r": "length_m", "m": "mass_kg", "g": "gravity_m_s2",
               "J": "shaft_inertia_kgm2"}
    torque_names = ("T",)
    variables = (
        *COMMON_PARAMETERS,
        param("length_m", 0.02, "m", "rod length r (thesis Table 2.1)"),
        param("mass_kg", 0.01, "kg", "tip mass m (thesis Table 2.1)"),
        param("damping_Nms_per_rad", 0.0, "N.m.s/rad", "viscous joint friction c", "tunable"),
        param("alpha0_rad", -1.5707963267948966, "rad", "initial joint angle alpha(0) (thesis: -pi/2)"),
        param("alpha_rate0_rad_s", 0.0, "rad/s", "initial joint speed"),
        *KINEMATIC_VARIABLES, *SHAFT_VARIABLES, *LEDGER_VARIABLES,
    )

    def validate_parameters(self):
        self.require_positive("length_m", "mass_kg", "max_substep_s")
        self.require_non_negative("damping_Nms_per_rad")

    @staticmethod
    def bodies(rim, pivot, q, p):
        rod = rim.orientnew("rod", "Axis", (q[0], rim.z))
        return [me.Particle("tip", pivot.locatenew("M", p["r"] * rod.x), p["m"]), shaft_rotor(rod, pivot, p)]

    @staticmethod
    def torque_forcelist(rim, q, tq):
        rod = rim.orientnew("rod", "Axis", (q[0], rim.z))
        return [(rod, tq[0] * rim.z), (rim, -tq[0] * rim.z)]

    def joint_torques(self, qd, shaft_torque):
        return [-self._c * qd[0] - shaft_torque]

    def dissipation(self, qd):
        return self._c * qd[0] * qd[0]

    def initialize(self, t0=0.0):
        c = self.params["damping_Nms_per_rad"]
        self._c = c if self.batch_shape else float(c)
        super().initialize(t0)

    def initial_coordinates(self):
        return [self.params["alpha0_rad"]], [self.params["alpha_rate0_rad_s"]]
