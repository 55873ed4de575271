"""Where a chain's step time goes (run by hand: ``python bench/bench_kernels.py SCENARIO T_MID``).

The scenario runs to ``T_MID`` [s] on the compiled engine, then 1000 steps on the Python
master while every kernel call's arguments are logged; each kernel is then replayed on
those arguments in a numba loop.  Prints, per block and kernel, the calls per macro step
and the cost per call and per step [ns], measured in one run (the engine skips outputs
calls whose inputs did not change, so it makes fewer than the Python master logs here).
"""

import collections
import dataclasses
import sys
import time

import numpy as np
from numba import njit

from cosim import scenario
from cosim.kernel import KernelBlock
from cosim.run import run

sc = scenario.load(sys.argv[1])
t_mid = float(sys.argv[2])
first = run(dataclasses.replace(sc, duration_s=t_mid), engine="compiled")
names = list(first.system.components)
states = first.final_states(names)
log = collections.defaultdict(list)
orig_out, orig_adv = KernelBlock.outputs, KernelBlock.advance


def outputs(self):
    log[(self.name, "out")].append((self.p.copy(), self.state["x"].copy(), self.input_vector()))
    return orig_out(self)


def advance(self, t, h):
    log[(self.name, "adv")].append(
        (self.p.copy(), self.state["x"].copy(), self.input_vector(), t, h)
    )
    return orig_adv(self, t, h)


KernelBlock.outputs, KernelBlock.advance = outputs, advance
steps = 1000
second = run(
    dataclasses.replace(sc, duration_s=steps * sc.macro_step_s),
    engine="python",
    t0=t_mid,
    states=states,
)
KernelBlock.outputs, KernelBlock.advance = orig_out, orig_adv


@njit
def replay_out(f, P, X, U, n_y, reps):
    y = np.empty(n_y)
    for _r in range(reps):
        for i in range(P.shape[0]):
            f(P[i], X[i], U[i], y)
    return y[0]


@njit
def replay_adv(f, P, X, U, T, H, reps):
    x = np.empty(X.shape[1])
    for _r in range(reps):
        for i in range(P.shape[0]):
            x[:] = X[i]
            f(P[i], x, U[i], T[i], H[i])
    return x[0]


total = 0.0
for (name, role), calls in sorted(log.items()):
    comp = second.system.components[name]
    k = comp.kernel_for()
    P = np.array([c[0] for c in calls])
    X = np.array([c[1] for c in calls])
    U = np.array([c[2] for c in calls])
    if role == "out":
        replay_out(k.outputs, P, X, U, len(comp.names("output")), 1)
        t = time.perf_counter()
        replay_out(k.outputs, P, X, U, len(comp.names("output")), 5)
        dt = (time.perf_counter() - t) / 5
    else:
        T = np.array([c[3] for c in calls])
        H = np.array([c[4] for c in calls])
        replay_adv(k.advance, P, X, U, T, H, 1)
        t = time.perf_counter()
        replay_adv(k.advance, P, X, U, T, H, 5)
        dt = (time.perf_counter() - t) / 5
    per_step = dt / steps
    total += per_step
    print(
        f"{name:10s} {role}: {len(calls) / steps:.1f} calls/step, "
        f"{dt / len(calls) * 1e9:7.0f} ns/call, {per_step * 1e9:7.0f} ns/step"
    )
print(f"sum {total * 1e9:.0f} ns/step")
