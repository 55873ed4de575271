"""Roles declared by the components (cosim.block.ROLES): a run finds the generator, the
pendulum and the drive by role, so renaming an instance changes nothing but labels."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cosim import scenario
from cosim.errors import ConfigError
from cosim.run import run

BENCH = str(Path(__file__).resolve().parents[2] / "scenarios" / "bench_constant_simple.toml")
RENAMES = {"generator": "gen", "pendulum": "pend", "wheel": "drv"}


def renamed(sc: scenario.Scenario, names: dict[str, str]) -> scenario.Scenario:
    """``sc`` with its instances renamed, in its components, connections and records."""

    def end(text: str) -> str:
        comp, dot, var = text.strip().partition(".")
        return f"{names.get(comp, comp)}{dot}{var}"

    return dataclasses.replace(
        sc,
        components={names.get(n, n): spec for n, spec in sc.components.items()},
        connections=[" -> ".join(end(side) for side in c.split("->")) for c in sc.connections],
        record=[end(key) for key in sc.record],
    )


def test_renamed_instances_keep_the_harvest_and_regime_metrics():
    """The bench scenario's generator, pendulum and drive renamed: the same figures, the
    harvested energy and the settled window's ones included."""
    sc = dataclasses.replace(
        scenario.load(BENCH),
        duration_s=3.0,
        analysis={"start_s": 1.0, "settle_periods": 2},
    )
    a, b = run(sc), run(renamed(sc, RENAMES))
    assert b.system.by_role("generator") == ["gen"] and b.system.by_role("drive") == ["drv"]
    for key in (
        "harvested_electrical_J",
        "mean_harvested_power_W",
        "generator_terminal_voltage_rms_V",
        "transducer_speed_rms_rad_s",
        "settled_harvested_power_W",
        "forcing_period_s",
    ):
        assert key in b.metrics, key
    assert b.metrics["harvested_electrical_J"] > 0
    assert b.metrics["forcing_period_s"] == pytest.approx(0.6, rel=1e-4)  # 100 rpm
    assert b.metrics.keys() == a.metrics.keys()
    for key, value in a.metrics.items():
        same = pytest.approx(value, rel=1e-12) if isinstance(value, float) else value
        assert b.metrics[key] == same, key
    assert "gen.terminal_voltage_V" in b.series and "generator.terminal_voltage_V" in a.series


def test_a_scenario_gives_an_instance_its_role():
    """A block without a declared role (a resistor here) takes the scenario's; an unknown
    role is a one-line error naming the component and the roles."""
    sc = scenario.load(BENCH)
    sc.components["load"] = {**sc.components["load"], "role": "node"}
    assert sc.build().by_role("node") == ["load"]
    text = "[scenario]\nname = 'x'\nduration_s = 1.0\nmacro_step_s = 0.1\nconnections = []\n"
    text += "[components.r]\ntype = 'electrical.resistor:Resistor'\nrole = 'motor'\n"
    with pytest.raises(ConfigError) as error:
        scenario.parse(text, "x.toml")
    message = str(error.value)
    assert "[components.r] role = 'motor'" in message and "generator" in message
    assert "\n" not in message


CHAIN = str(Path(__file__).resolve().parents[2] / "scenarios" / "chain_bridge_supercap_tpms.toml")


def test_a_renamed_generator_keeps_the_autonomy_metrics():
    """The node's budget figures (surplus, frames, per km) rest on what lies downstream of the
    generator: found by its role, a renamed generator changes none of them."""
    sc = dataclasses.replace(scenario.load(CHAIN), duration_s=2.0)
    gen = renamed(sc, {"generator": "gen"})
    iterate = [["gen" if n == "generator" else n for n in g] for g in sc.coupling["iterate"]]
    gen = dataclasses.replace(gen, coupling={**sc.coupling, "iterate": iterate})
    a, b = run(sc), run(gen)
    for key in ("energy_surplus_J", "node_energy_J", "break_even_storage_input_power_W"):
        assert key in a.metrics, key
        assert b.metrics[key] == pytest.approx(a.metrics[key], rel=1e-12), key


