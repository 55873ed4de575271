"""The gallery's entries: the time really simulated, and the ledger's status apart from the
run's other checks (a step-check warning is not the ledger's)."""

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # runs every shipped scenario

ROOT = Path(__file__).resolve().parents[1]
SPEC = importlib.util.spec_from_file_location("make_gallery", ROOT / "docs/gallery/make_gallery.py")
assert SPEC is not None and SPEC.loader is not None
gallery = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(gallery)

ENTRY = {
    "name": "bench",
    "file": "scenarios/bench.toml",
    "description": "a bench run",
    "verdict": "No sensor node in this run: no energy-autonomy verdict.",
    "duration_s": 120.0,  # went on until its regime settled
    "scenario_duration_s": 12.0,
    "macro_step_s": 1e-3,
    "algorithm": "gauss-seidel",
    "steps": 120000,
    "engine": "compiled",
    "wall_s": 0.5,
    "total_s": 2.0,
    "components": {"pendulum": "DoublePendulum"},
    "metrics": {"harvested_electrical_J": 1e-3},
    "relative_residual": -6.5e-5,
    "residual_status": "ok",
    "accuracy": "warn",
    "accuracy_checks": ["step-doubling error estimate"],
}


def test_an_entry_shows_the_time_simulated_not_the_scenarios_duration():
    row = gallery.summary_table([ENTRY]).splitlines()[-1]
    assert "| 120 s (the scenario's 12 s, continued until settled) |" in row
    assert "`scenarios/bench.toml`: 120 s (the scenario's 12 s" in gallery.entry_markdown(ENTRY)
    same = ENTRY | {"scenario_duration_s": 120.0}
    assert "| 120 s |" in gallery.summary_table([same])


def test_a_step_check_warning_is_not_the_ledgers():
    text = gallery.entry_markdown(ENTRY)
    assert "| energy balance, relative residual | -6.50e-05 (ok) |" in text
    assert "| the run's own checks | warn: step-doubling error estimate |" in text
