"""Recording of a run at an interval, with envelopes and streaming statistics.

Both engines (the Python :class:`~cosim.master.Master` and the compiled loop
of :mod:`cosim.engine`) hand every macro step's recorded values to
:func:`record_step`, so memory stays flat in duration apart from the rows:

* a row every ``every`` steps (and at the last step), with the minimum and the
  maximum of every column over the steps since the previous row, so that a
  plot keeps its envelope;
* per column, over every step: the trapezoidal integrals of y and y^2, the
  minimum and the maximum, from which RMS, mean and peak-to-peak follow
  exactly as from the full-rate series.

The default interval keeps a run at about :data:`DEFAULT_MAX_ROWS` rows.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numba import njit

from .errors import ConfigError

DEFAULT_MAX_ROWS = 100_000
INTEGRAL, INTEGRAL_SQ, MINIMUM, MAXIMUM, PREVIOUS = range(5)


def steps_per_row(n_steps: int, step_s: float, record_interval_s: float | None) -> int:
    """Macro steps between recorded rows: ``record_interval_s`` [s] (a multiple of the
    step), or by default the fewest that keep the run at DEFAULT_MAX_ROWS rows."""
    if record_interval_s is None:
        return max(1, math.ceil(n_steps / DEFAULT_MAX_ROWS))
    every = round(record_interval_s / step_s)
    if every < 1 or not math.isclose(every * step_s, record_interval_s, rel_tol=1e-9):
        raise ConfigError(f"record_interval_s = {record_interval_s} s must be a positive multiple of the "
                          f"macro step {step_s} s (e.g. {max(1, every) * step_s:g})")
    return every


@njit(cache=True)
def start_recording(sample, t, rows, low, high, times, stats):
    """Row 0 and the statistics' start from the values at the start time."""
    for j in range(sample.shape[0]):
        v = sample[j]
        rows[0, j] = low[0, j] = high[0, j] = v
        stats[j, INTEGRAL] = stats[j, INTEGRAL_SQ] = 0.0
        stats[j, MINIMUM] = stats[j, MAXIMUM] = stats[j, PREVIOUS] = v
    times[0] = t


@njit(cache=True, inline="always")  # inlined into the compiled loops: a call costs more than the work
def record_step(sample, k, n_steps, every, h, t, rows, low, high, times, row, stats):
    """Take step ``k``'s values (1-based, at time ``t``); returns the next row's index."""
    fresh = (k - 1) % every == 0  # the first step of this row's interval
    for j in range(sample.shape[0]):
        v = sample[j]
        previous = stats[j, PREVIOUS]
        stats[j, INTEGRAL] += 0.5 * h * (previous + v)
        stats[j, INTEGRAL_SQ] += 0.5 * h * (previous * previous + v * v)
        stats[j, MINIMUM] = min(stats[j, MINIMUM], v)
        stats[j, MAXIMUM] = max(stats[j, MAXIMUM], v)
        stats[j, PREVIOUS] = v
        if fresh:
            low[row, j] = high[row, j] = v
        else:
            low[row, j] = min(low[row, j], v)
            high[row, j] = max(high[row, j], v)
    if k % every == 0 or k == n_steps:
        rows[row, :] = sample
        times[row] = t
        return row + 1
    return row


class Recorder:
    """Arrays of one run's recording, per variant (``n_variants`` = 1 unbatched)."""

    def __init__(self, columns, n_steps: int, every: int, n_variants: int, step_s: float):
        self.columns, self.n_steps, self.every, self.h = list(columns), n_steps, every, step_s
        n_rows = 1 + n_steps // every + (n_steps % every > 0)
        shape = (n_variants, n_rows, len(self.columns))
        self.rows, self.low, self.high = np.empty(shape), np.empty(shape), np.empty(shape)
        self.times = np.empty((n_variants, n_rows))
        self.stats = np.zeros((n_variants, len(self.columns), 5))
        self.row = np.ones(n_variants, dtype=np.int64)

    def start(self, t, samples):
        for v, sample in enumerate(samples):
            start_recording(sample, t, self.rows[v], self.low[v], self.high[v], self.times[v], self.stats[v])

    def add(self, k, t, samples):
        for v, sample in enumerate(samples):
            self.row[v] = record_step(sample, k, self.n_steps, self.every, self.h, t, self.rows[v], self.low[v],
                                      self.high[v], self.times[v], self.row[v], self.stats[v])

    def recordings(self) -> list["Recording"]:
        out = []
        for v in range(len(self.rows)):
            index = pd.Index(self.times[v], name="time_s")
            frame = lambda a: pd.DataFrame(a[v], index=index, columns=self.columns)  # noqa: E731
            duration = self.n_steps * self.h
            stats = self.stats[v]
            table = pd.DataFrame({
                "mean": stats[:, INTEGRAL] / duration if duration else stats[:, PREVIOUS],
                "rms": np.sqrt(stats[:, INTEGRAL_SQ] / duration) if duration else np.abs(stats[:, PREVIOUS]),
                "min": stats[:, MINIMUM], "max": stats[:, MAXIMUM]}, index=self.columns)
            out.append(Recording(frame(self.rows), frame(self.low), frame(self.high), table))
        return out


@dataclass
class Recording:
    """What a run recorded: rows at the interval, their envelopes, full-rate statistics."""

    series: pd.DataFrame      # one row per interval (and the start), columns 'component.variable'
    minimum: pd.DataFrame     # the minimum of each column over the steps of each row's interval
    maximum: pd.DataFrame     # the maximum, likewise
    statistics: pd.DataFrame  # per column, over every step: mean, rms, min, max
