"""The gallery's pages (docs/gallery/gallery_pages.py), written from two made-up runs: the grid
links every scenario's page, each page links its own report, on disk as in the built site (the
served folder is copied to the same place); and an entry shows the time really simulated and
the ledger's status apart from the run's other checks (a step-check warning is not the
ledger's)."""

import importlib.util
import re
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parents[2]
SPEC = importlib.util.spec_from_file_location(
    "gallery_pages", ROOT / "docs/gallery/gallery_pages.py"
)
assert SPEC is not None and SPEC.loader is not None
gallery = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(gallery)

ENTRY = {
    "name": "bench",
    "file": "scenarios/bench.toml",
    "description": "a bench run",
    "verdict": "No sensor node in this run: no energy-autonomy verdict.",
    "autonomous": None,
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
DRIVE = ENTRY | {
    "name": "drive",
    "file": "scenarios/drive.toml",
    "description": "a drive <with> a node",
    "verdict": "Node energy-autonomous: NO.",
    "autonomous": False,
    "duration_s": 12.0,
    "metrics": {"harvested_electrical_J": 2e-4, "harvested_energy_per_km_J": 5.65e-5},
    "accuracy": "ok",
}


def made_runs(tmp_path, entries):
    """``gallery/_generated`` with each entry's figure and report, as make_gallery leaves it."""
    out = tmp_path / "gallery" / "_generated"
    for entry in entries:
        report = gallery.runs(out) / entry["name"] / "report.html"
        report.parent.mkdir(parents=True)
        report.write_text(f"<h1>{entry['name']}</h1>")
        Image.new("RGB", (800, 1010), "white").save(out / f"{entry['name']}.png")
    return out


def test_the_grid_links_every_page_and_each_page_its_own_report(tmp_path):
    out = made_runs(tmp_path, [ENTRY, DRIVE])
    pages = tmp_path / "gallery" / "scenarios"
    grid = gallery.write_pages([ENTRY, DRIVE], out, pages).read_text()
    site = tmp_path / "gallery"  # gallery/index.html, which includes the grid
    links = re.findall(r'href="([^"]+)"', grid)
    assert links == ["scenarios/bench.html", "scenarios/drive.html"]
    assert all((site / link).with_suffix(".md").is_file() for link in links)
    for thumb in re.findall(r'<img src="([^"]+)"', grid):
        with Image.open(site / thumb) as image:
            assert image.size == (320, 404)  # 800 x 1010 scaled to 320 wide
    for name in ("bench", "drive"):
        reports = re.findall(r'href="([^"]+)"', (pages / f"{name}.md").read_text())
        assert reports == [f"../_generated/runs/{name}/report.html"]
        assert (pages / reports[0]).read_text() == f"<h1>{name}</h1>"


def test_a_stale_page_goes_and_a_hand_written_one_stays(tmp_path):
    out = made_runs(tmp_path, [ENTRY, DRIVE])
    pages = tmp_path / "gallery" / "scenarios"
    gallery.write_pages([ENTRY, DRIVE], out, pages)
    (pages / "mine.md").write_text("# not the gallery's\n")
    gallery.write_pages([DRIVE], out, pages)
    assert sorted(p.name for p in pages.iterdir()) == ["drive.md", "mine.md"]


def test_a_card_shows_the_verdict_and_the_harvest_per_km():
    assert gallery.headline(DRIVE) == "node NOT autonomous · 56.5 µJ/km harvested"
    assert gallery.headline(ENTRY) == "1 mJ harvested"  # no node, no distance


def test_an_entry_shows_the_time_simulated_not_the_scenarios_duration():
    assert "`scenarios/bench.toml`: 120 s (the scenario's 12 s" in gallery.page_markdown(ENTRY)
    assert "`scenarios/drive.toml`: 12 s at a" in gallery.page_markdown(DRIVE)


def test_a_step_check_warning_is_not_the_ledgers():
    text = gallery.page_markdown(ENTRY)
    assert "| energy balance, relative residual | -6.50e-05 (ok) |" in text
    assert "| the run's own checks | warn: step-doubling error estimate |" in text
