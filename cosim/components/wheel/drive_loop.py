"""Speed-tracking drive loop: a PI driver with anti-windup and a longitudinal vehicle model.

Vehicle (SI; Gillespie, "Fundamentals of Vehicle Dynamics", SAE 1992, ch. 2 and 4;
Guzzella & Sciarretta, "Vehicle Propulsion Systems", 3rd ed. 2013, ch. 2)::

    m dv/dt  = F - F_road(v)
    F_road   = m g sin(phi) + m g c_r cos(phi) + 1/2 rho c_d A v^2     (v > 0)
    tau dF/dt = u_sat - F                 powertrain / brake response lag
    u_sat    = min(max(u, -m a_brake), m a_drive)                      actuator limits

The vehicle does not roll backwards: at v = 0 a negative net force leaves it at
rest (brakes and static friction hold it); v is kept >= 0.

Driver: ``u = u_ff + K_p e + I`` with e = v_ref - v, a PI controller
C(s) = K_p (1 + 1/(T_i s)) and the feed-forward u_ff = m dv_ref/dt +
F_road(v_ref) (the driver knows the car; off with ``feedforward = False``).
Anti-windup by back-calculation (Astrom & Murray, "Feedback Systems", 2008,
sec. 10.4): dI/dt = K_i e + (u_sat - u)/T_t with tracking time T_t = T_i.

Design (:func:`design`): the plant linearised at ``design_speed_kmh``,
P(s) = 1/((tau s + 1)(m s + b)) with b = dF_road/dv = rho c_d A v_op;
T_i = ``integral_ratio`` / omega_c and K_p = ``1/|P(j w_c)(1 + 1/(j w_c T_i))|`` so
that the loop L = C P crosses 0 dB at omega_c.  python-control reports the
phase and gain margins of L and of its discrete-time version (controller and
ZOH-sampled plant at ``loop_step_s``) and the closed loop's -3 dB bandwidth;
the controller's discrete-time realisation (ZOH, ``control.c2d``) is what
:func:`simulate` steps.

Simulation: every ``loop_step_s`` the discrete controller computes u from the
sampled error; over the step u_sat is held, F follows its lag exactly
(F(s) = u_sat + (F_k - u_sat) exp(-s/tau)) and v is integrated with classical RK4.
Defaults: a compact car, estimated (EST) from typical C-segment data:
m = 1300 kg with driver, c_d = 0.30, A = 2.2 m2, c_r = 0.010, rho = 1.204 kg/m3
(20 degC, 1 atm), a_drive = 3 m/s2, a_brake = 8 m/s2, tau = 0.2 s.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...errors import ConfigError

if TYPE_CHECKING:  # imported where used: python-control (and the matplotlib it loads) cost a
    import control  # fresh process ~0.3 s, which a run whose drive loop is cached never pays

KMH = 1 / 3.6  # m/s per km/h


@dataclass(frozen=True)
class Vehicle:
    """Longitudinal model parameters (SI)."""

    mass_kg: float = 1300.0
    drag_coefficient: float = 0.30
    frontal_area_m2: float = 2.2
    rolling_resistance: float = 0.010
    air_density_kg_m3: float = 1.204
    road_grade_rad: float = 0.0
    gravity_m_s2: float = 9.81
    max_accel_m_s2: float = 3.0
    max_decel_m_s2: float = 8.0
    actuator_time_constant_s: float = 0.2

    def __post_init__(self):
        for name in (
            "mass_kg",
            "gravity_m_s2",
            "max_accel_m_s2",
            "max_decel_m_s2",
            "actuator_time_constant_s",
        ):
            _require(name, getattr(self, name) > 0, "> 0")
        for name in (
            "drag_coefficient",
            "frontal_area_m2",
            "rolling_resistance",
            "air_density_kg_m3",
        ):
            _require(name, getattr(self, name) >= 0, ">= 0")

    @property
    def drag_N_s2_m2(self) -> float:
        """Quadratic drag coefficient 1/2 rho c_d A [N s2/m2]."""
        return 0.5 * self.air_density_kg_m3 * self.drag_coefficient * self.frontal_area_m2

    def road_load_N(self, v_m_s):
        """F_road at forward speeds v > 0 [m/s] (scalar or array) [N]."""
        mg = self.mass_kg * self.gravity_m_s2
        return (
            mg * math.sin(self.road_grade_rad)
            + mg * self.rolling_resistance * math.cos(self.road_grade_rad)
            + self.drag_N_s2_m2 * np.square(v_m_s)
        )


@dataclass(frozen=True)
class DriverSpec:
    """Design targets of the PI driver."""

    crossover_rad_s: float = 1.0
    integral_ratio: float = 4.0  # T_i = integral_ratio / crossover
    design_speed_kmh: float = 50.0
    loop_step_s: float = 0.05
    feedforward: bool = True
    anti_windup: bool = True

    def __post_init__(self):
        for name in ("crossover_rad_s", "integral_ratio", "loop_step_s"):
            _require(name, getattr(self, name) > 0, "> 0")
        _require("design_speed_kmh", self.design_speed_kmh >= 0, ">= 0")
        _require(
            "loop_step_s", self.crossover_rad_s * self.loop_step_s < 0.5, "< 0.5 / crossover_rad_s"
        )


def _require(name, ok, what):
    if not ok:
        raise ConfigError(f"drive loop parameter {name} must be {what}")


@dataclass(frozen=True)
class DriveLoopDesign:
    """The designed loop: gains, transfer functions, discrete realisation, figures."""

    vehicle: Vehicle
    driver: DriverSpec
    kp_N_per_m_s: float
    ki_N_per_m: float
    plant: control.TransferFunction  # F command -> v, linearised [m/s per N]
    controller: control.TransferFunction  # e [m/s] -> u [N]
    controller_d: control.StateSpace  # its ZOH realisation at loop_step_s
    figures: dict

    @property
    def integral_time_s(self) -> float:
        return self.kp_N_per_m_s / self.ki_N_per_m


def design(vehicle: Vehicle = Vehicle(), driver: DriverSpec = DriverSpec()) -> DriveLoopDesign:
    """PI gains for the crossover target; margins, bandwidth and the discrete realisation."""
    import control

    m, tau = vehicle.mass_kg, vehicle.actuator_time_constant_s
    b = 2 * vehicle.drag_N_s2_m2 * driver.design_speed_kmh * KMH
    plant = control.tf([1.0], [tau * m, tau * b + m, b])
    wc, ti = driver.crossover_rad_s, driver.integral_ratio / driver.crossover_rad_s
    shape = control.tf([ti, 1.0], [ti, 0.0])
    kp = 1.0 / abs(complex(control.evalfr(shape * plant, 1j * wc)))
    controller = kp * shape
    controller_d = control.c2d(control.ss(controller), driver.loop_step_s, method="zoh")
    figures = _figures(
        controller * plant, controller_d * control.c2d(plant, driver.loop_step_s, method="zoh")
    )
    return DriveLoopDesign(
        vehicle,
        driver,
        kp,
        kp / ti,
        plant,
        controller,
        controller_d,
        {
            **figures,
            "kp_N_per_m_s": kp,
            "ki_N_per_m": kp / ti,
            "integral_time_s": ti,
            "loop_step_s": driver.loop_step_s,
            "design_speed_kmh": driver.design_speed_kmh,
        },
    )


def _figures(loop, loop_d) -> dict:
    import control

    gm, pm, _, _, wgc, _ = control.stability_margins(loop)
    with warnings.catch_warnings():  # python-control falls back to frequency data for sampled loops
        warnings.simplefilter("ignore")
        gm_d, pm_d, _, wpc_d, wgc_d, _ = control.stability_margins(loop_d)
    bandwidth = float(control.bandwidth(control.feedback(loop, 1)))
    return {
        "crossover_rad_s": float(wgc),
        "phase_margin_deg": float(pm),
        "gain_margin_db": _db(gm),
        "bandwidth_rad_s": bandwidth,
        "bandwidth_hz": bandwidth / (2 * math.pi),
        "discrete_crossover_rad_s": float(wgc_d),
        "discrete_phase_margin_deg": float(pm_d),
        "discrete_gain_margin_db": _db(gm_d),
        "discrete_phase_crossover_rad_s": float(wpc_d),
    }


def _db(gain_margin) -> float | None:
    """Gain margin in dB; None when infinite (the phase never reaches -180 deg)."""
    return None if not np.isfinite(gain_margin) else 20 * math.log10(float(gain_margin))


@dataclass
class DriveResponse:
    """The loop's response on the uniform grid t_k = k * loop_step_s (SI)."""

    time_s: np.ndarray
    speed_m_s: np.ndarray
    accel_m_s2: np.ndarray
    force_N: np.ndarray
    reference_m_s: np.ndarray

    def tracking_rms_m_s(self) -> float:
        error = self.speed_m_s - self.reference_m_s
        return float(
            np.sqrt(np.trapezoid(error * error, self.time_s) / (self.time_s[-1] - self.time_s[0]))
        )


