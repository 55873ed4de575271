"""The rectifiers' and the PMIC's kernels (cosim.components.electrical.bridge, schottky_bridge,
active_rectifier, pmic): the compiled Wright omega against scipy's, the diode solve, the
blocks against the bridge's operating point, and the compiled loop against the Python master."""

from __future__ import annotations

import math

import numpy as np
import pytest
from comparisons import assert_staged_is_plain
from numba import njit
from scipy.special import wrightomega

from cosim.block import energy, inp, out, param
from cosim.components.electrical.active_rectifier import ActiveRectifier
from cosim.components.electrical.bridge import (
    DIODE,
    SWITCH,
    Switch,
    _newton_point,
    bridge_point,
    junction_limit,
    operating_point,
    solve_exp_linear,
    wright_omega,
)
from cosim.components.electrical.pmic import COLD, OPEN, REGULATED, HarvestingPMIC
from cosim.components.electrical.schottky_bridge import SchottkyBridge
from cosim.components.generator import DCGenerator
from cosim.engine import CompiledMaster
from cosim.errors import SimulationError
from cosim.kernel import Kernel, KernelBlock
from cosim.master import Master
from cosim.system import System

RECTIFIERS = {"bridge": SchottkyBridge, "active": ActiveRectifier, "pmic": HarvestingPMIC}


def arguments():
    """Real arguments from -1e300 to 1e300: both tails, the interval edges, a dense middle."""
    edges = [
        -50.0,
        -2.0,
        1.0,
        1e20,
        0.0,
        -0.0,
        -1.0,
        math.nextafter(-50.0, 0),
        math.nextafter(-2.0, -3),
        math.nextafter(1.0, 0),
        math.nextafter(1e20, 0),
    ]
    return np.concatenate(
        [
            -np.logspace(-300, 300, 6001),
            np.logspace(-300, 300, 6001),
            np.linspace(-60.0, 40.0, 100001),
            edges,
        ]
    )


def test_wright_omega_equals_scipy_over_the_real_line():
    z = arguments()
    ours = np.array([wright_omega(float(v)) for v in z])
    theirs = wrightomega(z)
    nonzero = theirs != 0
    assert np.all(ours[~nonzero] == 0)  # exp underflows far below -50
    rel = np.abs(ours[nonzero] - theirs[nonzero]) / theirs[nonzero]
    assert rel.max() <= 1e-14
    # and it solves w + ln(w) = z to rounding where w is a normal number
    ok = (ours > 1e-300) & (z < 1e300)
    residual = np.abs(ours[ok] + np.log(ours[ok]) - z[ok]) / np.maximum(1.0, np.abs(z[ok]))
    assert residual.max() < 4e-16 * 8


def test_wright_omega_special_values():
    assert math.isnan(wright_omega(math.nan))
    assert wright_omega(math.inf) == math.inf
    assert wright_omega(-math.inf) == 0.0
    assert wright_omega(1.0) == 1.0  # 1 + ln 1 = 1
    assert wright_omega(-750.0) == 0.0 and wright_omega(-700.0) == math.exp(-700.0)


@pytest.mark.parametrize("c", [-1e3, -30.0, -1.0, 0.0, 1e-3, 0.3, 2.0, 30.0, 1e4])
def test_exp_linear_solve_has_no_overflow_and_closes_its_equation(c):
    """k x + b exp(x/a) = c for a BAT54-like junction (a = 26 mV, b = 2e-8 A ohm), as the
    diode's current at a voltage needs it, far into exp's overflow."""
    k, b, a = 1.0 + 1.15 * 2e-8, 1.15 * 2.2e-8, 0.0265
    x, e = solve_exp_linear(k, b, c, a)
    assert np.isfinite(x) and np.isfinite(e)
    assert e == pytest.approx(math.exp(x / a), rel=1e-12 * max(1.0, abs(x / a)))
    assert k * x + b * e == pytest.approx(c, rel=1e-14, abs=1e-18)


def test_bridge_kernel_is_the_python_operating_point_and_a_nan_is_an_error():
    element = Switch(1.0, 1e7, 5e-3)
    python = operating_point(element, 3.0, 60.5, 2.0, 0.1)
    compiled = bridge_point((1.0, 1.0, 1e7, 5e-3, 0.0), 3.0, 60.5, 2.0, 0.1)
    assert (
        python.current_A,
        python.voltage_V,
        python.resistance_ohm,
        python.dc_current_A,
        python.dc_voltage_V,
    ) == compiled
    assert all(
        math.isnan(v)
        for v in bridge_point((DIODE, 2e-8, 0.026, 1.0, 1e-8), math.nan, 60.5, 2.0, 0.1)
    )
    with pytest.raises(SimulationError, match="no operating point"):
        operating_point(element, math.nan, 60.5, 2.0, 0.1)


