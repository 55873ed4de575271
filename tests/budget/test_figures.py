"""The report's figures and units: their data against closed forms, and what they draw
(rendered with Agg: coloured curve pixels inside each axes, on every machine)."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from cosim.budget import figures  # noqa: E402
from cosim.display import labels  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SPEED, VOLTAGE, CURRENT = figures.SPEED, figures.VOLTAGE, figures.CURRENT
BLUE, RED, ORANGE, GREEN = (31, 119, 180), (214, 39, 40), (255, 127, 14), (44, 160, 44)


def series_of(t, speed_kmh, power_w, **more):
    """A recorded series: the generator's power as 1 V times ``power_w`` A."""
    return pd.DataFrame(
        {SPEED: speed_kmh, VOLTAGE: 1.0, CURRENT: power_w, **more},
        index=pd.Index(np.asarray(t, dtype=float), name="time_s"),
    )


# -- pixels: what a person would see ----------------------------------------------------------


def axes_pixels(fig, ax) -> np.ndarray:
    """The RGB pixels inside ``ax`` of the figure rendered by Agg (legends removed, so that
    only curves, bands and marks count)."""
    for a in fig.axes:
        if a.get_legend() is not None:
            a.get_legend().remove()
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
    box = ax.get_window_extent()
    height = image.shape[0]
    rows = slice(int(height - box.y1) + 2, int(height - box.y0) - 2)
    return image[rows, int(box.x0) + 2 : int(box.x1) - 2]


def coloured(pixels, near=None) -> np.ndarray:
    """Mask of coloured pixels (saturation above 0.15: not white, not grey, not black text),
    or of those of the hue of the colour ``near`` (a colour blended with white keeps its hue)."""
    hsv = matplotlib.colors.rgb_to_hsv(pixels / 255.0)
    saturated = (hsv[..., 1] > 0.15) & (hsv[..., 2] > 0.2)
    if near is None:
        return saturated
    hue = matplotlib.colors.rgb_to_hsv(np.array(near) / 255.0)[0]
    distance = np.abs(hsv[..., 0] - hue)
    return saturated & (np.minimum(distance, 1.0 - distance) < 0.03)


def assert_curve_across(mask, share=0.6, at_least=300):
    """The coloured pixels are many and cover ``share`` of the axes' columns (a curve
    along the time axis, not a legend or a dot)."""
    assert mask.sum() >= at_least, mask.sum()
    assert mask.any(axis=0).mean() >= share, mask.any(axis=0).mean()


def test_the_pixel_count_finds_nothing_on_empty_axes():
    fig = plt.figure(figsize=(6, 3))
    ax = fig.add_subplot(111)
    ax.plot([0, 1], [np.nan, np.nan], color="C0")
    ax.grid(alpha=0.3)
    assert coloured(axes_pixels(fig, ax)).sum() == 0
    plt.close(fig)


@pytest.mark.slow
@pytest.mark.parametrize("rows", [2_001, 1_800_001], ids=["20 s", "1800 s"])
def test_speed_and_power_are_visible_at_any_run_length(rows):
    """The default 20 s run and a 1800 s run at 1 ms rows: speed (blue) and harvested power
    (red band, orange mean) both drawn along the whole time axis, not a faint ghost."""
    t = np.linspace(0.0, (rows - 1) * 1e-3 if rows > 10_000 else 20.0, rows)
    speed = 50.0 * (1 - np.exp(-0.25 * t)) + 0.5 * np.sin(2 * np.pi * t / 7.0)
    power = 1e-3 * (1.0 + np.sin(2 * np.pi * 7.0 * t)) * (0.5 + 0.5 * np.sin(t / 3.0) ** 2)
    fig = plt.figure(figsize=(10, 4))
    assert figures.plot_speed_and_power(series_of(t, speed, power), fig)
    left, right = fig.axes
    assert right.get_ylabel() == "harvested power [mW]"
    pixels = axes_pixels(fig, left)
    for colour in (BLUE, RED, ORANGE):
        assert_curve_across(coloured(pixels, colour), share=0.8)
    plt.close(fig)


