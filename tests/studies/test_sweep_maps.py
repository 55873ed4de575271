"""The sweep's maps: colour scales chosen by the values' span and sign, round ticks, human
axis labels, and the break-even contour against a surplus whose zero is known in closed
form."""

import numpy as np
import pandas as pd
import pytest
from matplotlib import colors
from matplotlib.figure import Figure

from cosim.display.colour_scale import colour_scale, log_ticks, symlog_ticks
from cosim.display.labels import parameter_axis
from cosim.sweep import SURPLUS, draw_heat_map, draw_plot


def round_number(value: float) -> bool:
    """1, 2 or 5 times a power of ten (or 0)."""
    if value == 0:
        return True
    mantissa = abs(value) / 10 ** np.floor(np.log10(abs(value)))
    return any(np.isclose(mantissa, m) for m in (1, 2, 5))


def test_values_over_decades_get_a_log_scale_with_round_ticks():
    scale = colour_scale([2e-3, 0.05, 3.0, 40.0])
    assert scale.kind == "log" and isinstance(scale.norm, colors.LogNorm)
    assert scale.ticks == [0.01, 0.1, 1.0, 10.0]
    assert colour_scale([1.0, 20.0]).kind == "linear"  # 1.3 decades: linear shows them


def test_values_on_both_sides_of_zero_get_a_signed_scale_centred_on_zero():
    narrow = colour_scale([-3.0, -0.5, 1.2])
    assert narrow.kind == "signed" and narrow.norm(0.0) == pytest.approx(0.5)
    wide = colour_scale([-2e-3, 0.0, 0.4, 50.0])
    assert wide.kind == "symlog" and wide.norm(0.0) == pytest.approx(0.5)
    assert wide.norm(-50.0) == pytest.approx(1.0 - wide.norm(50.0))  # symmetric
    assert wide.norm.linthresh == pytest.approx(1e-3)  # the smallest magnitude's decade
    assert 0.0 in wide.ticks and all(round_number(t) for t in wide.ticks)
    assert wide.ticks == sorted(wide.ticks) and wide.ticks == [-t for t in reversed(wide.ticks)]


def test_ticks_are_round_numbers_inside_the_range():
    assert log_ticks(0.3, 20.0) == [0.5, 1.0, 2.0, 5.0, 10.0, 20.0]
    assert log_ticks(3e-9, 2e-5) == [1e-8, 1e-7, 1e-6, 1e-5]
    assert symlog_ticks(1e-3, 50.0) == [-10.0, -0.1, -0.001, 0.0, 0.001, 0.1, 10.0]


def test_parameter_axes_read_as_words_with_scaled_units():
    current = parameter_axis("node.sleep_current_A", [3e-7, 1e-5])
    assert current == (1e-6, "node: sleep current [µA]")
    assert parameter_axis("pendulum.mass_kg", [0.005, 0.02]) == (1e-3, "pendulum: mass [g]")
    capacitance = parameter_axis("storage.capacitance_F", [0.1, 0.47])
    assert capacitance == (1e-3, "storage: capacitance [mF]")


def sweep_table(surplus) -> pd.DataFrame:
    """A 4 x 5 sweep of sleep current (decades) and mass with a harvest over 4 decades."""
    currents, masses = [1e-7, 1e-6, 1e-5, 1e-4], [0.005, 0.01, 0.015, 0.02, 0.025]
    rows = []
    for i, current in enumerate(currents):
        for j, mass in enumerate(masses):
            rows.append(
                {
                    "node.sleep_current_A": current,
                    "pendulum.mass_kg": mass,
                    "mean_harvested_power_W": 1e-9 * 10 ** (i + j / 4),
                    SURPLUS: surplus(i, j),
                    "status": "ok",
                }
            )
    return pd.DataFrame(rows)


KEYS = ["node.sleep_current_A", "pendulum.mass_kg"]


def test_the_break_even_contour_runs_where_the_surplus_is_zero():
    """surplus = j - i - 0.5 (i across, j up, in grid steps): its zero is the line
    y = x + 0.5 through the cell centres (x = i + 0.5, y = j + 0.5); linear between the
    centres, the contour lies on it exactly."""
    table = sweep_table(lambda i, j: 1e-3 * (j - i - 0.5))
    fig = Figure()
    draw_heat_map(table, KEYS, "mean_harvested_power_W", fig)
    ax = fig.axes[0]
    (contour,) = [c for c in ax.collections if hasattr(c, "levels")]
    assert list(contour.levels) == [0.0]
    points = np.concatenate([p.vertices for p in contour.get_paths()])
    assert len(points) >= 2
    np.testing.assert_allclose(points[:, 1] - points[:, 0], 0.5, atol=1e-9)
    assert "break-even" in ax.get_title()
    mesh = ax.collections[0]
    assert isinstance(mesh.norm, colors.LogNorm)  # the harvest spans 4.75 decades
    assert ax.get_xlabel() == "node: sleep current [µA]"
    assert ax.get_ylabel() == "pendulum: mass [g]"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.1", "1", "10", "100"]
    bar = fig.axes[1]
    assert "log scale" in bar.get_ylabel()
    labels = [float(t.get_text()) for t in bar.get_yticklabels()]
    assert labels and all(round_number(v) for v in labels)


def test_no_contour_when_the_surplus_keeps_its_sign():
    table = sweep_table(lambda i, j: -1e-3 * (1 + i + j))
    fig = Figure()
    draw_heat_map(table, KEYS, SURPLUS, fig)
    ax = fig.axes[0]
    assert not [c for c in ax.collections if hasattr(c, "levels")]
    assert "break-even" not in ax.get_title()


def test_the_sweep_plot_takes_log_axes_for_decades():
    table = sweep_table(lambda i, j: 0.0)
    fig = Figure()
    draw_plot(table, KEYS, "mean_harvested_power_W", fig)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert ax.get_xlabel() == "node: sleep current [µA]"
    assert ax.get_legend().get_title().get_text() == "pendulum: mass [g]"


def test_the_sweep_table_names_the_varied_parameters_in_words():
    from cosim.budget.compare import sweep_table as html_table

    text = html_table(sweep_table(lambda i, j: 0.0))
    assert "<th>node: sleep current [µA]</th><th>pendulum: mass [g]</th>" in text
    assert '<td class="num">0.1</td><td class="num">5</td>' in text  # 1e-7 A, 0.005 kg
