"""The BQ25570-class PMIC behind a real front end (cosim.components.electrical.pmic:
BoostChargerPMIC behind a BAT54 bridge or a storage-supplied active bridge): the coupled
blocks against the operating point of the bridge's four elements solved by hand (Kirchhoff
at the bridge's nodes, each element's law by brentq, independent of cosim's bridge
solution), nothing through the bridge below its conduction, and the chains' energy balance.
"""

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from comparisons import assert_same_result
from conftest import shortened
from scipy.optimize import brentq, root

from cosim.components.electrical.pmic import COLD, OPEN, BoostChargerPMIC, HarvestingPMIC
from cosim.components.electrical.schottky_bridge import BAT54, SchottkyBridge
from cosim.components.electrical.supplied_active_rectifier import SuppliedActiveRectifier
from cosim.run import run, run_batch

ROOT = Path(__file__).resolve().parents[3]
H = 1e-3  # step [s]
R_G = 60.5  # generator armature resistance [Ohm] (16N78 datasheet)
V_STORE = 3.0  # a charged storage: the boost runs and samples V_oc at once [V]
SAMPLED = 300  # steps past the 256 ms open-circuit window
R_OPEN = 1e7  # the PMIC's open input [Ohm]
I_Q_PMIC = 0.49e-6  # [A]

# -- the elements' laws, by hand -----------------------------------------------------------


def bat54_current(u):
    """BAT54 (the SchottkyBridge's datasheet fit at 25 degC): I at the element voltage u [V],
    the junction voltage found by brentq on u = V_j + R_s*I(V_j)."""
    i_s, r_s = BAT54["saturation_current_A"], BAT54["series_resistance_ohm"]
    a = BAT54["ideality"] * 8.617333262e-5 * 298.15
    g = (BAT54["reverse_current_A"] - i_s) / BAT54["reverse_voltage_V"]

    def junction(v_j):
        return i_s * math.expm1(v_j / a) + g * v_j

    if u == 0:
        return 0.0
    v_j = brentq(lambda v: v + r_s * junction(v) - u, min(u, 0.0), max(u, 0.0), xtol=1e-15)
    return junction(v_j)


def switch_current(u, r_on=1.0, r_off=1e7, v_on=5e-3):
    """The active bridge's comparator-driven MOSFET (its EST defaults), piecewise linear."""
    return u / r_off if u <= v_on else v_on / r_off + (u - v_on) / r_on


def bridge_by_kirchhoff(element, emf, v_dc=None, load_ohm=None):
    """The full bridge (elements a->p, b->p, n->a, n->b) between the source (emf, R_G) and the
    DC side held at v_dc, or a load_ohm resistor: (i_dc [A], V_dc [V]) by Powell's hybrid
    method on KCL at the AC nodes a, b (and p for the resistor), rail n at 0 V."""

    def kcl(z):
        v_a, v_b = z[0], z[1]
        v_p = v_dc if load_ohm is None else z[2]
        i_src = (emf - (v_a - v_b)) / R_G
        rows = [
            i_src + element(-v_a) - element(v_a - v_p),
            -i_src + element(-v_b) - element(v_b - v_p),
        ]
        if load_ohm is not None:
            rows.append(element(v_a - v_p) + element(v_b - v_p) - v_p / load_ohm)
        return rows

    v_guess = v_dc if load_ohm is None else 0.9 * abs(emf)
    guess = [(v_guess + emf) / 2, (v_guess - emf) / 2] + ([v_guess] if load_ohm else [])
    solution = root(kcl, guess, method="hybr", options={"xtol": 1e-13})
    z = solution.x
    assert max(abs(r) for r in kcl(z)) < 1e-15  # amperes: converged
    v_p = v_dc if load_ohm is None else z[2]
    return element(z[0] - v_p) + element(z[1] - v_p), v_p


