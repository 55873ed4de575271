"""Shared machinery of the pendulum blocks: inputs, integration, joints, ledger.

A design file subclasses :class:`RimPendulum`, declares its coordinates
(the first one is the transducer joint's angle relative to the rim), its
parameters and sympy symbols, builds its particles and rigid bodies in
:meth:`RimPendulum.bodies` and applies one torque symbol per joint in
:meth:`RimPendulum.torque_forcelist` (on the joint's child link, the reaction
on its parent).  The equations come from :mod:`.derive`
(sympy.physics.mechanics), cached per class.  Joint j's relative speed is
w_j = (B^T q')_j with B = dF/dT from the derivation; its viscous damping
``damping_parameters[j]`` [N m s/rad] gives the torque -c_j w_j.

Inputs are held over a macro step except the wheel angle and speed, which are
extrapolated with the wheel acceleration input (constant angular acceleration
over the step), so the rotating forcing keeps its phase within the step, and
the transducer torque, which is linearised with the interface Jacobian
``shaft_damping_Nms_per_rad`` (tau(s) = tau + d*(w(s) - w_start)) so that the
electromagnetic damping acts within the step instead of one step late.

Transducer and gear: the generator shaft turns ``gear_ratio`` n times the
transducer joint (relative to the rim, where the generator housing sits), so
``shaft_speed_rad_s`` = n*w_0, the joint carries n*tau, and the rotor (input
``shaft_inertia_kgm2``) is a rigid body on the joint axis turning by n*q_0
relative to the housing (:func:`shaft_rotor`), with the rim's rotation.

Integration: classical RK4 on ``ceil(h / max_substep_s)`` equal sub-steps.
When the viscous damping makes that unstable (sub-step * trace(M^-1 C) > 2,
RK4's real-axis limit being 2.79; C = B diag(c) B^T plus n^2 d on the
transducer joint) -- the thesis' c = 0.01-0.5 N m s/rad on point masses --
the step is integrated with scipy's stiff-switching LSODA instead.

Ledger (rim frame, see :mod:`.derive`): ``E_in_drive_J`` is the work gravity
and the rim's motion do on the pendulum's relative motion, ``E_loss_damping_J``
the viscous joint loss, ``E_port_shaft_J`` the energy entering through the
transducer shaft (negative: harvested), ``E_stored_kinetic_J`` the relative
kinetic energy.
"""
from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np
import sympy.physics.mechanics as me
from scipy.integrate import solve_ivp

from ...block import Block, energy, inp, out, param
from ...errors import SimulationError
from .derive import Derivation, derive

KINEMATIC_VARIABLES = (
    inp("wheel_angle_rad", "rad", "rim angle theta"),
    inp("wheel_speed_rad_s", "rad/s", "rim angular speed"),
    inp("wheel_accel_rad_s2", "rad/s2", "rim angular acceleration"),
    inp("hub_accel_x_m_s2", "m/s2", "hub acceleration along the road"),
    inp("hub_accel_y_m_s2", "m/s2", "hub vertical acceleration"),
)
SHAFT_VARIABLES = (
    inp("shaft_torque_Nm", "N.m", "transducer torque opposing the generator shaft's relative motion"),
    inp("shaft_damping_Nms_per_rad", "N.m.s/rad", "d(transducer torque)/d(shaft speed), interface Jacobian"),
    inp("shaft_inertia_kgm2", "kg.m2", "inertia turning with the generator shaft (its rotor)"),
    out("shaft_speed_rad_s", "rad/s", "generator shaft speed relative to the rim: gear ratio x joint speed"),
    out("shaft_angle_rad", "rad", "generator shaft angle relative to the rim: gear ratio x joint angle"),
    out("joint_speed_rad_s", "rad/s", "transducer joint speed relative to the rim"),
    out("joint_angle_rad", "rad", "transducer joint angle relative to the rim (0: along the radius)"),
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
    param("gear_ratio", 1.0, "1", "gear ratio n: generator shaft turns per transducer joint turn"),
    param("max_substep_s", 5e-4, "s", "largest RK4 sub-step inside a macro step"),
)
COMMON_SYMBOLS = {"R": "pivot_radius_m", "g": "gravity_m_s2", "n": "gear_ratio", "J": "shaft_inertia_kgm2"}
TRANSDUCER_DAMPING = param("damping_Nms_per_rad", 0.0, "N.m.s/rad",
                           "viscous damping c1 of the transducer joint", "tunable")
