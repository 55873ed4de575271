"""Chapter 4's multiple scales (cosim.analysis.multiple_scales) against closed forms, direct
integration and the co-simulation."""

import numpy as np
import pytest
import sympy as sp

from cosim.analysis import chapter4
from cosim.analysis import multiple_scales as ms
from cosim.errors import ConfigError


def thesis(design="design1", speed=55.0, sigma1=0.0, sigma2=0.0, case="second"):
    return ms.modulation(design, speed, case, "thesis", sigma1=sigma1, sigma2=sigma2)


# (case, parameters, design) at 55 rad/s, sigma1 = -1, sigma2 = 0.5: each has a non-zero one
WITH_NONZERO_POINTS = [
    ("first", "thesis", "design2"),
    ("first", "consistent", "design1"),
    ("first", "consistent", "design2"),
    ("second", "thesis", "design1"),
    ("second", "thesis", "design2"),
    ("second", "consistent", "design1"),
    ("second", "consistent", "design2"),
]


@pytest.mark.slow
@pytest.mark.parametrize("case, parameters, design", WITH_NONZERO_POINTS)
def test_fixed_points_satisfy_the_modulation_equations(case, parameters, design):
    m = ms.modulation(design, 55.0, case, parameters, sigma1=-1.0, sigma2=0.5)
    points = ms.fixed_points(m, n_random=20)
    assert any(max(p.a1_rad, p.a2_rad) > 0 for p in points)
    for p in points:
        assert np.max(np.abs(m.rates(p.x))) < 1e-12


def test_printed_amplitude_a2_of_eq_4_59_when_the_equilibria_vanish():
    """Eq. 4.55-4.59 (alpha0 = beta0 = 0): a2 = sqrt(mu1^2 + (sigma1 + sigma2/2)^2/4)/delta2
    in the thesis' a, i.e. half the amplitude."""
    design = {**ms.DESIGNS["design1"], "alpha0_deg": 0.0}
    m = ms.thesis_modulation(design, 100.0, "second", -1.0, 0.4)
    delta2 = abs(m.quad1)
    expected = np.sqrt(m.mu1**2 + (m.sigma1 + m.sigma2 / 2) ** 2 / 4) / delta2
    nontrivial = [p for p in ms.fixed_points(m) if p.a1_rad > 0]
    assert nontrivial
    for p in nontrivial:
        assert p.a2_rad / 2 == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("parameters", ms.PARAMETER_SETS)
def test_zero_solution_is_unstable_inside_the_closed_form_tongue(parameters):
    base = ms.modulation("design1", 55.0, "second", parameters, sigma1=0.0, sigma2=0.0)
    half_width = base.trivial_tongue_half_width()
    assert half_width > 0
    for factor, unstable in ((0.999, True), (1.001, False), (-0.999, True), (-1.001, False)):
        m = ms.with_detuning(base, sigma2=factor * half_width)
        assert m.is_stable(np.zeros(4)) is not unstable


def test_integrated_modulation_equations_settle_on_the_stable_fixed_point():
    """Case "first", derived set (gravity's primary forcing of mode 2 included): a stable
    non-zero fixed point; solve_ivp from a point 20 % away ends on it."""
    m = ms.modulation("design1", 55.0, "first", "consistent", sigma1=-1.0, sigma2=0.5)
    stable = [p for p in ms.fixed_points(m) if p.stable]
    assert len(stable) == 1
    final = ms.integrate(m, stable[0].x * 1.2, 300.0).y[:, -1]
    assert final == pytest.approx(stable[0].x, abs=1e-7)


def test_derived_parametric_coefficient_is_eq_4_41s_delta7_delta8():
    """|P2| of the derived set is omega02^2 / (4 omega2) (eq. 4.41: |delta7 - i delta8|), at
    the derived frequency: gravity's parametric term is the same in both sets."""
    m = ms.modulation("design1", 55.0, "second", "consistent")
    p = ms.design_parameters("design1")
    inertia_b = p["body2_inertia_kgm2"] + p["body2_mass_kg"] * p["g2_m"] ** 2
    w02 = p["g2_m"] * p["body2_mass_kg"] * 9.81 / inertia_b
    assert abs(m.param2) == pytest.approx(w02 / (4 * m.omega2), rel=1e-9)


