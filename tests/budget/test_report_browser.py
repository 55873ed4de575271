"""The reports in a real browser (Debian's headless Chromium, as a user opens them): the verdict
banner above the fold at 1400 and 420 px, nothing wider than a 420 px screen, no request that
leaves the machine.

Headless Chromium will not make its window narrower than 500 px, so a page is measured inside
an iframe of the screen's size; a script in the wrapper writes what it measured into the DOM,
which ``--dump-dom`` prints.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from browser import SCREENS, chromium, measure

from cosim.cli import main

pytestmark = pytest.mark.slow  # renders reports in headless Chromium

ROOT = Path(__file__).resolve().parents[2]
CHAIN = str(ROOT / "scenarios" / "chain_bridge_supercap_tpms.toml")
PMIC = str(ROOT / "scenarios" / "chain_pmic_supercap_tpms.toml")


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    """A run report, the comparison of that run and the PMIC chain's (on shared axes) and a
    budget report of the chain."""
    chromium()  # skips (or fails under COSIM_REQUIRE_CHROMIUM) before anything is built
    folder = tmp_path_factory.mktemp("reports")
    assert main(["run", CHAIN, "--duration", "2", "--out", str(folder / "run")]) == 0
    assert main(["run", PMIC, "--duration", "2", "--out", str(folder / "pmic")]) == 0
    runs = [str(folder / "run"), str(folder / "pmic")]
    assert main(["report", *runs, "--out", str(folder / "compare.html")]) == 0
    assert 'data-figure="shared_axes"' in (folder / "compare.html").read_text()
    assert main(["budget", CHAIN, "--profile", "park:600", "--out", str(folder / "budget")]) == 0
    return {
        "run": folder / "run" / "report.html",
        "comparison": folder / "compare.html",
        "budget": folder / "budget" / "report.html",
    }


@pytest.mark.parametrize(("width", "height"), SCREENS)
@pytest.mark.parametrize("kind", ["run", "comparison", "budget"])
def test_the_page_fits_the_screen_and_shows_the_verdict_above_the_fold(
    reports, kind, width, height
):
    seen = measure(reports[kind], width, height)
    assert seen["screen_width"] == width
    assert seen["page_width"] <= width and not seen["wide"], seen
    if kind != "comparison":  # a comparison's verdicts are per run, in its table
        assert seen["banner_bottom"] is not None and seen["banner_bottom"] < height, seen


def test_the_probe_sees_a_page_wider_than_the_screen(reports, tmp_path):
    """The check can fail: a 600 px wide block in a 420 px screen is seen."""
    page = tmp_path / "wide.html"
    page.write_text('<html><body><div class="verdict">v</div><div style="width:600px">x</div>')
    seen = measure(page, 420, 900)
    assert seen["page_width"] > 420 and "DIV" in seen["wide"]


@pytest.mark.parametrize("kind", ["run", "comparison", "budget"])
def test_no_request_leaves_the_machine(reports, kind):
    """Every script, style, image or frame a report loads is inline or a local file: a link a
    reader may follow is the only remote address."""
    text = reports[kind].read_text()
    loads = re.findall(r'<(?:script|link|img|iframe|source)\b[^>]*(?:src|href)="([^"]+)"', text)
    assert not [u for u in loads if re.match(r"(?:https?:)?//", u)], loads
    assert not re.search(r"url\((['\"]?)(?:https?:)?//", text)  # nor from CSS


ZOOM_PROBE = """<!doctype html><html><body style="margin:0">
<iframe id="f" src="{src}" style="width:1200px;height:900px;border:0"></iframe><script>
document.getElementById('f').addEventListener('load', function () {{
  var d = this.contentDocument, w = this.contentWindow, tp = d.getElementById('tp');
  (function ready() {{ if (tp.dataset.x1) probe(); else setTimeout(ready, 20); }})();
  function probe() {{  // once the plot has drawn (after the page's first paint)
  var c = tp.querySelector('canvas'), r = c.getBoundingClientRect(), seen = {{}};
  function range(name) {{ seen[name] = [+tp.dataset.x0, +tp.dataset.x1]; }}
  var at = {{clientX: r.left + 64 + (r.width - 80) / 4, clientY: r.top + r.height / 2,
            bubbles: true, cancelable: true}};
  range('start');
  c.dispatchEvent(new w.WheelEvent('wheel', Object.assign({{deltaY: -400}}, at)));
  range('zoomed');
  c.dispatchEvent(new w.PointerEvent('pointerdown', Object.assign({{pointerId: 1}}, at)));
  at.clientX += 100;
  c.dispatchEvent(new w.PointerEvent('pointermove', Object.assign({{pointerId: 1}}, at)));
  c.dispatchEvent(new w.PointerEvent('pointerup', Object.assign({{pointerId: 1}}, at)));
  range('panned');
  c.dispatchEvent(new w.MouseEvent('dblclick', at));
  range('reset');
  seen.panels = tp.querySelectorAll('canvas').length;
  document.body.setAttribute('data-probe', JSON.stringify(seen));
  }}
}});
</script></body></html>"""


def test_the_time_plot_zooms_pans_and_resets(reports):
    """A wheel step narrows the time axis about the pointer, a drag moves it by the dragged
    share of the plot's width, a double click restores the whole run."""
    seen = measure(reports["run"], 1200, 900, ZOOM_PROBE)
    (a0, b0), (a1, b1), (a2, b2) = seen["start"], seen["zoomed"], seen["panned"]
    assert seen["panels"] >= 4  # speed or power, storage, frames, transducer
    assert a0 == 0 and b0 == pytest.approx(2.0, rel=1e-3)
    factor = np.exp(-400 * 0.002)  # the script's zoom per wheel unit
    assert b1 - a1 == pytest.approx((b0 - a0) * factor, rel=1e-9)
    pointer = a0 + (b0 - a0) / 4  # the time under the pointer stays where it was
    assert (pointer - a1) / (b1 - a1) == pytest.approx(0.25, rel=1e-6)
    assert b2 - a2 == pytest.approx(b1 - a1, rel=1e-9) and a2 < a1  # dragged right: earlier
    assert seen["reset"] == [a0, b0]