SECOND_DAMPING = param("second_damping_Nms_per_rad", 1e-4, "N.m.s/rad",
                       "viscous damping c2 of the second joint (thesis ch. 2.3: 1e-4)", "tunable")
RK4_STABLE_RATE_STEP = 2.0  # damping rate x sub-step above which RK4 hands over to LSODA


def coordinate_variables(initial_angles_rad: dict[str, float]):
    """Per coordinate ``c``: parameters ``c0_rad`` and ``c_rate0_rad_s`` (initial
    angle [rad] and speed [rad/s]); per coordinate after the transducer joint's,
    outputs ``c_rad`` and ``c_rate_rad_s``."""
    names = list(initial_angles_rad)
    variables = []
    for c, angle in initial_angles_rad.items():
        variables += [param(f"{c}0_rad", angle, "rad", f"initial angle {c}(0)"),
                      param(f"{c}_rate0_rad_s", 0.0, "rad/s", f"initial speed d{c}/dt(0)")]
    for c in names[1:]:
        variables += [out(f"{c}_rad", "rad", f"joint coordinate {c}"),
                      out(f"{c}_rate_rad_s", "rad/s", f"d{c}/dt")]
    return tuple(variables)


def with_defaults(variables, **starts):
    """The variables with new start values for the names given."""
    return tuple(dataclasses.replace(v, start=starts[v.name]) if v.name in starts else v for v in variables)


def shaft_rotor(housing, axis, pivot, q0, p):
    """The generator rotor: a rigid body of inertia ``J`` about ``axis`` (a unit
    vector fixed in ``housing``) at ``pivot``, turning by n*q0 relative to the housing."""
    frame = housing.orientnew("rotor", "Axis", (p["n"] * q0, axis))
    return me.RigidBody("rotor", pivot, frame, 0, (p["J"] * me.outer(axis, axis), pivot))


def joint_torque_pairs(links, tq):
    """Forcelist for planar joints about z in series: torque tq[j] acts on
    ``links[j + 1]`` and its reaction on ``links[j]`` (``links[0]``: the rim)."""
    forces = []
    for parent, child, torque in zip(links, links[1:], tq):
        forces += [(child, torque * links[0].z), (parent, -torque * links[0].z)]
    return forces


def relative_links(rim, q):
    """Rim, link 1 (q[0] from the rim), link 2 (q[1] from link 1), turning about z."""
    link1 = rim.orientnew("link1", "Axis", (q[0], rim.z))
    return [rim, link1, link1.orientnew("link2", "Axis", (q[1], rim.z))]


def solve_small(rows, force):
    """q'' from M q'' = F for one or two coordinates (scalars or arrays)."""
    if len(force) == 1:
        return [force[0] / rows[0][0]]
    if len(force) == 2:
        (a, b), (c, d) = rows
        det = a * d - b * c
        return [(d * force[0] - b * force[1]) / det, (a * force[1] - c * force[0]) / det]
    return list(np.linalg.solve(np.moveaxis(np.array(rows, dtype=float), (0, 1), (-2, -1)),
                                np.moveaxis(np.array(force), 0, -1)).T)


