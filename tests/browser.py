"""Debian's headless Chromium, as the report tests drive it: the browser (or the test skipped,
or failed where CI requires it) and a page measured inside an iframe of a screen's size."""

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

SCREENS = [(1400, 900), (420, 900)]  # width, height [CSS px]
PROBE = """<!doctype html><html><body style="margin:0">
<iframe id="f" src="{src}" style="width:{w}px;height:{h}px;border:0"></iframe><script>
document.getElementById('f').addEventListener('load', function () {{
  var d = this.contentDocument, w = this.contentWindow, wide = [];
  d.querySelectorAll('body *').forEach(function (e) {{
    var inside = e.closest('table') && e.tagName !== 'TABLE';  // tables scroll in their box
    if (!inside && e.getBoundingClientRect().right > w.innerWidth + 1) wide.push(e.tagName);
    var clipped = !e.closest('table') && e.clientWidth > 0 && e.scrollWidth > e.clientWidth + 1;
    if (clipped) wide.push(e.tagName);  // text wider than its box (a long word)
  }});
  var b = d.querySelector('.verdict');
  document.body.setAttribute('data-probe', JSON.stringify({{
    page_width: d.documentElement.scrollWidth, screen_width: w.innerWidth,
    wide: wide, banner_bottom: b ? b.getBoundingClientRect().bottom : null}}));
}});
</script></body></html>"""


def chromium() -> str:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser:
        return browser
    if os.environ.get("CI") == "true" or os.environ.get("COSIM_REQUIRE_CHROMIUM") == "1":
        pytest.fail("CI=true or COSIM_REQUIRE_CHROMIUM=1: Chromium is required but not installed")
    pytest.skip(
        "Chromium is not installed (apt-get install chromium); the figures' pixels are "
        "checked without it in tests/budget/test_figures.py"
    )


def measure(page: Path, width: int, height: int, probe: str = PROBE) -> dict:
    """What ``probe`` (a wrapper page showing ``page`` in an iframe) wrote into its DOM."""
    wrapper = page.parent / f"probe_{page.stem}_{width}_{abs(hash(probe))}.html"
    wrapper.write_text(probe.format(src=page.name, w=width, h=height))
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        "--allow-file-access-from-files",
        "--no-first-run",
        "--disable-background-networking",
        f"--user-data-dir={page.parent / 'chromium-profile'}",
        "--window-size=1500,1000",
        "--virtual-time-budget=5000",
        "--dump-dom",
        wrapper.as_uri(),
    ]
    done = subprocess.run([chromium(), *flags], capture_output=True, text=True, timeout=180)
    found = re.search(r'data-probe="([^"]*)"', done.stdout)
    assert found, done.stderr[-2000:]
    return json.loads(html.unescape(found.group(1)))
