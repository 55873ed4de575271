"""A rough road felt at the hub: an ISO 8608 profile under a linear quarter-car model.

The block takes the hub's speed and acceleration along the road from the wheel drive
("wheel -> road") and gives the pendulum its vertical acceleration ("road -> pendulum"),
in place of the drive's (zero for every road drive: the rim's rotation and the
acceleration along the road go straight from the wheel to the pendulum, connected by
name): that of the unsprung mass of a quarter car rolling over a road profile of ISO 8608
class ``road_class`` (:mod:`.iso8608`; ``"smooth"``: none).

Quarter car (SI; z up from the static equilibrium, so gravity drops out; the
tyre a linear spring in point contact, always on the road)::

    m_s z_s'' = k_s (z_u - z_s) + c_s (z_u' - z_s')                     body
    m_u z_u'' = -k_s (z_u - z_s) - c_s (z_u' - z_s') + k_t (z_r - z_u)   hub

as the state space x' = A x + B z_r, x = (z_s, z_s', z_u, z_u'), built with
python-control (:func:`state_space`); its outputs are the hub acceleration z_u''
(to the pendulum's ``hub_accel_y_m_s2``), the hub's vertical speed, the body
acceleration, the suspension travel z_u - z_s, the tyre deflection z_r - z_u and
the dynamic tyre load over the static one, k_t (z_r - z_u) / ((m_s + m_u) g) (the
linear model holds while it stays above -1: the wheel never leaves the road).
The hub acceleration over the road elevation is, at s = j 2 pi f,

    H(s) = s^2 k_t (m_s s^2 + c_s s + k_s)
           / [(m_s s^2 + c_s s + k_s)(m_u s^2 + c_s s + k_s + k_t) - (c_s s + k_s)^2]

The road is a periodic profile of length ``road_length_m`` sampled every
``sample_spacing_m`` (seeded: ``seed``), interpolated linearly; the car reaches
distance d(t) = integral of the wheel's hub speed.  Over a macro step the hub's
speed and acceleration along the road are held from its start (constant
acceleration, as the pendulum extrapolates the wheel), and the quarter car is
integrated by classical RK4 on ``ceil(h / max_substep_s)`` sub-steps with the
road elevation at each stage's distance.  The default car is a compact one
(1300 kg, a quarter of it per wheel; body 1.4 Hz at 30 % damping, wheel hop
12.7 Hz: EST, textbook values, e.g. Gillespie, Fundamentals of Vehicle Dynamics).

Kernel layout (:mod:`cosim.kernel`): ``p`` = the declared parameters, then A
(4 x 4), B (4), C (6 x 4), D (6), all row-major, the number of samples and
the profile; ``x`` = (z_s, z_s', z_u, z_u', d).  The profile is synthesised in
Python at set-up (cached per class, seed, length, spacing and band); a batch
shares one road.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from ...block import inp, out, param
from ...errors import ConfigError
from ...kernel import Kernel, KernelBlock
from ...provenance import est, sec
from . import iso8608

N_STATE, N_LTI_OUT = 4, 6
(
    SPRUNG_MASS,
    UNSPRUNG_MASS,
    SUSPENSION_STIFFNESS,
    SUSPENSION_DAMPING,
    TYRE_STIFFNESS,
    GRAVITY,
    SEED,
    SPACING,
    LENGTH,
    BAND_MIN,
    BAND_MAX,
    MAX_SUBSTEP,
) = range(12)
A0 = MAX_SUBSTEP + 1
B0 = A0 + N_STATE * N_STATE
C0 = B0 + N_STATE
D0 = C0 + N_LTI_OUT * N_STATE
SAMPLES = D0 + N_LTI_OUT
PROFILE = SAMPLES + 1
DISTANCE = N_STATE  # x = (z_s, z_s', z_u, z_u', d)
HUB_SPEED_X, HUB_ACCEL_X = range(2)  # inputs, in declaration order


@njit(cache=True)
def elevation(p, distance):
    """Road elevation [m] at ``distance`` [m] (periodic, linear between samples)."""
    n = int(p[SAMPLES])
    position = distance / p[SPACING]
    k = math.floor(position)
    frac = position - k
    i = int(k) % n
    return p[PROFILE + i] + frac * (p[PROFILE + (i + 1) % n] - p[PROFILE + i])


@njit(cache=True)
def _rates(p, z0, z1, z2, z3, road):
    """dx/dt = A x + B z_r of the quarter car's state (z0..z3) on a road at ``road`` [m]."""
    return (
        _row(p, 0, z0, z1, z2, z3, road),
        _row(p, 1, z0, z1, z2, z3, road),
        _row(p, 2, z0, z1, z2, z3, road),
        _row(p, 3, z0, z1, z2, z3, road),
    )


