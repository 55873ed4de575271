"""The load's torque law (cosim.components.shaft_law, ``[coupling] shaft_law``): its current
against the active bridge's operating point and a bisection, its harvest against the
independent monolithic reference (tests/electrical_reference.py), the ledger of a WLTC window
closed on every bond, the opt-in's declarations and refusals."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from cosim import scenario
from cosim.components.electrical.active_rectifier import (
    ActiveRectifier,
    ShaftLawActiveRectifier,
    active_bridge_lines,
)
from cosim.components.electrical.bridge import SWITCH, rectifier_point
from cosim.components.generator import _DATASHEET, DCGenerator, ShaftLawGenerator
from cosim.components.pendulum.double import DoublePendulum, ShaftLawDoublePendulum
from cosim.components.shaft_law import friction_sign, law_current, law_rates, tangent_line
from cosim.errors import ConfigError
from cosim.run import run
from tests import electrical_reference as ref

R_ON, R_OFF, V_ON = 1.0, 1e7, 5e-3  # the active rectifier's switches (its defaults)
SWITCH_ELEMENT = (SWITCH, R_ON, R_OFF, V_ON, 0.0)
R_G, V_DC, R_DC = _DATASHEET["resistance_ohm"], 2.47, 0.1  # 16N78, the WLTC store's pair
KE, KT = _DATASHEET["emf_constant_Vs_per_rad"], _DATASHEET["torque_constant_Nm_per_A"]


def lines(element=SWITCH_ELEMENT):
    """The bridge's off and on lines (v0, R0, v1, R1), as the rectifier reads them
    (:func:`cosim.components.electrical.active_rectifier.active_bridge_lines`)."""
    off = tangent_line(rectifier_point(element, 0.0, 0.0, 1e-3, R_G, V_DC, R_DC))
    on = tangent_line(rectifier_point(element, 0.0, 0.0, V_DC + 10.0, R_G, V_DC, R_DC))
    return (*off, *on)


def law(friction=(0.0, 1.0, 0.0)):
    """The law's tuple: the 16N78's constants, friction (T_c, w_s, b), the bridge's lines."""
    return (KE, KT, R_G, *friction, *lines())


@pytest.mark.parametrize("emf", [0.5, 2.0, 2.47, 2.49, 2.6, 3.5, 5.2, -3.0])
def test_the_law_current_is_the_bridges_operating_point(emf):
    """Two lines are the switches' whole characteristic: the law's closed form is the point
    the bridge solves from Kirchhoff's laws, on both sides of the knee."""
    point = rectifier_point(SWITCH_ELEMENT, 0.0, 0.0, emf, R_G, V_DC, R_DC)
    current, _ = law_current(law(), emf / KE)
    assert current == pytest.approx(abs(point[0]), rel=1e-9, abs=1e-15)


def test_the_largest_line_current_solves_the_concave_characteristic():
    """|i| = max_k i_k against a bisection of R_G*i + min_k(v_k + R_k*i) = |e|."""
    v0, r0, v1, r1 = lines()
    for emf in np.linspace(0.0, 6.0, 61):

        def g(i, emf=emf):
            return R_G * i + min(v0 + r0 * i, v1 + r1 * i) - emf

        lo, hi = 0.0, 1.0
        for _ in range(200):
            lo, hi = (lo, (lo + hi) / 2) if g((lo + hi) / 2) > 0 else ((lo + hi) / 2, hi)
        assert law_current(law(), emf / KE)[0] == pytest.approx(lo, rel=1e-12, abs=1e-18)


def test_shaft_power_is_friction_conversion_copper_and_terminal():
    """tau*w = friction + terminal + copper + conversion power at every speed, off and on the
    bridge's lines, with the terminal's (kE|w| - R_G*i)*i: the split the generator books from
    (docs/design_notes/load_torque_law.md)."""
    t_c, w_s, b = _DATASHEET["friction_torque_Nm"], 1.0, _DATASHEET["viscous_friction_Nms_per_rad"]
    for w in (-150.0, -20.0, 0.0, 0.7, 30.0, 95.0, 187.0):
        tau, terminal, friction, copper, conversion, charge, i_sq = law_rates(law((t_c, w_s, b)), w)
        i, k = law_current(law(), w)
        assert (charge, i_sq) == ((i, i * i) if k == 1 else (0.0, 0.0))
        assert friction == pytest.approx((t_c * math.tanh(w / w_s) + b * w) * w, rel=1e-15)
        assert terminal == pytest.approx((KE * abs(w) - R_G * i) * i, rel=1e-12, abs=1e-18)
        assert copper == pytest.approx(R_G * i * i, rel=1e-15, abs=1e-30)
        assert tau * w == pytest.approx(
            friction + terminal + copper + conversion, rel=1e-14, abs=1e-18
        )
        assert conversion == pytest.approx((KT - KE) * abs(w) * i, rel=1e-12, abs=1e-18)


