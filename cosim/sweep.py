"""Parameter sweeps of a scenario on Dask (dask.distributed).

A sweep is the cartesian product of the varied parameters
(``{'wheel.speed_rpm': [25.0, ...], ...}``); every point is one
:func:`cosim.run.run` of the scenario with those overrides, submitted as a
task to a Dask cluster: a :class:`~dask.distributed.LocalCluster` of N worker
processes by default, or an existing scheduler by address, so the same sweep
runs on a laptop or a real cluster.  With ``batch`` > 1 a task steps that many
points together as one NumPy batch (:func:`cosim.run.run_batch`): for a
scalar-heavy chain a batch of 256 costs about what 5 single runs do.  Each run gives one row: the varied
values, every scalar metric, the energy balance [J], the run's status and
wall time [s].  A failed run is a row with its error, never the sweep's end.
"""
from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pandas as pd

from .errors import ConfigError

BALANCE_KEYS = ("input_J", "losses_J", "stored_change_J", "delivered_J", "residual_J", "relative_residual",
                "coupling_J")
PLOT_METRICS = ("generator_terminal_voltage_pp_V", "transducer_speed_rms_rad_s")


def parse_values(key: str, text: str) -> list[float]:
    """``'1,2,5'`` -> [1, 2, 5]; ``'25:630:60'`` -> 60 points from 25 to 630 inclusive."""
    try:
        if ":" in text:
            start, stop, count = text.split(":")
            if int(count) < 1 or int(count) != float(count):
                raise ValueError
            values = list(np.linspace(float(start), float(stop), int(count)))
        else:
            values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"--vary {key}={text}: expected V1,V2,... or START:STOP:N (N a whole number >= 1)") from None
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"--vary {key}={text}: values must be finite numbers")
    return [float(v) for v in values]


def parse_vary(items) -> dict[str, list[float]]:
    """``['wheel.speed_rpm=25:630:60', ...]`` -> ``{'wheel.speed_rpm': [...]}``."""
    vary = {}
    for item in items or []:
        key, eq, text = item.partition("=")
        key = key.strip()
        if not eq or "." not in key:
            raise ConfigError(f"--vary {item!r}: expected COMPONENT.PARAM=VALUES")
        if key in vary:
            raise ConfigError(f"--vary {key} given twice")
        vary[key] = parse_values(key, text)
    return vary


def grid(vary: dict[str, list[float]]) -> list[dict[str, float]]:
    """The cartesian product of the varied values, one dict of overrides per run."""
    keys = list(vary)
    return [dict(zip(keys, values)) for values in itertools.product(*(vary[k] for k in keys))]


def run_one(scenario, overrides: dict, fixed: dict | None = None, step_s=None) -> dict:
    """One run as a row: overrides, scalar metrics, energy balance, status, wall time."""
    return run_chunk(scenario, [overrides], fixed, step_s)[0]


def run_chunk(scenario, points: list[dict], fixed: dict | None = None, step_s=None) -> list[dict]:
    """The runs of ``points`` as rows; several points are stepped together as one
    NumPy batch (:func:`cosim.run.run_batch`), each row then carries the batch's
    wall time divided by its size.  A failed batch is run again point by point,
    so that only the failing points are failed rows."""
    from .run import run, run_batch

    start = time.perf_counter()
    try:
        if len(points) == 1:
            results = [run(scenario, {**(fixed or {}), **points[0]}, step_s)]
        else:
            results = run_batch(scenario, [{**(fixed or {}), **point} for point in points], step_s)
    except Exception as exc:  # a failed run is reported in its row
        if len(points) > 1:
            return [row for point in points for row in run_chunk(scenario, [point], fixed, step_s)]
        return [{**points[0], "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                 "wall_time_s": time.perf_counter() - start}]
    wall = (time.perf_counter() - start) / len(points)
    rows = []
    for point, result in zip(points, results):
        balance = result.balance.as_dict()
        rows.append({**point, **{k: v for k, v in result.metrics.items() if isinstance(v, (int, float, str))},
                     **{k: balance[k] for k in BALANCE_KEYS}, "status": "ok", "error": "", "wall_time_s": wall})
    return rows


def client(jobs: int, scheduler: str | None):
    """A Dask client of the scheduler at ``scheduler``, or of a new local cluster
    of ``jobs`` single-threaded worker processes (closed with the client)."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler)
    cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=":0")
    dask_client = Client(cluster)
    dask_client.close = _closing(dask_client.close, cluster)
    return dask_client


def _closing(close, cluster):
    def close_both(*args, **kwargs):
        close(*args, **kwargs)
        cluster.close()
    return close_both


def run_sweep(scenario, vary: dict, fixed: dict | None = None, jobs: int = 2, scheduler: str | None = None,
              step_s=None, progress: bool = True, batch: int = 1) -> pd.DataFrame:
    """Run the grid of ``vary`` on Dask, ``batch`` points per task stepped together
    (one NumPy batch); rows in grid order."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    if batch < 1:
        raise ConfigError(f"--batch must be >= 1, got {batch}")
    points = grid(vary)
    chunks = [points[i:i + batch] for i in range(0, len(points), batch)]
    dask_client = client(jobs, scheduler)
    try:
        futures = [dask_client.submit(run_chunk, scenario, chunk, fixed, step_s, pure=False) for chunk in chunks]
        index = {f.key: i for i, f in enumerate(futures)}
        rows = [None] * len(chunks)
        for future in tqdm(as_completed(futures), total=len(futures), disable=not progress, unit="task"):
            rows[index[future.key]] = future.result()
    finally:
        dask_client.close()
    return pd.DataFrame([row for chunk in rows for row in chunk])


def plot(table: pd.DataFrame, key: str, metric: str, path):
    """``metric`` against the varied ``key``; points coloured by ``pendulum_regime`` if present."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = table[table["status"] == "ok"].sort_values(key)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(ok[key], ok[metric], color="0.6", lw=0.8)
    groups = ok.groupby("pendulum_regime") if "pendulum_regime" in ok else [(None, ok)]
    for regime, part in groups:
        ax.plot(part[key], part[metric], "o", ms=4, label=regime)
    if "pendulum_regime" in ok:
        ax.legend(title="regime")
    ax.set_xlabel(key)
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def default_metric(table: pd.DataFrame) -> str | None:
    return next((m for m in PLOT_METRICS if m in table and table[m].notna().any()), None)