@njit(cache=True)
def _row(p, r, z0, z1, z2, z3, road):
    """Row r of A x + B z_r."""
    row = A0 + r * N_STATE
    return p[row] * z0 + p[row + 1] * z1 + p[row + 2] * z2 + p[row + 3] * z3 + p[B0 + r] * road


@njit(cache=True)
def _outputs(p, x, u, y):
    road = elevation(p, x[DISTANCE])
    for r in range(N_LTI_OUT):  # y = C x + D z_r
        row = C0 + r * N_STATE
        value = p[D0 + r] * road
        for j in range(N_STATE):
            value += p[row + j] * x[j]
        y[r] = value
    y[N_LTI_OUT] = road  # road_elevation_m
    y[N_LTI_OUT + 1] = x[DISTANCE]  # road_distance_m


@njit(cache=True)
def _advance(p, x, u, t, h):
    v, a, d0 = u[HUB_SPEED_X], u[HUB_ACCEL_X], x[DISTANCE]
    n = max(1, math.ceil(h / p[MAX_SUBSTEP] - 1e-9))
    hs = h / n
    z0, z1, z2, z3 = x[0], x[1], x[2], x[3]
    for i in range(n):  # classical RK4, the road elevation at each stage's distance
        s = i * hs
        r0 = elevation(p, d0 + s * (v + 0.5 * a * s))
        sm = s + 0.5 * hs
        rm = elevation(p, d0 + sm * (v + 0.5 * a * sm))
        se = s + hs
        r1 = elevation(p, d0 + se * (v + 0.5 * a * se))
        a0, a1, a2, a3 = _rates(p, z0, z1, z2, z3, r0)
        b0, b1, b2, b3 = _rates(
            p, z0 + 0.5 * hs * a0, z1 + 0.5 * hs * a1, z2 + 0.5 * hs * a2, z3 + 0.5 * hs * a3, rm
        )
        c0, c1, c2, c3 = _rates(
            p, z0 + 0.5 * hs * b0, z1 + 0.5 * hs * b1, z2 + 0.5 * hs * b2, z3 + 0.5 * hs * b3, rm
        )
        d0_, d1, d2, d3 = _rates(p, z0 + hs * c0, z1 + hs * c1, z2 + hs * c2, z3 + hs * c3, r1)
        z0 += hs / 6.0 * (a0 + 2.0 * b0 + 2.0 * c0 + d0_)
        z1 += hs / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        z2 += hs / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        z3 += hs / 6.0 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
    x[0], x[1], x[2], x[3] = z0, z1, z2, z3
    x[DISTANCE] = d0 + h * (v + 0.5 * a * h)


def state_space(
    sprung_mass_kg: float,
    unsprung_mass_kg: float,
    suspension_stiffness_N_m: float,
    suspension_damping_Ns_m: float,
    tyre_stiffness_N_m: float,
    gravity_m_s2: float = 9.81,
):
    """The quarter car as a python-control StateSpace: input z_r [m], state (z_s, z_s', z_u,
    z_u'), outputs (hub acceleration [m/s2], hub vertical speed [m/s], body acceleration
    [m/s2], suspension travel [m], tyre deflection [m], dynamic / static tyre load [1])."""
    import control

    ms, mu = sprung_mass_kg, unsprung_mass_kg
    ks, cs, kt = suspension_stiffness_N_m, suspension_damping_Ns_m, tyre_stiffness_N_m
    body = [-ks / ms, -cs / ms, ks / ms, cs / ms]
    hub = [ks / mu, cs / mu, -(ks + kt) / mu, -cs / mu]
    a = np.array([[0, 1, 0, 0], body, [0, 0, 0, 1], hub], dtype=float)
    b = np.array([[0], [0], [0], [kt / mu]], dtype=float)
    static_load = (ms + mu) * gravity_m_s2
    c = np.array(
        [hub, [0, 0, 0, 1], body, [-1, 0, 1, 0], [0, 0, -1, 0], [0, 0, -kt / static_load, 0]],
        dtype=float,
    )
    d = np.array([[kt / mu], [0], [0], [0], [1], [kt / static_load]], dtype=float)
    return control.ss(a, b, c, d)


