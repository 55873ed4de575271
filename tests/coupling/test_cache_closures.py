"""Compiled closures cached by different processes stay apart (cosim.cache.owned_njit).

The pendulum designs' Radau and bearing steps and the transmission's event locator are closures
made by one factory per design or kernel.  Numba names compiled code after the function's module,
qualified name and a per-process counter, so two such closures compiled and cached by two
processes can carry one name; a process that loads both may then run the second with the first
one's code.  Seen once on a shared cache (the double pendulum's run drew no energy after the
simple pendulum's had run in the same process, and ran right alone); this test did not
reproduce that collision from fresh caches before the fix, so it guards the property, not that
exact history: each design compiled by its own process into fresh caches, then both run in a
third, each giving what it gave alone.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUN = """
import json, sys
from cosim import scenario
from cosim.run import run
out = {}
for name in sys.argv[1:]:
    sc = scenario.load(name)
    sc.duration_s = 20 * sc.macro_step_s
    r = run(sc, engine="python")
    out[name] = [r.balance.input_J, float(r.series.iloc[-1].abs().sum())]
print(json.dumps(out))
"""
# two pendulum-only chains on the stiff path: each process compiles the same sequence of
# functions, so their counters meet
FIRST, SECOND = "scenarios/thesis_transient_simple.toml", "scenarios/thesis_transient_double.toml"


def _run(names, env):
    done = subprocess.run(
        [sys.executable, "-c", RUN, *names], env=env, capture_output=True, text=True, cwd=ROOT
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_designs_cached_by_different_processes_keep_their_own_code(tmp_path):
    env = {
        **os.environ,
        "COSIM_CACHE_DIR": str(tmp_path / "cosim"),
        "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
        "PYTHONPATH": str(ROOT),
    }
    alone = {**_run([FIRST], env), **_run([SECOND], env)}  # each compiled by its own process
    assert alone[SECOND][0] > 0  # the double pendulum draws energy from the rim
    together = _run([FIRST, SECOND], env)  # both loaded from the caches into one process
    assert together == alone