def efficiency_by_hand(power_W, input_V):
    """The module's efficiency table (EST, from the datasheet's curves) read by np.interp."""
    eta = np.interp(math.log10(power_W), [-6, -5, -4, -3], [0.30, 0.50, 0.75, 0.85])
    return eta - 0.15 * min(max((0.5 - input_V) / 0.3, 0.0), 1.0)


# -- the coupled blocks --------------------------------------------------------------------


def front_end(kind, **pmic_parameters):
    rectifier = {"bat54": SchottkyBridge, "active": SuppliedActiveRectifier}[kind]("rectifier")
    pmic = BoostChargerPMIC("pmic")
    pmic.set_parameters(pmic_parameters)
    for b in (rectifier, pmic):
        b.initialize(0.0)
    return rectifier, pmic


def step_chain(rectifier, pmic, emf, v_store, t):
    """One Gauss-Seidel step of rectifier and PMIC at a constant emf and storage voltage (no
    ESR): the PMIC's input pair to the rectifier, the rectifier's DC point back."""
    f = np.float64
    pmic.set_inputs({"dc_source_voltage_V": f(v_store), "dc_resistance_ohm": f(0.0)})
    pair = pmic.get_outputs()
    inputs = {
        "emf_V": f(emf),
        "source_resistance_ohm": f(R_G),
        "dc_source_voltage_V": pair["input_source_voltage_V"],
        "dc_resistance_ohm": pair["input_resistance_ohm"],
    }
    if isinstance(rectifier, SuppliedActiveRectifier):
        inputs["controller_supply_voltage_V"] = pair["vstor_voltage_V"]
    rectifier.set_inputs(inputs)
    dc = rectifier.get_outputs()
    pmic.set_inputs(
        {
            "input_current_A": dc["dc_current_A"],
            "input_voltage_V": dc["dc_voltage_V"],
            "vstor_load_current_A": dc.get("controller_current_A", f(0.0)),
        }
    )
    out = pmic.get_outputs()
    rectifier.do_step(t, H)
    pmic.do_step(t, H)
    return dc, out


def run_chain(kind, emf, v_store, n, **pmic_parameters):
    rectifier, pmic = front_end(kind, **pmic_parameters)
    for k in range(n):
        dc, out = step_chain(rectifier, pmic, emf, v_store, k * H)
    return rectifier, pmic, dc, out


ELEMENTS = {"bat54": bat54_current, "active": switch_current}


@pytest.mark.parametrize("kind", ELEMENTS)
@pytest.mark.parametrize("emf", [0.55, 1.0, 1.66, -1.0])
def test_regulated_input_power_equals_the_hand_solved_bridge_point(kind, emf):
    element = ELEMENTS[kind]
    v_oc = bridge_by_kirchhoff(element, emf, load_ohm=R_OPEN)[1]  # sampled with the input open
    v_reg = 0.5 * v_oc
    i_in, v_in = bridge_by_kirchhoff(element, emf, v_dc=v_reg)
    rectifier, pmic, dc, out = run_chain(kind, emf, V_STORE, SAMPLED + 1)
    assert pmic.converting()
    assert float(out["input_regulation_V"]) == pytest.approx(v_reg, rel=1e-9)
    assert float(dc["dc_current_A"]) == pytest.approx(i_in, rel=1e-7)
    p_in = v_in * i_in
    eta = efficiency_by_hand(p_in, v_reg)
    i_q = I_Q_PMIC + (1e-6 if kind == "active" else 0.0)  # the comparators from the storage
    assert float(out["dc_current_A"]) == pytest.approx(eta * p_in / V_STORE - i_q, rel=1e-7)


@pytest.mark.parametrize("offset", [-0.1, 0.05])
def test_the_efficiency_offset_shifts_the_curve(offset):
    """``efficiency_offset`` adds to the curve's efficiency at the same operating point."""
    emf = 1.0
    v_reg = 0.5 * bridge_by_kirchhoff(bat54_current, emf, load_ohm=R_OPEN)[1]
    i_in, v_in = bridge_by_kirchhoff(bat54_current, emf, v_dc=v_reg)
    out = run_chain("bat54", emf, V_STORE, SAMPLED + 1, efficiency_offset=offset)[3]
    eta = efficiency_by_hand(v_in * i_in, v_reg) + offset
    expected = eta * v_in * i_in / V_STORE - I_Q_PMIC
    assert float(out["dc_current_A"]) == pytest.approx(expected, rel=1e-7)


