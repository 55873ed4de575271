"""Shared machinery of the pendulum blocks: inputs, RK4 integration, ledger.

A design file subclasses :class:`RimPendulum`, declares its coordinates and
parameters, builds its particles in :meth:`RimPendulum.bodies` and says which
joint torques act (:meth:`RimPendulum.joint_torques`).  The equations come from
:mod:`.derive` (sympy.physics.mechanics), cached per class.

Inputs are held over a macro step except the wheel angle and speed, which are
extrapolated with the wheel acceleration input (constant angular acceleration
over the step), so the rotating forcing keeps its phase within the step, and
the transducer torque, which is linearised with the interface Jacobian
``shaft_damping_Nms_per_rad`` (tau(s) = tau + d*(w(s) - w_start)) so that the
electromagnetic damping acts within the step instead of one step late.  The
transducer's rotor inertia (input ``shaft_inertia_kgm2``) is a rigid body on
the transducer joint of every design (:func:`shaft_rotor`), turning with the
rim and the joint.
The state (coordinates, speeds and the ledger's quadratures) is integrated with
classical RK4 on ``ceil(h / max_substep_s)`` equal sub-steps.

Ledger (rim frame, see :mod:`.derive`): ``E_in_drive_J`` is the work gravity
and the rim's motion do on the pendulum's relative motion, ``E_loss_damping_J``
the viscous joint loss, ``E_port_shaft_J`` the energy entering through the
transducer shaft (negative: harvested), ``E_stored_kinetic_J`` the relative
kinetic energy.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import sympy.physics.mechanics as me

from ...block import Block, energy, inp, out, param
from .derive import Derivation, derive

KINEMATIC_VARIABLES = (
    inp("wheel_angle_rad", "rad", "rim angle theta"),
    inp("wheel_speed_rad_s", "rad/s", "rim angular speed"),
    inp("wheel_accel_rad_s2", "rad/s2", "rim angular acceleration"),
    inp("hub_accel_x_m_s2", "m/s2", "hub acceleration along the road"),
    inp("hub_accel_y_m_s2", "m/s2", "hub vertical acceleration"),
)
SHAFT_VARIABLES = (
    inp("shaft_torque_Nm", "N.m", "transducer torque opposing the joint's relative motion"),
    inp("shaft_damping_Nms_per_rad", "N.m.s/rad", "d(transducer torque)/d(joint speed), interface Jacobian"),
    inp("shaft_inertia_kgm2", "kg.m2", "inertia turning with the transducer shaft (generator rotor)"),
    out("shaft_speed_rad_s", "rad/s", "transducer joint speed relative to the rim"),
    out("shaft_angle_rad", "rad", "transducer joint angle relative to the rim"),
)
LEDGER_VARIABLES = (
    energy("in", "drive", "work of gravity and the rim's motion on the relative motion"),
    energy("loss", "damping", "viscous joint friction loss"),
    energy("port", "shaft", "energy received through the transducer shaft"),
    energy("stored", "kinetic", "kinetic energy relative to the rim (rotor included)"),
)
COMMON_PARAMETERS = (
    param("pivot_radius_m", 0.1905, "m", "rim radius R: distance hub - transducer joint (195/65 R15)"),
    param("gravity_m_s2", 9.81, "m/s2", "gravitational acceleration g"),
    param("max_substep_s", 5e-4, "s", "largest RK4 sub-step inside a macro step"),
)


def shaft_rotor(frame, pivot, p):
    """The transducer's rotor: a rigid body of inertia ``J`` about the joint axis
    at ``pivot``, turning with ``frame`` (the first link)."""
    inertia = (me.inertia(frame, 0, 0, p["J"]), pivot)
    return me.RigidBody("rotor", pivot, frame, 0, inertia)


class RimPendulum(Block):
    """Base of the pendulum designs: a mechanism on the rim, driven by its motion."""

    coordinates: ClassVar[tuple[str, ...]]
    symbols: ClassVar[dict[str, str]]  # sympy symbol -> parameter or input name
    torque_names: ClassVar[tuple[str, ...]]
    _derivations: ClassVar[dict] = {}

    # -- to implement per design -------------------------------------------
    @staticmethod
    def bodies(rim, pivot, q, p):
        raise NotImplementedError

    @staticmethod
    def torque_forcelist(rim, q, tq):
        raise NotImplementedError

    def joint_torques(self, qd, shaft_torque):
        """Values of the torque symbols for speeds ``qd`` and transducer torque."""
        raise NotImplementedError

    def dissipation(self, qd):
        """Power dissipated by the joints' viscous friction [W]."""
        raise NotImplementedError

    def initial_coordinates(self):
        """(q0, qd0) lists from the parameters."""
        raise NotImplementedError

    # -- machinery -------------------------------------------------------------
    @classmethod
    def model(cls) -> Derivation:
        if cls not in RimPendulum._derivations:
            RimPendulum._derivations[cls] = derive(cls.coordinates, tuple(cls.symbols), cls.torque_names,
                                                   cls.bodies, cls.torque_forcelist)
        return RimPendulum._derivations[cls]

    def initialize(self, t0=0.0):
        self._eval = self.model().batch if self.batch_shape else self.model().scalar
        super().initialize(t0)

    def _symbol_values(self, conv):
        return [conv(self.params[n] if n in self.params else self.inputs[n]) for n in self.symbols.values()]

    def initial_state(self):
        q0, qd0 = self.initial_coordinates()
        return {"y": np.array([*q0, *qd0, 0.0, 0.0, 0.0], dtype=float)
                if not self.batch_shape else np.stack(np.broadcast_arrays(*q0, *qd0, *[0 * q0[0]] * 3))}

    def _rhs(self, y, s, kin, shaft):
        n = len(self.coordinates)
        q, qd = y[:n], y[n:2 * n]
        theta0, theta_d0, theta_dd, ax, ay = kin
        kinematics = (theta0 + theta_d0 * s + 0.5 * theta_dd * s * s, theta_d0 + theta_dd * s, theta_dd, ax, ay)
        torque0, damping, speed0, symbols = shaft
        tau = torque0 + damping * (qd[0] - speed0)
        *rows, force, drive, _ = self._eval(*q, *qd, *kinematics, *symbols, *self.joint_torques(qd, tau))
        qdd = [force[0] / rows[0][0]] if n == 1 else list(np.linalg.solve(
            np.moveaxis(np.array(rows, dtype=float), (0, 1), (-2, -1)), np.moveaxis(np.array(force), 0, -1)).T)
        return [*qd, *qdd, drive, self.dissipation(qd), -tau * qd[0]]

    def advance(self, t, h):
        scalar = not self.batch_shape
        conv = float if scalar else np.asarray
        kin = [conv(self.inputs[v.name]) for v in KINEMATIC_VARIABLES]
        y = [conv(v) for v in self.state["y"]]
        n = len(self.coordinates)
        shaft = (conv(self.inputs["shaft_torque_Nm"]), conv(self.inputs["shaft_damping_Nms_per_rad"]), y[n],
                 self._symbol_values(conv))
        n_sub = max(1, math.ceil(h / float(np.max(self.params["max_substep_s"])) - 1e-9))
        dt = h / n_sub
        for k in range(n_sub):
            s = k * dt
            k1 = self._rhs(y, s, kin, shaft)
            k2 = self._rhs([a + 0.5 * dt * b for a, b in zip(y, k1)], s + 0.5 * dt, kin, shaft)
            k3 = self._rhs([a + 0.5 * dt * b for a, b in zip(y, k2)], s + 0.5 * dt, kin, shaft)
            k4 = self._rhs([a + dt * b for a, b in zip(y, k3)], s + dt, kin, shaft)
            y = [a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
        self.state["y"] = np.array(y, dtype=float) if scalar else np.stack(y)

    def kinetic_energy(self):
        """Kinetic energy relative to the rim [J] (rotor included)."""
        n = len(self.coordinates)
        conv = float if not self.batch_shape else np.asarray
        y = [conv(v) for v in self.state["y"][:2 * n]]
        kin = [conv(self.inputs[v.name]) for v in KINEMATIC_VARIABLES]
        zeros = [0.0] * len(self.torque_names)
        return self._eval(*y, *kin, *self._symbol_values(conv), *zeros)[-1]

    def outputs(self):
        n = len(self.coordinates)
        y = self.state["y"]
        return {"shaft_speed_rad_s": y[n], "shaft_angle_rad": y[0],
                "E_in_drive_J": y[2 * n], "E_loss_damping_J": y[2 * n + 1], "E_port_shaft_J": y[2 * n + 2],
                "E_stored_kinetic_J": np.asarray(self.kinetic_energy(), dtype=float)}
