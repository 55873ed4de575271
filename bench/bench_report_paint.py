"""Page size and paint times of reports in headless Chromium (run by hand:
``python bench/bench_report_paint.py results/wltc_budget/report.html [...] [--loads N]``).

Each page is loaded ``--loads`` times in a 1400 x 900 iframe of a probe page (as
tests/budget/test_report_browser.py does); the probe reads the page's own performance entries: first
contentful paint, DOMContentLoaded and load [ms from the page's navigation start].  On a shared
machine the times wait for a core: quote them with the load average printed.
"""

from __future__ import annotations

import argparse
import html
import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

PROBE = """<!doctype html><html><body><iframe id="f" src="{src}"
style="width:1400px;height:900px;border:0"></iframe><script>
document.getElementById('f').addEventListener('load', function () {{
  var w = this.contentWindow, tries = 0;
  (function read() {{  // the paint entry is queued once a frame has been painted
    var seen = {{}}, nav = w.performance.getEntriesByType('navigation')[0] || {{}};
    w.performance.getEntriesByType('paint').forEach(function (e) {{
      seen[e.name] = e.startTime; }});
    if (!('first-contentful-paint' in seen) && ++tries < 100) {{
      return setTimeout(read, 30); }}
    seen.dcl = nav.domContentLoadedEventEnd; seen.load = nav.loadEventEnd;
    document.body.setAttribute('data-probe', JSON.stringify(seen));
  }})();
}});
</script></body></html>"""


def load_times(page: Path, profile: Path) -> dict:
    """One load of ``page``: its performance entries [ms]."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        raise SystemExit("Chromium is not installed (apt-get install chromium)")
    probe = profile / "probe.html"  # beside the browser's profile, not the user's report
    probe.write_text(PROBE.format(src=page.as_uri()))
    done = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--allow-file-access-from-files",
            "--no-first-run",
            "--disable-background-networking",
            f"--user-data-dir={profile}",
            "--window-size=1500,1000",
            "--virtual-time-budget=10000",
            "--dump-dom",
            probe.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=180,
        check=False,
    )
    found = re.search(r'data-probe="([^"]*)"', done.stdout)
    if not found:
        raise SystemExit(f"{page}: the probe saw no load: {done.stderr[-500:]}")
    return json.loads(html.unescape(found.group(1)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pages", nargs="+", type=Path, help="report.html files")
    parser.add_argument("--loads", type=int, default=3, help="loads of each page")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="paint_") as profile:
        for page in args.pages:
            page = page.resolve()
            runs = [load_times(page, Path(profile)) for _ in range(args.loads)]
            fcp = ", ".join(f"{r.get('first-contentful-paint', float('nan')):.0f}" for r in runs)
            dcl = ", ".join(f"{r['dcl']:.0f}" for r in runs)
            load = ", ".join(f"{r['load']:.0f}" for r in runs)
            print(
                f"{page}: {page.stat().st_size / 1024:.0f} kB; first contentful paint {fcp} ms; "
                f"DOMContentLoaded {dcl} ms; load {load} ms"
            )


if __name__ == "__main__":
    main()
