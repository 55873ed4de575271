"""How much energy reaches the storage through each front end: the BAT54 bridge, the active
bridge, the BQ25570-class PMIC behind its ideal front end (an upper bound no circuit
reaches), and the PMIC behind a BAT54 bridge or a storage-supplied active bridge.  Drives:
the thesis transient (20 s), the bench at 70 rpm (12 s) and the WLTC class 3b cycle
(1800 s); the supercapacitor starts at 2.5 V (an operating node), and for the two short
drives also empty.

    python examples/compare_rectifiers.py [WORKERS]   # prints a Markdown table

Each case is a shipped scenario (``chain_*_supercap_tpms.toml``, ``wltc_budget*.toml``);
for the bench its wheel, pendulum and generator are those of ``bench_constant_simple.toml``
at 70 rpm (the bench reports no vehicle speed: the node is held parked).  "to storage" is
the energy through the storage's charging port, negative when the front end's leakage and
quiescent draws take more than it gives (the node draws on its own port).
"""

from __future__ import annotations

import copy
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from cosim import scenario
from cosim.run import run

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
# chain -> (its thesis-transient scenario, its WLTC scenario, parameter overrides)
CHAINS = {
    "BAT54 bridge": ("chain_bridge_supercap_tpms.toml", "wltc_budget_bat54.toml", {}),
    "active bridge": ("chain_active_supercap_tpms.toml", "wltc_budget.toml", {}),
    "PMIC + ideal front end (bound)": (
        "chain_pmic_supercap_tpms.toml",
        "wltc_budget_pmic.toml",
        {},
    ),
    "PMIC + BAT54 bridge": (
        "chain_pmic_bat54_supercap_tpms.toml",
        "wltc_budget_pmic_bat54.toml",
        {},
    ),
    "PMIC + active bridge": (
        "chain_pmic_active_supercap_tpms.toml",
        "wltc_budget_pmic_active.toml",
        {},
    ),
    # the MPPT ratio set by the VOC_SAMP resistors (BQ25570 DS 7.3.1) nearer the BAT54
    # bridge's maximum power point, 0.14-0.39 of its open-circuit voltage for emf 0.55-2.5 V
    "PMIC + BAT54 bridge, k = 0.3": (
        "chain_pmic_bat54_supercap_tpms.toml",
        "wltc_budget_pmic_bat54.toml",
        {"pmic.mppt_ratio": 0.3},
    ),
    # the comparators' draw, an estimate (1 uA), at a nano-power comparator's figure
    "PMIC + active bridge, I_q = 0.2 uA": (
        "chain_pmic_active_supercap_tpms.toml",
        "wltc_budget_pmic_active.toml",
        {"rectifier.quiescent_current_A": 0.2e-6},
    ),
}
DRIVES = ("thesis transient", "bench 70 rpm", "WLTC")
FRONT_ENDS = ("rectifier", "pmic")  # the components whose losses are the front end's


def case(chain: str, drive: str) -> scenario.Scenario:
    """The scenario of ``chain`` on ``drive``."""
    transient, wltc, _ = CHAINS[chain]
    sc = scenario.load(str(SCENARIOS / (wltc if drive == "WLTC" else transient)))
    sc.components = copy.deepcopy(sc.components)
    if drive == "bench 70 rpm":
        bench = scenario.load(str(SCENARIOS / "bench_constant_simple.toml"))
        for name in ("wheel", "pendulum", "generator"):
            sc.components[name] = copy.deepcopy(bench.components[name])
        sc.components["wheel"]["parameters"]["speed_rpm"] = 70.0
        sc.components["node"].setdefault("inputs", {})["vehicle_speed_kmh"] = 0.0
        sc.connections = [c for c in sc.connections if c != "wheel -> node"]
        sc.duration_s = bench.duration_s
    return sc


def figures(args: tuple[str, str, float]) -> dict[str, float]:
    """Harvest, energy to the storage, front-end losses [J] and final voltage [V] of a case."""
    chain, drive, v0 = args
    result = run(case(chain, drive), {**CHAINS[chain][2], "storage.initial_voltage_V": v0})
    energy = result.summary()["energy_J"]
    return {
        "harvested_J": result.metrics["harvested_electrical_J"],
        "to_storage_J": energy["storage.E_port_dc_J"],
        "front_end_losses_J": sum(
            v for k, v in energy.items() if k.split(".")[0] in FRONT_ENDS and ".E_loss_" in k
        ),
        "final_V": result.metrics["storage_final_voltage_V"],
    }


def cases() -> list[tuple[str, str, float]]:
    return [
        (chain, drive, v0)
        for drive in DRIVES
        for v0 in ((2.5,) if drive == "WLTC" else (2.5, 0.0))
        for chain in CHAINS
    ]


def main(workers: int = 2) -> None:
    todo = cases()
    with ProcessPoolExecutor(workers) as pool:
        rows = list(pool.map(figures, todo))
    print(
        "| drive | storage at t0 | front end | harvested [mJ] | to storage [mJ] "
        "| front-end losses [mJ] | final V |"
    )
    print("|---|---|---|---|---|---|---|")
    for (chain, drive, v0), r in zip(todo, rows):
        print(
            f"| {drive} | {v0:g} V | {chain} | {r['harvested_J'] * 1e3:.4g} "
            f"| {r['to_storage_J'] * 1e3:.4g} | {r['front_end_losses_J'] * 1e3:.4g} "
            f"| {r['final_V']:.4f} |"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
