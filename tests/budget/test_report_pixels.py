"""What a person sees: a run's report.html rendered in headless Chromium and screenshotted;
every figure is found in the screenshot and shows coloured curve pixels inside its axes.

Without Chromium the test skips with the reason (the figures' pixels are still checked with
matplotlib's Agg in tests/budget/test_figures.py); under ``CI=true`` or ``COSIM_REQUIRE_CHROMIUM=1``
a missing Chromium fails it instead.
"""

import base64
import io
import re
import subprocess
from pathlib import Path

import matplotlib
import matplotlib.image
import numpy as np
import pytest
from browser import chromium

from cosim.budget.html import FIGURES
from cosim.cli import main

pytestmark = pytest.mark.slow  # renders reports in headless Chromium

ROOT = Path(__file__).resolve().parents[2]
WINDOW = (1200, 8000)  # the screenshot is of the viewport: the report down to its tables
IMG = re.compile(r'<img data-figure="(\w+)"[^>]*src="data:image/png;base64,([^"]+)"')
EXPECTED = {  # (coloured pixels at least, share of the axes' columns they cover at least)
    "speed_power": (1500, 0.7),
    "storage": (1500, 0.7),
    "power_vs_speed": (150, 0.05),
    "energy_per_km": (1500, 0.5),
    "sankey": (20000, 0.3),
}