def _stage_quadrature(power, w_of_t, duration, h, max_substep=5e-4):
    """The harvest the law's pendulum books: the RK4 weights (Simpson's) of its stages on
    ceil(h/max_substep) sub-steps of each macro step h [s], here on a prescribed speed."""
    n_sub = math.ceil(h / max_substep - 1e-9)
    t = np.arange(0.0, duration - 1e-12, h / n_sub)
    dt = h / n_sub
    p = [power(w_of_t(t + s)) for s in (0.0, dt / 2, dt)]
    return float(np.sum(dt / 6 * (p[0] + 4 * p[1] + p[2])))


def _held_end_speed(power, w_of_t, duration, h):
    """What the generator books today: the power at the held end-of-step speed, times h."""
    t = np.arange(h, duration + 1e-12, h)
    return float(np.sum(power(w_of_t(t)) * h))


def test_the_stage_quadrature_meets_the_monolithic_reference():
    """A whip-like spike train (187 rad/s, 83 Hz: 6 ms half-waves, conducting above ~90 rad/s)
    into the active bridge and a 2.47 V store.  The reference integrates the armature's
    inductance and the bridge from Kirchhoff's laws (LSODA); the law is quasi-static, so the
    quadrature of its terminal power along the stages meets it at every macro step (+0.128 %
    measured: +0.064 % the inductance's lag, which the converged quadrature leaves, and +0.062 %
    Simpson's rule across the kink on 0.5 ms sub-steps), where the power at the held end speed
    misses by +10.5 %, -2.4 % and -0.09 % at 2, 1 and 0.5 ms."""
    amplitude, frequency, duration = 187.0, 83.0, 4 / 83.0
    generator = {**_DATASHEET}
    storage = {
        "capacitance_F": 0.22,
        "esr_ohm": R_DC,
        "leakage_conductance_S": 0.0,
        "initial_voltage_V": V_DC,
    }
    drive = {"amplitude_rad_s": amplitude, "frequency_Hz": frequency}
    bridge = ref.Bridge(ref.switch(R_ON, R_OFF, V_ON))
    harvest = ref.chain(drive, generator, bridge, storage, duration)["harvested_J"]

    def w_of_t(t):
        return amplitude * np.sin(2 * np.pi * frequency * t)

    power = np.vectorize(lambda w: law_rates(law(), w)[1])
    errors = {}
    for h in (2e-3, 1e-3, 5e-4):
        staged = _stage_quadrature(power, w_of_t, duration, h)
        held = _held_end_speed(power, w_of_t, duration, h)
        errors[h] = (staged / harvest - 1, held / harvest - 1)
    print({h: (f"{s:+.4%}", f"{e:+.4%}") for h, (s, e) in errors.items()})
    assert all(abs(staged) < 2e-3 for staged, _ in errors.values())
    assert abs(errors[2e-3][1]) > 10 * abs(errors[2e-3][0])


LAW_SCENARIO = Path(__file__).parents[2] / "docs/design_notes/wltc_budget_law.toml"
WLTC = Path(__file__).parents[2] / "scenarios/wltc_budget.toml"


def test_the_lines_are_the_rectifiers_own():
    """The rectifier block's lines (its kernel's) are the tangents the law was checked with."""
    p = np.asarray(ShaftLawActiveRectifier("r").kernel_parameters(), dtype=float)
    got = active_bridge_lines(p, np.array([0.0, R_G, V_DC, R_DC]))
    # the block draws I_q from the storage: its lines sit R_dc*I_q lower
    i_q = 1e-6
    off = tangent_line(rectifier_point(SWITCH_ELEMENT, 0.0, i_q, 1e-3, R_G, V_DC, R_DC))
    on = tangent_line(rectifier_point(SWITCH_ELEMENT, 0.0, i_q, V_DC + 10.0, R_G, V_DC, R_DC))
    assert got == pytest.approx((*off, *on), rel=1e-12, abs=1e-15)
    assert got[1] > 1e6 and got[3] == pytest.approx(2 * R_ON + R_DC, rel=1e-6)