def test_plot_series_draws_a_smooth_long_signal_as_a_line():
    t = np.linspace(0.0, 1800.0, 1_800_001)
    frame = pd.DataFrame({"a.x_V": np.sin(t / 100.0)}, index=t)
    fig = plt.figure(figsize=(8, 3))
    (ax,) = figures.plot_series(frame, ["a.x_V"], fig)
    assert_curve_across(coloured(axes_pixels(fig, ax), BLUE), share=0.85)
    plt.close(fig)


def test_storage_figure_draws_voltage_thresholds_and_frame_marks():
    t = np.linspace(0.0, 100.0, 10_001)
    due = np.searchsorted([10.0, 40.0, 70.0], t, side="right")
    sent = np.searchsorted([10.05, 70.05], t, side="right")  # the slot at 40 s is missed
    frame = pd.DataFrame(
        {
            "storage.voltage_V": 2.5 - 1e-3 * t / 100,
            "node.frames_due": due,
            "node.frames_sent": sent,
        },
        index=t,
    )
    frames = figures.frame_events(frame, "node")
    fig = plt.figure(figsize=(10, 5.5))
    figures.plot_storage(frame, "storage.voltage_V", [("node: V_bo", 1.9)], frames, fig)
    top, zoom = fig.axes
    pixels = axes_pixels(fig, top)
    assert_curve_across(coloured(pixels, BLUE), share=0.85)
    threshold = coloured(pixels, (148, 103, 189))  # C4, the first threshold line
    assert_curve_across(threshold, share=0.6)  # dashed
    assert coloured(axes_pixels(fig, zoom), GREEN).sum() > 2 * coloured(pixels, RED).sum() > 0
    assert_curve_across(coloured(axes_pixels(fig, zoom), BLUE), share=0.85)
    plt.close(fig)


def test_power_vs_speed_draws_steady_and_transient_apart():
    t = np.linspace(0.0, 40.0, 4001)
    speed = np.where(t < 20, 36.0, 36.0 + 3.6 * (t - 20))
    frame = series_of(t, speed, 1e-3 * speed / 36)
    windows = figures.windowed_power(frame, 2.0)
    fig = plt.figure(figsize=(8, 4.5))
    ax = fig.add_subplot(111)
    figures.plot_power_vs_speed(windows, ax, 2.0)
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert labels == [
        "steady (speed within 1 km/h): 10 windows",
        "transient (speed changing): 10 windows",
    ]
    pixels = axes_pixels(fig, ax)
    assert coloured(pixels, BLUE).sum() > 50 and coloured(pixels, ORANGE).sum() > 200
    plt.close(fig)


def test_energy_per_km_draws_its_curve_and_bars():
    t = np.linspace(0.0, 360.0, 3601)
    frame = series_of(t, 36.0, 1e-3 * (1 + (t > 180)))
    fig = plt.figure(figsize=(10, 3.8))
    figures.plot_energy_per_km(*figures.energy_along_distance(frame), fig)
    left, right = fig.axes
    assert_curve_across(coloured(axes_pixels(fig, left), GREEN), share=0.9)
    assert_curve_across(coloured(axes_pixels(fig, right), GREEN), share=0.8, at_least=2000)
    assert fig._suptitle.get_text() == "harvested energy per km: 150 mJ/km over 3.6 km"
    plt.close(fig)


# -- the data behind the figures --------------------------------------------------------------


