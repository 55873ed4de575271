"""A run continued until it settles: the settle loop :func:`cosim.run.run` ends with.

:func:`continue_until_settled` steps a finished run on from its final state, a chunk of the
run so far at a time (doubling it), until the response has settled (:mod:`cosim.regime`) or the
limit ``[analysis] until_settled_max_s`` [s] (or ``run(..., until_settled_s=)``, ``tpms-cosim
run --until-settled``) is reached; the chunks' recordings are joined and their energy
changes summed, so the result reads as one run of the total duration.  Below the run (it
imports no run): the speed sweeps of :mod:`cosim.steady` are built on runs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from . import ledger, metrics, regime
from .errors import ConfigError
from .recording import Recording

if TYPE_CHECKING:
    from .master import Master
    from .scenario import Scenario

Snapshot = dict[tuple[str, str], float]
CHUNKS_KEY = "until_settled_max_s"


def is_settled(recording: Recording, analysis: dict[str, Any], roles: dict[str, str]) -> bool:
    """Whether the recorded response has settled in the ``[analysis]`` window; ``roles``:
    the recorded keys in role terms (:func:`cosim.metrics.role_keys`)."""
    frames = (recording.series, recording.minimum, recording.maximum)
    found = regime.settling(*(metrics.in_role_terms(f, roles) for f in frames), analysis)
    return found.settled


def join_recordings(first: Recording, then: Recording) -> Recording:
    """One recording of a run and its continuation (which starts where ``first`` ends: its
    first row is ``first``'s last); the statistics weighted by the two spans."""

    def joined(a: pd.DataFrame, b: pd.DataFrame) -> pd.DataFrame:
        return pd.concat([a, b.iloc[1:]])

    spans = [float(r.series.index[-1] - r.series.index[0]) for r in (first, then)]
    total = sum(spans)
    a, b = first.statistics, then.statistics
    statistics = pd.DataFrame(
        {
            "mean": (a["mean"] * spans[0] + b["mean"] * spans[1]) / total,
            "rms": np.sqrt((a["rms"] ** 2 * spans[0] + b["rms"] ** 2 * spans[1]) / total),
            "min": np.minimum(a["min"], b["min"]),
            "max": np.maximum(a["max"], b["max"]),
        }
    )
    return Recording(
        joined(first.series, then.series),
        joined(first.minimum, then.minimum),
        joined(first.maximum, then.maximum),
        statistics,
    )


def continue_until_settled(
    master: Master,
    scenario: Scenario,
    limit_s: float,
    record: list[str],
    record_every: int,
    starts: list[Snapshot],
    ends: list[Snapshot],
) -> tuple[list[Recording], list[Snapshot], list[float]]:
    """Step ``master`` (which has just run ``scenario``) on from its final state, each chunk as
    long as the run so far (so a run needs few chunks: the settled check reads the whole
    recording), until every variant's response has settled or the run has lasted ``limit_s``
    [s].  A variant ends with the first chunk after which it is settled, so a variant of a
    batch gives what its single run gives.  Returns each variant's joined recording, its end
    snapshot as if its run had been one (start + the summed changes of its chunks) and its
    duration [s]; the master's ``steps`` and ``wall_time_s`` then count every chunk."""
    if "end_s" in scenario.analysis:
        raise ConfigError(
            f"{scenario.source}: [analysis] end_s ends the window a continued run is judged "
            f"on; remove it to continue until settled"
        )
    recordings, total = list(master.recordings), scenario.duration_s
    durations = [total] * len(recordings)
    roles = metrics.role_keys(master.system, record)
    done = [is_settled(r, scenario.analysis, roles) for r in recordings]
    h, steps, wall = master.h, master.steps, master.wall_time_s
    changes = [{k: e - s.get(k, 0.0) for k, e in end.items()} for s, end in zip(starts, ends)]
    while not all(done):
        chunk = round(min(total, limit_s - total) / h) * h
        if chunk < h:
            break
        chunk_starts: list[Snapshot] = []
        master.run(
            chunk,
            record=record,
            record_every=record_every,
            on_start=lambda m, into=chunk_starts: into.extend(ledger.snapshots(m)),
            resume=True,
        )
        chunk_ends = ledger.snapshots(master)
        for v in (v for v in range(len(recordings)) if not done[v]):
            for key, value in chunk_ends[v].items():
                changes[v][key] = changes[v].get(key, 0.0) + value - chunk_starts[v].get(key, 0.0)
            recordings[v] = join_recordings(recordings[v], master.recordings[v])
            durations[v] += chunk
            done[v] = is_settled(recordings[v], scenario.analysis, roles)
        total += chunk
        steps, wall = steps + master.steps, wall + master.wall_time_s
    master.steps, master.wall_time_s = steps, wall
    totals = [
        {k: start.get(k, 0.0) + c for k, c in change.items()}
        for start, change in zip(starts, changes)
    ]
    return recordings, totals, durations