def reference_on_grid(time_s, speed_m_s, step_s):
    """The linear interpolation of a profile and its slope at t_k = k * step_s up to its end."""
    time_s, speed_m_s = np.asarray(time_s, float), np.asarray(speed_m_s, float)
    grid = (
        np.arange(int(math.floor((time_s[-1] - time_s[0]) / step_s + 1e-9)) + 1) * step_s
        + time_s[0]
    )
    slope = np.diff(speed_m_s) / np.diff(time_s)
    segment = np.clip(np.searchsorted(time_s, grid, side="right") - 1, 0, len(slope) - 1)
    return grid, np.interp(grid, time_s, speed_m_s), slope[segment]


def simulate(loop: DriveLoopDesign, time_s, speed_m_s) -> DriveResponse:
    """Drive the vehicle along the speed profile (time_s, speed_m_s) with the designed loop."""
    veh, drv, h = loop.vehicle, loop.driver, loop.driver.loop_step_s
    grid, v_ref, a_ref = reference_on_grid(time_s, speed_m_s, h)
    (ad,), (bd,), (cd,), (dd,) = (
        loop.controller_d.A[0],
        loop.controller_d.B[0],
        loop.controller_d.C[0],
        loop.controller_d.D[0],
    )
    aw_gain = h / (loop.integral_time_s * cd) if drv.anti_windup else 0.0
    f_max, f_min = veh.mass_kg * veh.max_accel_m_s2, -veh.mass_kg * veh.max_decel_m_s2
    feedforward = (
        veh.mass_kg * a_ref + veh.road_load_N(v_ref) if drv.feedforward else np.zeros_like(v_ref)
    )
    accel = _accel_function(veh)
    decay = math.exp(-h / veh.actuator_time_constant_s)
    n = len(grid)
    out_v, out_a, out_f = np.empty(n), np.empty(n), np.empty(n)
    v = float(v_ref[0])
    force, z = (float(veh.road_load_N(v)) if v > 0 else 0.0), 0.0
    for k, (ref, ff) in enumerate(zip(v_ref.tolist(), feedforward.tolist())):
        out_v[k], out_f[k], out_a[k] = v, force, accel(v, force)
        e = ref - v
        u = cd * z + dd * e + ff
        u_sat = min(max(u, f_min), f_max)
        z = ad * z + bd * e + aw_gain * (u_sat - u)
        v = _rk4_step(accel, v, force, u_sat, h, veh.actuator_time_constant_s)
        force = u_sat + (force - u_sat) * decay
    return DriveResponse(grid, out_v, out_a, out_f, v_ref)


def _accel_function(veh: Vehicle):
    m, drag = veh.mass_kg, veh.drag_N_s2_m2
    mg = m * veh.gravity_m_s2
    grade, rolling = (
        mg * math.sin(veh.road_grade_rad),
        mg * veh.rolling_resistance * math.cos(veh.road_grade_rad),
    )

    def accel(v, force):
        if v <= 0.0:  # at rest: moves only if the force overcomes grade and rolling resistance
            return max((force - grade - rolling) / m, 0.0)
        return (force - grade - rolling - drag * v * v) / m

    return accel


def _rk4_step(accel, v, force, u_sat, h, tau):
    """v after h [s] with F(s) = u_sat + (force - u_sat) exp(-s/tau); v kept >= 0."""
    lag = force - u_sat
    f_mid, f_end = u_sat + lag * math.exp(-h / (2 * tau)), u_sat + lag * math.exp(-h / tau)
    k1 = accel(v, force)
    k2 = accel(max(v + h / 2 * k1, 0.0), f_mid)
    k3 = accel(max(v + h / 2 * k2, 0.0), f_mid)
    k4 = accel(max(v + h * k3, 0.0), f_end)
    return max(v + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), 0.0)