ELEMENTS = {
    "BAT54": (DIODE, 2.2177e-8, 1.0283 * 8.617333262e-5 * 298.15, 1.1544, 1.9112e-8),
    "body diode": (DIODE, 1e-10, 1.3 * 8.617333262e-5 * 298.15, 1.0, 1e-7),
    "switch": (SWITCH, 1.0, 1e7, 5e-3, 0.0),
    "front end": (SWITCH, 1.0, 1e7, 0.0, 0.0),
}


@pytest.mark.parametrize("name", ELEMENTS)
def test_closed_form_point_is_the_newton_point(name):
    """Below the reverse element's knee the point is in closed form: it equals Newton's
    method on D(r) to rounding (currents relative to |i_ac| + |i_dc|, voltages likewise)."""
    element = ELEMENTS[name]
    rng = np.random.default_rng(7)
    n = 4000
    emf = np.concatenate(
        [rng.uniform(-8, 8, n), rng.normal(0, 0.5, n), rng.uniform(-1e-3, 1e-3, 200), [0.0]]
    )
    v_dc = rng.uniform(0.0, 5.5, len(emf))
    r_s, r_dc = rng.uniform(5, 100, len(emf)), rng.uniform(0, 1, len(emf))
    fast = np.array([bridge_point(element, *a) for a in zip(emf, r_s, v_dc, r_dc)])
    newton = np.array([_newton_point(element, *a) for a in zip(emf, r_s, v_dc, r_dc)])
    assert np.all(np.isfinite(fast))
    currents = np.abs(newton[:, 0]) + np.abs(newton[:, 3]) + 1e-300
    voltages = np.abs(newton[:, 1]) + np.abs(newton[:, 4]) + 1e-300
    assert np.max(np.abs(fast[:, [0, 3]] - newton[:, [0, 3]]).max(axis=1) / currents) < 1e-13
    assert np.max(np.abs(fast[:, [1, 4]] - newton[:, [1, 4]]).max(axis=1) / voltages) < 1e-13
    assert np.max(np.abs(fast[:, 2] - newton[:, 2]) / np.abs(newton[:, 2])) < 1e-13


def test_junction_limit_keeps_the_exponential_below_rounding():
    _, i_s, a, series, g = ELEMENTS["BAT54"]
    t_lin = junction_limit(ELEMENTS["BAT54"])
    assert math.exp(t_lin) <= 1e-16 and i_s * math.exp(t_lin) / a <= 1e-16 * g
    assert junction_limit(ELEMENTS["switch"]) == 0.0


@pytest.mark.parametrize("name", RECTIFIERS)
def test_block_outputs_are_the_operating_point_of_their_inputs(name):
    block = RECTIFIERS[name]("r")
    block.initialize(0.0)
    block.set_inputs(
        {
            "emf_V": np.asarray(3.0),
            "source_resistance_ohm": np.asarray(60.5),
            "dc_source_voltage_V": np.asarray(2.0 if name != "pmic" else 0.5),
            "dc_resistance_ohm": np.asarray(0.1),
        }
    )
    o = block.get_outputs()
    if name == "pmic":  # cold start: the front end regulated at V_cs into the boost
        element, v_dc, r_dc = Switch(1.0, 1e7, 0.0), 0.33, 0.0
    else:
        element, v_dc, r_dc = block.element(), 2.0 - (1e-6 * 0.1 if name == "active" else 0.0), 0.1
    p = operating_point(element, 3.0, 60.5, v_dc, r_dc)
    assert float(o["terminal_current_A"]) == p.current_A
    assert float(o["terminal_voltage_V"]) == p.voltage_V
    assert float(o["terminal_resistance_ohm"]) == p.resistance_ohm
    assert float(o["terminal_source_voltage_V"]) == p.source_voltage_V


@pytest.mark.parametrize("name", ["bridge", "active"])
def test_staged_kernel_is_the_kernel_bit_for_bit(name):
    """outputs and advance through the stage's w (cosim.kernel.Staged, what the compiled loop
    calls) give the floats the plain kernel gives, in both of the active bridge's modes, at a
    zero emf, reverse and forward conduction."""
    block = RECTIFIERS[name]("r")
    block.initialize(0.0)
    x0 = np.array([1e-3, -2e-3, 3e-4, 1e-6])
    emfs, v_dcs = (-9.0, -0.3, -0.0, 0.0, 1e-9, 0.4, 3.0, 25.0), (0.2, 0.5, 2.5)
    assert_staged_is_plain(block, x0, [(emf, 60.5, v_dc, 0.1) for emf in emfs for v_dc in v_dcs])