@pytest.mark.parametrize(
    "v_store, mode, share",
    [(1.0, "cold start", 1.0), (5.2, "full", 1.0), (0.05, "cold start", 0.5)],
)
def test_the_quiescent_current_is_drawn_in_every_mode(v_store, mode, share):
    """The datasheet's I_q is the chip's supply current: drawn in cold start (below V_chgen)
    and with a full storage (above V_ov) too, and below V_floor = 0.1 V as the resistor
    V_floor/I_q (at 0.05 V half of it).  No EMF: nothing is converted."""
    n = 3
    rectifier, pmic, dc, out = run_chain("bat54", 0.0, v_store, n)
    assert pmic.mode()[0] == {"cold start": COLD, "full": OPEN}[mode]
    i_q = I_Q_PMIC * share
    assert float(out["dc_current_A"]) == pytest.approx(-i_q, rel=1e-12)
    e_q = float(pmic.get_outputs()["E_loss_quiescent_J"])
    assert e_q == pytest.approx(v_store * i_q * n * H, rel=1e-12)  # R_dc = 0: V = v_s


@pytest.mark.parametrize("emf", [0.55, 1.0, 1.66])
def test_a_real_front_end_stays_below_the_ideal_bound(emf):
    ideal = HarvestingPMIC("ideal")
    ideal.initialize(0.0)
    inputs = {"emf_V": emf, "source_resistance_ohm": R_G, "dc_source_voltage_V": V_STORE}
    for k in range(SAMPLED + 1):
        ideal.set_inputs({n: np.float64(v) for n, v in inputs.items()})
        before = ideal.get_outputs()
        ideal.do_step(k * H, H)
    after = ideal.get_outputs()
    # the boost's input power: what entered at the terminals less the ideal bridge's loss
    p_bound = sum(
        sign * float(after[n] - before[n]) / H
        for sign, n in ((1, "E_port_terminal_J"), (-1, "E_loss_frontend_J"))
    )
    inputs = {}
    for kind in ELEMENTS:
        dc = run_chain(kind, emf, V_STORE, SAMPLED + 1)[2]
        inputs[kind] = float(dc["dc_voltage_V"] * dc["dc_current_A"])
    assert 0 < inputs["bat54"] < inputs["active"] < p_bound


@pytest.mark.parametrize("kind", ELEMENTS)
@pytest.mark.parametrize("v_store", [V_STORE, 0.0])  # MPPT, and cold start at V_cs = 0.33 V
def test_below_the_bridges_conduction_the_pmic_gets_nothing(kind, v_store):
    emf, n = 0.10, SAMPLED + 50
    rectifier, pmic, dc, out = run_chain(kind, emf, v_store, n)
    o = pmic.get_outputs()
    assert not pmic.converting()  # the boost paused (or never had a V_reg to hold)
    assert abs(float(o["E_port_input_J"])) < emf**2 / R_OPEN * n * H  # the open input's
    assert float(o["E_loss_conversion_J"]) == 0.0
    i_q = 0.0 if v_store == 0.0 else I_Q_PMIC + (1e-6 if kind == "active" else 0.0)
    assert float(out["dc_current_A"]) == pytest.approx(-i_q, abs=1e-18)  # no charge at all


