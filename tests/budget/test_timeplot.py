"""The run report's interactive time plot (cosim.budget.timeplot): its data decode to the
recorded envelopes, no swing is lost by merging, every recorded signal is offered once.
That it zooms and pans in a browser: tests/budget/test_report_browser.py."""

import base64
import re
from pathlib import Path

import numpy as np
import pytest

from cosim.budget import timeplot

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def decoded(entry) -> np.ndarray:
    """What the page's script computes from a quantized entry."""
    text, low, high = entry
    q = np.frombuffer(base64.b64decode(text), dtype="<u2").astype(float)
    return low + q * (high - low) / timeplot.LEVELS


def test_quantized_values_decode_within_half_a_step_of_their_range():
    values = np.sin(np.linspace(0.0, 20.0, 5001)) * 3.7e-6 + 2.5
    entry = timeplot.quantized(values)
    step = (values.max() - values.min()) / timeplot.LEVELS
    assert np.abs(decoded(entry) - values).max() <= 0.5 * step * (1 + 1e-9)
    assert (decoded(entry).min(), decoded(entry).max()) == (values.min(), values.max())


def test_a_constant_signal_decodes_to_itself():
    assert np.array_equal(decoded(timeplot.quantized(np.full(7, -1.25))), np.full(7, -1.25))


def test_merging_keeps_every_swing_of_a_long_signal():
    """A one-row spike in 10^5 rows survives the merge to MAX_POINTS blocks, at its size."""
    t = np.arange(100_000) * 1e-3
    low = np.zeros_like(t)
    high = np.zeros_like(t)
    high[54_321] = 5.0
    entry = timeplot.signal("x.y", "y", t, low, high)
    assert len(decoded(entry["lo"])) <= timeplot.MAX_POINTS
    assert decoded(entry["hi"]).max() == 5.0 and decoded(entry["lo"]).max() == 0.0


@pytest.fixture(scope="module")
def chain_run():
    from conftest import shortened

    from cosim.run import run

    return run(shortened(SCENARIOS / "chain_bridge_supercap_tpms.toml", 1.0))


def test_the_curated_panels_come_first_and_every_signal_is_offered_once(chain_run):
    data = timeplot.plot_data(chain_run)
    assert [s["label"].split(" [")[0] for s in data["shown"]] == [
        "vehicle speed",
        "harvested power",
        "storage voltage",
        "frames sent (cumulative)",
        "transducer joint speed",
    ]
    keys = [s["key"] for s in data["shown"] + data["others"]]
    assert sorted(keys) == sorted([*chain_run.series.columns, "harvested_power_W"])
    speed = next(s for s in data["shown"] if s["key"].endswith("vehicle_speed_kmh"))
    recorded = chain_run.recording.maximum[speed["key"]]
    assert decoded(speed.get("hi", speed["lo"])).max() == pytest.approx(recorded.max())


def test_the_plot_is_inline_and_its_data_cannot_close_the_script(chain_run):
    page = timeplot.time_plot(chain_run)
    assert not re.search(r"\bsrc=", page)  # nothing loaded: data and script inline
    data = page.split('id="tp-data">', 1)[1].split("</script>", 1)[0]
    assert "</" not in data
