"""How much energy reaches the storage through the passive bridge, the active
rectifier and the PMIC: the thesis transient (20 s) and the bench at 70 rpm
(12 s), the supercapacitor starting empty or at 2.5 V.

    python examples/compare_rectifiers.py            # prints a Markdown table

Each case is a chain scenario of scenarios/ (``chain_*_supercap_tpms.toml``);
for the bench its wheel, pendulum and generator are those of
``bench_constant_simple.toml`` at 70 rpm (the bench reports no vehicle speed:
the node counts as parked).
"""

from __future__ import annotations

import copy
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from cosim import scenario
from cosim.run import run

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
CHAINS = {
    "passive bridge (BAT54)": "chain_bridge_supercap_tpms.toml",
    "active rectifier": "chain_active_supercap_tpms.toml",
    "PMIC (BQ25570 class)": "chain_pmic_supercap_tpms.toml",
}


def case(chain: str, drive: str, v0: float) -> scenario.Scenario:
    sc = scenario.load(str(SCENARIOS / chain))
    sc.components = copy.deepcopy(sc.components)
    sc.components["storage"].setdefault("parameters", {})["initial_voltage_V"] = v0
    if drive == "bench 70 rpm":
        bench = scenario.load(str(SCENARIOS / "bench_constant_simple.toml"))
        for name in ("wheel", "pendulum", "generator"):
            sc.components[name] = copy.deepcopy(bench.components[name])
        sc.components["wheel"]["parameters"]["speed_rpm"] = 70.0
        sc.connections = [c for c in sc.connections if c != "wheel -> node"]
        sc.duration_s = bench.duration_s
    return sc


def figures(args):
    chain, drive, v0 = args
    result = run(case(chain, drive, v0))
    energy = result.summary()["energy_J"]
    charger = "pmic" if "pmic" in chain else "rectifier"
    return {
        "harvested_J": result.metrics["harvested_electrical_J"],
        "to_storage_J": energy["storage.E_port_dc_J"],
        "charger_losses_J": sum(v for k, v in energy.items() if k.startswith(f"{charger}.E_loss_")),
        "final_V": result.metrics["storage_final_voltage_V"],
        "wall_s": result.wall_time_s,
    }


def main(workers: int = 2):
    cases = [
        (chain, drive, v0)
        for drive in ("thesis transient", "bench 70 rpm")
        for v0 in (0.0, 2.5)
        for chain in CHAINS.values()
    ]
    with ProcessPoolExecutor(workers) as pool:
        rows = list(pool.map(figures, cases))
    names = {v: k for k, v in CHAINS.items()}
    print(
        "| drive | storage at t0 | charger | harvested [mJ] | to storage [mJ] | charger losses [mJ] | final V |"
    )
    print("|---|---|---|---|---|---|---|")
    for (chain, drive, v0), r in zip(cases, rows):
        print(
            f"| {drive} | {v0:g} V | {names[chain]} | {r['harvested_J'] * 1e3:.4g} | {r['to_storage_J'] * 1e3:.4g} "
            f"| {r['charger_losses_J'] * 1e3:.4g} | {r['final_V']:.4f} |"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
