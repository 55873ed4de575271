"""The energy budget: ledger against recomputation from the series, closure on
every shipped scenario, Sankey flows, HTML reports rendered in Chromium."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import short_toml

from cosim import scenario
from cosim.budget.sankey import sankey_flows
from cosim.cli import main
from cosim.run import run

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "scenarios").glob("*.toml"))
CLOSE_WITHIN_S = 3.0  # long scenarios are checked on their first seconds (CI time)


def shortened(path, duration=CLOSE_WITHIN_S):
    sc = scenario.load(str(path))
    sc.duration_s = min(sc.duration_s, duration)
    sc.duration_s -= sc.duration_s % sc.macro_step_s
    return sc


@pytest.fixture(scope="module")
def default_run():
    record = [
        "generator.terminal_current_A",
        "generator.shaft_torque_Nm",
        "generator.shaft_speed_rad_s",
        "load.voltage_V",
        "pendulum.shaft_speed_rad_s",
    ]
    return run(shortened(ROOT / "scenarios" / "thesis_transient.toml"), record=record)


def integral(series, values):
    return float(np.trapezoid(values, series.index.to_numpy()))


def term(result, component, kind, mechanism):
    t = result.ledger
    return float(
        t[(t.component == component) & (t.kind == kind) & (t.mechanism == mechanism)].energy_J.iloc[
            0
        ]
    )


def test_ledger_terms_match_recomputation_from_the_series(default_run):
    s, gen = default_run.series, default_run.scenario.build().components["generator"]
    p = {k: float(v) for k, v in gen.params.items()}
    i, w = s["generator.terminal_current_A"], s["generator.shaft_speed_rad_s"]
    copper = integral(s, p["resistance_ohm"] * i**2)
    friction = integral(
        s,
        (
            p["friction_torque_Nm"] * np.tanh(w / p["friction_smoothing_rad_s"])
            + p["viscous_friction_Nms_per_rad"] * w
        )
        * w,
    )
    delivered = integral(s, s["load.voltage_V"] * i)
    assert term(default_run, "generator", "loss", "copper") == pytest.approx(copper, rel=0.01)
    assert term(default_run, "generator", "loss", "friction") == pytest.approx(friction, rel=0.01)
    assert term(default_run, "load", "delivered", "load") == pytest.approx(delivered, rel=0.01)
    inertia = 0.01 * 0.02**2 + p["rotor_inertia_kgm2"]
    kinetic = 0.5 * inertia * s["pendulum.shaft_speed_rad_s"].iloc[-1] ** 2
    assert term(default_run, "pendulum", "stored", "kinetic") == pytest.approx(kinetic, rel=1e-9)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_ledger_closes_on_every_shipped_scenario(path):
    result = run(shortened(path))
    assert abs(result.balance.relative_residual) < 0.005


def test_sankey_flows_balance(default_run):
    labels, flows = sankey_flows(default_run.ledger, min_share=0.0)
    assert len(labels) == len(flows) == len(default_run.ledger)
    assert sum(flows) == pytest.approx(0.0, abs=1e-12 * default_run.balance.input_J)


def chromium_text(html_file: Path, tmp_path) -> str:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if not browser:  # CI must render it: .ci/run installs Debian's chromium and sets the variable
        required = os.environ.get("CI") == "true" or os.environ.get("COSIM_REQUIRE_CHROMIUM")
        assert not required, "CI=true or COSIM_REQUIRE_CHROMIUM is set but chromium is missing"
        pytest.skip("Chromium is not installed (apt-get install chromium); .ci/run installs it")
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'chromium-profile'}",
        "--dump-dom",
        html_file.as_uri(),
    ]
    done = subprocess.run([browser, *flags], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.mark.slow
def test_run_report_renders_in_headless_chromium(tmp_path):
    short_toml(tmp_path / "short.toml", 0.5, ROOT / "scenarios" / "thesis_transient.toml")
    assert main(["run", str(tmp_path / "short.toml"), "--out", str(tmp_path / "run")]) == 0
    report = tmp_path / "run" / "report.html"
    dom = chromium_text(report, tmp_path)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    harvested = summary["metrics"]["harvested_electrical_J"]
    assert 1e-6 < harvested < 1e-3  # so that the report shows it in µJ
    for text in (
        "Energy budget",
        "Metrics",
        "Parameters",
        "Versions",
        "<td>harvested energy (generator terminals)</td>"
        f'<td class="num">{harvested * 1e6:.4g}</td><td>µJ</td>',
        "Portescap 16N78 Athlonix datasheet",
    ):
        assert text in dom, text
    for raw_key in ("harvested_electrical_J", "sources_J", "coupling_J", "unexplained_J"):
        assert raw_key not in dom, raw_key  # raw keys stay in summary.json
    raw = report.read_text()
    assert raw.count("<img") >= 4 and raw.count('src="data:image/png;base64,') == raw.count("<img")
    assert '<script type="application/json" id="tp-data">' in raw  # the time plot, inline
    assert "http://" not in raw and "https://" not in raw  # self-contained


@pytest.mark.slow
def test_comparison_report_lists_every_run(tmp_path):
    short_toml(tmp_path / "short.toml", 0.3, ROOT / "scenarios" / "thesis_transient.toml")
    outs = []
    for r in ("59", "200"):
        out = tmp_path / f"load{r}"
        assert (
            main(
                [
                    "run",
                    str(tmp_path / "short.toml"),
                    "--set",
                    f"load.resistance_ohm={r}",
                    "--out",
                    str(out),
                ]
            )
            == 0
        )
        outs.append(out)
    assert main(["report", *map(str, outs), "--out", str(tmp_path / "cmp.html")]) == 0
    dom = chromium_text(tmp_path / "cmp.html", tmp_path)
    harvests = [
        json.loads((out / "summary.json").read_text())["metrics"]["harvested_electrical_J"]
        for out in outs
    ]
    assert all(1e-6 < h < 1e-3 for h in harvests)  # one row in µJ
    cells = "".join(f'<td class="num">{h * 1e6:.4g}</td>' for h in harvests)
    assert f"<td>harvested energy (generator terminals)</td><td>µJ</td>{cells}" in dom
    assert all(f"<th>{out.name}</th>" in dom for out in outs)


def test_report_of_a_folder_without_results_is_a_user_error(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "neither a run folder" in capsys.readouterr().err


def test_autonomy_figures_from_a_known_ledger():
    from cosim.autonomy import autonomy_metrics

    rows = [
        ("pendulum", "in", "drive", 10.0),
        ("generator", "loss", "copper", 2.0),
        ("storage", "loss", "leakage", 0.5),
        ("storage", "stored", "electric", -1.5),
        ("node", "delivered", "sleep", 1.0),
        ("node", "delivered", "transmit", 3.0),
    ]
    table = pd.DataFrame(rows, columns=["component", "kind", "mechanism", "energy_J"])
    t = np.linspace(0.0, 100.0, 101)
    series = pd.DataFrame({"wheel.vehicle_speed_kmh": 36.0}, index=pd.Index(t))  # 10 m/s: 1 km
    metrics = {"tpms_frames_due": 4, "tpms_frames_sent": 3, "harvested_electrical_J": 5.0}
    out = autonomy_metrics(
        table, metrics, series, ["wheel", "pendulum", "generator", "storage", "node"], 100.0
    )
    assert out["distance_km"] == pytest.approx(1.0)
    assert out["tpms_frames_sent_fraction"] == 0.75
    assert out["node_energy_J"] == 4.0 and out["energy_surplus_J"] == -1.5
    assert out["energy_surplus_per_km_J"] == pytest.approx(-1.5)
    assert out["energy_surplus_per_hour_J"] == pytest.approx(-54.0)
    assert out["break_even_storage_input_power_W"] == pytest.approx(0.045)
    assert out["mean_storage_input_power_W"] == pytest.approx(0.03)
    assert out["harvested_energy_per_km_J"] == pytest.approx(5.0)  # with a node too
    no_node = autonomy_metrics(
        table, {"harvested_electrical_J": 5.0}, series, ["wheel", "generator", "load"], 100.0
    )
    assert no_node == {
        "distance_km": pytest.approx(1.0),
        "harvested_energy_per_km_J": pytest.approx(5.0),
    }
    parked = autonomy_metrics(
        table[table.component.isin({"storage", "node"})],
        metrics,
        pd.DataFrame(index=pd.Index(t)),
        ["storage", "node"],
        100.0,
    )
    # parked: the electrical side alone, whose storage still pays the node and its leakage
    assert parked["energy_surplus_J"] == -1.5
    assert parked["break_even_storage_input_power_W"] == pytest.approx(0.045)


def test_relative_residual_is_taken_on_the_energy_drawn():
    from cosim.ledger import Balance

    terms = pd.DataFrame(
        [
            ("storage", "stored", "electric", -2.0),
            ("node", "delivered", "sleep", 1.9),
            ("pendulum", "stored", "kinetic", 0.5),
            ("pendulum", "in", "drive", 0.6),
        ],
        columns=["component", "kind", "mechanism", "energy_J"],
    )
    balance = Balance(terms, pd.DataFrame(columns=["bond", "energy_J"]), 0.6, 0.0, -1.5, 1.9, 0.0)
    assert balance.sources_J == pytest.approx(2.6)  # 0.6 J in + 2 J out of the supercapacitor
    assert balance.residual_J == pytest.approx(0.2)
    assert balance.relative_residual == pytest.approx(0.2 / 2.6)