def printed_secular_terms(case):
    """The bookkeeping of multiple scales on the printed eq. 4.21-4.22 (sympy): the resonant
    coefficients -[bracket]/(2 omega) of eta1 = A1 z + cc, eta2 = A2 z^2 + cc, z = e^{i w1 t}."""
    z, a1, a1c, a2, a2c = sp.symbols("z A1 A1c A2 A2c")
    w1, w2, w, g1, g2, cab, sab, w01, w02, al, be, mu1, mu2 = sp.symbols(
        "w1 w2 W G1 G2 cab sab w01 w02 al be mu1 mu2", real=True
    )
    pw = 4 if case == "second" else 2
    e1, e2 = a1 * z + a1c / z, a2 * z**2 + a2c / z**2
    d1, d2 = sp.I * w1 * (a1 * z - a1c / z), sp.I * w2 * (a2 * z**2 - a2c / z**2)
    dd1, dd2 = -(w1**2) * e1, -(w2**2) * e2

    def sin_w(phase):
        return (z**pw * sp.exp(sp.I * phase) - z**-pw * sp.exp(-sp.I * phase)) / (2 * sp.I)

    cos_w = (z**pw + z**-pw) / 2
    b1 = 2 * mu1 * d1 - w01 * sin_w(al) * e1 + w01 * cos_w
    b1 += g1 * cab * (d2 * (d2 + 2 * w) - dd2 * (e1 - e2))
    b1 += g1 * sab * (e2 * (d2 + w) ** 2 + e1 * d2 * (d2 - 2 * w) - dd2)
    b2 = 2 * mu2 * d2 - w02 * sin_w(be) * e2 + w02 * cos_w
    b2 += g2 * cab * (-d1 * (d1 - 2 * w) - dd1 * (e1 - e2))
    b2 += g2 * sab * (e1 * (d1 + w) ** 2 - e2 * d1 * (d1 - 2 * w) - dd1)
    s1 = sp.expand(-sp.expand(b1).coeff(z, 1) / (2 * w1))
    s2 = sp.expand(-sp.expand(b2).coeff(z, 2) / (2 * w2))
    names = (w1, w2, w, g1, g2, cab, sab, w01, w02, al, be)
    return names, (a1, a1c, a2, a2c), s1, s2


@pytest.mark.parametrize("case", ms.CASES)
def test_printed_eq_4_21_4_22_give_the_printed_coefficients(case):
    """The code's "thesis" coefficients (eq. 4.41, 4.80) are what the bookkeeping gives on the
    printed equations of motion 4.21-4.22 (checked at design 1, 55 rad/s)."""
    names, (a1, a1c, a2, a2c), s1, s2 = printed_secular_terms(case)
    m = thesis("design1", 55.0, case=case)
    p = ms.design_parameters("design1")
    m1, m2, a, b, c, radius, inertia_a, inertia_b = ms._thesis_geometry(p)
    alpha0 = np.radians(ms.PRINTED_EQUILIBRIUM_DEG["design1"])
    values = dict(
        zip(
            names,
            (
                m.omega1,
                m.omega2,
                55.0,
                b * c * m2 / inertia_a,
                b * c * m2 / inertia_b,
                np.cos(2 * alpha0),
                np.sin(2 * alpha0),
                a * (m1 + m2) * 9.81 / inertia_a,
                c * m2 * 9.81 / inertia_b,
                alpha0,
                -alpha0,
            ),
        )
    )

    def value(expr):
        return complex(sp.N(expr.subs(values)))

    assert value(s1.coeff(a1).coeff(a2).coeff(a2c)) == pytest.approx(m.cubic1)
    assert value(s1.coeff(a1c).coeff(a2)) == pytest.approx(m.quad1)
    assert value(s1.coeff(a1c).subs(a2, 0)) == pytest.approx(m.param1, abs=1e-12)
    assert value(s2.coeff(a1).coeff(a1c).coeff(a2)) == pytest.approx(m.cubic2)
    assert value(s2.coeff(a1, 2)) == pytest.approx(m.quad2)
    assert value(s2.coeff(a2c)) == pytest.approx(m.param2, abs=1e-12)
    forcing = value(s2.subs({a1: 0, a1c: 0, a2: 0, a2c: 0}))
    assert (forcing != 0) == (case == "first")  # the primary forcing eq. 4.79 leaves out