def renamed_chain(names: dict[str, str]) -> tuple[scenario.Scenario, scenario.Scenario]:
    """The bridge chain (2 s) and the same with ``names``, its iterated group renamed too."""
    sc = dataclasses.replace(scenario.load(CHAIN), duration_s=2.0)
    other = renamed(sc, names)
    iterate = [[names.get(n, n) for n in g] for g in sc.coupling.get("iterate", [])]
    return sc, dataclasses.replace(other, coupling={**sc.coupling, "iterate": iterate})


@pytest.mark.slow
def test_a_renamed_chain_draws_the_same_report_figures():
    """The run report's drive, harvest and storage figures find the drive, the generator
    and the storage by role: renamed, the same pictures (bit for bit where no label names
    an instance)."""
    from cosim.budget.figures import node_view
    from cosim.budget.html import run_figures

    sc, other = renamed_chain({"generator": "gen", "wheel": "drv", "storage": "store"})
    a, b = run(sc), run(other)
    figures_a, figures_b = ({k: uri for k, uri, _ in run_figures(r)} for r in (a, b))
    drawn = ("speed_power", "storage", "power_vs_speed", "energy_per_km", "sankey")
    assert all(figures_a[k] and figures_b[k] for k in drawn), figures_b
    for key in ("speed_power", "power_vs_speed", "energy_per_km"):
        assert figures_b[key] == figures_a[key], key
    assert node_view(b)[0] == "store.voltage_V"


def test_a_renamed_storage_keeps_the_budget_verdict(tmp_path):
    """The budget follows the storage's voltage by role: its lowest and last values, the
    verdict and the report's storage figure survive renaming it (and the generator, drive)."""
    from cosim.budget.budget_report import budget_report
    from cosim.budget.chain import parse_phases, run_budget
    from cosim.commands.budget import budget_verdict

    profile = tmp_path / "hop.csv"
    profile.write_text("time_s,speed_kmh\n0,0\n2,40\n3,0\n")
    sc, other = renamed_chain({"generator": "gen", "wheel": "drv", "storage": "store"})
    phases = parse_phases([str(profile), "park:20"])
    (ta, sa), (tb, sb) = (
        (b.phases, b.series) for b in (run_budget(s, phases, park_step_s=0.5) for s in (sc, other))
    )
    assert tb.attrs["storage_voltage"] == "store.voltage_V"
    np.testing.assert_array_equal(tb.storage_min_voltage_V, ta.storage_min_voltage_V)
    verdict = budget_verdict(tb, sb)
    assert verdict == budget_verdict(ta, sa) and "storage_voltage_min_V" in verdict
    assert 'data-figure="budget_storage"' in budget_report("b", tb, sb, verdict)


SIMPLE = str(Path(__file__).resolve().parents[2] / "scenarios" / "thesis_transient_simple.toml")


def test_a_renamed_pendulum_keeps_the_pareto_front():
    """The proof mass is the pendulum's, whatever it is called."""
    from cosim.optimize import mass_key, optimize

    sc = dataclasses.replace(scenario.load(SIMPLE), duration_s=0.2)
    other = renamed(sc, {"pendulum": "pend"})
    assert (mass_key(sc), mass_key(other)) == ("pendulum.mass_kg", "pend.mass_kg")
    study = optimize(
        other,
        {"pend.mass_kg": (0.005, 0.02)},
        "transducer_speed_rms_rad_s",
        method="bounded",
        max_generations=1,
        population=4,
        accept_inaccurate=True,
    )
    assert study.pareto is not None and len(study.pareto) >= 1
    assert study.mass_key == "pend.mass_kg" and study.pareto["pend.mass_kg"].is_monotonic_increasing
