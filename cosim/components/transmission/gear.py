"""Gear train between the pendulum's transducer shaft and the generator.

The source's future work proposes "a gear train ... to increase the output rotation speed from
the pendulum" (thesis, "Future works").  A rigid gear of ratio n (output turns per input turn)
and efficiency eta, on the input side (port ``input``) a driving shaft, on the output side
(port ``output``) a driven one, the generator's.  SI units; speeds relative to the housing::

    w_out = n w_in                                                  [rad/s]
    tau_in = n tau_out / eta    if tau_out w_out >= 0 (input drives output)   [N m]
    tau_in = n tau_out eta      otherwise (the output drives the input back)
    d_in  = n^2 d_out / eta  (or x eta)   the interface Jacobian d(tau_in)/d(w_in)
    J_in  = J_gear,in + n^2 (J_gear,out + J_out)   inertia reflected to the input

``tau_out``, ``d_out``, ``J_out`` are the generator's shaft torque, its Jacobian and its rotor
inertia.  The loss is eta's share of the power that crosses the mesh, in whichever direction
it flows, so it is never negative: (1/eta - 1) P_out forward, (1 - eta) |P_out| backward.

Assumptions: a constant efficiency (no load-independent drag torque, no speed dependence;
the default 0.9 is an assumption, not a value of the source); rigid teeth, no backlash; the
gear's and rotor's inertia reflected as one inertia on the input shaft.  The driving pendulum
carries that inertia as a body turning with its joint (``shaft_inertia_kgm2``, pendulum/base.py):
so the rotor's rotation with the rim is counted once instead of n times, an error of
J_out (n^2 - n) theta'' in the joint torque (1.18e-7 kg m2 x 20 x 10 rad/s^2 ~ 2e-5 N m at
n = 5 in a hard WLTC acceleration, against the pendulum's m g r = 2e-3 N m); with n = 1 use the
pendulum's own ``gear_ratio`` for the exact form.

Ledger (inputs held over the step, as the generator holds its speed)::

    E_port_input  += tau_in w_in h        E_port_output -= tau_out w_out h
    E_loss_gear   += tau_in w_in h - tau_out w_out h                         [J]
"""

from __future__ import annotations

from numba import njit

from ...block import energy, inp, out, param
from ...kernel import Kernel, KernelBlock

RATIO, EFFICIENCY, J_IN, J_OUT = range(4)
W_IN, TAU_OUT, D_OUT, INERTIA_OUT = range(4)
E_IN, E_OUT, E_LOSS = range(3)


@njit(cache=True)
def _efficiency_factor(p, u):
    """1/eta when the input drives the output (tau_out w_out >= 0), eta when it is driven."""
    forward = u[TAU_OUT] * u[W_IN] * p[RATIO] >= 0.0
    return 1.0 / p[EFFICIENCY] if forward else p[EFFICIENCY]


@njit(cache=True)
def _outputs(p, x, u, y):
    n = p[RATIO]
    factor = _efficiency_factor(p, u)
    y[0] = n * u[TAU_OUT] * factor  # input_torque_Nm
    y[1] = n * n * u[D_OUT] * factor  # input_damping_Nms_per_rad
    y[2] = p[J_IN] + n * n * (p[J_OUT] + u[INERTIA_OUT])  # input_inertia_kgm2
    y[3] = n * u[W_IN]  # output_speed_rad_s
    y[4], y[5], y[6] = x[E_IN], x[E_OUT], x[E_LOSS]


@njit(cache=True)
def _advance(p, x, u, t, h):
    n = p[RATIO]
    p_in = n * u[TAU_OUT] * _efficiency_factor(p, u) * u[W_IN]  # [W]
    p_out = u[TAU_OUT] * n * u[W_IN]
    x[E_IN] += p_in * h
    x[E_OUT] -= p_out * h
    x[E_LOSS] += (p_in - p_out) * h


class GearTrain(KernelBlock):
    """Rigid gear train of ratio n and efficiency eta (see the module docstring)."""

    variables = (
        param("ratio", 5.0, "1", "gear ratio n: output (generator) turns per input turn"),
        param(
            "efficiency",
            0.9,
            "1",
            "mesh efficiency eta in either direction (an assumption: one small gear stage)",
        ),
        param("input_gear_inertia_kgm2", 0.0, "kg.m2", "gear inertia turning with the input"),
        param("output_gear_inertia_kgm2", 0.0, "kg.m2", "gear inertia turning with the output"),
        inp("input_speed_rad_s", "rad/s", "input shaft speed (the pendulum's shaft speed)"),
        inp("output_torque_Nm", "N.m", "torque the output shaft's load exerts against it"),
        inp("output_damping_Nms_per_rad", "N.m.s/rad", "d(output torque)/d(output speed)"),
        inp("output_inertia_kgm2", "kg.m2", "inertia turning with the output shaft (the rotor)"),
        out(
            "input_torque_Nm",
            "N.m",
            "torque the input shaft exerts against its drive",
            ("input_speed_rad_s", "output_torque_Nm"),
        ),
        out(
            "input_damping_Nms_per_rad",
            "N.m.s/rad",
            "d(input torque)/d(input speed) (interface Jacobian)",
            ("input_speed_rad_s", "output_torque_Nm", "output_damping_Nms_per_rad"),
        ),
        out(
            "input_inertia_kgm2",
            "kg.m2",
            "inertia reflected to the input shaft",
            ("output_inertia_kgm2",),
        ),
        out("output_speed_rad_s", "rad/s", "output shaft speed n w_in", ("input_speed_rad_s",)),
        energy("port", "input", "mechanical work received at the input shaft"),
        energy("port", "output", "mechanical work received at the output shaft (negative)"),
        energy("loss", "gear", "mesh loss (1 - eta share of the power through the mesh)"),
    )
    kernel = Kernel(_outputs, _advance)
    state_names = ("E_input", "E_output", "E_gear")

    def validate_parameters(self):
        self.require_positive("ratio", "efficiency")
        self.require_non_negative("input_gear_inertia_kgm2", "output_gear_inertia_kgm2")
        if not (self.params["efficiency"] <= 1.0).all():
            from ...errors import ConfigError

            raise ConfigError(
                f"{self.name}.efficiency must be in (0, 1], got {self.params['efficiency']}"
            )

    def kernel_initial_state(self):
        return [0.0, 0.0, 0.0]