@functools.lru_cache(maxsize=8)
def _profile(road_class, seed, spacing, length, band_min, band_max) -> np.ndarray:
    samples = round(length / spacing)
    table = iso8608.profile(road_class, samples, spacing, (band_min, band_max), seed)
    table.flags.writeable = False  # shared by every block on this road
    return table


CAR = "compact car, a quarter of 1300 kg per wheel (textbook range)"


class QuarterCarRoad(KernelBlock):
    """The hub's vertical acceleration on a rough road (ISO 8608 profile, quarter car)."""

    variables = (
        param("sprung_mass_kg", 290.0, "kg", "body mass per wheel m_s", source=est(250, 400, CAR)),
        param("unsprung_mass_kg", 35.0, "kg", "wheel, hub, brake m_u", source=est(25, 50, CAR)),
        param(
            "suspension_stiffness_N_m",
            22e3,
            "N/m",
            "suspension spring k_s (body 1.4 Hz)",
            source=est(15e3, 35e3, CAR),
        ),
        param(
            "suspension_damping_Ns_m",
            1500.0,
            "N.s/m",
            "suspension damper c_s (30 % of critical)",
            source=est(800, 3000, CAR),
        ),
        param(
            "tyre_stiffness_N_m",
            200e3,
            "N/m",
            "tyre radial stiffness k_t (wheel hop 12.7 Hz)",
            source=est(150e3, 300e3, "195/65 R15 at its rated pressure"),
        ),
        param("gravity_m_s2", 9.81, "m/s2", "gravitational acceleration g (static tyre load)"),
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
            "highest spatial frequency (shorter waves are bridged by the contact patch)",
            source=sec("ISO 8608:2016, classification band 0.011 - 2.83 cycles/m"),
        ),
        param("max_substep_s", 5e-4, "s", "largest RK4 sub-step inside a macro step"),
        inp("hub_velocity_x_m_s", "m/s", "hub speed along the road (moves the car on the road)"),
        inp("hub_accel_x_m_s2", "m/s2", "hub acceleration along the road (within a step)"),
        out("hub_accel_y_m_s2", "m/s2", "hub vertical acceleration z_u'' on the road"),
        out("hub_velocity_y_m_s", "m/s", "hub vertical speed z_u' on the road"),
        out("body_accel_m_s2", "m/s2", "body vertical acceleration z_s''"),
        out("suspension_travel_m", "m", "suspension travel z_u - z_s"),
        out("tyre_deflection_m", "m", "tyre deflection z_r - z_u"),
        out("tyre_load_ratio", "1", "dynamic over static tyre load (-1: the wheel lifts off)"),
        out("road_elevation_m", "m", "road elevation z_r under the tyre"),
        out("road_distance_m", "m", "distance travelled on the road"),
    )
    metric_variables = ("hub_accel_y_m_s2", "tyre_load_ratio")
    text_parameters = {"road_class": "ISO 8608 road class A-H, or 'smooth' (no profile)"}
    kernel = Kernel(_outputs, _advance)
    state_names = ("z_s", "z_s_rate", "z_u", "z_u_rate", "distance")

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
        self.require_non_negative("suspension_damping_Ns_m")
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
        """The quarter car (:func:`state_space`) of this block, or of a batch's ``variant``."""
        names = [v.name for v in self.variables if v.causality == "parameter"][: GRAVITY + 1]
        if variant is None:
            return state_space(*map(self.single_value, names))
        return state_space(*(float(np.ravel(self.params[n])[variant]) for n in names))

    def kernel_initial_state(self):
        return [0.0] * (N_STATE + 1)  # at rest on the road's start

    def kernel_parameters(self):
        road = self.road()
        table = np.concatenate([[float(len(road))], road])
        if not self.batch_shape:
            return [*super().kernel_parameters(), _flat_model(self.model()), table]
        n = int(np.prod(self.batch_shape))  # the car may differ per variant, the road does not
        matrices = np.stack([_flat_model(self.model(k)) for k in range(n)])
        return [*super().kernel_parameters(), matrices, np.broadcast_to(table, (n, len(table)))]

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
        }


def _flat_model(model) -> np.ndarray:
    return np.concatenate([np.ravel(m) for m in (model.A, model.B, model.C, model.D)])