def test_the_law_is_opt_in_and_swaps_only_declaring_classes():
    """Without the option the blocks are the shipped ones; with it the driver, the generator
    and its load run their declared variants, the rest of the chain as it was."""
    shipped = scenario.load(str(WLTC)).build()
    law_system = scenario.load(str(LAW_SCENARIO)).build()
    kinds = {n: type(b) for n, b in law_system.components.items()}
    assert {n: type(b) for n, b in shipped.components.items()} == {
        **kinds,
        "pendulum": DoublePendulum,
        "generator": DCGenerator,
        "rectifier": ActiveRectifier,
    }
    assert kinds["pendulum"] is ShaftLawDoublePendulum
    assert kinds["generator"] is ShaftLawGenerator
    assert kinds["rectifier"] is ShaftLawActiveRectifier
    assert [c.shaft_law for c in (kinds["pendulum"], kinds["generator"], kinds["rectifier"])] == [
        "accepts",
        "provides",
        "lines",
    ]


def _law_scenario(tmp_path, extends, value="true"):
    path = tmp_path / "law.toml"
    path.write_text(f'[scenario]\nextends = "{extends}"\n[coupling]\nshaft_law = {value}\n')
    return path


def test_a_block_without_the_law_is_refused_by_name(tmp_path):
    """The BAT54 bridge declares no lines: asking for the law is one line naming it."""
    path = _law_scenario(tmp_path, WLTC.parent / "wltc_budget_bat54.toml")
    with pytest.raises(ConfigError) as err:
        scenario.load(str(path)).build()
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    assert "'rectifier'" in message and "does not declare the load's torque law" in message


def test_the_option_is_a_bool(tmp_path):
    path = _law_scenario(tmp_path, WLTC, '"yes"')
    with pytest.raises(ConfigError, match=r"shaft_law must be true or false, got 'yes'"):
        scenario.load(str(path)).build()


def _terms(balance, component):
    return {
        m: e for c, k, m, e in balance.terms.itertuples(index=False) if c == component and k != "in"
    }


def test_every_bond_of_a_wltc_window_closes():
    """WLTC's first 16 s with the store at 0.6 V (the bridge conducts from ~22 rad/s), 2 ms:
    every bond's two sides book the same stage quadrature, so
    - the shaft and terminal bonds close exactly (the same increments on both sides);
    - the generator's and the rectifier's own ledgers close to rounding (the law's rates sum
      to tau*w at every stage; the rectifier's split of dW is an identity);
    - the dc bond closes to the storage's voltage drift within a step and its ESR's
      (mean current)^2 for the mean of i^2: 1.7e-5 of the harvest measured, where booking
      the rail's energy without R_dc*i^2 would leave 4.1e-4 (under the held point's books
      the terminal bond was 4.5 % of the harvest)."""
    sc = dataclasses.replace(scenario.load(str(LAW_SCENARIO)), duration_s=16.0)
    balance = run(sc, {"storage.initial_voltage_V": 0.6}, step_s=2e-3, engine="compiled").balance
    coupling = dict(balance.coupling.itertuples(index=False))
    gen, rect = _terms(balance, "generator"), _terms(balance, "rectifier")
    harvest = -gen["terminal"]
    assert harvest > 1e-4  # [J]: the bridge conducted
    assert coupling["generator.shaft <-> pendulum.shaft"] == 0.0
    assert coupling["generator.terminal <-> rectifier.terminal"] == 0.0
    assert abs(coupling["rectifier.dc <-> storage.dc"]) < 1e-4 * harvest
    losses = gen["copper"] + gen["friction"] + gen["conversion"] + gen["magnetic"]
    assert gen["shaft"] - harvest - losses == pytest.approx(0.0, abs=1e-15)
    assert rect["terminal"] + rect["dc"] - rect["switches"] - rect["quiescent"] == pytest.approx(
        0.0, abs=1e-15
    )
    assert rect["switches"] > 0.0


