"""Figures of a run: time series per component, harvested power vs. wheel speed."""

from __future__ import annotations

import numpy as np

MAX_POINTS = 20_000


def plot_series(series, columns, fig, low=None, high=None):
    """One panel per recorded variable, sharing the time axis [s].  ``low`` / ``high`` are
    the recording's envelopes (the minimum and maximum over each row's interval,
    :class:`cosim.recording.Recording`); beyond MAX_POINTS rows, blocks of rows are merged
    into their min-max envelope, so that no swing is lost.  The envelope is drawn as a
    band edged by its two bounds, so a smooth signal (a band of zero width) stays a line."""
    axes = fig.subplots(len(columns), 1, sharex=True, squeeze=False)[:, 0]
    low = series if low is None else low
    high = series if high is None else high
    block = -(-len(series) // MAX_POINTS)
    groups = np.arange(len(series)) // block
    low, high = low[columns].groupby(groups).min(), high[columns].groupby(groups).max()
    times = series.index.to_numpy()[::block]
    for ax, col in zip(axes, columns):
        if block > 1 or not low[col].equals(high[col]):
            ax.fill_between(times, low[col], high[col], color="C0", alpha=0.35, lw=0)
            ax.plot(times, low[col], color="C0", lw=0.5)
            ax.plot(times, high[col], color="C0", lw=0.5)
        else:
            ax.plot(series.index, series[col], color="C0", lw=0.7)
        ax.set_ylabel(col.replace(".", ".\n", 1), fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return axes


def harvested_power_vs_speed(series, n_bins=20):
    """Mean electrical power out of the generator [W] per bin of |wheel speed| [rad/s].

    Returns (bin centres, mean power, time share of each bin) or None when the
    run did not record the generator's terminal voltage and current and the wheel speed."""
    need = (
        "generator.terminal_voltage_V",
        "generator.terminal_current_A",
        "wheel.wheel_speed_rad_s",
    )
    if not all(c in series for c in need):
        return None
    power = (series[need[0]] * series[need[1]]).to_numpy()
    speed = np.abs(series[need[2]].to_numpy())
    edges = np.linspace(0.0, speed.max() * (1 + 1e-9) + 1e-12, n_bins + 1)
    which = np.clip(np.digitize(speed, edges) - 1, 0, n_bins - 1)
    counts = np.bincount(which, minlength=n_bins)
    sums = np.bincount(which, weights=power, minlength=n_bins)
    keep = counts > 0
    centres = 0.5 * (edges[1:] + edges[:-1])
    return centres[keep], sums[keep] / counts[keep], counts[keep] / counts.sum()


def plot_power_vs_speed(series, ax):
    """The harvest by wheel speed: the energy [mJ] the generator delivered while |wheel speed|
    was in each bin (mean power x time in the bin).  A transient run's harvest comes from its
    speed changes, so this says where the energy came from, not a steady-state P(speed)."""
    binned = harvested_power_vs_speed(series)
    if binned is None:
        return False
    centres, mean_power, share = binned
    duration = float(series.index[-1] - series.index[0])
    width = 0.9 * (centres[1] - centres[0]) if len(centres) > 1 else 1.0
    ax.bar(centres, mean_power * share * duration * 1e3, width=width)
    ax.set_xlabel("|wheel speed| [rad/s]")
    ax.set_ylabel("harvested energy [mJ]")
    ax.set_title("energy harvested while the wheel turned at each speed", fontsize=9)
    ax.grid(alpha=0.3)
    return True
