#!/usr/bin/env bash
# Release check: build the sdist and the wheel (python -m build, the wheel from the sdist), install
# the wheel into a fresh venv in a temporary folder outside the checkout and run it from there,
# so that a file the package reads at run time but does not ship fails here.
#   usage: .ci/wheel_smoke.sh [PYTHON]   (PYTHON has `build` installed; default .venv/bin/python)
set -euo pipefail
cd "$(dirname "$0")/.."
checkout=$PWD
python=${1:-.venv/bin/python}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

"$python" -m build --outdir "$work/dist" . >"$work/build.log" 2>&1 || { cat "$work/build.log"; exit 1; }
ls "$work"/dist/cosim-*.tar.gz >/dev/null  # the sdist was made too
python3 -m venv "$work/venv"
"$work/venv/bin/pip" install -q "$work"/dist/cosim-*.whl

cd "$work"  # the checkout is not importable from here
export COSIM_CACHE_DIR="$work/cache"  # generated code made afresh from the installed files
unset NUMBA_CACHE_DIR PYTHONPATH
# the default scenario, the built-in one (exit 0; accuracy checked by the run itself)
"$work/venv/bin/tpms-cosim" run --out "$work/default"
# a shipped driving cycle through the drive loop (cycle data, pendulum code generation)
"$work/venv/bin/tpms-cosim" run --profile wltc_class3b --duration 60 --out "$work/wltc"
# a standalone FMU from the installed files (the C FMI layer is package data)
"$work/venv/bin/tpms-cosim" export-fmu generator --standalone --out "$work/fmus"
# the same default run in the checkout, for the comparison below
(cd "$checkout" && "$checkout/.venv/bin/tpms-cosim" run --out "$work/reference" >/dev/null)

"$work/venv/bin/python" - "$work" "$checkout" <<'EOF'
"""Smoke test of the installed wheel: where cosim comes from, its version, its data, its numbers."""

import json
import math
import sys
from importlib import metadata
from pathlib import Path

import cosim
from cosim import scenario
from cosim.profiles import cycle_names, load_profile

work, checkout = Path(sys.argv[1]), Path(sys.argv[2]).resolve()
where = Path(cosim.__file__).resolve()
assert where.is_relative_to(work / "venv"), f"cosim imported from {where}, not the wheel"
assert not where.is_relative_to(checkout), f"cosim imported from the checkout: {where}"
assert metadata.version("cosim") == cosim.__version__, (metadata.version("cosim"), cosim.__version__)

# every shipped cycle reads and cleans (cosim/data/cycles is package data)
for name in cycle_names():
    profile = load_profile(name)
    assert profile.time_s[-1] > 100.0, (name, profile.time_s[-1])
assert "wltc_class3b" in cycle_names()
assert scenario.load(None).name == "thesis_transient"

# the wheel's default run gives the checkout's numbers (same code, same data)
mine = json.loads((work / "default" / "summary.json").read_text())
ref = json.loads((work / "reference" / "summary.json").read_text())
assert mine["engine"] == "compiled", mine["engine"]
for key, value in ref["energy_J"].items():
    assert math.isclose(mine["energy_J"][key], value, rel_tol=1e-9, abs_tol=1e-15), key
assert mine["metrics"]["harvested_electrical_J"] > 0.0
assert (work / "default" / "report.html").stat().st_size > 10_000
wltc = json.loads((work / "wltc" / "summary.json").read_text())
assert wltc["simulated_time_s"] == 60.0, wltc["simulated_time_s"]
print(f"wheel smoke test passed: cosim {cosim.__version__} from {where.parent}, {len(cycle_names())} cycles")
EOF
