"""Elastic transducer joint: the simple and double pendulums with a torsion spring and end stops.

The source's future work (thesis, "Future works") proposes elastic elements to reinforce the
transient response.  Here a torsion spring acts at the transducer joint A between the rim and
link 1, on the joint angle q (alpha [rad], relative to the rim), with end stops at
``stop_lower_rad`` <= q <= ``stop_upper_rad`` modelled as a stiff spring with damping::

    e     = max(q - q_hi, 0) + min(q - q_lo, 0)                penetration of a stop  [rad]
    tau_s = tau_p + k (q - q_n) + k_s e + c_s |e| q'           torque resisting q'    [N m]
    V     = tau_p (q - q_n) + k (q - q_n)^2 / 2 + k_s e^2 / 2  elastic energy         [J]
    P_stop = c_s |e| q'^2                                      end-stop loss          [W]

k [N m/rad] the spring's stiffness, tau_p [N m] its preload at the neutral angle q_n [rad]
(with k > 0 a preload is a shift of the neutral angle by -tau_p / k; with k = 0 it is a
constant-torque spring), k_s [N m/rad] the stops' contact stiffness, c_s [N m s/rad^2] their
damping per radian of penetration (Hunt & Crossley, J. Appl. Mech. 42 (1975) 440: the contact
torque is continuous at touch-down and lift-off, unlike a Kelvin-Voigt dashpot that pulls the
pendulum back at lift-off).  The spring is massless and linear, its hysteresis neglected; the
values are the user's (the source gives none), the defaults only illustrative.

The spring torque enters the generated kernel at every integration stage (:mod:`.codegen`,
:func:`.runtime.joint_spring`), so a stiff stop is integrated like the rest of the motion; the
RK4 sub-step (``max_substep_s``) must resolve the contact mode sqrt(k_s / I_joint) (the run's
step check includes it, :meth:`ElasticJoint.fastest_mode_rad_s`).

Small oscillations of the simple pendulum (point mass m on a rod r, rotor inertia J on the
joint), rim at constant speed W with gravity off, spring neutral at the radial position
(q_n = 0, no preload): about q = 0

    (m r^2 + J) q'' = -(m r R W^2 + k) q        omega^2 = (m r R W^2 + k) / (m r^2 + J),

and with the wheel at rest, hanging (theta + q = -pi/2) and q_n there, omega^2 =
(m r g + k) / (m r^2 + J) (tests/components/pendulum/test_elastic_joint.py).

Ledger: the elastic energy is ``E_stored_spring_J`` (V, zero at the neutral angle inside the
stops), the end-stop loss is booked in ``E_loss_damping_J`` with the joints' viscous loss.
"""

from __future__ import annotations

import math

import numpy as np

from ...block import energy, param
from .double import DoublePendulum
from .simple import SimplePendulum

SPRING_VARIABLES = (
    param(
        "joint_stiffness_Nm_per_rad",
        1e-3,
        "N.m/rad",
        "torsion spring stiffness k at the transducer joint (illustrative: ~ m g r of the "
        "thesis' simple pendulum, 2e-3 N m)",
        "tunable",
    ),
    param("joint_preload_Nm", 0.0, "N.m", "spring torque tau_p at the neutral angle", "tunable"),
    param(
        "joint_neutral_angle_rad",
        0.0,
        "rad",
        "joint angle q_n where the spring's torque is the preload (0: along the radius)",
        "tunable",
    ),
    param("stop_lower_rad", -math.inf, "rad", "lower end stop q_lo (-inf: none)"),
    param("stop_upper_rad", math.inf, "rad", "upper end stop q_hi (inf: none)"),
    param("stop_stiffness_Nm_per_rad", 1.0, "N.m/rad", "contact stiffness k_s of the end stops"),
    param(
        "stop_damping_Nms_per_rad2",
        0.0,
        "N.m.s/rad2",
        "Hunt-Crossley damping c_s of the end stops, per radian of penetration",
    ),
    energy("stored", "spring", "elastic energy of the joint spring and end stops"),
)


class ElasticJoint:
    """Mixin of the elastic designs: parameter checks and the step check's fastest mode."""

    def validate_parameters(self):
        super().validate_parameters()
        self.require_non_negative(
            "joint_stiffness_Nm_per_rad", "stop_stiffness_Nm_per_rad", "stop_damping_Nms_per_rad2"
        )
        if not np.all(self.params["stop_lower_rad"] < self.params["stop_upper_rad"]):
            from ...errors import ConfigError

            raise ConfigError(
                f"{self.name}.stop_lower_rad ({self.params['stop_lower_rad']}) must be below "
                f"stop_upper_rad ({self.params['stop_upper_rad']})"
            )

    def fastest_mode_rad_s(self, wheel_speed_rad_s: float) -> float:
        """The rigid design's fastest mode with the spring's and, when a stop exists, the
        contact's stiffness added on the transducer joint: sqrt(omega^2 + k_total / M_00), exact
        for one coordinate, an upper estimate for two."""
        rigid = super().fastest_mode_rad_s(wheel_speed_rad_s)
        stops = np.isfinite(self.params["stop_lower_rad"]) or np.isfinite(
            self.params["stop_upper_rad"]
        )
        k = float(self.params["joint_stiffness_Nm_per_rad"]) + stops * float(
            self.params["stop_stiffness_Nm_per_rad"]
        )
        n = len(self.coordinates)
        kinematics = (-np.pi / 2, wheel_speed_rad_s, 0.0, 0.0, 0.0)
        mass = self.evaluate_model(np.zeros(n), np.zeros(n), kinematics)[0]
        return float(np.sqrt(rigid**2 + k / mass[0, 0]))


class ElasticSimplePendulum(ElasticJoint, SimplePendulum):
    """The simple pendulum (:mod:`.simple`) with an elastic transducer joint."""

    variables = (*SimplePendulum.variables, *SPRING_VARIABLES)


class ElasticDoublePendulum(ElasticJoint, DoublePendulum):
    """The double pendulum (:mod:`.double`) with an elastic transducer joint."""

    variables = (*DoublePendulum.variables, *SPRING_VARIABLES)
