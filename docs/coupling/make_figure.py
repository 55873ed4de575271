"""The convergence plot of docs/coupling.md: the pinned default chain's harvest error
against the macro step, held inputs (``input_order = 0``, as shipped) and polynomial ones
(``input_order = 1``), beside the monolithic compiled loop of the same equations, all
against the converged stiff solve (bench/bench_coupling.py measures the same figures).

Run from the project's root: ``python docs/coupling/make_figure.py`` (about a minute).
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import bench_coupling as bench  # noqa: E402

from cosim import scenario  # noqa: E402


def main() -> None:
    sc = scenario.load(None)
    params = bench.scenario_params(sc.build(bench.PINNED))
    reference, _ = bench.reference_harvest(params, sc.duration_s)
    shipped = bench.SUBSTEPS["shipped sub-steps (<= 0.5 ms)"]
    loop = bench.compiled_monolithic()
    constants = bench.chain_constants(params)
    inductance = params["generator"]["inductance_H"]
    steps = np.array(sorted(bench.STEPS))
    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=120)
    for order, label, style in (
        (0, "co-simulation, held inputs (input_order = 0)", "o-"),
        (1, "co-simulation, polynomial inputs (input_order = 1)", "s-"),
    ):
        errors, _ = bench.order_table(sc, reference, order, shipped)
        ax.loglog(steps * 1e3, [abs(errors[h]) * 100 for h in steps], style, label=label)
        print(order, {f"{h * 1e3:g} ms": f"{errors[h]:+.4%}" for h in steps})
    mono = [abs(loop(constants, inductance, sc.duration_s, h) / reference - 1) for h in steps]
    ax.loglog(steps * 1e3, np.array(mono) * 100, "^--", label="monolithic loop (RK4 + exp.)")
    ax.loglog(steps * 1e3, 0.19 * steps / 1e-3, ":", color="grey", label="slope 1")
    ax.axhline(0.1, color="red", lw=0.8, label="0.1 % target")
    ax.set_xlabel("macro step [ms]")
    ax.set_ylabel("|harvest error| [%] vs converged stiff solve")
    ax.set_title("Pinned default chain (20 s): harvest error against the step")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(HERE / "convergence.png")
    print("wrote", HERE / "convergence.png")


if __name__ == "__main__":
    main()
