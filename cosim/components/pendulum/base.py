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
over the step), so the rotating forcing keeps its phase within the step (under
``[coupling] input_order`` >= 1 the rim's kinematics are the wheel's at the step's
start, :attr:`input_derivatives`, and its acceleration and the hub's along the road are the
step's means a + h/2 * jerk, the jerks ``wheel_jerk_rad_s3`` and ``hub_jerk_x_m_s3`` being
the slopes through the wheel's values at t and t + h; held, they are its latest, at the
step's end, and the jerks 0), the
hub's vertical acceleration, which is the line ``hub_accel_y_m_s2`` +
``hub_accel_y_slope_m_s3`` (tau - h/2) over the step (a road gives the least-squares line
through its hub's acceleration over the step it has just taken,
:mod:`cosim.components.road.quarter_car`; unconnected, the slope is 0 and the acceleration
held), and the transducer torque, which is linearised with the interface Jacobian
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
the sub-steps are integrated with the L-stable 3-stage Radau IIA (order 5,
simplified Newton on the small system, :mod:`.radau`) instead, the ledger integrals as
its quadratures.  Both are compiled: the equations and the RK4 loop are printed from the
sympy derivation into a numba module in the cache folder (:mod:`.codegen`; shipped with the
package for its own designs), which a new process imports without deriving (nor importing sympy).

Bearing friction (``bearing_friction_radius_m`` mu_r [m]): the
transducer joint A turns in the generator's shaft bearings, whose dry friction torque grows
with the load on them -- the journal-bearing model tau_f = f r_b |F| with f the friction
coefficient and r_b the journal radius (Rabinowicz, *Friction and Wear of Materials*, 2nd ed.,
1995, ch. 4; Shigley's *Mechanical Engineering Design*, the "friction circle" of a journal
bearing; the SKF rolling-bearing catalogue's M = 0.5 mu P d is the same law for rolling
bearings, mu d/2 there being mu_r here):

    tau_f = -mu_r |F_A| sgn(q0')      (slipping)
    |tau_hold| <= mu_r |F_A|          (stuck: q0' = 0, q0 fixed on the rim, q0'' = 0)

with F_A the force the pendulum's bodies load A with, ``pivot_load`` of :mod:`.derive`:
|sum m_i a_i - M g_vec| with every body's acceleration at q'' = 0, i.e. from the rim's
kinematics (wheel angle, speed, acceleration, hub accelerations, pivot radius) and the
pendulum's speeds; its own tangential accelerations are neglected (relative error
~ l_c q0'' / (R Omega^2), small in SR where the centrifugal load M Omega^2 R dominates).  The
rotor's own weight on the bearings is not counted (its mass is not in the model).
tau_hold is the torque that keeps q0'' = 0 (gravity, rim motion, damping, generator; with
two coordinates the second row solved with q0'' = 0, q1'' = f1 / M11, and tau_hold from row 0:
M01 q1'' - f0, the friction entering row 0 only as B's first column is e0); a stuck
joint slips again at the located instant |tau_hold| > mu_r |F_A|, in the direction of
tau_hold.  Both instants are located inside the sub-step (:mod:`.bearing`,
``advance_bearing``), neither chattered through nor smoothed; the generator's torque
enters through the shaft inputs as without friction (the shaft at rest while stuck).  The
friction's loss tau_f q0' is in ``E_loss_damping_J`` (while stuck the hold does no work).
With mu_r = 0 the kernel runs the code it runs without the parameter.

Ledger (rim frame, see :mod:`.derive`): ``E_in_drive_J`` is the work gravity
and the rim's motion do on the pendulum's relative motion, ``E_loss_damping_J``
the viscous joint loss and the bearing friction's, ``E_port_shaft_J`` the energy
entering through the transducer shaft (negative: harvested), ``E_stored_kinetic_J`` the
relative kinetic energy.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import math
import threading
from typing import ClassVar

import numpy as np

from ...block import Capability, energy, inp, out, param
from ...kernel import Kernel, KernelBlock
from . import codegen


class _LazyModule:
    """A module imported on first attribute access: the design files describe their
    bodies with sympy.physics.mechanics, which is only imported when a derivation runs."""

    def __init__(self, name):
        self._name = name

    def __getattr__(self, attr):
        return getattr(importlib.import_module(self._name), attr)


me = _LazyModule("sympy.physics.mechanics")
sp = _LazyModule("sympy")

KINEMATIC_VARIABLES = (
    inp("wheel_angle_rad", "rad", "rim angle theta"),
    inp("wheel_speed_rad_s", "rad/s", "rim angular speed"),
    inp("wheel_accel_rad_s2", "rad/s2", "rim angular acceleration"),
    inp("hub_accel_x_m_s2", "m/s2", "hub acceleration along the road"),
    inp("hub_accel_y_m_s2", "m/s2", "hub vertical acceleration (over a step: its mean)"),
    inp(
        "hub_accel_y_slope_m_s3",
        "m/s3",
        "slope of the hub vertical acceleration over the step (about its mean at mid-step)",
        optional=True,
    ),
    inp(
        "wheel_jerk_rad_s3",
        "rad/s3",
        "rim angular jerk over the step (input_order >= 1: the slope of wheel_accel_rad_s2)",
        optional=True,
    ),
    inp(
        "hub_jerk_x_m_s3",
        "m/s3",
        "hub jerk along the road over the step (input_order >= 1: the slope of hub_accel_x_m_s2)",
        optional=True,
    ),
)
SHAFT_VARIABLES = (
    inp(
        "shaft_torque_Nm", "N.m", "transducer torque opposing the generator shaft's relative motion"
    ),
    inp(
        "shaft_damping_Nms_per_rad",
        "N.m.s/rad",
        "d(transducer torque)/d(shaft speed), interface Jacobian",
    ),
    inp("shaft_inertia_kgm2", "kg.m2", "inertia turning with the generator shaft (its rotor)"),
    out(
        "shaft_speed_rad_s",
        "rad/s",
        "generator shaft speed relative to the rim: gear ratio x joint speed",
    ),
    out(
        "shaft_angle_rad",
        "rad",
        "generator shaft angle relative to the rim: gear ratio x joint angle",
    ),
    out("joint_speed_rad_s", "rad/s", "transducer joint speed relative to the rim"),
    out(
        "joint_angle_rad", "rad", "transducer joint angle relative to the rim (0: along the radius)"
    ),
)
LEDGER_VARIABLES = (
    energy("in", "drive", "work of gravity and the rim's motion on the relative motion"),
    energy("loss", "damping", "joint friction loss: viscous, and the transducer joint's bearing"),
    energy("port", "shaft", "energy received through the transducer shaft"),
    energy("stored", "kinetic", "kinetic energy relative to the rim (rotor included)"),
)
COMMON_PARAMETERS = (
    param(
        "pivot_radius_m", 0.1905, "m", "rim radius R: distance hub - transducer joint (195/65 R15)"
    ),
    param("gravity_m_s2", 9.81, "m/s2", "gravitational acceleration g"),
    param("gear_ratio", 1.0, "1", "gear ratio n: generator shaft turns per transducer joint turn"),
    param("max_substep_s", 5e-4, "s", "largest RK4 sub-step inside a macro step"),
    param(
        "bearing_friction_radius_m",
        0.0,
        "m",
        "bearing friction mu_r of the transducer joint: friction coefficient x bearing radius "
        "(torque mu_r |F_A|, F_A the pivot load; 0: none)",
        "tunable",
    ),
)
COMMON_SYMBOLS = {
    "R": "pivot_radius_m",
    "g": "gravity_m_s2",
    "n": "gear_ratio",
    "J": "shaft_inertia_kgm2",
}
TRANSDUCER_DAMPING = param(
    "damping_Nms_per_rad", 0.0, "N.m.s/rad", "viscous damping c1 of the transducer joint", "tunable"
)
SECOND_DAMPING = param(
    "second_damping_Nms_per_rad",
    1e-4,
    "N.m.s/rad",
    "viscous damping c2 of the second joint (thesis ch. 2.3: 1e-4)",
    "tunable",
)
RK4_STABLE_RATE_STEP = (
    codegen.STIFF_RATE_STEP
)  # damping rate x sub-step above which Radau IIA takes over


# the load's torque law's inputs before they are connected: no friction, an open circuit
_LAW_START = {
    "shaft_law_friction_smoothing_rad_s": 1.0,
    "shaft_law_line0_resistance_ohm": math.inf,
    "shaft_law_line1_resistance_ohm": math.inf,
}


def shaft_law_variables():
    """A design's variables for the load's torque law (:class:`ShaftLawDesign`): the law's
    inputs (:data:`cosim.components.shaft_law.LAW_INPUTS`) and its stage integrals' outputs
    (:data:`cosim.components.shaft_law.INTEGRALS`, cumulative)."""
    from ..shaft_law import INTEGRALS, LAW_INPUTS, LAW_UNITS

    return (
        *(
            inp(
                name,
                unit,
                f"the load's torque law: {name.removeprefix('shaft_law_')}",
                start=_LAW_START.get(name, 0.0),
            )
            for name, unit in zip(LAW_INPUTS, LAW_UNITS, strict=True)
        ),
        *(
            out(
                name,
                unit,
                f"the load's torque law's {name.removeprefix('shaft_law_')}, "
                "integrated along the stages since t0",
            )
            for name, unit in INTEGRALS
        ),
    )


class ShaftLawDesign:
    """Mixin of a design whose stages evaluate the load's torque law (``[coupling]
    shaft_law``; :mod:`cosim.components.shaft_law`, :mod:`.codegen`): the held torque and
    damping inputs are not read; the stage integrals of the law's rates are more states.
    Its variables add :func:`shaft_law_variables` to the design's.  Not exported as an FMU
    yet (the standalone FMU's parity with the law is not tested)."""

    shaft_law: ClassVar[str | None] = "accepts"
    exportable_as_fmu: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.state_names = (*cls.state_names, *(f"law_{r}" for r in codegen.LAW_RATES))

    def kernel_initial_state(self):
        return [*super().kernel_initial_state(), *[0.0] * len(codegen.LAW_RATES)]


def coordinate_variables(initial_angles_rad: dict[str, float]):
    """Per coordinate ``c``: parameters ``c0_rad`` and ``c_rate0_rad_s`` (initial
    angle [rad] and speed [rad/s]); per coordinate after the transducer joint's,
    outputs ``c_rad`` and ``c_rate_rad_s``."""
    names = list(initial_angles_rad)
    variables = []
    for c, angle in initial_angles_rad.items():
        variables += [
            param(f"{c}0_rad", angle, "rad", f"initial angle {c}(0)"),
            param(f"{c}_rate0_rad_s", 0.0, "rad/s", f"initial speed d{c}/dt(0)"),
        ]
    for c in names[1:]:
        variables += [
            out(f"{c}_rad", "rad", f"joint coordinate {c}"),
            out(f"{c}_rate_rad_s", "rad/s", f"d{c}/dt"),
        ]
    return tuple(variables)


def with_defaults(variables, **starts):
    """The variables with new start values for the names given."""
    return tuple(
        dataclasses.replace(v, start=starts[v.name]) if v.name in starts else v for v in variables
    )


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


@functools.cache
def _derived_names(cls: type) -> tuple[str, ...]:
    """The derived values' names in the kernel's p, in order (:func:`.codegen.layout`: it reads
    every declared variable, ~8 us at each initialisation); per class, as its kernel is."""
    return tuple(codegen.layout(cls)["derived"])


_MODES: dict[tuple[type, bytes], float] = {}  # RimPendulum.fastest_mode_rad_s, kept
_MODES_KEPT = 256
_MODES_LOCK = threading.Lock()


class RimPendulum(KernelBlock):
    """Base of the pendulum designs: a mechanism on the rim, driven by its motion."""

    capabilities = KernelBlock.capabilities | {Capability.STEP_CHECK}

    role = "pendulum"
    # the rim's motion as a Taylor polynomial from the step's start, its acceleration the
    # step's mean a + h/2 * jerk (held, it would lag by h/2: a first-order error): under a
    # polynomial coupling the wheel's outputs at t, not t + h, and the jerks their slopes
    input_derivatives = {
        "wheel_angle_rad": ("wheel_speed_rad_s", "wheel_accel_rad_s2"),
        "wheel_speed_rad_s": ("wheel_accel_rad_s2",),
        "wheel_accel_rad_s2": ("wheel_jerk_rad_s3",),
        "hub_accel_x_m_s2": ("hub_jerk_x_m_s3",),
    }  # not hub_accel_y_m_s2 and its slope: the road's line over this very step, as it comes

    coordinates: ClassVar[tuple[str, ...]]
    symbols: ClassVar[dict[str, str]]  # sympy symbol -> parameter, derived value or input name
    torque_names: ClassVar[tuple[str, ...]]  # one per joint, transducer joint first
    damping_parameters: ClassVar[tuple[str, ...]] = ("damping_Nms_per_rad",)  # one per joint
    positive_parameters: ClassVar[tuple[str, ...]] = ()
    metric_variables = ("joint_angle_rad", "wheel_angle_rad", "wheel_speed_rad_s")
    _derivations: ClassVar[dict] = {}
    _modules: ClassVar[dict] = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if hasattr(cls, "coordinates"):
            c = cls.coordinates
            cls.state_names = (
                *c,
                *(f"{n}_rate" for n in c),
                "E_in_drive",
                "E_loss_damping",
                "E_port_shaft",
            )

    # -- to implement per design -------------------------------------------
    @staticmethod
    def bodies(rim, pivot, q, p):
        raise NotImplementedError

    @staticmethod
    def torque_forcelist(rim, q, tq):
        raise NotImplementedError

    # -- equations -----------------------------------------------------------------
    @classmethod
    def model(cls):
        """The sympy derivation (:class:`.derive.Derivation`), derived on first use: the
        blocks step the generated module (:meth:`compiled`), this is for inspection."""
        if cls not in RimPendulum._derivations:
            from .derive import derive

            RimPendulum._derivations[cls] = derive(
                cls.coordinates,
                tuple(cls.symbols),
                cls.torque_names,
                cls.bodies,
                cls.torque_forcelist,
            )
        return RimPendulum._derivations[cls]

    @classmethod
    def compiled(cls):
        """The generated module of the class (:mod:`.codegen`): ``model``, ``outputs``,
        ``advance``, ..."""
        if cls not in RimPendulum._modules:
            RimPendulum._modules[cls] = codegen.kernel_module(cls)
        return RimPendulum._modules[cls]

    @classmethod
    def kernel_for(cls) -> Kernel:
        module = cls.compiled()
        return Kernel(module.outputs, module.advance)

    def evaluate_model(self, q, qd, kinematics, torques=None, symbol_values=None):
        """(M, F, drive_power, kinetic) of a single (unbatched) pendulum at the coordinates,
        speeds, kinematics (theta, theta', theta'', a_x, a_y) and joint torques given."""
        values = self._symbol_values(float) if symbol_values is None else symbol_values
        torques = [0.0] * len(self.torque_names) if torques is None else torques
        n = len(self.coordinates)
        v = self.compiled().model(
            *map(float, q),
            *map(float, qd),
            *map(float, kinematics),
            *map(float, values),
            *map(float, torques),
        )
        return np.array(v[: n * n]).reshape(n, n), np.array(v[n * n : n * n + n]), v[-2], v[-1]

    # -- set-up ----------------------------------------------------------------------
    def validate_parameters(self):
        self.require_positive("max_substep_s", "gear_ratio", *self.positive_parameters)
        self.require_non_negative(*self.damping_parameters, "bearing_friction_radius_m")

    def derived_parameters(self) -> dict:
        """Values of symbols computed from the parameters (name -> value), fixed after
        initialisation."""
        return {}

    def kernel_parameters(self):
        derived = self.derived_parameters()
        return [
            *super().kernel_parameters(),
            *[derived[n] for n in _derived_names(type(self))],
        ]

    def kernel_initial_state(self):
        q0 = [self.params[f"{c}0_rad"] for c in self.coordinates]
        qd0 = [self.params[f"{c}_rate0_rad_s"] for c in self.coordinates]
        return [*q0, *qd0, 0.0, 0.0, 0.0]

    def _symbol_values(self, conv):
        sources = (self.params, self.derived_parameters(), self.inputs)
        return [conv(next(s[n] for s in sources if n in s)) for n in self.symbols.values()]

    def fastest_mode_rad_s(self, wheel_speed_rad_s: float) -> float:
        """The fastest small-oscillation frequency [rad/s] about the radial position (q = 0)
        with the rim turning at ``wheel_speed_rad_s`` and its axis pointing down: the square
        root of the largest eigenvalue of M^-1 K, K = -dF/dq by central differences, with the
        block's present inputs (the generator rotor's inertia on the shaft matters: it slows
        the double pendulum's elbow mode ~3x).  The centrifugal field stiffens every mode,
        ~ theta' sqrt(R / r) for a simple pendulum.  Kept per class and values of the
        model's symbols and the speed, by their bytes (a run's fixed cost: the model is
        evaluated 2n + 1 times)."""
        values = self._symbol_values(float)
        key = (type(self), np.array([*values, wheel_speed_rad_s], dtype=float).tobytes())
        found = _MODES.get(key)
        if found is None:
            found = self._fastest_mode(values, wheel_speed_rad_s)
            with _MODES_LOCK:  # runs in a Dask worker's threads too
                if len(_MODES) >= _MODES_KEPT:
                    _MODES.pop(next(iter(_MODES)), None)  # the oldest
                _MODES[key] = found
        return found

    def _fastest_mode(self, values: list[float], wheel_speed_rad_s: float) -> float:
        """:meth:`fastest_mode_rad_s` derived afresh, the symbols at ``values``."""
        n = len(self.coordinates)
        q0, qd, kinematics = (
            np.zeros(n),
            np.zeros(n),
            (-np.pi / 2, wheel_speed_rad_s, 0.0, 0.0, 0.0),
        )
        model = functools.partial(self.evaluate_model, symbol_values=values)
        mass, stiffness, dq = model(q0, qd, kinematics)[0], np.empty((n, n)), 1e-6
        for j in range(n):
            step = np.eye(n)[j] * dq
            stiffness[:, j] = -(
                model(q0 + step, qd, kinematics)[1] - model(q0 - step, qd, kinematics)[1]
            ) / (2 * dq)
        return float(np.sqrt(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(mass, stiffness))))))

    def step_check(self, statistics, macro_step_s: float) -> dict | None:
        """How finely the run resolved the fastest mode: the mode at the run's largest wheel
        speed (``statistics``: this block's recorded columns, :class:`cosim.recording.Recording`)
        against the RK4 sub-step.  None for a batch (each variant has its own)."""
        if self.batch_shape or "wheel_speed_rad_s" not in statistics.index:
            return None
        # NumPy on the two cells, read from the values (.at or a pandas row selection costs a
        # run's fixed time); nanmax, as pandas' max skips NaN
        row = statistics.to_numpy()[statistics.index.get_loc("wheel_speed_rad_s")]
        low, high = (row[statistics.columns.get_loc(c)] for c in ("min", "max"))
        speed = float(np.nanmax(np.abs([low, high])))
        period = 2 * np.pi / self.fastest_mode_rad_s(speed)
        sub_step = macro_step_s / max(
            1, int(np.ceil(macro_step_s / float(self.params["max_substep_s"]) - 1e-9))
        )
        return {
            "component": self.name,
            "what": f"fastest mode at {speed:.4g} rad/s wheel speed",
            "period_s": period,
            "integration_step_s": sub_step,
            "steps_per_period": period / sub_step,
            "remedy": f"--set {self.name}.max_substep_s={period / 20:.2g}",
        }

    def kinetic_energy(self):
        """Kinetic energy relative to the rim [J] (rotor included)."""
        return self.outputs()["E_stored_kinetic_J"]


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