def test_merged_blocks_keep_every_extreme():
    rng = np.random.default_rng(1)
    values = rng.normal(size=100_003)
    t, low, high = figures.merged(np.arange(values.size), values, values, max_points=1000)
    block = -(-values.size // 1000)
    assert len(t) == -(-values.size // block)
    assert low.min() == values.min() and high.max() == values.max()
    np.testing.assert_array_equal(high[3], values[3 * block : 4 * block].max())
    np.testing.assert_array_equal(low[-1], values[(len(t) - 1) * block :].min())


def test_frame_events_from_the_recorded_counters():
    """Slots at 10, 40, 70 s; frames completed at 10.05 s and 70.05 s: 40 s is missed.  A
    slot still running at the end of the run counts as missed (it was not sent)."""
    t = np.linspace(0.0, 100.0, 1001)
    due = np.searchsorted([10.0, 40.0, 70.0, 99.95], t, side="right")
    sent = np.searchsorted([10.05, 70.05], t, side="right")
    frame = pd.DataFrame({"node.frames_due": due, "node.frames_sent": sent}, index=t)
    sent_at, missed_at = figures.frame_events(frame, "node")
    np.testing.assert_allclose(sent_at, [10.0, 70.0])
    np.testing.assert_allclose(missed_at, [40.0, 100.0])
    assert figures.frame_events(frame.drop(columns="node.frames_sent"), "node") is None


def test_windowed_power_means_and_steadiness():
    """36 km/h and 2 mW for 10 s, then a ramp of 3.6 km/h/s with the power growing
    linearly: windows of 1 s; the steady ones are the first ten, the means exact."""
    t = np.linspace(0.0, 20.0, 20_001)
    ramp = np.clip(t - 10.0, 0.0, None)
    frame = series_of(t, 36.0 + 3.6 * ramp, 2e-3 + 1e-3 * ramp)
    windows = figures.windowed_power(frame, 1.0)
    assert len(windows) == 20 and list(windows.steady) == [True] * 10 + [False] * 10
    k = np.arange(10)
    np.testing.assert_allclose(windows.speed_kmh[10:], 36.0 + 3.6 * (k + 0.5), rtol=1e-12)
    np.testing.assert_allclose(windows.power_W[10:], 2e-3 + 1e-3 * (k + 0.5), rtol=1e-12)
    np.testing.assert_allclose(windows.power_W[:10], 2e-3, rtol=1e-12)


def test_windowed_power_counts_swings_between_recorded_rows():
    """Rows at a constant speed, but the recording's envelope swung by 3 km/h in the
    third window: that window is not steady."""
    t = np.linspace(0.0, 5.0, 51)
    frame = series_of(t, 50.0, 1e-3)
    high = frame.copy()
    high.loc[2.2, SPEED] = 53.0
    windows = figures.windowed_power(frame, 1.0, low=frame, high=high)
    assert list(windows.steady) == [True, True, False, True, True]


def test_energy_along_distance_is_the_integral_of_power_over_distance():
    """10 m/s for 100 s (1 km) at 1 W: 100 J over 1 km."""
    t = np.linspace(0.0, 100.0, 1001)
    km, energy = figures.energy_along_distance(series_of(t, 36.0, 1.0))
    np.testing.assert_allclose(km, t / 100.0, atol=1e-12)
    np.testing.assert_allclose(energy, t * 1.0, atol=1e-9)
    assert figures.energy_along_distance(series_of(t, 0.0, 1.0)) is None


def test_sliding_mean_power_over_a_window():
    """Power 2 t [W]: energy t^2 [J]; its mean over the second before t is 2 t - 1."""
    t = np.linspace(0.0, 10.0, 1001)
    mean = figures.sliding_mean_power(t, t**2, 1.0)
    np.testing.assert_allclose(mean[100:], 2.0 * t[100:] - 1.0, rtol=1e-12)
    np.testing.assert_allclose(mean[1:100], t[1:100], rtol=1e-12)  # the run's start: 0 .. t


def test_stretches_are_round_and_few():
    assert figures.nice_stretch_km(23.27) == 1.0
    assert figures.nice_stretch_km(0.2226) == 0.01
    assert figures.nice_stretch_km(3.6) == 0.2


# -- units ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("values", "unit", "expected"),
    [
        ([6.156e-4, 3.6e-3], "J", (1e-3, "mJ")),
        ([6.156e-4], "J", (1e-6, "µJ")),
        ([4.1e-10], "W", (1e-9, "nW")),
        ([2.5, 1.9], "V", (1.0, "V")),
        ([1800.0], "s", (1.0, "s")),
        ([3e-3], "s", (1e-3, "ms")),
        ([2.0e-3], "J/km", (1e-3, "mJ/km")),
        ([1500.0], "Ohm", (1e3, "kΩ")),
        ([0.0], "J", (1.0, "J")),
        ([None, float("nan")], "W", (1.0, "W")),
        ([3.1], "rad/s", (1.0, "rad/s")),
        ([0.75], "%", (0.01, "%")),
    ],
)
def test_scale_reads_the_largest_value_between_1_and_1000(values, unit, expected):
    assert labels.scale(values, unit) == expected


def test_quantities_and_labels():
    assert labels.quantity(6.15642e-4, "J") == "615.6 µJ"
    assert labels.quantity(None, "s") == "n/a"
    assert labels.metric_label("harvested_electrical_J") == (
        "harvested energy (generator terminals)",
        "J",
    )
    assert labels.metric_label("some_new_peak_W") == ("some new peak", "W")
    assert labels.metric_label("speed_rms_rad_s") == ("speed rms", "rad/s")


def test_a_symmetric_log_axis_only_for_a_few_bursts():
    assert figures.wide_range_threshold([1e-3, 2e-3, 1.5e-3]) is None
    bursts = [4e-4, 3e-4, *[5e-11] * 100]
    assert figures.wide_range_threshold(bursts) == pytest.approx(4e-10)  # 1e-6 of the top
    assert figures.wide_range_threshold([4e-4, *[2e-9] * 100]) == pytest.approx(2e-9)
    assert figures.wide_range_threshold([0.0, 0.0]) is None


# -- the reports: which figures a run gets, the thresholds, side by side, sweeps --------------


@pytest.fixture(scope="module")
def chain_runs():
    """2 s of the bridge chain and of the active-rectifier chain (same front end)."""
    from conftest import shortened

    from cosim.run import run

    return {
        name: run(shortened(SCENARIOS / f"chain_{name}_supercap_tpms.toml", 2.0))
        for name in ("bridge", "active")
    }


@pytest.mark.slow
def test_a_run_without_storage_leaves_its_figure_out_with_a_note():
    from conftest import shortened

    from cosim.budget.html import FIGURES, run_figures, run_report
    from cosim.run import run

    result = run(shortened("thesis_transient", 1.0))
    shown = {key: uri for key, uri, _ in run_figures(result)}
    assert list(shown) == list(FIGURES)
    assert shown["storage"] is None and all(shown[k] for k in FIGURES if k != "storage")
    page = run_report(result)
    assert page.count('<p class="note" data-figure="storage">Storage voltage: not drawn') == 1
    assert 'data-figure="storage"' not in page.replace('<p class="note" data-figure="storage"', "")


def test_the_storage_figure_reads_the_thresholds_from_the_parameters(chain_runs):
    from conftest import shortened

    from cosim.budget.figures import node_view
    from cosim.run import run

    column, thresholds, node = node_view(chain_runs["bridge"])
    assert (column, node) == ("storage.voltage_V", "node")
    assert thresholds == [("node: brown-out and turn-on V_bo", 1.9)]
    moved = run(
        shortened(SCENARIOS / "chain_bridge_supercap_tpms.toml", 0.1),
        {"node.brownout_voltage_V": 2.1},
    )
    assert node_view(moved)[1] == [("node: brown-out and turn-on V_bo", 2.1)]
    pmic = run(shortened(SCENARIOS / "chain_pmic_supercap_tpms.toml", 0.1))
    params = {(c, p): v for c, p, v, *_ in pmic.parameters}
    opens, hysteresis = (
        params["pmic", "undervoltage_V"],
        params["pmic", "undervoltage_hysteresis_V"],
    )
    assert node_view(pmic)[1][1:] == [
        ("pmic: load switch opens below", opens),
        ("pmic: load switch closes above", opens + hysteresis),
    ]


@pytest.mark.slow
def test_report_compares_two_rectifiers_side_by_side(tmp_path):
    """``tpms-cosim report DIR DIR`` of 2 s of the bridge chain and of the active one."""
    import json
    import re

    from cosim.budget.compare import energy_to_storage_J
    from cosim.budget.html import FIGURES
    from cosim.cli import main

    folders = [tmp_path / "bridge", tmp_path / "active"]
    for folder in folders:
        scenario = SCENARIOS / f"chain_{folder.name}_supercap_tpms.toml"
        assert main(["run", str(scenario), "--duration", "2", "--out", str(folder)]) == 0
    assert main(["report", *map(str, folders), "--out", str(tmp_path / "both.html")]) == 0
    page = (tmp_path / "both.html").read_text()
    summaries = [json.loads((f / "summary.json").read_text()) for f in folders]
    # the key figures, one column per run, each row in one unit
    to_storage = [energy_to_storage_J(s) for s in summaries]
    for into, s in zip(to_storage, summaries):  # the storage's own balance closes on it
        e = s["energy_J"]
        kept = e["storage.E_stored_electric_J"] + e["storage.E_loss_esr_J"]
        kept += e["storage.E_loss_leakage_J"]
        assert into + e["storage.E_port_supply_J"] == pytest.approx(kept, rel=1e-6)
    assert to_storage[1] < to_storage[0] < 0  # 2 s of a slow start: the rectifiers draw
    factor, unit = labels.scale(to_storage, "J")
    cells = "".join(f'<td class="num">{v / factor:.4g}</td>' for v in to_storage)
    assert f"<td>net energy into storage from the rectifier</td><td>{unit}</td>{cells}" in page
    volts = [s["metrics"]["storage_final_voltage_V"] for s in summaries]
    assert (
        "<td>storage voltage at the end</td><td>V</td>"
        + "".join(f'<td class="num">{v:.4g}</td>' for v in volts)
        in page
    )
    assert "<th>bridge</th><th>active</th>" in page
    # each run's figures side by side: the very images of its own report
    for key in FIGURES:
        row = page.split(f"<h3>{FIGURES[key]}</h3>")[1].split("<h3>")[0]
        for folder in folders:
            own = re.search(
                f'<img data-figure="{key}"[^>]*src="([^"]+)"', (folder / "report.html").read_text()
            )
            assert own[1] in row, (key, folder.name)
    assert "sources_J" not in page and "harvested_electrical_J" not in page


def test_sweep_of_two_parameters_draws_a_heat_map(tmp_path):
    from cosim import sweep
    from cosim.budget.compare import sweep_parts

    a, b = [1.0, 2.0, 4.0], [10.0, 20.0]
    table = pd.DataFrame(
        [
            {
                "x.a_V": x,
                "y.b_V": y,
                "mean_harvested_power_W": 1e-6 * x * y,
                "generator_terminal_voltage_pp_V": 1.0,
                "status": "ok",
                "error": "",
                "wall_time_s": 0.1,
            }
            for x in a
            for y in b
        ]
    )
    table.loc[5, ["status", "mean_harvested_power_W"]] = ["failed", np.nan]
    assert sweep.default_metric(table) == "mean_harvested_power_W"
    names = sweep.write_plots(table, ["x.a_V", "y.b_V"], "mean_harvested_power_W", tmp_path)
    assert names == [
        "mean_harvested_power_W_vs_x.a_V.png",
        "mean_harvested_power_W_map_x.a_V_y.b_V.png",
    ]
    assert all((tmp_path / n).stat().st_size > 1000 for n in names)
    fig = plt.figure(figsize=(7, 5))
    sweep.draw_heat_map(table, ["x.a_V", "y.b_V"], "mean_harvested_power_W", fig)
    ax, bar = fig.axes
    mesh = ax.collections[0]
    expected = np.array([[x * y for x in a] for y in b])  # µW: rows b, columns a
    expected[1, 2] = np.nan  # the failed point is left blank
    np.testing.assert_allclose(mesh.get_array().filled(np.nan).reshape(2, 3), expected)
    assert bar.get_ylabel() == "mean harvested power [µW]"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["1", "2", "4"]  # a cell per value
    assert [t.get_text() for t in ax.texts] == ["10", "20", "40", "20", "40"]  # µW, not failed
    pixels = axes_pixels(fig, ax)
    assert coloured(pixels).mean() > 0.7  # the map fills its axes, bar the blank cell
    plt.close(fig)
    parts = "".join(sweep_parts(tmp_path, table))
    assert parts.count("<img") == 2 and "mean harvested power [µW]" in parts
    assert sweep.varied_keys(table) == ["x.a_V", "y.b_V"]


def test_a_bench_run_without_vehicle_speed_says_what_is_missing():
    from conftest import shortened

    from cosim.budget.html import run_figures
    from cosim.run import run

    rows = run_figures(run(shortened(SCENARIOS / "bench_constant_simple.toml", 0.2)))
    notes = {key: text for key, uri, text in rows if uri is None}
    assert set(notes) == {"speed_power", "storage", "power_vs_speed", "energy_per_km"}
    assert notes["energy_per_km"] == (
        "Energy per km: not drawn, this run did not record the vehicle speed."
    )


def test_the_energy_figure_integrates_to_the_ledger_harvest():
    """The figures' harvested energy is the generator's port energy the ledger counts (its
    sign too), at any recording interval."""
    import dataclasses

    from conftest import shortened

    from cosim.run import run

    scenario = shortened(SCENARIOS / "thesis_transient.toml", 3.0)
    result = run(scenario)
    km, energy = figures.energy_along_distance(figures.in_roles(result)[0])
    harvested = result.metrics["harvested_electrical_J"]
    assert energy[-1] == pytest.approx(harvested, rel=1e-12)  # the recorded ledger output
    assert km[-1] == pytest.approx(result.metrics["distance_km"], rel=1e-12)
    # a row every 50 steps: the ledger output keeps it exact, the samples alone do not
    sparse = figures.in_roles(run(dataclasses.replace(scenario, record_interval_s=0.05)))[0]
    assert figures.harvested_energy(sparse)[-1] == pytest.approx(harvested, rel=1e-12)
    sampled = figures.harvested_energy(sparse.drop(columns=figures.ENERGY))
    assert abs(sampled[-1] / harvested - 1) > 1e-3
    windows = figures.windowed_power(sparse, 0.5)
    assert (windows.power_W * 0.5).sum() == pytest.approx(harvested, rel=1e-12)


def test_speed_and_power_turn_logarithmic_for_short_bursts():
    """Two 50 ms bursts of 40 mW on a background of 10 nW: the mean would be a flat zero
    on a linear axis, so the power axis is symmetric-logarithmic and says so."""
    t = np.linspace(0.0, 600.0, 600_001)
    bursts = (np.abs(t - 100.0) < 0.025) | (np.abs(t - 400.0) < 0.025)
    frame = series_of(t, 30.0 + 10 * np.sin(t / 50), np.where(bursts, 40e-3, 1e-8))
    fig = plt.figure(figsize=(10, 4))
    figures.plot_speed_and_power(frame, fig)
    _, right = fig.axes
    assert right.get_yscale() == "symlog"
    assert right.get_ylabel() == "harvested power (symmetric log scale) [mW]"
    assert_curve_across(coloured(axes_pixels(fig, right), ORANGE), share=0.8)
    plt.close(fig)
