"""PI speed loop of the test bench's disk, designed with python-control.

Plant (thesis ch. 3.4: motor driven by a variable-speed drive, POM disk;
values EST, the thesis does not give them)::

    tau_d dtau/dt = u - tau          drive's torque response to its command u [N m]
    J dw/dt       = tau - b w        motor + disk, speed w [rad/s]
    dtheta/dt     = w                disk angle [rad]

so P(s) = w/u = 1 / ((J s + b)(tau_d s + 1)).  Controller on the speed error:
C(s) = Kp (1 + 1/(Ti s)) with Kp = J w_c and Ti = 4 / w_c, which puts the
open-loop crossover near w_c [rad/s] with the integral corner two octaves
below it.  :func:`design` returns the loop with its margins (control.margin)
and closed-loop bandwidth (control.bandwidth); :func:`discrete_loop` the
discrete-time closed loop the bench block steps: the controller by Tustin
and the plant by zero-order hold at the control period, from the speed
command to (theta, w, dw/dt).  The pendulum's reaction on the disk is
neglected (its inertia is ~1e-5 of the disk's).

Run ``python -m cosim.components.wheel.speed_loop`` for the design report.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

DISK_INERTIA_KGM2 = 0.09  # POM disk r = 0.25 m, 10 mm thick, plus the motor (EST)
FRICTION_NMS_PER_RAD = 0.01  # bearings and slip rings (EST)
DRIVE_LAG_S = 0.01  # drive's torque response (EST)
CROSSOVER_RAD_S = 20.0  # design crossover of the speed loop


@dataclass
class SpeedLoop:
    plant: control.StateSpace  # u -> (theta, w, dw/dt), states (theta, w, tau)
    controller: control.TransferFunction
    gain_margin: float  # [1] (inf: none)
    phase_margin_deg: float
    crossover_rad_s: float
    bandwidth_rad_s: float  # closed loop, -3 dB

    def report(self) -> str:
        return (
            f"PI speed loop: Kp = {self.controller.num[0][0][0]:.4g} N m s/rad, "
            f"Ki = {self.controller.num[0][0][1]:.4g} N m/rad\n"
            f"crossover {self.crossover_rad_s:.3g} rad/s, "
            f"phase margin {self.phase_margin_deg:.1f} deg, "
            f"gain margin {self.gain_margin:.3g}, "
            f"closed-loop bandwidth {self.bandwidth_rad_s:.3g} rad/s"
        )


def plant(inertia_kgm2, friction_Nms_per_rad, lag_s) -> control.StateSpace:
    a = [[0, 1, 0], [0, -friction_Nms_per_rad / inertia_kgm2, 1 / inertia_kgm2], [0, 0, -1 / lag_s]]
    c = [[1, 0, 0], [0, 1, 0], [0, -friction_Nms_per_rad / inertia_kgm2, 1 / inertia_kgm2]]
    return control.ss(a, [[0], [0], [1 / lag_s]], c, np.zeros((3, 1)))


def design(
    inertia_kgm2=DISK_INERTIA_KGM2,
    friction_Nms_per_rad=FRICTION_NMS_PER_RAD,
    lag_s=DRIVE_LAG_S,
    crossover_rad_s=CROSSOVER_RAD_S,
) -> SpeedLoop:
    p = plant(inertia_kgm2, friction_Nms_per_rad, lag_s)
    kp, ti = inertia_kgm2 * crossover_rad_s, 4 / crossover_rad_s
    pi = control.tf([kp, kp / ti], [1, 0])
    open_loop = pi * control.minreal(control.ss2tf(p[1, 0]), verbose=False)  # drop the angle's pole
    with np.errstate(invalid="ignore"):  # no phase crossover: the gain margin is infinite
        gm, pm, _, wcp = control.margin(open_loop)
    return SpeedLoop(
        p,
        pi,
        float(gm),
        float(pm),
        float(wcp),
        float(control.bandwidth(control.feedback(open_loop, 1))),
    )


def discrete_loop(loop: SpeedLoop, period_s: float) -> control.StateSpace:
    """Closed loop at the control period [s]: speed command [rad/s] -> (theta, w, dw/dt);
    states (theta, w, tau, controller)."""
    pd = control.c2d(loop.plant, period_s, "zoh")
    cd = control.ss(control.c2d(loop.controller, period_s, "tustin"))
    speed = pd.C[1:2, :]
    a = np.block([[pd.A - pd.B @ cd.D @ speed, pd.B @ cd.C], [-cd.B @ speed, cd.A]])
    b = np.vstack([pd.B @ cd.D, cd.B])
    c = np.hstack([pd.C, np.zeros((3, cd.A.shape[0]))])
    return control.ss(a, b, c, np.zeros((3, 1)), period_s)


if __name__ == "__main__":
    print(design().report())
