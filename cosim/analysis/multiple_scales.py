"""The thesis' chapter 4 as code: multiple scales on the rigid Rott pendulum at constant
wheel speed W [rad/s] (thesis §4.3-4.6, Table 4.1).

Two resonance cases (``case``):

* ``"second"`` (§4.4): principal parametric resonance of the second mode with 2:1 internal
  resonance, omega2 = 2 omega1 + eps sigma1, W = 2 omega2 + eps sigma2 (eq. 4.38).
* ``"first"`` (§4.5): principal parametric resonance of the first mode with 2:1 internal
  resonance, omega2 = 2 omega1 + eps sigma1, W = 2 omega1 + eps sigma2 (eq. 4.77).

Both are written here in one complex form of the solvability conditions (eq. 4.39-4.40,
4.78-4.79), with eta1 = A1 e^{i omega1 t} + cc, eta2 = A2 e^{i omega2 t} + cc, A = a e^{ib}
(eq. 4.32-4.33, 4.42; the motion's amplitude is 2a -- eq. 4.49 drops the 2), primes d/dT1::

    -i (A1' + mu1 A1) + K1 A1 |A2|^2 + Q1 conj(A1) A2 e^{i sigma1 T1}
        + P1 conj(A1) e^{i sigma2 T1} = 0
    -i (A2' + mu2 A2) + K2 |A1|^2 A2 + Q2 A1^2 e^{-i sigma1 T1} + P2 conj(A2) e^{i sigma2 T1}
        + F2 e^{i (sigma2 - sigma1) T1} = 0

Printed coefficients (``parameters="thesis"``, eq. 4.41 and 4.80): K1 = -delta1,
Q1 = -(delta2 - i delta3), K2 = delta4, Q2 = -(delta5 + i delta6); case "second":
P2 = delta7 - i delta8, P1 = 0; case "first": P1 = delta9 - i delta10, P2 = 0; F2 = 0.
The frequencies are eq. 4.20's (diagonal terms only) at the printed equilibria
alpha0 = -beta0 of Table 4.1; sigma1, sigma2 are free, as in the thesis' figures.

Derived coefficients (``parameters="consistent"``, :func:`derived_terms`): the same
bookkeeping applied to the complete second-order expansion of the pendulum's own Lagrangian
(the block :class:`~cosim.components.pendulum.rigid_rott.RigidRottPendulum`'s geometry and
damping), because eq. 4.18-4.19 expand some terms of eq. 4.12-4.13 to first order only and so
drop quadratic terms of the same order as those kept (-s_alpha eta1^2/2 of the centrifugal
term, -c_ab (eta1 - eta2)^2/2 of the coupling, -s_beta eta2^2/2).  The cubic K1, K2 of the
thesis are of higher order there and are 0.  In case "first" W ~ omega2, so gravity's direct
forcing -omega02^2 cos(W t) of eq. 4.22 is a primary resonance of the second mode: its term
F2 = -omega02^2/(4 omega2) is missing from eq. 4.79 and is kept here (then a1 = a2 = 0 is not
a solution).  Equilibria: :func:`~cosim.components.pendulum.rigid_rott.radial_equilibrium`;
frequencies: the coupled linearisation (:func:`coupled_frequencies`, gyroscopic terms
included) and their decay rates mu1, mu2 (the damping of both joints shared by the coupled
modes); sigma1 = omega2 - 2 omega1, sigma2 = W - 2 omega2 (or W - 2 omega1) follow from the
design unless given (eps = 1).

Periodic solutions are the fixed points of the autonomous form in B = A e^{-i nu T1}
(b1' = nu1, b2' = nu2: eq. 4.48 and 4.86), found with scipy's root solver from many starts;
their stability is the sign of the largest real part of the Jacobian's eigenvalues (eq.
4.64-4.70 write the same linearisation in p, q).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np
import sympy as sp
from scipy.optimize import root

from ..components.pendulum.rigid_rott import DESIGNS, RigidRottPendulum, radial_equilibrium
from ..errors import ConfigError

CASES = ("second", "first")
PARAMETER_SETS = ("thesis", "consistent")
GRAM_CM2 = 1e-7  # kg m2 per g cm2
# Table 4.1 prints design 2's I2 as 160.13 "g mm2"; read in g cm2 (x100) it meets Rott's two
# conditions with eq. 4.20's frequencies (omega2 / omega1 = 2.004, omega2 / W = 0.49996,
# :func:`rott_ratios`), read literally it misses them by a factor of 4 (8.64, 2.16): the
# analysis takes "design2_gcm2" as the design the thesis describes (docs/chapter4.md)
I2_READINGS = {"design2": "160.13 g mm2 (literal)", "design2_gcm2": "160.13 g cm2"}
ANALYSIS_DESIGNS = {
    **DESIGNS,
    "design2_gcm2": {
        **DESIGNS["design2"],
        "source": "thesis Table 4.1, design 2, I2 read as 160.13 g cm2",
        "body2_inertia_kgm2": 160.13 * GRAM_CM2,
    },
}
PRINTED_EQUILIBRIUM_DEG = {  # Table 4.1, alpha0 = -beta0 (independent of the inertias)
    "design1": -3.04,
    "design2": -24.73,
    "design2_gcm2": -24.73,
}
GENERATOR_DAMPING_NMS = 4.7e-6  # Table 4.1's c_em = K_w^2/(eta R_opt), on the joint A
GRAVITY_M_S2 = 9.81
GEOMETRY_KEYS = (
    "g1_x_m",
    "g1_y_m",
    "joint_offset_m",
    "body1_mass_kg",
    "body1_inertia_kgm2",
    "g2_m",
    "body2_mass_kg",
    "body2_inertia_kgm2",
    "pivot_radius_m",
    "damping_Nms_per_rad",
    "second_damping_Nms_per_rad",
)


def design_parameters(design: str | dict) -> dict:
    """A design's parameters (the block's names, SI) from its name in Table 4.1 or a dict;
    ``damping_Nms_per_rad`` is c1 alone (the generator's c_em is added separately)."""
    if isinstance(design, str):
        if design not in ANALYSIS_DESIGNS:
            known = ", ".join(ANALYSIS_DESIGNS)
            raise ConfigError(f"design {design!r}: expected one of {known}")
        design = ANALYSIS_DESIGNS[design]
    missing = [k for k in GEOMETRY_KEYS if k not in design]
    if missing:
        raise ConfigError(f"design: missing {', '.join(missing)}")
    return {k: float(design[k]) for k in GEOMETRY_KEYS}


def pendulum_block(p: dict, generator_damping_Nms: float = GENERATOR_DAMPING_NMS):
    """The initialised block of a design, c_em added to the joint A's damping."""
    values = {**p, "damping_Nms_per_rad": p["damping_Nms_per_rad"] + generator_damping_Nms}
    block = RigidRottPendulum("pendulum", values)
    block.initialize(0.0)
    return block


def coupled_modes(block, speed_rad_s: float, q_rad, damping_Nms=(0.0, 0.0)):
    """(angular frequencies [rad/s], decay rates [1/s]) of the two modes of small motions about
    ``q_rad`` at constant wheel speed without gravity, from M dq'' = dF/dq dq + (G - C) dq' of
    the block's derived equations (central differences; G: the gyroscopic coupling) and the
    joints' damping C of ``damping_Nms`` = (c1 on alpha', c2 on beta' - alpha'), ascending."""
    values = block._symbol_values(float)
    values[list(block.symbols).index("g")] = 0.0
    q = np.asarray(q_rad, dtype=float)

    def force(dq, dv):
        mass, f, _, _ = block.evaluate_model(
            q + dq, dv, (0.0, speed_rad_s, 0.0, 0.0, 0.0), symbol_values=values
        )
        return mass, f

    h, unit, zero = 1e-7, np.eye(2), np.zeros(2)
    mass = force(zero, zero)[0]
    stiffness = np.array([(force(h * e, zero)[1] - force(-h * e, zero)[1]) / (2 * h) for e in unit])
    gyro = np.array([(force(zero, h * e)[1] - force(zero, -h * e)[1]) / (2 * h) for e in unit])
    c1, c2 = damping_Nms
    damping = np.array([[c1 + c2, -c2], [-c2, c2]])
    state = np.block(
        [
            [np.zeros((2, 2)), unit],
            [np.linalg.solve(mass, stiffness.T), np.linalg.solve(mass, gyro.T - damping)],
        ]
    )
    eigenvalues = np.linalg.eigvals(state)
    eigenvalues = eigenvalues[eigenvalues.imag > 0]
    eigenvalues = eigenvalues[np.argsort(eigenvalues.imag)]
    return eigenvalues.imag, -eigenvalues.real


def coupled_frequencies(block, speed_rad_s: float, q_rad) -> np.ndarray:
    """Undamped angular frequencies [rad/s] of the two modes (:func:`coupled_modes`)."""
    return coupled_modes(block, speed_rad_s, q_rad)[0]


def equilibrium(block) -> np.ndarray:
    """The radial equilibrium (alpha0, beta0) [rad] of the block, solved at the thesis' 55 rad/s
    (it does not depend on the speed: tests/components/pendulum/test_pendulums.py)."""
    try:
        return radial_equilibrium(block, 55.0)
    except RuntimeError as exc:
        raise ConfigError(f"design: {exc}") from None


def rott_ratios(design, parameters="thesis", speed_rad_s=55.0) -> tuple[float, float]:
    """(omega2 / omega1, omega2 / W) of ``design``: Rott's conditions for case "second" want
    2 and 1/2; "thesis": eq. 4.20's frequencies at the printed equilibria, "consistent": the
    coupled ones at the derived equilibrium (both independent of W, eq. 4.23)."""
    m = modulation(design, speed_rad_s, "second", parameters, sigma1=0.0, sigma2=0.0)
    return m.omega2 / m.omega1, m.omega2 / speed_rad_s


def exact_g1_y_m(design) -> float:
    """y_G1 [m] that eq. 4.4 asks for, -(m2 / m1) b, unrounded (Table 4.1 prints it to 0.01 mm;
    design 1's equilibrium alpha0 moves from -32.63 to -35.01 deg with it, because the centre
    of P1 and m2 at B is only a = 0.05 mm from A)."""
    p = design_parameters(design)
    return -p["body2_mass_kg"] / p["body1_mass_kg"] * p["joint_offset_m"]


# -- the modulation equations ------------------------------------------------------------------
@dataclass(frozen=True)
class Modulation:
    """Coefficients of the solvability conditions (module docstring), rates in 1/s on the slow
    time T1 = eps t with eps = 1: detunings sigma [rad/s], damping mu [1/s]."""

    case: str
    speed_rad_s: float
    omega1: float
    omega2: float
    mu1: float
    mu2: float
    sigma1: float
    sigma2: float
    cubic1: complex = 0j
    quad1: complex = 0j
    param1: complex = 0j
    cubic2: complex = 0j
    quad2: complex = 0j
    param2: complex = 0j
    force2: complex = 0j

    @property
    def nu(self) -> tuple[float, float]:
        """Phase rates b1', b2' [rad/s] of a periodic solution (eq. 4.48, 4.86)."""
        if self.case == "second":
            return (self.sigma1 + self.sigma2 / 2) / 2, self.sigma2 / 2
        return self.sigma2 / 2, self.sigma2 - self.sigma1

    def rates(self, x) -> np.ndarray:
        """dx/dT1 of x = (Re B1, Im B1, Re B2, Im B2), B = A e^{-i nu T1} (autonomous)."""
        b1, b2 = complex(x[0], x[1]), complex(x[2], x[3])
        s1 = self.cubic1 * b1 * abs(b2) ** 2 + self.quad1 * b1.conjugate() * b2
        s1 += self.param1 * b1.conjugate()
        s2 = self.cubic2 * abs(b1) ** 2 * b2 + self.quad2 * b1 * b1 + self.force2
        s2 += self.param2 * b2.conjugate()
        nu1, nu2 = self.nu
        d1 = -(self.mu1 + 1j * nu1) * b1 - 1j * s1
        d2 = -(self.mu2 + 1j * nu2) * b2 - 1j * s2
        return np.array([d1.real, d1.imag, d2.real, d2.imag])

    def jacobian(self, x, step: float = 1e-7) -> np.ndarray:
        """d(rates)/dx by central differences (exact to round-off for these polynomials of
        degree 3: the error is step^2 times their third derivative)."""
        x = np.asarray(x, dtype=float)
        columns = [
            (self.rates(x + step * e) - self.rates(x - step * e)) / (2 * step) for e in np.eye(4)
        ]
        return np.array(columns).T

    def is_stable(self, x) -> bool:
        return bool(np.max(np.linalg.eigvals(self.jacobian(x)).real) < 0)

    def trivial_is_solution(self) -> bool:
        return self.force2 == 0

    def trivial_tongue_half_width(self) -> float:
        """Closed form, case "second": the zero solution is unstable for
        (sigma2/2)^2 < |P2|^2 - mu2^2 (eigenvalues -mu2 +- sqrt(|P2|^2 - nu2^2)); returns the
        half-width [rad/s] in sigma2 (nan when mu2 >= |P2|: stable everywhere)."""
        excess = abs(self.param2) ** 2 - self.mu2**2
        return 2 * np.sqrt(excess) if excess > 0 else float("nan")


def amplitudes_rad(x) -> tuple[float, float]:
    """Amplitudes [rad] of eta1, eta2 (2 |A|, eq. 4.32-4.33)."""
    return 2 * float(np.hypot(x[0], x[1])), 2 * float(np.hypot(x[2], x[3]))


# -- coefficients: the thesis as printed --------------------------------------------------------
def _thesis_geometry(p: dict):
    m1, m2 = p["body1_mass_kg"], p["body2_mass_kg"]
    b, c, radius = p["joint_offset_m"], p["g2_m"], p["pivot_radius_m"]
    a = p["g1_x_m"] * m1 / (m1 + m2)  # eq. 4.3
    inertia_a = p["body1_inertia_kgm2"] + m1 * (p["g1_x_m"] ** 2 + p["g1_y_m"] ** 2) + m2 * b * b
    inertia_b = p["body2_inertia_kgm2"] + m2 * c * c
    return m1, m2, a, b, c, radius, inertia_a, inertia_b


def thesis_modulation(
    design, speed_rad_s, case, sigma1, sigma2, generator_damping_Nms=GENERATOR_DAMPING_NMS
):
    """Eq. 4.20, 4.41, 4.80 as printed, at the printed equilibria alpha0 = -beta0 (Table 4.1;
    a design given as a dict needs ``alpha0_deg``)."""
    p = design_parameters(design)
    name = design if isinstance(design, str) else None
    alpha0 = np.radians(PRINTED_EQUILIBRIUM_DEG[name] if name else design["alpha0_deg"])
    beta0 = -alpha0
    m1, m2, a, b, c, radius, inertia_a, inertia_b = _thesis_geometry(p)
    s_ab, c_ab = np.sin(alpha0 - beta0), np.cos(alpha0 - beta0)
    w = speed_rad_s
    omega1 = w * np.sqrt((a * (m1 + m2) * np.cos(alpha0) * radius - b * c * m2 * s_ab) / inertia_a)
    omega2 = w * np.sqrt(c * m2 * (radius * np.cos(beta0) - b * s_ab) / inertia_b)
    gamma1, gamma2 = b * c * m2 / inertia_a, b * c * m2 / inertia_b
    w01, w02 = a * (m1 + m2) * GRAVITY_M_S2 / inertia_a, c * m2 * GRAVITY_M_S2 / inertia_b
    d1 = gamma1 * s_ab * omega2**2 / omega1
    d2 = gamma1 * c_ab * omega2**2 / (2 * omega1)
    d3 = gamma1 * s_ab * w * omega2 / omega1
    d4 = gamma2 * s_ab * omega1**2 / omega2
    d5 = gamma2 * c_ab * omega1**2 / omega2
    d6 = gamma2 * s_ab * w * omega1 / omega2
    parametric = {
        "second": {"param2": w02 / (4 * omega2) * (np.sin(beta0) - 1j * np.cos(beta0))},
        "first": {"param1": w01 / (4 * omega1) * (np.sin(alpha0) - 1j * np.cos(alpha0))},
    }
    return Modulation(
        case=_checked_case(case),
        speed_rad_s=w,
        omega1=omega1,
        omega2=omega2,
        mu1=(p["damping_Nms_per_rad"] + generator_damping_Nms) / (2 * inertia_a),
        mu2=p["second_damping_Nms_per_rad"] / (2 * inertia_b),
        sigma1=float(sigma1),
        sigma2=float(sigma2),
        cubic1=-d1,
        quad1=-(d2 - 1j * d3),
        cubic2=d4,
        quad2=-(d5 + 1j * d6),
        **parametric[case],
    )


def _checked_case(case):
    if case not in CASES:
        raise ConfigError(f"case {case!r}: expected one of {', '.join(CASES)}")
    return case


# -- coefficients: derived from the Lagrangian ------------------------------------------------
SYMBOLS = "aG1 yG1 b m1 I1 c m2 I2 R g c1 c2 W omega1 omega2 alpha0 beta0"


def lagrange_equations():
    """(E_alpha, E_beta) = d/dt dL/dq' - dL/dq - Q = 0 of the block's geometry (module
    docstring of :mod:`~cosim.components.pendulum.rigid_rott`) with theta = W t, as sympy
    expressions in t and the symbols ``SYMBOLS``; c1 on alpha', c2 on beta' - alpha'."""
    t = sp.Symbol("t", real=True)
    aG1, yG1, b, m1, I1, c, m2, I2, R, g, c1, c2, W = sp.symbols(SYMBOLS, real=True)[:13]
    alpha, beta = sp.Function("alpha")(t), sp.Function("beta")(t)
    theta = W * t

    def x(angle):
        return sp.Matrix([sp.cos(angle), sp.sin(angle)])

    def y(angle):
        return sp.Matrix([-sp.sin(angle), sp.cos(angle)])

    g1 = R * x(theta) + aG1 * x(theta + alpha) + yG1 * y(theta + alpha)
    g2 = R * x(theta) + b * y(theta + alpha) + c * x(theta + beta)
    v1, v2 = g1.diff(t), g2.diff(t)
    kinetic = (m1 * v1.dot(v1) + m2 * v2.dot(v2)) / 2
    kinetic += (I1 * (alpha.diff(t) + W) ** 2 + I2 * (beta.diff(t) + W) ** 2) / 2
    lagrangian = kinetic - g * (m1 * g1[1] + m2 * g2[1])
    relative = beta.diff(t) - alpha.diff(t)
    forces = (-c1 * alpha.diff(t) + c2 * relative, -c2 * relative)
    return (
        t,
        alpha,
        beta,
        [
            sp.diff(lagrangian.diff(q.diff(t)), t) - lagrangian.diff(q) - f
            for q, f in zip((alpha, beta), forces)
        ],
    )


@functools.cache
def derived_terms(case: str):
    """Numeric function of (aG1, yG1, b, m1, I1, c, m2, I2, R, g, c1, c2, W, omega1, omega2,
    alpha0, beta0) giving (Q1, P1, Q2, P2, F2, M11, M22): the resonant coefficients of the
    complete second-order expansion about the equilibrium (gravity counted as first order),
    normalised by the diagonal inertias M11, M22, with exact resonance in the exponents."""
    t, alpha, beta, equations = lagrange_equations()
    names = sp.symbols(SYMBOLS, real=True)
    g, W, omega1, omega2, alpha0, beta0 = names[9], names[12], names[13], names[14], *names[15:]
    s, th, z = sp.symbols("s th z")
    e1, e2, v1, v2, u1, u2 = sp.symbols("e1 e2 v1 v2 u1 u2")
    a1, a1c, a2, a2c = sp.symbols("A1 A1c A2 A2c")
    power_w = {"second": 4, "first": 2}[case]  # W / omega1 at exact resonance
    small = {
        alpha.diff(t, 2): s * u1,
        beta.diff(t, 2): s * u2,
        alpha.diff(t): s * v1,
        beta.diff(t): s * v2,
        alpha: alpha0 + s * e1,
        beta: beta0 + s * e2,
    }
    harmonics = {
        e1: a1 * z + a1c / z,
        e2: a2 * z**2 + a2c / z**2,
        v1: sp.I * omega1 * (a1 * z - a1c / z),
        v2: sp.I * omega2 * (a2 * z**2 - a2c / z**2),
        u1: -(omega1**2) * (a1 * z + a1c / z),
        u2: -(omega2**2) * (a2 * z**2 + a2c / z**2),
    }
    result = []
    for i, equation in enumerate(equations):
        e = equation.subs(small).subs(W * t, th).subs(g, s * g)
        order1 = sp.diff(e, s).subs(s, 0)
        order2 = sp.diff(e, s, 2).subs(s, 0) / 2
        inertia = sp.simplify(order1.diff((u1, u2)[i]))
        own = (1, 2)[i]
        gravity_forcing = order1.subs({e1: 0, e2: 0, v1: 0, v2: 0, u1: 0, u2: 0})
        terms = sp.expand((order2 + gravity_forcing).subs(harmonics).rewrite(sp.exp))
        terms = sp.expand(terms.subs(sp.exp(sp.I * th), z**power_w), power_exp=True)
        terms = sp.expand(terms.subs(sp.exp(sp.I * th), z**power_w))
        resonant = sp.expand(-terms.coeff(z, own) / (2 * (omega1, omega2)[i] * inertia))
        result.append((resonant, inertia))
    (res1, m11), (res2, m22) = result
    coefficients = [
        res1.coeff(a1c).coeff(a2),
        res1.coeff(a1c).subs(a2, 0),
        res2.coeff(a1, 2),
        res2.coeff(a2c),
        res2.subs({a1: 0, a1c: 0, a2: 0, a2c: 0}),
        m11,
        m22,
    ]
    return sp.lambdify(names, coefficients, "numpy")


def consistent_modulation(
    design,
    speed_rad_s,
    case,
    sigma1=None,
    sigma2=None,
    generator_damping_Nms=GENERATOR_DAMPING_NMS,
):
    """Coefficients from the derived equations (module docstring); sigma1, sigma2 [rad/s]
    default to the design's own detunings at this speed (eps = 1)."""
    case = _checked_case(case)
    p = design_parameters(design)
    block = pendulum_block(p, generator_damping_Nms)
    q0 = equilibrium(block)
    c1 = p["damping_Nms_per_rad"] + generator_damping_Nms
    omega1, omega2 = coupled_frequencies(block, speed_rad_s, q0)
    mu1, mu2 = coupled_modes(block, speed_rad_s, q0, (c1, p["second_damping_Nms_per_rad"]))[1]
    w = speed_rad_s
    values = [p[k] for k in GEOMETRY_KEYS[:9]]
    values = [*values, GRAVITY_M_S2, c1, p["second_damping_Nms_per_rad"], w, omega1, omega2, *q0]
    q1, p1, q2, p2, f2, m11, m22 = (complex(v) for v in derived_terms(case)(*values))
    implied = (omega2 - 2 * omega1, w - 2 * (omega2 if case == "second" else omega1))
    return Modulation(
        case=case,
        speed_rad_s=w,
        omega1=omega1,
        omega2=omega2,
        mu1=mu1,
        mu2=mu2,
        sigma1=implied[0] if sigma1 is None else float(sigma1),
        sigma2=implied[1] if sigma2 is None else float(sigma2),
        quad1=q1,
        param1=p1,
        quad2=q2,
        param2=p2,
        force2=f2,
    )


def modulation(design, speed_rad_s, case="second", parameters="thesis", sigma1=None, sigma2=None):
    """The modulation equations of ``design`` at wheel speed [rad/s]: ``parameters`` "thesis"
    (as printed; sigma1, sigma2 required) or "consistent" (derived; module docstring)."""
    if parameters == "thesis":
        if sigma1 is None or sigma2 is None:
            raise ConfigError('parameters="thesis": give sigma1 and sigma2 (rad/s)')
        return thesis_modulation(design, speed_rad_s, case, sigma1, sigma2)
    if parameters == "consistent":
        return consistent_modulation(design, speed_rad_s, case, sigma1, sigma2)
    raise ConfigError(f"parameters {parameters!r}: expected one of {', '.join(PARAMETER_SETS)}")


# -- fixed points, stability, response curves ---------------------------------------------------
@dataclass(frozen=True)
class FixedPoint:
    x: np.ndarray  # (Re B1, Im B1, Re B2, Im B2)
    a1_rad: float  # amplitude of eta1 (2 |A1|)
    a2_rad: float
    stable: bool


def solve_from(m: Modulation, start) -> np.ndarray | None:
    """A fixed point of ``m`` by scipy's hybrid Powell method from ``start``, or None."""
    sol = root(m.rates, np.asarray(start, dtype=float), jac=m.jacobian, method="hybr", tol=1e-14)
    size = max(1e-3, float(np.max(np.abs(sol.x))))
    rate = max(m.mu1, m.mu2, abs(m.quad1) * size, abs(m.quad2) * size)
    if not np.all(np.isfinite(sol.x)) or np.max(np.abs(m.rates(sol.x))) > 1e-11 * size * rate:
        return None  # judged on the residual: hybr reports slow progress at round-off as failure
    return sol.x


def _same(x, y, tol=1e-6):
    return np.allclose(amplitudes_rad(x), amplitudes_rad(y), atol=tol, rtol=tol)


def fixed_points(m: Modulation, starts=None, n_random=40, seed=0, max_amplitude_rad=1.5):
    """The distinct fixed points (by amplitudes) found from ``starts`` and ``n_random`` random
    starts with amplitudes log-uniform in [1e-4, max_amplitude_rad] rad; the trivial solution
    included when it is one."""
    rng = np.random.default_rng(seed)
    radii = np.exp(rng.uniform(np.log(1e-4), np.log(max_amplitude_rad / 2), (n_random, 2)))
    phases = rng.uniform(0, 2 * np.pi, (n_random, 2))
    random_starts = np.column_stack(
        [radii[:, 0] * np.cos(phases[:, 0]), radii[:, 0] * np.sin(phases[:, 0])]
        + [radii[:, 1] * np.cos(phases[:, 1]), radii[:, 1] * np.sin(phases[:, 1])]
    )
    found: list[np.ndarray] = [np.zeros(4)] if m.trivial_is_solution() else []
    for start in [*(starts or []), *random_starts]:
        x = solve_from(m, start)
        if x is not None and max(amplitudes_rad(x)) <= max_amplitude_rad:
            if not any(_same(x, y) for y in found):
                found.append(x)
    return [FixedPoint(x, *amplitudes_rad(x), m.is_stable(x)) for x in found]


def response_curve(make, values, n_random=30, seed=0):
    """Branches of fixed points of ``make(v)`` over ``values``, by continuation (each branch
    solved again from its last point) plus random starts that open new branches.  Returns a
    list of branches, each a list of (v, FixedPoint)."""
    branches: list[list] = []
    previous = None
    for v in values:
        m = make(v)
        claimed: list[np.ndarray] = []
        for branch in (b for b in branches if b[-1][0] == previous):  # the branches still open
            last = branch[-1][1].x
            if not np.any(last):  # the zero solution continues while it is one
                x = np.zeros(4) if m.trivial_is_solution() else None
            else:
                x = solve_from(m, last)
            if x is not None and not any(_same(x, y) for y in claimed):
                claimed.append(x)
                branch.append((v, FixedPoint(x, *amplitudes_rad(x), m.is_stable(x))))
        for point in fixed_points(m, n_random=n_random, seed=seed):
            if not any(_same(point.x, y) for y in claimed):
                claimed.append(point.x)
                branches.append([(v, point)])
        previous = v
    return branches


def integrate(m: Modulation, x0, duration_s: float, t_eval=None):
    """The modulation equations integrated over ``duration_s`` [s] from x0 (scipy solve_ivp,
    LSODA), at ``t_eval`` [s] if given."""
    from scipy.integrate import solve_ivp

    return solve_ivp(
        t_eval=t_eval,
        fun=lambda _, x: m.rates(x),
        t_span=(0.0, duration_s),
        y0=x0,
        method="LSODA",
        rtol=1e-10,
        atol=1e-13,
    )


def with_detuning(m: Modulation, **changes) -> Modulation:
    """``m`` with other sigma1 / sigma2 [rad/s] (or other coefficients)."""
    return replace(m, **changes)


def tuned_design(design="design1", case="second", speed_rad_s=100.0) -> dict:
    """``design`` with the inertias I1, I2 [kg m2] of its bodies changed so that its coupled
    linear frequencies meet both resonances exactly (omega2 = 2 omega1 and W = 2 omega2, or
    W = 2 omega1 for case "first"): a design the multiple scales describe with sigma = 0 at
    every speed (the frequencies scale with W; the equilibrium does not depend on inertias)."""
    p = design_parameters(design)
    target = np.array([0.25, 0.5]) if _checked_case(case) == "second" else np.array([0.5, 1.0])
    q0 = equilibrium(pendulum_block(p))

    def mismatch(log_inertias):
        trial = {**p, "body1_inertia_kgm2": np.exp(log_inertias[0])}
        trial["body2_inertia_kgm2"] = np.exp(log_inertias[1])
        return coupled_frequencies(pendulum_block(trial), speed_rad_s, q0) / speed_rad_s - target

    start = np.log([p["body1_inertia_kgm2"], p["body2_inertia_kgm2"]])
    sol = root(mismatch, start, method="hybr", tol=1e-13)
    if not sol.success:
        raise ConfigError(f"design {design!r}: no inertias meet the resonances ({sol.message})")
    return {**p, "body1_inertia_kgm2": np.exp(sol.x[0]), "body2_inertia_kgm2": np.exp(sol.x[1])}
