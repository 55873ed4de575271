"""Benchmark of the coupling's accuracy and cost (run by hand: ``python bench/bench_coupling.py``).

Prints, measured in one run on this machine, for each coupling (``[coupling] input_order``
0: inputs held over the step, as shipped; 1, 2: the polynomial inputs of cosim/plan.py):

1. the order: the harvested energy of the pinned default chain (generator friction and rotor
   inertia 0: the form in which tests/monolithic.py has the same equations) on the compiled
   engine at 4 ... 0.125 ms, its error against a converged stiff solve (LSODA, rtol 1e-12:
   its distance to rtol 1e-11 printed; Radau at rtol 1e-10 agrees to 1e-9), the fitted
   slope of log|error| over log(step), and the observed order of successive differences
   (log2 of (E(2h) - E(h)) / (E(h) - E(h/2)): free of a constant model difference);
2. the time at 0.1 % harvest error: the fastest run within it (its finer steps too), for
   the co-simulation (with the pendulum's shipped RK4 sub-steps, one per macro step, or
   sub-steps of at most 4 ms, the loop's step at 0.1 %) and for the monolithic compiled
   loop of the same equations (RK4 pendulum, exact exponential update of the armature
   current, one numba function: :func:`monolithic_loop`), and their ratio;
3. the WLTC chain (scenarios/wltc_budget.toml): harvest against Richardson's extrapolation of
   the two finest steps, the real-time factor at the largest step within 0.1 %
   (``--wltc-seconds`` shortens the cycle);
4. the fixed cost per run once compiled: a whole ``run()`` of one step, and the time
   outside the stepping of a 20 s run.

Times are CPU times of this process (``time.process_time``; the run's stepping timer is
switched to it), best of five: on a shared machine a wall time also counts the other
processes' turns, and a run longer than the scheduler's slice is preempted where a short
one is not (wall times of 1.4 ms at 4 ms and 18 ms at 1 ms for the same loop, measured).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
import types
from pathlib import Path

import numpy as np
from bench_report import report

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from monolithic import chain_constants, scenario_params, thesis_chain  # noqa: E402

import cosim.master  # noqa: E402
from cosim import scenario  # noqa: E402
from cosim.run import run  # noqa: E402

clock = time.process_time
cosim.master.wallclock = types.SimpleNamespace(perf_counter=clock)  # the runs' wall_time_s

PINNED = {
    "generator.friction_torque_Nm": 0.0,
    "generator.viscous_friction_Nms_per_rad": 0.0,
    "generator.rotor_inertia_kgm2": 0.0,
}
STEPS = (16e-3, 8e-3, 4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4)  # [s]
SUBSTEPS = {  # the pendulum's RK4 sub-steps: as shipped, or one per macro step (as the loop)
    "shipped sub-steps (<= 0.5 ms)": lambda h: {},
    "one sub-step per macro step": lambda h: {"pendulum.max_substep_s": h},
    # the monolithic loop's RK4 step at 0.1 %: the same integration of the pendulum, while the
    # coupling's step may be longer
    "sub-steps <= 4 ms": lambda h: {"pendulum.max_substep_s": min(h, 4e-3)},
}
TARGET = 1e-3  # relative harvest error
REPEAT = 5  # runs per timing (best of); bench_issue25.py --quick sets fewer


def with_order(sc, order):
    """The scenario with ``[coupling] input_order`` (0: as shipped)."""
    coupling = {**sc.coupling, "input_order": order} if order else dict(sc.coupling)
    return dataclasses.replace(sc, coupling=coupling)


def timed_run(sc, overrides=None, step_s=None):
    """(the run, its stepping's best time [s] of REPEAT: CPU time, module docstring)."""
    results = [run(sc, overrides, step_s=step_s, engine="compiled") for _ in range(REPEAT)]
    return results[0], min(r.wall_time_s for r in results)


def reference_harvest(params, duration_s):
    """(harvest [J], its estimated error [J]) of the converged stiff solve."""
    fine = thesis_chain(params, duration_s, rtol=1e-12, atol=1e-15)[1]
    coarse = thesis_chain(params, duration_s, rtol=1e-11, atol=1e-14)[1]
    return fine, abs(fine - coarse)


def monolithic_loop(constants, inductance_H, duration_s, h):
    """Harvested energy [J] of the pinned default chain in one loop: classical RK4 on the
    pendulum and the load energy, the armature current in each stage its exact exponential
    solution from the step's start current with the stage's speed held
    (i = i_inf + (i_n - i_inf) exp(-s/tau), tau = L/(R_G + R_L)); numba-compiled by
    :func:`compiled_monolithic`."""
    (v0, k, r0, big_r, r, m, c, grav, ke, kt, rg, inertia, tc, ws, b, rl, a, ad) = constants
    joint_inertia = m * r * r + inertia
    rtot = rg + rl
    tau = inductance_H / rtot
    half, full = math.exp(-0.5 * h / tau), math.exp(-h / tau)
    current, energy = 0.0, 0.0
    for step in range(int(round(duration_s / h))):
        t = step * h
        stages_a, stages_d, stages_e = 0.0, 0.0, 0.0
        sa, sd = a, ad
        for stage in range(4):
            s = 0.0 if stage == 0 else (h if stage == 3 else 0.5 * h)
            decay = 1.0 if stage == 0 else (full if stage == 3 else half)
            i_inf = ke * sd / rtot
            i = i_inf + (current - i_inf) * decay
            da, dd = _pendulum_rates(
                t + s, sa, sd, i, v0, k, r0, big_r, r, m, c, grav, kt, tc, ws, b, joint_inertia
            )
            weight = 1.0 if stage in (0, 3) else 2.0
            stages_a += weight * da
            stages_d += weight * dd
            stages_e += weight * rl * i * i
            if stage < 3:
                step_to = h if stage == 2 else 0.5 * h
                sa, sd = a + step_to * da, ad + step_to * dd
        a += h / 6 * stages_a
        ad += h / 6 * stages_d
        energy += h / 6 * stages_e
        i_inf = ke * ad / rtot
        current = i_inf + (current - i_inf) * full
    return energy


def _pendulum_rates(t, a, ad, i, v0, k, r0, big_r, r, m, c, grav, kt, tc, ws, b, joint_inertia):
    """(a', a'') of tests/monolithic.py's equations at the armature current ``i`` [A]."""
    decay = math.exp(-k * t)
    xd, xdd = v0 * (1 - decay), v0 * k * decay
    x0 = v0 / k * (decay + k * t - 1)
    th, thd, thdd = -x0 / r0, -xd / r0, -xdd / r0
    tau = kt * i + tc * math.tanh(ad / ws) + b * ad
    add = (
        -m * r * big_r * (thd * thd * math.sin(a) + thdd * math.cos(a))
        - joint_inertia * thdd
        - m * r * grav * math.cos(th + a)
        + m * r * xdd * math.sin(th + a)
        - c * ad
        - tau
    ) / joint_inertia
    return ad, add


def compiled_monolithic():
    import numba

    global _pendulum_rates
    _pendulum_rates = numba.njit(_pendulum_rates)  # numba resolves the loop's globals
    return numba.njit(monolithic_loop)


def largest_within(errors, walls, target):
    """(step, error, wall) of the largest step whose |error| and every finer one's are
    within ``target``; None if none is."""
    within = None
    for h in sorted(errors):
        if abs(errors[h]) > target:
            break
        within = (h, errors[h], walls[h])
    return within


def cheapest_within(errors, walls, target):
    """(step, error, wall) of the fastest run within ``target`` whose finer steps all are."""
    within = [
        (h, errors[h], walls[h])
        for h in errors
        if all(abs(errors[g]) <= target for g in errors if g <= h)
    ]
    return min(within, key=lambda r: r[2]) if within else None


def order_table(sc, reference, order, substeps):
    errors, walls = {}, {}
    for h in STEPS:
        result, wall = timed_run(with_order(sc, order), {**PINNED, **substeps(h)}, step_s=h)
        errors[h] = result.metrics["harvested_electrical_J"] / reference - 1
        walls[h] = wall
    return errors, walls


def fitted_slope(errors):
    """Over the steps of 4 ms and less (the coarser ones are not yet asymptotic)."""
    hs = np.array(sorted(h for h in errors if h <= 4e-3))
    e = np.abs([errors[h] for h in hs])
    return float(np.polyfit(np.log(hs), np.log(e), 1)[0])


def observed_orders(errors):
    hs = sorted((h for h in errors if h <= 4e-3), reverse=True)
    diffs = [errors[a] - errors[b] for a, b in zip(hs, hs[1:])]
    return [math.log2(abs(d1 / d2)) for d1, d2 in zip(diffs, diffs[1:]) if d2]


def coupling_order(sc, params, orders, report):
    reference, ref_error = reference_harvest(params, sc.duration_s)
    report(
        "reference: pinned default chain, LSODA rtol 1e-12",
        {
            "harvest_J": reference,
            "rtol 1e-11 - 1e-12 (relative)": ref_error / reference,
        },
    )
    tables = {}
    for order in orders:
        for label, substeps in SUBSTEPS.items():
            errors, walls = order_table(sc, reference, order, substeps)
            tables[order, label] = errors, walls
            figures = {
                f"{h * 1e3:g} ms": f"{errors[h]:+.4%}  ({walls[h] * 1e3:.1f} ms CPU)" for h in STEPS
            }
            figures["fitted slope log|e| / log h (<= 4 ms)"] = fitted_slope(errors)
            figures["observed orders (differences)"] = " ".join(
                f"{p:.2f}" for p in observed_orders(errors)
            )
            report(f"input_order = {order}, {label} (pinned default, compiled)", figures)
    return reference, tables


def against_monolithic(sc, params, reference, tables, report):
    loop = compiled_monolithic()
    constants = chain_constants(params)
    inductance = params["generator"]["inductance_H"]
    loop(constants, inductance, 0.01, 1e-3)  # compile
    errors, walls = {}, {}
    for h in STEPS:
        best = math.inf
        for _ in range(REPEAT):
            start = clock()
            energy = loop(constants, inductance, sc.duration_s, h)
            best = min(best, clock() - start)
        errors[h], walls[h] = energy / reference - 1, best
    mono = cheapest_within(errors, walls, TARGET)
    figures = {f"{h * 1e3:g} ms": f"{errors[h]:+.4%}  ({walls[h] * 1e3:.2f} ms CPU)" for h in STEPS}
    report("monolithic compiled loop (RK4 + exact exponential current)", figures)
    for order in dict.fromkeys(order for order, _ in tables):
        candidates = [
            (within[2], label, within)
            for (o, label), (c_errors, c_walls) in tables.items()
            if o == order and (within := cheapest_within(c_errors, c_walls, TARGET))
        ]
        if not candidates or mono is None:
            report(f"at 0.1 %, input_order = {order}", {"within 0.1 %": "no step of the list"})
            continue
        _, label, cosim = min(candidates)
        report(
            f"at 0.1 % harvest error, input_order = {order}",
            {
                "co-simulation step / error / CPU": (
                    f"{cosim[0] * 1e3:g} ms / {cosim[1]:+.4%} / {cosim[2] * 1e3:.2f} ms, {label}"
                ),
                "monolithic step / error / CPU": (
                    f"{mono[0] * 1e3:g} ms / {mono[1]:+.4%} / {mono[2] * 1e3:.2f} ms"
                ),
                "co-simulation / monolithic CPU time": cosim[2] / mono[2],
                "target": "<= 2",
            },
        )


def wltc(seconds, orders, report):
    sc = scenario.load(str(ROOT / "scenarios" / "wltc_budget.toml"))
    if seconds:
        sc = dataclasses.replace(sc, duration_s=seconds)
    steps = (16e-3, 8e-3, 4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4)
    variants = {f"input_order = {order}": with_order(sc, order) for order in orders}
    # the load's torque law on the shaft bond (docs/coupling.md), with polynomial inputs
    law = dataclasses.replace(sc, coupling={**sc.coupling, "shaft_law": True})
    variants["[coupling] shaft_law = true, input_order = 1"] = with_order(law, 1)
    for label, variant in variants.items():
        run(dataclasses.replace(variant, duration_s=0.01), engine="compiled")  # compile / load
        harvest, walls = {}, {}
        for h in steps:
            result = run(variant, step_s=h, engine="compiled")
            harvest[h], walls[h] = result.metrics["harvested_electrical_J"], result.wall_time_s
        fine, finer = harvest[steps[-2]], harvest[steps[-1]]
        reference = 2 * finer - fine  # Richardson, first order
        errors = {h: harvest[h] / reference - 1 for h in steps}
        figures = {f"{h * 1e3:g} ms": f"{errors[h]:+.4%}  ({walls[h]:.2f} s CPU)" for h in steps}
        within = largest_within(errors, walls, TARGET)
        figures["real-time factor at 0.1 %"] = (
            f"{sc.duration_s / within[2]:.0f}x at {within[0] * 1e3:g} ms" if within else "none"
        )
        figures["target"] = ">= 2000x"
        report(f"WLTC chain ({sc.duration_s:g} s), {label}", figures)


FIXED_RUNS = 100  # one-step runs timed for the fixed cost (best and mean)


def fixed_cost(orders, report):
    default = scenario.load(None)
    one_step = dataclasses.replace(default, duration_s=default.macro_step_s)
    for order in orders:
        sc = with_order(one_step, order)
        run(sc, engine="compiled")  # compile / load
        times = []
        for _ in range(FIXED_RUNS):
            start = clock()
            run(sc, engine="compiled")
            times.append(clock() - start)
        full = with_order(default, order)
        start = clock()
        result = run(full, engine="compiled")
        outside = clock() - start - result.wall_time_s
        report(
            f"fixed cost per run, input_order = {order} (default scenario, compiled, warm)",
            {
                "run() of one step [ms]": min(times) * 1e3,
                f"mean of {FIXED_RUNS} [ms]": sum(times) / FIXED_RUNS * 1e3,
                "20 s run: outside the stepping [ms]": outside * 1e3,
                "target": "<= 1 ms",
            },
        )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--orders", default="0,1", help="input orders to compare (0: shipped)")
    parser.add_argument(
        "--wltc-seconds", type=float, default=None, help="shorten the WLTC cycle [s]"
    )
    parser.add_argument("--only", help="comma-separated items: order,wltc,fixed")
    args = parser.parse_args()
    orders = [int(o) for o in args.orders.split(",")]

    items = args.only.split(",") if args.only else ["order", "wltc", "fixed"]
    if "order" in items:
        sc = scenario.load(None)
        params = scenario_params(sc.build(PINNED))
        reference, tables = coupling_order(sc, params, orders, report)
        against_monolithic(sc, params, reference, tables, report)
    if "wltc" in items:
        wltc(args.wltc_seconds, orders, report)
    if "fixed" in items:
        fixed_cost(orders, report)


if __name__ == "__main__":
    main()
