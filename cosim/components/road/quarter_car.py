"""A rough road felt at the hub: an ISO 8608 profile under a quarter car whose tyre can leave it.

The block takes the hub's speed and acceleration along the road from the wheel drive
("wheel -> road") and gives the pendulum its vertical acceleration ("road -> pendulum"),
in place of the drive's (zero for every road drive: the rim's rotation and the
acceleration along the road go straight from the wheel to the pendulum, connected by
name): that of the unsprung mass of a quarter car rolling over a road profile of ISO 8608
class ``road_class`` (:mod:`.iso8608`; ``"smooth"``: none).

Quarter car (SI; z up from the static equilibrium, so gravity drops out of the springs;
F_s = (m_s + m_u) g the static tyre load)::

    m_s z_s'' = k_s (z_u - z_s) + c_s (z_u' - z_s')                       body
    m_u z_u'' = -k_s (z_u - z_s) - c_s (z_u' - z_s') + F_t - F_s           hub
    F_t = max(k_t delta + c_t delta', 0) while in contact (delta > 0), 0 airborne   tyre [N]
    delta = F_s / k_t + z_r - z_u                                           deflection [m]

The tyre is a Kelvin-Voigt spring and damper (the ride models' tyre; the IRI quarter car
below has c_t = 0) in unilateral contact: it is on the road while its deflection delta is
positive, and its force is clipped at zero, so it pushes and never pulls (where the damper
would pull, in the last instants before lift-off, the tread is taken to relax freely and
the spring's energy is dissipated).  Each sub-step is integrated by classical RK4 in the
mode it starts in; when delta changes sign at its end, the crossing is located by Illinois
regula falsi on the RK4 step's length, the mode switches there and the rest of the
sub-step runs in the other mode, so lift-off and touch-down fall inside the step at the
integrator's accuracy (the force jumps by c_t delta' at touch-down).  The block reports
the time spent airborne and the number of lift-offs (outputs and the
``road_airborne_time_s``, ``road_lift_offs`` metrics); ``tyre_load_ratio`` = F_t / F_s - 1
stops at -1, the airborne wheel.  Unilateral contact and the clipped damper are a model,
not validated here against a measured tyre: tests/components/road/test_road.py checks the
located events against an independent event-located integration of the same equations.

The contact patch envelops waves shorter than itself: the road seen by the tyre is the
profile z_p averaged over the contact length l_c (the fixed-footprint tyre of Captain,
Boghani & Wormley 1979, Vehicle System Dynamics 8(1), 1-32; l_c = 0: a point follower)::

    z_r(d) = (Z(d + l_c / 2) - Z(d - l_c / 2)) / l_c,    Z(d) = integral_0^d z_p
    z_r'   = v (z_p(d + l_c / 2) - z_p(d - l_c / 2)) / l_c

Z is exact for the linearly interpolated profile (a cumulative table), so z_r is C1 and
the tyre damper's force continuous along the road.  In spatial frequency the average is
the filter sinc(n l_c) = sin(pi n l_c) / (pi n l_c).  Linearised (always in contact), the
hub acceleration over the profile is, at s = j 2 pi f and n = f / v,

    H(s) = s^2 (k_t + c_t s)(m_s s^2 + c_s s + k_s) sinc(n l_c)
           / [(m_s s^2 + c_s s + k_s)(m_u s^2 + (c_s + c_t) s + k_s + k_t) - (c_s s + k_s)^2]

and at a steady speed v the road's temporal PSD is S_z(f) = G_d(f / v) / v
(:func:`.iso8608.temporal_psd_m2_per_hz`: for ISO 8608's n^-2 line, G_d(n0) n0^2 v / f^2,
so the road's vertical speed is white with a level proportional to v), and the hub
acceleration's PSD is |H(f)|^2 S_z(f) (tests/components/road/test_road.py checks the
simulation against it).

Energy (the car is outside the harvester's ledger: the pendulum's ``E_in_drive_J`` counts
the hub's work on it; the car's own balance is kept in the kernel and reported)::

    road_work_J       = integral F_t z_r' dt
    suspension_loss_J = integral c_s (z_u' - z_s')^2 dt
    tyre_loss_J       = integral (F_t - k_t delta) delta' dt (in contact; c_t delta'^2 unclipped)
    car_energy_J      = 1/2 m_s z_s'^2 + 1/2 m_u z_u'^2 + 1/2 k_s (z_s - z_u)^2 + F_s z_u
                        + 1/2 k_t max(delta, 0)^2 - 1/2 k_t (F_s / k_t)^2

with road_work_J = car_energy_J + suspension_loss_J + tyre_loss_J to the RK4's error.

The road is a periodic profile of length ``road_length_m`` sampled every
``sample_spacing_m`` (seeded: ``seed``), interpolated linearly; the car reaches
distance d(t) = integral of the wheel's hub speed.  Over a macro step the hub's
speed and acceleration along the road are held from its start (constant
acceleration, as the pendulum extrapolates the wheel; under ``[coupling] input_order`` >= 1
they are the wheel's at the step's start, as the pendulum's rim then is, held the wheel's at
t + h for both: the road must keep its phase with the rim's turn, or the harvest of
``road_transient_c.toml`` at 1 ms is +0.87 % instead of -0.054 %), and the quarter car is
integrated on ``ceil(h / max_substep_s)`` sub-steps with the road at each stage's
distance.

The hub acceleration the block outputs, ``hub_accel_y_m_s2``, is its mean over the macro
step just taken, (z_u'(t + h) - z_u'(t)) / h: the impulse per unit mass the hub gave over
the step, which the pendulum holds over that same step (the road steps before it), so the
pendulum receives the hub's velocity change exactly, whatever the road's content above the
step's Nyquist frequency.  An end-of-step sample z_u''(t + h) of this broadband signal
(the road's vertical speed is white up to the contact patch's cut-off) made the harvest
first order in the step with a large constant: on ``road_transient_c.toml`` +0.31, +0.19,
+0.10 % at 1, 0.5, 0.25 ms against Richardson's extrapolation of 0.25 and 0.125 ms, and
-0.20, -0.069, -0.026 % with the mean (the two extrapolations agree to 3e-5).  In frequency
the mean is sinc(f h) exp(-j pi f h) times the sample at t + h (for h = 1 ms: 3 mrad of
phase at 1 Hz, -0.26 % of amplitude at 40 Hz).

With it the block outputs ``hub_accel_y_slope_m_s3``, the slope b of the least-squares line
through z_u'' over the same step, by parts from the hub's speeds and displacement::

    b = 12 / h^3 integral z_u''(t') (t' - t - h / 2) dt'
      = 12 / h^3 ((z_u'(t) + z_u'(t + h)) h / 2 - (z_u(t + h) - z_u(t)))

and the pendulum integrates the line a + b (t' - t - h / 2) over its sub-steps: the line
gives the hub's displacement over the step exactly too, and takes the held mean's leading
error, the sinc^2(f h) at the pendulum's 14-28 Hz, out of the harvest: on
``road_transient_c.toml`` -0.76, -0.20, -0.069, -0.026 % at 2, 1, 0.5, 0.25 ms with the mean
held, -0.28, -0.057, -0.031, -0.013 % with the line (against Richardson's extrapolation of
0.25 and 0.125 ms).  In frequency the slope is 6 j (sin x - x cos x) / (x^2 h) exp(-j x) times
the sample at t + h, x = pi f h (j 2 pi f exp(-j x) as x -> 0).

Default car: the International Roughness Index's reference quarter car, the "Golden
Car" (Sayers, Gillespie & Paterson 1986, World Bank Technical Paper 46; ASTM E1926):
k_s / m_s = 63.3 1/s^2, c_s / m_s = 6.0 1/s, k_t / m_s = 653 1/s^2, m_u / m_s = 0.15
(body 1.27 Hz, wheel hop 11 Hz), scaled by a compact car's m_s = 290 kg per wheel (EST:
1330 kg in all).  The Golden Car has no tyre damping and a point contact; c_t = 200 N s/m
(3.5 % of critical on the tyre spring) and l_c = 0.15 m (below the 0.21 m chord
2 sqrt(2 R delta_s) of the static deflection of a 0.317 m tyre) are estimates (EST).

Kernel layout (:mod:`cosim.kernel`): ``p`` = the declared parameters, then the road
table (:func:`road_table`: the number of samples, the profile, its cumulative integral
at the samples and over a period); ``x`` = (z_s, z_s', z_u, z_u', d, airborne, airborne
time, lift-offs, road work, suspension loss, tyre loss).  The profile is synthesised in
Python at set-up (cached per class, seed, length, spacing and band); a batch shares one road.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from ...block import Capability, inp, out, param
from ...errors import ConfigError
from ...kernel import Kernel, KernelBlock
from ...provenance import est, sec
from ..stepping import illinois
from . import iso8608

(
    SPRUNG_MASS,
    UNSPRUNG_MASS,
    SUSPENSION_STIFFNESS,
    SUSPENSION_DAMPING,
    TYRE_STIFFNESS,
    TYRE_DAMPING,
    GRAVITY,
    CONTACT_LENGTH,
    SEED,
    SPACING,
    LENGTH,
    BAND_MIN,
    BAND_MAX,
    MAX_SUBSTEP,
) = range(14)
SAMPLES = MAX_SUBSTEP + 1
PROFILE = SAMPLES + 1  # n elevations [m], then n cumulative integrals [m2], then a period's
N_CAR = 4  # (z_s, z_s', z_u, z_u')
(
    DISTANCE,
    AIRBORNE,
    AIRBORNE_TIME,
    LIFT_OFFS,
    ROAD_WORK,
    SUSPENSION_LOSS,
    TYRE_LOSS,
    MEAN_ACCEL,
    ACCEL_SLOPE,
) = range(N_CAR, N_CAR + 9)
HUB_SPEED_X, HUB_ACCEL_X = range(2)  # inputs, in declaration order
MAX_EVENTS = 8  # mode switches located in one sub-step (more: the rest runs in the last mode)
MAX_LOCATE = 60  # Illinois iterations a crossing
LOCATE_TOL = 1e-12  # of the sub-step, the crossing's time


@njit(cache=True)
def _segment(p, distance):
    """(index, fraction) of ``distance`` [m] on the periodic sample grid, and the periods."""
    n = int(p[SAMPLES])
    position = distance / p[SPACING]
    k = math.floor(position)
    return int(k) % n, position - k, math.floor(k / n)


@njit(cache=True)
def profile_at(p, distance):
    """The profile z_p [m] at ``distance`` [m] (periodic, linear between samples)."""
    n = int(p[SAMPLES])
    i, frac, _ = _segment(p, distance)
    z0 = p[PROFILE + i]
    return z0 + frac * (p[PROFILE + (i + 1) % n] - z0)


@njit(cache=True)
def _integral(p, distance):
    """Z(d) = integral_0^d z_p [m2] of the interpolated profile (exact: it is quadratic on a
    segment)."""
    n = int(p[SAMPLES])
    i, frac, periods = _segment(p, distance)
    z0, z1 = p[PROFILE + i], p[PROFILE + (i + 1) % n]
    inside = p[SPACING] * frac * (z0 + 0.5 * frac * (z1 - z0))
    return periods * p[PROFILE + 2 * n] + p[PROFILE + n + i] + inside


@njit(cache=True)
def road_under_tyre(p, distance, speed):
    """(z_r [m], z_r' [m/s]): the profile averaged over the contact length at ``distance``
    [m], and its rate at ``speed`` [m/s] along the road (module docstring)."""
    half = 0.5 * p[CONTACT_LENGTH]
    if half > 0.0:
        front, rear = distance + half, distance - half
        z = (_integral(p, front) - _integral(p, rear)) / p[CONTACT_LENGTH]
        slope = (profile_at(p, front) - profile_at(p, rear)) / p[CONTACT_LENGTH]
        return z, slope * speed
    n = int(p[SAMPLES])
    i, frac, _ = _segment(p, distance)
    z0, z1 = p[PROFILE + i], p[PROFILE + (i + 1) % n]
    return z0 + frac * (z1 - z0), (z1 - z0) / p[SPACING] * speed


@njit(cache=True)
def _tyre_force(p, z2, z3, road, road_rate, airborne):
    """Tyre force beyond the static load, F_t - F_s [N]: F_t = max(k_t delta + c_t delta', 0)
    in contact (it pushes, never pulls), 0 while airborne."""
    static = (p[SPRUNG_MASS] + p[UNSPRUNG_MASS]) * p[GRAVITY]
    if airborne:
        return -static
    spring = static + p[TYRE_STIFFNESS] * (road - z2)
    return max(spring + p[TYRE_DAMPING] * (road_rate - z3), 0.0) - static


@njit(cache=True)
def _contact_gap(p, z2, road):
    """g = k_t delta [N], the tyre spring's force: the tyre touches the road while g > 0."""
    static = (p[SPRUNG_MASS] + p[UNSPRUNG_MASS]) * p[GRAVITY]
    return static + p[TYRE_STIFFNESS] * (road - z2)


@njit(cache=True)
def _rates(p, z0, z1, z2, z3, road, road_rate, airborne):
    """d/dt of (z_s, z_s', z_u, z_u', road work, suspension loss, tyre loss)."""
    suspension = p[SUSPENSION_STIFFNESS] * (z2 - z0) + p[SUSPENSION_DAMPING] * (z3 - z1)
    tyre = _tyre_force(p, z2, z3, road, road_rate, airborne)
    static = (p[SPRUNG_MASS] + p[UNSPRUNG_MASS]) * p[GRAVITY]
    # the tyre's loss is F_t delta' less its spring's power k_t delta delta': c_t delta'^2
    # while the force is positive, the spring's released energy while it is clipped at zero
    tyre_loss = 0.0
    if not airborne:
        tyre_loss = ((static + tyre) - _contact_gap(p, z2, road)) * (road_rate - z3)
    return (
        z1,
        suspension / p[SPRUNG_MASS],
        z3,
        (tyre - suspension) / p[UNSPRUNG_MASS],
        (static + tyre) * road_rate,
        p[SUSPENSION_DAMPING] * (z3 - z1) ** 2,
        tyre_loss,
    )


@njit(cache=True)
def _road(p, d0, v, a, s):
    """(z_r, z_r') at time s [s] into the macro step (held speed v, acceleration a)."""
    return road_under_tyre(p, d0 + s * (v + 0.5 * a * s), v + a * s)


@njit(cache=True)
def _rk4(p, z, d0, v, a, s, dt, airborne):
    """One RK4 step of length dt from z (7 entries, see :func:`_rates`) at s into the step."""
    r0, q0 = _road(p, d0, v, a, s)
    rm, qm = _road(p, d0, v, a, s + 0.5 * dt)
    r1, q1 = _road(p, d0, v, a, s + dt)
    k1 = _rates(p, z[0], z[1], z[2], z[3], r0, q0, airborne)
    k2 = _rates(
        p,
        z[0] + 0.5 * dt * k1[0],
        z[1] + 0.5 * dt * k1[1],
        z[2] + 0.5 * dt * k1[2],
        z[3] + 0.5 * dt * k1[3],
        rm,
        qm,
        airborne,
    )
    k3 = _rates(
        p,
        z[0] + 0.5 * dt * k2[0],
        z[1] + 0.5 * dt * k2[1],
        z[2] + 0.5 * dt * k2[2],
        z[3] + 0.5 * dt * k2[3],
        rm,
        qm,
        airborne,
    )
    k4 = _rates(
        p,
        z[0] + dt * k3[0],
        z[1] + dt * k3[1],
        z[2] + dt * k3[2],
        z[3] + dt * k3[3],
        r1,
        q1,
        airborne,
    )
    w = dt / 6.0
    return (
        z[0] + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        z[1] + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        z[2] + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        z[3] + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        z[4] + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        z[5] + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
        z[6] + w * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
    )


@njit(cache=True)
def _gap_after(p, z, d0, v, a, s, dt, airborne):
    """(g at the end of an RK4 step of length dt, the state there)."""
    end = _rk4(p, z, d0, v, a, s, dt, airborne)
    road, _ = _road(p, d0, v, a, s + dt)
    return _contact_gap(p, end[2], road), end


@njit(cache=True)
def _switches(gap, airborne):
    """Whether g says the tyre is in the other mode than ``airborne``."""
    return gap > 0.0 if airborne else gap <= 0.0


@njit(cache=True)
def _step_with_road(p, y, dt, d0, v, a, s, airborne):
    """An RK4 step of length dt from y = (7 states, the road's elevation there), the road's
    elevation at its end appended: the contact gap, the locator's event, moves with the road."""
    end = _rk4(p, y[:7], d0, v, a, s, dt, airborne)
    road, _ = _road(p, d0, v, a, s + dt)
    return end + (road,)


@njit(cache=True)
def _in_mode(p, y, airborne):
    """> 0 while the tyre stays in its mode, <= 0 once it has switched [N]: g in contact, -g
    airborne, where g = 0 still counts as airborne (the tyre touches the road while g > 0), so
    it is given the smallest positive value instead of -0: as small as 0 in the regula falsi
    (its products with the step's length underflow to 0), on the airborne side."""
    g = _contact_gap(p, y[2], y[7])
    if not airborne:
        return g
    return -g if g != 0.0 else 5e-324


_locate_switch = illinois(_step_with_road, _in_mode, MAX_LOCATE, f"{__name__}.switch")


@njit(cache=True)
def _sub_step(p, x, d0, v, a, s, dt):
    """Advance x over [s, s + dt] into the macro step, switching the tyre's mode where g
    crosses zero."""
    z = (x[0], x[1], x[2], x[3], x[ROAD_WORK], x[SUSPENSION_LOSS], x[TYRE_LOSS])
    airborne = x[AIRBORNE] != 0.0
    remaining = dt
    for _ in range(MAX_EVENTS):
        gap, end = _gap_after(p, z, d0, v, a, s, remaining, airborne)
        if not _switches(gap, airborne):
            break
        road, _ = _road(p, d0, v, a, s)
        length, located = _locate_switch(
            p,
            z + (road,),
            remaining,
            (d0, v, a, s, airborne),
            (airborne,),
            -1.0,
            LOCATE_TOL * remaining,
        )
        end = located[:7]
        if airborne:
            x[AIRBORNE_TIME] += length
        else:
            x[LIFT_OFFS] += 1.0
        z, s, remaining, airborne = end, s + length, remaining - length, not airborne
    else:
        end = _rk4(p, z, d0, v, a, s, remaining, airborne)
    if airborne:
        x[AIRBORNE_TIME] += remaining
    x[0], x[1], x[2], x[3] = end[0], end[1], end[2], end[3]
    x[ROAD_WORK], x[SUSPENSION_LOSS], x[TYRE_LOSS] = end[4], end[5], end[6]
    x[AIRBORNE] = 1.0 if airborne else 0.0


@njit(cache=True)
def _outputs(p, x, u, y):
    road, rate = road_under_tyre(p, x[DISTANCE], u[HUB_SPEED_X])
    airborne = x[AIRBORNE] != 0.0
    k = _rates(p, x[0], x[1], x[2], x[3], road, rate, airborne)
    static = (p[SPRUNG_MASS] + p[UNSPRUNG_MASS]) * p[GRAVITY]
    tyre = _tyre_force(p, x[2], x[3], road, rate, airborne)
    deflection = static / p[TYRE_STIFFNESS] + road - x[2]
    y[0] = x[MEAN_ACCEL]  # hub_accel_y_m_s2
    y[1] = x[3]  # hub_velocity_y_m_s
    y[2] = k[1]  # body_accel_m_s2
    y[3] = x[2] - x[0]  # suspension_travel_m
    y[4] = road - x[2]  # tyre_deflection_m
    y[5] = tyre / static  # tyre_load_ratio
    y[6] = 0.0 if airborne else 1.0  # tyre_in_contact
    y[7] = x[AIRBORNE_TIME]  # airborne_time_s
    y[8] = x[LIFT_OFFS]  # lift_offs
    y[9] = road  # road_elevation_m
    y[10] = x[DISTANCE]  # road_distance_m
    y[11] = x[ROAD_WORK]  # road_work_J
    y[12] = x[SUSPENSION_LOSS]  # suspension_loss_J
    y[13] = x[TYRE_LOSS]  # tyre_loss_J
    y[14] = (  # car_energy_J
        0.5 * p[SPRUNG_MASS] * x[1] ** 2
        + 0.5 * p[UNSPRUNG_MASS] * x[3] ** 2
        + 0.5 * p[SUSPENSION_STIFFNESS] * (x[0] - x[2]) ** 2
        + static * x[2]
        + 0.5 * p[TYRE_STIFFNESS] * (max(deflection, 0.0) ** 2 - (static / p[TYRE_STIFFNESS]) ** 2)
    )
    y[15] = x[ACCEL_SLOPE]  # hub_accel_y_slope_m_s3


@njit(cache=True)
def _advance(p, x, u, t, h):
    v, a, d0 = u[HUB_SPEED_X], u[HUB_ACCEL_X], x[DISTANCE]
    n = max(1, math.ceil(h / p[MAX_SUBSTEP] - 1e-9))
    hs = h / n
    hub, hub_speed = x[2], x[3]
    for i in range(n):
        _sub_step(p, x, d0, v, a, i * hs, hs)
    x[DISTANCE] = d0 + h * (v + 0.5 * a * h)
    x[MEAN_ACCEL] = (x[3] - hub_speed) / h  # the impulse per unit mass (module docstring)
    # the least-squares slope, 12 / h^3 integral z_u'' (s - h / 2) ds, by parts from the
    # hub's speeds and displacement: the mean and slope give its displacement exactly too
    x[ACCEL_SLOPE] = 12.0 / h**3 * (0.5 * h * (hub_speed + x[3]) - (x[2] - hub))


def road_table(profile_m: np.ndarray, spacing_m: float) -> np.ndarray:
    """The kernel's road: [n, the n elevations [m], their cumulative integrals Z(x_j) [m2]
    (trapezoids: exact for the linear interpolant), Z over one period]."""
    z = np.asarray(profile_m, dtype=float)
    segments = 0.5 * spacing_m * (z + np.roll(z, -1))
    cumulative = np.concatenate([[0.0], np.cumsum(segments)])
    return np.concatenate([[float(len(z))], z, cumulative])


def state_space(
    sprung_mass_kg: float,
    unsprung_mass_kg: float,
    suspension_stiffness_N_m: float,
    suspension_damping_Ns_m: float,
    tyre_stiffness_N_m: float,
    tyre_damping_Ns_m: float = 0.0,
    gravity_m_s2: float = 9.81,
):
    """The quarter car linearised (always in contact, the road under the tyre given) as a
    python-control StateSpace: inputs (z_r [m], z_r' [m/s]), state (z_s, z_s', z_u, z_u'),
    outputs (hub acceleration [m/s2], hub vertical speed [m/s], body acceleration [m/s2],
    suspension travel [m], tyre deflection [m], dynamic / static tyre load [1])."""
    import control

    ms, mu = sprung_mass_kg, unsprung_mass_kg
    ks, cs = suspension_stiffness_N_m, suspension_damping_Ns_m
    kt, ct = tyre_stiffness_N_m, tyre_damping_Ns_m
    body = [-ks / ms, -cs / ms, ks / ms, cs / ms]
    hub = [ks / mu, cs / mu, -(ks + kt) / mu, -(cs + ct) / mu]
    a = np.array([[0, 1, 0, 0], body, [0, 0, 0, 1], hub], dtype=float)
    b = np.array([[0, 0], [0, 0], [0, 0], [kt / mu, ct / mu]], dtype=float)
    static_load = (ms + mu) * gravity_m_s2
    load = [0, 0, -kt / static_load, -ct / static_load]
    c = np.array([hub, [0, 0, 0, 1], body, [-1, 0, 1, 0], [0, 0, -1, 0], load], dtype=float)
    d = np.array(
        [[kt / mu, ct / mu], [0, 0], [0, 0], [0, 0], [1, 0], [kt / static_load, ct / static_load]],
        dtype=float,
    )
    return control.ss(a, b, c, d)


def hub_accel_response(f_hz, speed_m_s: float, block: QuarterCarRoad) -> np.ndarray:
    """The linearised hub acceleration over the profile z_p, H(j 2 pi f) [1/s2] at a steady
    ``speed_m_s`` (module docstring: the car's, with the tyre damper fed z_r' = s z_r, times
    the contact patch's sinc(n l_c), n = f / v)."""
    f = np.asarray(f_hz, dtype=float)
    s = 2j * np.pi * f
    response = block.model()(s)  # (outputs, inputs, frequencies)
    car = response[0, 0] + s * response[0, 1]
    return car * np.sinc(f / speed_m_s * block.single_value("contact_length_m"))


@functools.lru_cache(maxsize=8)
def _profile(road_class, seed, spacing, length, band_min, band_max) -> np.ndarray:
    samples = round(length / spacing)
    table = iso8608.profile(road_class, samples, spacing, (band_min, band_max), seed)
    table.flags.writeable = False  # shared by every block on this road
    return table


GOLDEN_CAR = sec(
    "IRI Golden Car (Sayers, Gillespie & Paterson 1986, World Bank Technical Paper 46; "
    "ASTM E1926) scaled by m_s = 290 kg"
)
CAR = "compact car, a quarter of 1330 kg per wheel"


class QuarterCarRoad(KernelBlock):
    """The hub's vertical acceleration on a rough road (ISO 8608 profile, quarter car with a
    tyre that can leave the road)."""

    capabilities = KernelBlock.capabilities | {Capability.STEP_CHECK}
    # the hub's motion along the road as a Taylor polynomial from the step's start, as the
    # pendulum takes the rim's: under a polynomial coupling the wheel's outputs at t, so that
    # the road under the tyre keeps its phase with the rim's turn
    input_derivatives = {"hub_velocity_x_m_s": ("hub_accel_x_m_s2",), "hub_accel_x_m_s2": ()}

    variables = (
        param("sprung_mass_kg", 290.0, "kg", "body mass per wheel m_s", source=est(250, 400, CAR)),
        param(
            "unsprung_mass_kg",
            43.5,
            "kg",
            "wheel, hub, brake m_u (Golden Car: 0.15 m_s)",
            source=GOLDEN_CAR,
        ),
        param(
            "suspension_stiffness_N_m",
            18357.0,
            "N/m",
            "suspension spring k_s (Golden Car: 63.3 m_s 1/s2; body 1.27 Hz)",
            source=GOLDEN_CAR,
        ),
        param(
            "suspension_damping_Ns_m",
            1740.0,
            "N.s/m",
            "suspension damper c_s (Golden Car: 6.0 m_s 1/s)",
            source=GOLDEN_CAR,
        ),
        param(
            "tyre_stiffness_N_m",
            189370.0,
            "N/m",
            "tyre radial stiffness k_t (Golden Car: 653 m_s 1/s2; wheel hop 11 Hz)",
            source=GOLDEN_CAR,
        ),
        param(
            "tyre_damping_Ns_m",
            200.0,
            "N.s/m",
            "tyre radial damping c_t (3.5 % of critical on the tyre spring)",
            source=est(0, 500, "passenger tyre, a few % of critical; not in the Golden Car"),
        ),
        param("gravity_m_s2", 9.81, "m/s2", "gravitational acceleration g (static tyre load)"),
        param(
            "contact_length_m",
            0.15,
            "m",
            "contact patch length l_c the road is averaged over (0: point follower)",
            source=est(
                0.10, 0.21, "below the chord 2 sqrt(2 R delta_s) = 0.21 m of a 0.317 m tyre"
            ),
        ),
        param("seed", 0.0, "1", "seed of the profile's random phases"),
        param("sample_spacing_m", 0.05, "m", "spacing of the profile's samples"),
        param("road_length_m", 3276.8, "m", "length of the periodic profile (then repeated)"),
        param(
            "min_wavenumber_cycles_per_m",
            0.011,
            "cycles/m",
            "lowest spatial frequency of the profile (ISO 8608 band)",
            source=sec("ISO 8608:2016, classification band 0.011 - 2.83 cycles/m"),
        ),
        param(
            "max_wavenumber_cycles_per_m",
            2.83,
            "cycles/m",
            "highest spatial frequency of the profile (ISO 8608 band)",
            source=sec("ISO 8608:2016, classification band 0.011 - 2.83 cycles/m"),
        ),
        param("max_substep_s", 5e-4, "s", "largest RK4 sub-step inside a macro step"),
        inp("hub_velocity_x_m_s", "m/s", "hub speed along the road (moves the car on the road)"),
        inp("hub_accel_x_m_s2", "m/s2", "hub acceleration along the road (within a step)"),
        out("hub_accel_y_m_s2", "m/s2", "hub vertical acceleration z_u'', the last step's mean"),
        out("hub_velocity_y_m_s", "m/s", "hub vertical speed z_u' on the road"),
        out("body_accel_m_s2", "m/s2", "body vertical acceleration z_s''"),
        out("suspension_travel_m", "m", "suspension travel z_u - z_s"),
        out("tyre_deflection_m", "m", "tyre deflection beyond the static one, z_r - z_u"),
        out("tyre_load_ratio", "1", "dynamic over static tyre load, F_t / F_s - 1 (-1: airborne)"),
        out("tyre_in_contact", "1", "1 while the tyre touches the road, 0 while airborne"),
        out("airborne_time_s", "s", "time the tyre has spent off the road so far"),
        out("lift_offs", "1", "number of times the tyre has left the road so far"),
        out("road_elevation_m", "m", "road elevation z_r under the tyre (contact patch mean)"),
        out("road_distance_m", "m", "distance travelled on the road"),
        out("road_work_J", "J", "work of the road on the tyre, integral F_t z_r' dt"),
        out("suspension_loss_J", "J", "energy dissipated in the suspension damper"),
        out("tyre_loss_J", "J", "energy dissipated in the tyre damper"),
        out("car_energy_J", "J", "the quarter car's mechanical energy above its rest on z_r = 0"),
        out(
            "hub_accel_y_slope_m_s3",
            "m/s3",
            "slope of the least-squares line through z_u'' over the last step",
        ),
    )
    metric_variables = ("hub_accel_y_m_s2", "tyre_load_ratio", "airborne_time_s", "lift_offs")
    text_parameters = {"road_class": "ISO 8608 road class A-H, or 'smooth' (no profile)"}
    kernel = Kernel(_outputs, _advance)
    state_names = (
        "z_s",
        "z_s_rate",
        "z_u",
        "z_u_rate",
        "distance",
        "airborne",
        "airborne_time",
        "lift_offs",
        "road_work",
        "suspension_loss",
        "tyre_loss",
        "mean_accel",
        "accel_slope",
    )

    def __init__(self, name, parameters=None, batch_shape=()):
        super().__init__(name, parameters, batch_shape)
        if not self.text["road_class"]:
            self.text["road_class"] = "C"

    def validate_parameters(self):
        self.require_positive(
            "sprung_mass_kg",
            "unsprung_mass_kg",
            "suspension_stiffness_N_m",
            "tyre_stiffness_N_m",
            "gravity_m_s2",
            "sample_spacing_m",
            "road_length_m",
            "max_substep_s",
        )
        self.require_non_negative(
            "suspension_damping_Ns_m", "tyre_damping_Ns_m", "contact_length_m"
        )
        try:
            self.road()
        except ConfigError as exc:
            raise ConfigError(f"component {self.name!r}: {exc}") from None

    def road(self) -> np.ndarray:
        """The profile's elevation samples [m] (one road for a whole batch)."""
        names = (
            "seed",
            "sample_spacing_m",
            "road_length_m",
            "min_wavenumber_cycles_per_m",
            "max_wavenumber_cycles_per_m",
        )
        return _profile(self.text["road_class"], *map(self.single_value, names))

    def model(self, variant: int | None = None):
        """The linearised quarter car (:func:`state_space`) of this block, or of a batch's
        ``variant``."""
        names = [v.name for v in self.variables if v.causality == "parameter"][: GRAVITY + 1]
        if variant is None:
            return state_space(*map(self.single_value, names))
        return state_space(*(float(np.ravel(self.params[n])[variant]) for n in names))

    def kernel_initial_state(self):
        """At rest on the road's start: both masses at the road under the tyre (no jolt)."""
        p = self.p if not self.batch_shape else self.p[0]  # one road for a batch
        start, _ = road_under_tyre(p, 0.0, 0.0)
        return [start, 0.0, start, 0.0, *[0.0] * 9]

    def kernel_parameters(self):
        table = road_table(self.road(), self.single_value("sample_spacing_m"))
        if not self.batch_shape:
            return [*super().kernel_parameters(), table]
        n = int(np.prod(self.batch_shape))  # the car may differ per variant, the road does not
        return [*super().kernel_parameters(), np.broadcast_to(table, (n, len(table)))]

    def step_check(self, statistics, macro_step_s: float) -> dict | None:
        """How finely the RK4 sub-step resolves the quarter car's fastest mode (the wheel hop);
        None for a batch (each variant has its own)."""
        if self.batch_shape:
            return None
        fastest = float(np.abs(np.linalg.eigvals(self.model().A)).max())
        period = 2 * np.pi / fastest
        sub_step = macro_step_s / max(
            1, int(np.ceil(macro_step_s / float(self.params["max_substep_s"]) - 1e-9))
        )
        return {
            "component": self.name,
            "what": "quarter car's fastest mode (wheel hop)",
            "period_s": period,
            "integration_step_s": sub_step,
            "steps_per_period": period / sub_step,
            "remedy": f"--set {self.name}.max_substep_s={period / 20:.2g}",
        }

    @staticmethod
    def metrics(series) -> dict:
        if series.empty:
            return {}
        return {
            "road_hub_accel_rms_m_s2": float(np.sqrt(np.mean(series["hub_accel_y_m_s2"] ** 2))),
            "road_tyre_load_ratio_min": float(series["tyre_load_ratio"].min()),
            "road_airborne_time_s": float(series["airborne_time_s"].iloc[-1]),
            "road_lift_offs": int(series["lift_offs"].iloc[-1]),
        }