def test_batched_pmic_equals_its_scalar_variants_in_every_mode():
    storage = [0.5, 3.0, 5.2]  # cold start, running (sampling), overvoltage
    batch = HarvestingPMIC("p", batch_shape=(3,))
    batch.initialize(0.0)
    batch.set_inputs(
        {
            "emf_V": np.full(3, 2.0),
            "dc_source_voltage_V": np.array(storage),
            "dc_resistance_ohm": np.full(3, 0.1),
            "source_resistance_ohm": np.full(3, 60.5),
        }
    )
    assert list(batch.mode()[0]) == [COLD, OPEN, OPEN]
    for _ in range(300):
        batch.do_step(batch.time, 1e-3)
    assert list(batch.mode()[0]) == [COLD, REGULATED, OPEN]
    out_batch = batch.get_outputs()
    for k, v in enumerate(storage):
        one = HarvestingPMIC("p")
        one.initialize(0.0)
        one.set_inputs(
            {
                "emf_V": np.asarray(2.0),
                "dc_source_voltage_V": np.asarray(v),
                "dc_resistance_ohm": np.asarray(0.1),
            }
        )
        for _ in range(300):
            one.do_step(one.time, 1e-3)
        o = one.get_outputs()
        for key in o:
            assert out_batch[key][k] == float(o[key]), key


# -- the compiled loop --------------------------------------------------------------------------


@njit(cache=True)
def _drive_outputs(p, x, u, y):
    y[0] = p[0] * math.sin(2 * math.pi * p[1] * x[0])


@njit(cache=True)
def _drive_advance(p, x, u, t, h):
    x[0] = t + h


class KDrive(KernelBlock):
    """Prescribed shaft speed W sin(2 pi f t) [rad/s]."""

    variables = (
        param("amplitude_rad_s", 72.0, "rad/s", "W"),
        param("frequency_Hz", 2.5, "Hz", "f"),
        out("shaft_speed_rad_s", "rad/s", "speed"),
    )
    kernel = Kernel(_drive_outputs, _drive_advance)
    state_names = ("t",)

    def kernel_initial_state(self):
        return [self.time]


@njit(cache=True)
def _cap_outputs(p, x, u, y):
    y[0], y[1], y[2], y[3] = x[0], p[1], x[0], x[1]


@njit(cache=True)
def _cap_advance(p, x, u, t, h):
    i = u[0] - p[3] * u[1]
    x[1] += (x[0] + p[1] * i) * i * h
    x[0] += i * h / p[0]


class KCapacitor(KernelBlock):
    """Ideal capacitor behind an ESR with a constant load switched by ``supply_enable``."""

    variables = (
        param("capacitance_F", 1e-3, "F", "C"),
        param("esr_ohm", 0.3, "Ohm", "ESR"),
        param("initial_voltage_V", 2.5, "V", "v0"),
        param("load_A", 2e-5, "A", "load"),
        inp("dc_current_A", "A", "charge current"),
        inp("supply_enable", "1", "load on", start=1.0),
        out("dc_source_voltage_V", "V", "v"),
        out("dc_resistance_ohm", "Ohm", "ESR"),
        out("voltage_V", "V", "v"),
        energy("port", "dc", "received"),
    )
    kernel = Kernel(_cap_outputs, _cap_advance)
    state_names = ("v", "E")

    def kernel_initial_state(self):
        return [self.params["initial_voltage_V"], 0.0]


CHAINS = {  # (rectifier parameters, capacitor's initial voltage, drive amplitude): all modes in 1 s
    "bridge": ({}, 2.5, 160.0),
    "active": ({}, 0.49, 100.0),  # body diodes, then the switches
    "pmic": (
        {"mppt_period_s": 0.3, "mppt_sample_s": 0.05},
        1.72,
        72.0,
    ),  # cold start, MPPT, load switch
}


def chain(name):
    params, v0, amplitude = CHAINS[name]
    comps = {
        "drive": KDrive("drive", {"amplitude_rad_s": amplitude}),
        "generator": DCGenerator("generator"),
        "rectifier": RECTIFIERS[name]("rectifier", params),
        "storage": KCapacitor("storage", {"initial_voltage_V": v0}),
    }
    conns = [
        "drive -> generator",
        "generator -> rectifier",
        "rectifier -> generator",
        "rectifier -> storage",
        "storage -> rectifier",
    ]
    if name == "pmic":
        conns.append("rectifier.load_enable -> storage.supply_enable")
    return System(comps, conns)


@pytest.mark.parametrize("name", RECTIFIERS)
def test_compiled_loop_equals_the_python_master(name):
    record = [f"rectifier.{v}" for v in RECTIFIERS[name]("r").names("output")] + [
        "storage.voltage_V"
    ]
    runs = []
    for cls in (Master, CompiledMaster):
        master = cls(chain(name), 1e-3, iterate=[["generator", "rectifier"]])
        runs.append((master.run(1.0, record=record), master.iterations))
    (a, ia), (b, ib) = runs
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    assert ia == ib
    if name == "pmic":  # every mode was visited
        assert {0.0, 0.33} < set(np.round(b["rectifier.input_regulation_V"], 2))
        assert set(b["rectifier.load_enable"]) == {0.0, 1.0}
    if name == "active":
        assert b["storage.voltage_V"].iloc[0] < 0.5 < b["storage.voltage_V"].iloc[-1]