def test_user_errors_name_the_value():
    with pytest.raises(ConfigError, match="design3"):
        ms.modulation("design3", 55.0, "second", "thesis", 0.0, 0.0)
    with pytest.raises(ConfigError, match="third"):
        ms.modulation("design1", 55.0, "third", "thesis", 0.0, 0.0)
    with pytest.raises(ConfigError, match="sigma1"):
        ms.modulation("design1", 55.0, "second", "thesis")
    with pytest.raises(ConfigError, match="printed"):
        ms.modulation("design1", 55.0, "second", "printed", 0.0, 0.0)


def test_tuned_design_meets_both_resonances():
    """sigma / W below 1e-7 (finite-difference frequencies), far inside mu2 / W ~ 5e-4."""
    d = ms.tuned_design("design1")
    for speed in (60.0, 200.0):
        m = ms.modulation(d, speed, "second", "consistent")
        assert (m.sigma1 / speed, m.sigma2 / speed) == pytest.approx((0.0, 0.0), abs=1e-7)


# -- against the co-simulation -----------------------------------------------------------------
@pytest.mark.parametrize("speed", [50.0, 100.0, 240.0])
def test_cosimulation_follows_the_modulation_equations_over_the_linear_stage(speed):
    """The resonant design co-simulated (compiled engine) from beta0 + 0.01 rad against the
    modulation equations (derived set) integrated from the co-simulation's first window: the
    envelope of beta at W/2 within 4 % until it reaches 0.05 rad or for 12 s (eps = g/(R W^2)
    = 0.035, 0.0087, 0.0015; at 240 rad/s the zero solution is stable, the envelope decays)."""
    design = chapter4.resonant_design()
    centres, simulated, predicted = chapter4.side_by_side(
        design, speed, chapter4.simulate(design, speed, 12.0, seed_rad=1e-2)
    )
    stage = np.cumsum(simulated[1] > 0.05) == 0
    assert np.count_nonzero(stage) > 8
    assert simulated[1, stage] == pytest.approx(predicted[1, stage], rel=0.04)
    growing = predicted[1, stage][-1] > predicted[1, 0]
    assert growing == (chapter4.predicted_growth_rate(design, speed) > 0)


def test_parametric_growth_rate_matches_the_cosimulation():
    """At 100 rad/s the zero solution's largest eigenvalue (0.033 1/s) is the rate of beta's
    envelope in the co-simulation over its linear stage, within 5 %."""
    design = chapter4.resonant_design()
    predicted_fit, simulated_fit, _, stage_s = chapter4.linear_stage(design, 100.0)
    assert stage_s > 30
    assert simulated_fit == pytest.approx(chapter4.predicted_growth_rate(design, 100.0), rel=0.05)
    assert simulated_fit == pytest.approx(predicted_fit, rel=0.05)


# -- Table 4.1's I2 of design 2 and y_G1 of design 1 -------------------------------------------
def test_only_the_g_cm2_reading_of_design_2s_i2_meets_rotts_conditions():
    """Read in g cm2, I2 gives eq. 4.20's omega2 / omega1 = 2 and omega2 / W = 1/2 within
    0.3 % (the thesis' design conditions); read in g mm2, 8.64 and 2.16."""
    assert ms.rott_ratios("design2_gcm2") == pytest.approx((2.0, 0.5), rel=3e-3)
    literal = ms.rott_ratios("design2")
    assert literal == pytest.approx((8.644, 2.156), rel=1e-3)
    assert ms.equilibrium(ms.pendulum_block(ms.design_parameters("design2_gcm2"))) == (
        pytest.approx(ms.equilibrium(ms.pendulum_block(ms.design_parameters("design2"))))
    )  # the inertia does not move the equilibrium


def test_stable_branches_appear_with_the_g_cm2_reading_only():
    """Thesis' coefficients at 55 rad/s, sigma1 = 0, sigma2 = -3 rad/s: a stable periodic
    solution for I2 in g cm2, none in g mm2 (chapter4.i2_readings, docs/chapter4.md)."""
    counts = {row[0]: len(row[4]) for row in chapter4.i2_readings()}
    assert counts["design2_gcm2"] >= 1
    assert counts["design2"] == 0