@pytest.mark.parametrize("kind", ELEMENTS)
def test_the_pmic_resumes_once_the_input_is_back_above_v_reg(kind):
    rectifier, pmic = front_end(kind)
    emfs = [1.0] * (SAMPLED + 1) + [0.1] * 5 + [1.0] * 5
    charge = []
    for k, emf in enumerate(emfs):
        charge.append(float(step_chain(rectifier, pmic, emf, V_STORE, k * H)[1]["dc_current_A"]))
    assert charge[SAMPLED] > 0  # regulating at 1 V
    assert max(charge[SAMPLED + 2 : SAMPLED + 6]) < 0  # paused: only the draws
    assert charge[-1] == pytest.approx(charge[SAMPLED], rel=1e-9)  # regulating again


@pytest.mark.parametrize("kind", ELEMENTS)
def test_pmic_ledger_closes_with_a_varying_emf(kind):
    rectifier, pmic = front_end(kind)
    rng = np.random.default_rng(7)
    for k, emf in enumerate(rng.normal(0.0, 1.5, 3000)):
        step_chain(rectifier, pmic, emf, V_STORE, k * H)
    o = pmic.get_outputs()
    ports = sum(float(o[k]) for k in ("E_port_input_J", "E_port_dc_J", "E_port_vstor_J"))
    losses = sum(float(o[k]) for k in o if k.startswith("E_loss_"))
    assert ports == pytest.approx(losses, rel=1e-12)
    assert float(o["E_port_input_J"]) > 0 and float(o["E_port_dc_J"]) < 0


@pytest.mark.parametrize(
    "name", ["chain_pmic_bat54_supercap_tpms", "chain_pmic_active_supercap_tpms"]
)
def test_chain_energy_balance(name):
    sc = shortened(ROOT / "scenarios" / f"{name}.toml", 4.0)
    result = run(sc)
    balance = result.balance.as_dict()
    assert abs(balance["relative_residual"]) < 1e-3
    assert abs(balance["unexplained_J"]) < 1e-9  # the blocks' own ledgers close
    bonds = balance["coupling_by_bond_J"]
    assert bonds["pmic.input <-> rectifier.dc"] == pytest.approx(0.0, abs=1e-15)
    if "active" in name:
        assert bonds["pmic.vstor <-> rectifier.controller"] == pytest.approx(0.0, abs=1e-15)
    energy = result.summary()["energy_J"]
    assert energy["pmic.E_port_input_J"] == pytest.approx(-energy["rectifier.E_port_dc_J"])


@pytest.mark.slow
def test_an_fmu_rectifier_drives_the_pmic_as_the_block_does(tmp_path):
    """The front end may be an FMU: the BAT54 bridge exported as one, in front of the PMIC,
    gives the block's energies (python master for both)."""
    export = pytest.importorskip("cosim.export.fmu")
    pytest.importorskip("pythonfmu3")
    pytest.importorskip("fmpy")
    fmu = export.build_fmu(SchottkyBridge, tmp_path, fmi_version=3)
    sc = shortened(ROOT / "scenarios" / "chain_pmic_bat54_supercap_tpms.toml", 1.0)
    block_run = run(sc, engine="python")
    sc.components = copy.deepcopy(sc.components)
    sc.components["rectifier"] = {"type": str(fmu)}
    fmu_run = run(sc)
    for key in ("rectifier.E_port_dc_J", "pmic.E_port_input_J", "storage.E_port_dc_J"):
        assert fmu_run.summary()["energy_J"][key] == pytest.approx(
            block_run.summary()["energy_J"][key], rel=1e-9
        )
    assert block_run.summary()["energy_J"]["pmic.E_port_input_J"] > 0  # something flowed


def test_each_variant_of_a_front_end_batch_is_its_single_run():
    """Cold start behind unsupplied body diodes and MPPT behind supplied switches in one batch
    (compiled engine) equal their single runs."""
    sc = shortened(ROOT / "scenarios" / "chain_pmic_active_supercap_tpms.toml", 0.5)
    values = [0.0, 2.5]
    batch = run_batch(sc, [{"storage.initial_voltage_V": v} for v in values])
    for value, batched in zip(values, batch):
        assert_same_result(batched, run(sc, {"storage.initial_voltage_V": value}), rtol=1e-12)