class RimPendulum(Block):
    """Base of the pendulum designs: a mechanism on the rim, driven by its motion."""

    coordinates: ClassVar[tuple[str, ...]]
    symbols: ClassVar[dict[str, str]]  # sympy symbol -> parameter or input name
    torque_names: ClassVar[tuple[str, ...]]  # one per joint, transducer joint first
    damping_parameters: ClassVar[tuple[str, ...]] = ("damping_Nms_per_rad",)  # one per joint
    positive_parameters: ClassVar[tuple[str, ...]] = ()
    metric_variables = ("joint_angle_rad", "wheel_angle_rad")
    _derivations: ClassVar[dict] = {}

    # -- to implement per design -------------------------------------------
    @staticmethod
    def bodies(rim, pivot, q, p):
        raise NotImplementedError

    @staticmethod
    def torque_forcelist(rim, q, tq):
        raise NotImplementedError

    # -- machinery -------------------------------------------------------------
    @classmethod
    def model(cls) -> Derivation:
        if cls not in RimPendulum._derivations:
            RimPendulum._derivations[cls] = derive(cls.coordinates, tuple(cls.symbols), cls.torque_names,
                                                   cls.bodies, cls.torque_forcelist)
        return RimPendulum._derivations[cls]

    def validate_parameters(self):
        self.require_positive("max_substep_s", "gear_ratio", *self.positive_parameters)
        self.require_non_negative(*self.damping_parameters)

    def initialize(self, t0=0.0):
        conv = np.asarray if self.batch_shape else float
        self._eval = self.model().batch if self.batch_shape else self.model().scalar
        self._c = [conv(self.params[n]) for n in self.damping_parameters]
        self._gear = conv(self.params["gear_ratio"])
        self._derived = self.derived_parameters()
        b = self.model().joint_map
        self._rate_terms = None if np.array_equal(b, np.eye(len(b))) else \
            [[(k, row[j]) for k, row in enumerate(b) if row[j]] for j in range(len(self.torque_names))]
        super().initialize(t0)

    def derived_parameters(self) -> dict:
        """Values of symbols computed from the parameters (name -> value), fixed after initialisation."""
        return {}

    def _symbol_values(self, conv):
        sources = (self.params, self._derived, self.inputs)
        return [conv(next(s[n] for s in sources if n in s)) for n in self.symbols.values()]

    def initial_state(self):
        q0 = [self.params[f"{c}0_rad"] for c in self.coordinates]
        qd0 = [self.params[f"{c}_rate0_rad_s"] for c in self.coordinates]
        return {"y": np.array([*q0, *qd0, 0.0, 0.0, 0.0], dtype=float)
                if not self.batch_shape else np.stack(np.broadcast_arrays(*q0, *qd0, *[0 * q0[0]] * 3))}

    def _joint_rates(self, qd):
        if self._rate_terms is None:  # relative coordinates: the joint speeds are the q'
            return qd
        return [sum(b * qd[k] for k, b in terms) for terms in self._rate_terms]

    def _rhs(self, y, s, kin, shaft):
        n = len(self.coordinates)
        q, qd = y[:n], y[n:2 * n]
        theta0, theta_d0, theta_dd, ax, ay = kin
        kinematics = (theta0 + theta_d0 * s + 0.5 * theta_dd * s * s, theta_d0 + theta_dd * s, theta_dd, ax, ay)
        torque0, damping, speed0, symbols = shaft
        shaft_speed = self._gear * qd[0]
        tau = torque0 + damping * (shaft_speed - speed0)
        rates = self._joint_rates(qd)
        torques = [-c * w for c, w in zip(self._c, rates)]
        torques[0] = torques[0] - self._gear * tau
        *rows, force, drive, _ = self._eval(*q, *qd, *kinematics, *symbols, *torques)
        loss = sum([c * w * w for c, w in zip(self._c, rates)])
        return [*qd, *solve_small(rows, force), drive, loss, -tau * shaft_speed]

    def _damping_rate(self, y, kin, shaft):
        """Largest bound trace(M^-1 C) [1/s] of the viscous damping rates over the batch."""
        n, b = len(self.coordinates), self.model().joint_map
        rows = self._eval(*y[:2 * n], *kin, *shaft[3], *[0 * y[0]] * len(self.torque_names))[:n]
        c = [sum(b[i][j] * cj * b[k][j] for j, cj in enumerate(self._c)) for i in range(n) for k in range(n)]
        c[0] = c[0] + shaft[1] * self._gear ** 2
        return float(np.max(sum(solve_small(rows, c[k::n])[k] for k in range(n))))

    def _rk4(self, y, h, n_sub, kin, shaft):
        dt = h / n_sub
        for k in range(n_sub):
            s = k * dt
            k1 = self._rhs(y, s, kin, shaft)
            k2 = self._rhs([a + 0.5 * dt * b for a, b in zip(y, k1)], s + 0.5 * dt, kin, shaft)
            k3 = self._rhs([a + 0.5 * dt * b for a, b in zip(y, k2)], s + 0.5 * dt, kin, shaft)
            k4 = self._rhs([a + dt * b for a, b in zip(y, k3)], s + dt, kin, shaft)
            y = [a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
        return y

    def _lsoda(self, y, h, kin, shaft):
        shape = np.shape(y[0])

        def fun(s, flat):
            return np.ravel(np.array(self._rhs(list(flat.reshape(len(y), *shape)), s, kin, shaft), dtype=float))

        sol = solve_ivp(fun, (0.0, h), np.ravel(np.array(y, dtype=float)), method="LSODA", rtol=1e-6, atol=1e-12)
        if not sol.success:
            raise SimulationError(f"{self.name}: stiff integration failed at t = {self.time:.6g} s: {sol.message}")
        return list(sol.y[:, -1].reshape(len(y), *shape))

    def advance(self, t, h):
        scalar = not self.batch_shape
        conv = float if scalar else np.asarray
        kin = [conv(self.inputs[v.name]) for v in KINEMATIC_VARIABLES]
        y = [conv(v) for v in self.state["y"]]
        n = len(self.coordinates)
        shaft = (conv(self.inputs["shaft_torque_Nm"]), conv(self.inputs["shaft_damping_Nms_per_rad"]),
                 self._gear * y[n], self._symbol_values(conv))
        n_sub = max(1, math.ceil(h / float(np.max(self.params["max_substep_s"])) - 1e-9))
        if self._damping_rate(y, kin, shaft) * h / n_sub > RK4_STABLE_RATE_STEP:
            y = self._lsoda(y, h, kin, shaft)
        else:
            y = self._rk4(y, h, n_sub, kin, shaft)
        self.state["y"] = np.array(y, dtype=float) if scalar else np.stack(y)

    def kinetic_energy(self):
        """Kinetic energy relative to the rim [J] (rotor included)."""
        n = len(self.coordinates)
        conv = np.asarray if self.batch_shape else float
        y = [conv(v) for v in self.state["y"][:2 * n]]
        kin = [conv(self.inputs[v.name]) for v in KINEMATIC_VARIABLES]
        zeros = [0 * y[0]] * len(self.torque_names)
        return self._eval(*y, *kin, *self._symbol_values(conv), *zeros)[-1]

    def outputs(self):
        n = len(self.coordinates)
        y = self.state["y"]
        extra = {}
        for k, c in enumerate(self.coordinates[1:], start=1):
            extra.update({f"{c}_rad": y[k], f"{c}_rate_rad_s": y[n + k]})
        return {"shaft_speed_rad_s": self._gear * y[n], "shaft_angle_rad": self._gear * y[0],
                "joint_speed_rad_s": y[n], "joint_angle_rad": y[0], **extra,
                "E_in_drive_J": y[2 * n], "E_loss_damping_J": y[2 * n + 1], "E_port_shaft_J": y[2 * n + 2],
                "E_stored_kinetic_J": np.asarray(self.kinetic_energy(), dtype=float)}


class ChainPendulum(RimPendulum):
    """Two links in series: link 1 on the transducer joint (alpha), link 2 on the
    second joint (beta); ``links`` gives their frames (default: beta from link 1)."""

    coordinates = ("alpha", "beta")
    torque_names = ("T1", "T2")
    damping_parameters = ("damping_Nms_per_rad", "second_damping_Nms_per_rad")
    links = staticmethod(relative_links)

    @classmethod
    def torque_forcelist(cls, rim, q, tq):
        return joint_torque_pairs(cls.links(rim, q), tq)