def screenshot(html_file: Path, tmp_path: Path) -> np.ndarray:
    """The page as Chromium shows it in a WINDOW-sized viewport, RGB 0..255."""
    out = tmp_path / f"{html_file.stem}.png"
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        "--force-device-scale-factor=1",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'chromium-profile'}",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        f"--screenshot={out}",
        html_file.as_uri(),
    ]
    done = subprocess.run([chromium(), *flags], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0 and out.is_file(), done.stderr[-2000:]
    return rgb(matplotlib.image.imread(out))


def rgb(image: np.ndarray) -> np.ndarray:
    image = image[..., :3]
    return np.rint(image * 255).astype(int) if image.dtype.kind == "f" else image.astype(int)


def locate(page: np.ndarray, figure: np.ndarray) -> tuple[int, int]:
    """(top, left) of ``figure`` in the screenshot ``page``: the offset where its three
    busiest rows (most non-white pixels) match the page (mean difference below 4 of 255).
    Figures sit at the body's left edge, the first column the page draws anything in."""
    h, w = figure.shape[:2]
    busy = (figure < 250).any(axis=-1).sum(axis=1)
    probes = sorted(np.argsort(busy)[-3:])
    body = int(np.flatnonzero((page < 250).any(axis=-1).any(axis=0))[0])
    for left in sorted(range(max(0, body - 3), body + 4), key=lambda x: abs(x - body)):
        strip = page[:, left : left + w]
        if strip.shape[1] < w:
            continue
        sample = np.s_[::7]  # every 7th column to find candidate rows fast, then all of them
        first = np.abs(strip[:, sample] - figure[probes[0], sample]).mean(axis=(1, 2)) < 6
        for top in np.flatnonzero(first) - probes[0]:
            if 0 <= top <= page.shape[0] - h and all(
                np.abs(strip[top + p] - figure[p]).mean() < 4 for p in probes
            ):
                return int(top), left
    raise AssertionError("figure not found in the screenshot of the report")


def inside_axes(pixels: np.ndarray) -> np.ndarray:
    """The pixels within the outermost axes frames (the black spines: rows and columns
    with long dark runs); the whole image when it has no frame (the Sankey)."""
    dark = pixels.max(axis=-1) < 90
    rows = np.flatnonzero(_longest_run(dark) > 0.2 * dark.shape[1])
    cols = np.flatnonzero(_longest_run(dark.T) > 0.2 * dark.shape[0])
    if len(rows) < 2 or len(cols) < 2:
        return pixels
    return pixels[rows[0] + 2 : rows[-1] - 1, cols[0] + 2 : cols[-1] - 1]


def _longest_run(mask: np.ndarray) -> np.ndarray:
    """Per row, the longest run of True."""
    padded = np.pad(mask.astype(int), ((0, 0), (1, 1)))
    edges = np.diff(padded, axis=1)
    out = np.zeros(mask.shape[0], dtype=int)
    for r in range(mask.shape[0]):
        starts, ends = np.flatnonzero(edges[r] == 1), np.flatnonzero(edges[r] == -1)
        out[r] = (ends - starts).max() if len(starts) else 0
    return out


def coloured(pixels: np.ndarray) -> np.ndarray:
    """Curve pixels: saturated colours (not the white background, grey grid or black text)."""
    hsv = matplotlib.colors.rgb_to_hsv(pixels / 255.0)
    return (hsv[..., 1] > 0.15) & (hsv[..., 2] > 0.2)


@pytest.fixture(scope="module")
def chain_report(tmp_path_factory):
    """A short chain run (rectifier, storage, TPMS node) with frame slots due: every
    figure of the report is drawn."""
    chromium()
    folder = tmp_path_factory.mktemp("pixels")
    scenario = ROOT / "scenarios" / "chain_bridge_supercap_tpms.toml"
    sets = ["node.frame_phase_s=0.5", "node.alert_mode=1", "node.alert_interval_s=0.6"]
    args = ["run", str(scenario), "--duration", "2", "--out", str(folder / "run")]
    assert main([*args, *[a for s in sets for a in ("--set", s)]]) == 0
    return folder / "run" / "report.html", folder


def test_every_figure_of_the_report_shows_curves_in_chromium(chain_report):
    report, folder = chain_report
    figures = {
        key: rgb(matplotlib.image.imread(io.BytesIO(base64.b64decode(data))))
        for key, data in IMG.findall(report.read_text())
    }
    assert list(figures) == list(FIGURES)  # all five drawn, none left out
    page = screenshot(report, folder)
    for key, png in figures.items():
        top, left = locate(page, png)
        seen = page[top : top + png.shape[0], left : left + png.shape[1]]
        curves = coloured(inside_axes(seen))
        at_least, share = EXPECTED[key]
        assert curves.sum() >= at_least, (key, curves.sum())
        assert curves.any(axis=0).mean() >= share, (key, curves.any(axis=0).mean())
        # the browser shows the image as it is: as many coloured pixels as the PNG holds
        assert coloured(seen).sum() == pytest.approx(coloured(png).sum(), rel=0.02), key


def test_a_blank_figure_would_fail_the_check(chain_report):
    """The check can fail: the same report with the Sankey's curves painted white."""
    report, folder = chain_report
    text = report.read_text()
    key, data = IMG.findall(text)[-1]
    png = matplotlib.image.imread(io.BytesIO(base64.b64decode(data)))
    blank = png.copy()
    blank[..., :3] = np.where(coloured(rgb(png))[..., None], 1.0, png[..., :3])
    buffer = io.BytesIO()
    matplotlib.image.imsave(buffer, blank, format="png")
    encoded = base64.b64encode(buffer.getvalue()).decode()
    (folder / "blank.html").write_text(text.replace(data, encoded))
    page = screenshot(folder / "blank.html", folder)
    top, left = locate(page, rgb(blank))
    seen = page[top : top + png.shape[0], left : left + png.shape[1]]
    assert key == "sankey" and coloured(inside_axes(seen)).sum() == 0


def plot_panels(page: np.ndarray) -> list[float]:
    """Per panel of a time plot in a screenshot (between the top and bottom lines of its
    grey frame, a 1 px #888 line drawn over two rows at half strength): the share of the
    frame's columns that hold curve pixels."""
    flat = (page.max(axis=-1) - page.min(axis=-1)) <= 2
    grey = flat & (np.abs(page[..., 0] - 195) <= 4)  # not the headings' #ccc rule
    rows = np.flatnonzero(_longest_run(grey) > 0.5 * page.shape[1])
    lines = [int(r) for k, r in enumerate(rows) if k == 0 or r > rows[k - 1] + 1]
    cols = np.flatnonzero(grey[lines[0]]) if lines else []
    return [
        float(coloured(page[top + 2 : bottom - 1, cols[0] : cols[-1]]).any(axis=0).mean())
        for top, bottom in zip(lines[::2], lines[1::2])
    ]


def test_the_time_plot_draws_every_panel_in_a_screenshot(chain_report):
    """The report's interactive time plot as a screenshot shows it (no animation frame is
    waited for): every curated panel framed, its curve across its whole width; without its
    script, nothing."""
    report, folder = chain_report
    text = report.read_text()
    start = text.index("<h2>Time series</h2>")
    end = text.index("</script>", text.index("<script>(function", start)) + len("</script>")
    head = text[: text.index("<body>") + len("<body>")]
    (folder / "plot.html").write_text(head + text[start:end] + "</body></html>")
    shown = text[start:end].count('"key":') - text[start:end].split('"others":')[1].count('"key":')
    panels = plot_panels(screenshot(folder / "plot.html", folder))
    assert shown >= 4 and len(panels) == shown and min(panels) > 0.95, (shown, panels)
    script = text.index("<script>(function", start)
    (folder / "plot_off.html").write_text(head + text[start:script] + "</body></html>")
    assert plot_panels(screenshot(folder / "plot_off.html", folder)) == []