def test_the_summary_names_the_law_s_blocks_only_when_it_ran():
    """summary.json says which blocks took their part in the law; without it, no such key."""
    sc = dataclasses.replace(scenario.load(str(LAW_SCENARIO)), duration_s=0.01)
    assert run(sc, step_s=2e-3).summary()["shaft_law"] == {
        "pendulum": "accepts",
        "generator": "provides",
        "rectifier": "lines",
    }
    shipped = dataclasses.replace(scenario.load(str(WLTC)), duration_s=0.01)
    assert "shaft_law" not in run(shipped, step_s=2e-3).summary()


@pytest.mark.slow
def test_the_law_chain_is_bit_identical_on_both_engines():
    """The law's path through the generated pendulum, the generator's and the rectifier's
    kernels, on WLTC's first 16 s with a store at 0.6 V: the Python master and the compiled
    loop end in the same states, bit for bit."""
    sc = dataclasses.replace(scenario.load(str(LAW_SCENARIO)), duration_s=16.0)
    final = {}
    for engine in ("python", "compiled"):
        result = run(sc, {"storage.initial_voltage_V": 0.6}, step_s=2e-3, engine=engine)
        final[engine] = result.final_states(["pendulum", "generator", "rectifier", "storage"])
    for name, saved in final["python"].items():
        np.testing.assert_array_equal(saved[1]["x"], final["compiled"][name][1]["x"])


@njit
def _compiled_tanh(s):
    return math.tanh(s)


@pytest.mark.parametrize("w_s", [1.0, 0.3, 7.1e-3, 3.3e2])
def test_the_friction_sign_is_tanh_to_one_ulp_of_one(w_s):
    """The law's tanh(w/w_s) is within 2^-52 of the compiled tanh (the largest difference on
    this grid is that, first at |w/w_s| = 0.554), odd to the bit, and beyond |w| = 20 w_s, also at
    the floats next to the bound, tanh's +-1 to the bit."""
    bound = 20.0 * w_s
    edge = [bound, *np.nextafter(bound, [0.0, np.inf]), *(20.0 * np.nextafter(w_s, [0.0, np.inf]))]
    s = np.concatenate([np.linspace(0.0, 60.0, 240001), np.geomspace(1e-300, 1e300, 20000)])
    w = np.concatenate([w_s * s, edge])
    got = np.array([friction_sign(v, w_s) for v in w])
    tanh = np.array([_compiled_tanh(v / w_s) for v in w])
    np.testing.assert_allclose(got, tanh, rtol=0.0, atol=2.0**-52)
    np.testing.assert_array_equal(got[np.abs(tanh) == 1.0], tanh[np.abs(tanh) == 1.0])
    np.testing.assert_array_equal(got[w >= bound], 1.0)
    np.testing.assert_array_equal(np.array([friction_sign(-v, w_s) for v in w]), -got)
    assert math.isnan(friction_sign(math.nan, w_s))


def test_the_law_converges_to_the_shipped_chain():
    """At 0.125 ms both couplings are converged on WLTC's first 16 s (store at 0.6 V), so they
    must agree: the harvest to 5.3e-5 and the store's voltage rise to 1.8e-4 (measured with
    the law's scenario at input_order = 1, the accelerations' step mean; at input_order = 0,
    before: 7.5e-6 and 1.1e-4; the shipped chain, held, takes the rim one step ahead: which
    of the two carries the 5.3e-5 was not separated).  Had the rectifier left out the bridge's
    reverse current (-V_dc/R_off, which the shipped one books), the rise would differ by
    2.3e-3.  At 2 ms the law is +0.0051 % off it (+0.10 % at input_order = 0), the held
    coupling +0.70 %."""
    results = {}
    for path in (WLTC, LAW_SCENARIO):
        sc = dataclasses.replace(scenario.load(str(path)), duration_s=16.0)
        r = run(sc, {"storage.initial_voltage_V": 0.6}, step_s=1.25e-4, engine="compiled")
        harvest = -_terms(r.balance, "generator")["terminal"]
        rise = float(r.final_states(["storage"])["storage"][1]["x"][0]) - 0.6
        results[path] = harvest, rise
    (harvest, rise), (law_harvest, law_rise) = results[WLTC], results[LAW_SCENARIO]
    assert harvest > 2e-4 and rise > 1e-3  # [J], [V]: the bridge conducted, the store charged
    assert law_harvest == pytest.approx(harvest, rel=1e-4)
    assert law_rise == pytest.approx(rise, rel=5e-4)