def test_eq_4_4s_unrounded_y_g1_gives_the_thesis_equilibrium_of_design_1():
    """With y_G1 = -(m2 / m1) b unrounded (-0.8563 mm against the printed -0.86 mm) the
    derived radial equilibrium is alpha0 = -35.01 deg, the value issue 26 reports from eq.
    4.16-4.17 (which assume eq. 4.4 exactly), not -32.63 deg."""
    p = ms.design_parameters("design1")
    printed = np.degrees(ms.equilibrium(ms.pendulum_block(p)))
    exact = np.degrees(ms.equilibrium(ms.pendulum_block({**p, "g1_y_m": ms.exact_g1_y_m(p)})))
    assert printed[0] == pytest.approx(-32.63, abs=0.01)
    assert exact[0] == pytest.approx(-35.01, abs=0.01)


@pytest.mark.parametrize("speed", [180.0, 220.0])
def test_long_time_decay_is_the_zero_solutions_slow_eigenvalue(speed):
    """Over 40 s at 180 and 220 rad/s (zero solution stable): the co-simulated envelope of beta
    decays over 30-40 s at the slow eigenvalue -mu2 + |P2| of the modulation equations within
    5 % (measured 1 % and 2.5 %).  The amplitude differs more (up to 49 % at 220 rad/s at
    40 s), because the prediction starts from the first window's estimate of the two
    components' mixture: started from the window at 10 s, the difference at 220 rad/s is
    16 % (docs/chapter4.md)."""
    design = chapter4.resonant_design()
    sim = chapter4.simulate(design, speed, 40.0, seed_rad=1e-2)
    simulated = chapter4.growth_rate(sim.t, sim.beta, speed, start_s=30.0)
    predicted = chapter4.predicted_growth_rate(design, speed)
    assert predicted < 0
    assert simulated == pytest.approx(predicted, rel=0.05)


def test_decay_at_240_rad_s_is_the_mixture_of_the_two_eigen_components():
    """At 240 rad/s (sigma2 = 0) the zero solution's A2 has two real eigenvalues, -mu2 -+ |P2|
    (-0.115 and -0.028 1/s), along orthogonal directions of the complex A2 plane, so its
    envelope is their quadrature sum, |a2|^2 = f e^{2 l_fast t} + s e^{2 l_slow t}.  The seed
    puts 28 times more amplitude in the fast one, which dominates until ~38 s (ln 28 / 0.087 1/s):
    this is why the co-simulated decay over 20-40 s (-0.095 1/s) is neither eigenvalue.  With the
    modulation equations' two eigenvalues and two fitted weights (both > 0) the law follows the
    co-simulated envelope within 3 % over 2-40 s and its 20-40 s rate within 2 % (measured:
    1.4 % and 0.4 %)."""
    speed = 240.0
    design = chapter4.resonant_design()
    m = ms.modulation(design, speed, "second", "consistent")
    rates = np.sort(np.linalg.eigvals(m.jacobian(np.zeros(4))).real)[2:]  # the A2 pair
    assert rates == pytest.approx([-m.mu2 - abs(m.param2), -m.mu2 + abs(m.param2)], rel=1e-3)
    sim = chapter4.simulate(design, speed, 40.0, seed_rad=1e-2)
    centres, amplitude = chapter4.envelope(sim.t, sim.beta, speed / 2, 8 * np.pi / speed)
    inside = centres >= 2.0
    t, a = centres[inside], amplitude[inside]
    basis = np.exp(2 * np.outer(t, rates))
    weights = np.linalg.lstsq(basis / a[:, None] ** 2, np.ones_like(t), rcond=None)[0]
    assert np.all(weights > 0)
    law = np.sqrt(basis @ weights)
    assert law == pytest.approx(a, rel=0.03)
    late = t >= 20.0
    simulated = np.polyfit(t[late], np.log(a[late]), 1)[0]
    assert rates[0] < simulated < rates[1]
    assert np.polyfit(t[late], np.log(law[late]), 1)[0] == pytest.approx(simulated, rel=0.02)
    assert weights[0] > 100 * weights[1]  # the fast one's energy share at the start: > 99 %
