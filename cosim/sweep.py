"""Parameter sweeps of a scenario on Dask (dask.distributed).

A sweep is the cartesian product of the varied parameters
(``{'wheel.speed_rpm': [25.0, ...], ...}``); every point is one
:func:`cosim.run.run` of the scenario with those overrides, submitted as a
task to a Dask cluster: a :class:`~dask.distributed.LocalCluster` of N worker
processes by default, or an existing scheduler by address, so the same sweep
runs on a laptop or a real cluster.  With ``batch`` > 1 a task steps that many
points together as one NumPy batch (:func:`cosim.run.run_batch`): for a
scalar-heavy chain a batch of 256 costs about what 5 single runs do.  Each run
gives one row: the varied values, every scalar metric, the energy balance [J],
the run's status and wall time [s].  A failed run is a row with its error, never the sweep's end.

Rows are kept as they finish (:class:`PartialRows`): each finished task's rows
are appended, flushed and fsynced, by the client alone, to a JSON-lines file
next to the output folder (``<out>.partial.jsonl``), one line per grid point
with its index in the grid.  A killed sweep keeps every finished row there, and
resuming it runs only the grid points that have no row yet.  A task whose
worker dies is run again by Dask on another worker (a task has no side effect:
its rows are written by the client, once per grid point), so a lost worker
neither loses rows nor duplicates them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import logging
import math
import os
import re
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import ConfigError, SimulationError

BALANCE_KEYS = (
    "input_J",
    "losses_J",
    "stored_change_J",
    "delivered_J",
    "residual_J",
    "relative_residual",
    "coupling_J",
)
PLOT_METRICS = (
    "settled_harvested_power_W",  # a run with an [analysis] window: at steady state
    "mean_harvested_power_W",
    "generator_terminal_voltage_pp_V",
    "transducer_speed_rms_rad_s",
)
"""The metric a one-key sweep plots by default: the harvest first (what a designer sweeps for),
at steady state where the scenario says how to find it (:mod:`cosim.regime`)."""


def parse_values(key: str, text: str) -> list[float]:
    """``'1,2,5'`` -> [1, 2, 5]; ``'25:630:60'`` -> 60 points from 25 to 630 inclusive."""
    try:
        if ":" in text:
            start, stop, count = text.split(":")
            if float(count) < 1 or int(float(count)) != float(count):
                raise ValueError
            values = list(np.linspace(float(start), float(stop), int(float(count))))
        else:
            values = [float(v) for v in text.split(",")]
    except (ValueError, OverflowError):
        raise ConfigError(
            f"--vary {key}={text}: expected V1,V2,... or START:STOP:N (N a whole number >= 1)"
        ) from None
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
        return [
            {
                **points[0],
                "status": "failed",
                "error": f"{type(exc).__name__}: {exc}",
                "wall_time_s": time.perf_counter() - start,
            }
        ]
    wall = (time.perf_counter() - start) / len(points)
    rows = []
    for point, result in zip(points, results):
        balance = result.balance.as_dict()
        accuracy = getattr(result, "accuracy", None)
        status, error = "ok", ""
        if (
            accuracy is not None and accuracy.status == "fail"
        ):  # its numbers are kept, never counted as ok
            status, error = (
                "inaccurate",
                f"InaccurateError: {accuracy.messages[0] if accuracy.messages else ''}",
            )
        rows.append(
            {
                **point,
                **{k: _cell(v) for k, v in result.metrics.items() if _cell(v) is not None},
                **{k: balance[k] for k in BALANCE_KEYS},
                **({"accuracy": accuracy.status} if accuracy is not None else {}),
                "status": status,
                "error": error,
                "wall_time_s": wall,
            }
        )
    return rows


def _cell(value):
    """A scalar metric as a table cell: NaN for a figure a run has not got (None: e.g. the
    settling time of a run that never settled); None for what is no scalar (left out)."""
    if value is None:
        return math.nan
    return value if isinstance(value, (int, float, str)) else None


def client(jobs: int, scheduler: str | None):
    """A Dask client of the scheduler at ``scheduler``, or of a new local cluster
    of ``jobs`` single-threaded worker processes (closed with the client)."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return _remote_client(Client, scheduler)
    cluster = LocalCluster(
        n_workers=jobs,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        preload=["cosim.dask_worker"],  # Ctrl-C is the main process's to handle
        # a batch's compiled loop runs its variants on numba's threads, one per core by
        # default in every worker: the workers share the cores instead of oversubscribing
        env={"NUMBA_NUM_THREADS": str(max(1, (os.cpu_count() or 1) // jobs))},
    )
    dask_client = Client(cluster)
    dask_client.close = _closing(dask_client.close, cluster)
    return dask_client


SCHEDULER_TIMEOUT_S = 20.0
"""How long a sweep waits to reach a ``--scheduler`` before it gives up (exit 3)."""


def _remote_client(client_class, address: str):
    """A client of the scheduler at ``address``; a malformed address is a ConfigError, one
    that does not answer within :data:`SCHEDULER_TIMEOUT_S` a SimulationError."""
    try:
        return client_class(address, timeout=SCHEDULER_TIMEOUT_S)
    except (ValueError, TypeError) as exc:
        raise ConfigError(
            f"--scheduler {address!r}: not a Dask scheduler address ({exc})"
        ) from None
    except (OSError, TimeoutError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SimulationError(
            f"--scheduler {address}: no Dask scheduler answered within "
            f"{SCHEDULER_TIMEOUT_S:g} s ({reason})"
        ) from None


def _closing(close, cluster):
    def close_both(*args, **kwargs):
        close(*args, **kwargs)
        cluster.close()

    return close_both


NO_WORKERS_TIMEOUT_S = 60.0
"""How long a sweep waits, with tasks left, at a scheduler without a worker (an external
cluster whose workers all died) before the rest of its points are lost (exit 3)."""
POLL_S = 0.2


def _as_finished(dask_client, futures):
    """The futures as they finish; ends early once the scheduler has had no worker for
    :data:`NO_WORKERS_TIMEOUT_S` (Dask would wait for one forever)."""
    from dask.distributed import as_completed

    pending = as_completed(futures)
    idle_since = None
    while not pending.is_empty():
        finished = pending.next_batch(block=False)
        yield from finished
        if finished or dask_client.nthreads():
            idle_since = None
        elif idle_since is None:
            idle_since = time.monotonic()
        elif time.monotonic() - idle_since > NO_WORKERS_TIMEOUT_S:
            return
        if not finished:
            time.sleep(POLL_S)


def run_sweep(
    scenario,
    vary: dict,
    fixed: dict | None = None,
    jobs: int = 2,
    scheduler: str | None = None,
    step_s=None,
    progress: bool = True,
    batch: int = 1,
    partial: PartialRows | None = None,
) -> pd.DataFrame:
    """Run the grid of ``vary`` on Dask, ``batch`` points per task stepped together
    (one NumPy batch); rows in grid order.  With ``partial`` every finished task's
    rows are appended to it at once, and the grid points it already holds are
    not run again (a resumed sweep).  A task that Dask gives up on (its workers
    kept dying), or that waits at a scheduler without a worker for
    :data:`NO_WORKERS_TIMEOUT_S`, raises :class:`SimulationError` once every other
    task is done: its points are missing, the others kept in ``partial``."""
    from tqdm import tqdm

    if batch < 1:
        raise ConfigError(f"--batch must be >= 1, got {batch}")
    points = grid(vary)
    done = partial.rows if partial is not None else {}
    todo = [i for i in range(len(points)) if i not in done]
    chunks = [todo[i : i + batch] for i in range(0, len(todo), batch)]
    rows = dict(done)
    lost = []
    if chunks:
        dask_client = client(jobs, scheduler)
        try:
            futures = [
                dask_client.submit(
                    run_chunk, scenario, [points[i] for i in chunk], fixed, step_s, pure=False
                )
                for chunk in chunks
            ]
            index = {f.key: chunk for f, chunk in zip(futures, chunks)}
            with tqdm(total=len(futures), disable=not progress, unit="task") as bar:
                for future in _as_finished(dask_client, futures):
                    bar.update()
                    chunk = index[future.key]
                    try:  # a result on a worker that died waits for one: not forever
                        finished = future.result(timeout=NO_WORKERS_TIMEOUT_S)
                    except TimeoutError:
                        break
                    except Exception as exc:  # Dask gave up on it (KilledWorker): points lost
                        lost.append((chunk, f"{type(exc).__name__}: {exc}"))
                        continue
                    fresh = {i: row for i, row in zip(chunk, finished) if i not in rows}
                    rows.update(fresh)
                    if partial is not None:
                        partial.append(fresh)
            idle = f"no Dask worker at the scheduler for {NO_WORKERS_TIMEOUT_S:g} s"
            given_up = [chunk for chunk, _ in lost]
            lost += [  # stopped early for want of a worker: what has no row yet
                (chunk, idle)
                for chunk in chunks
                if chunk not in given_up and any(i not in rows for i in chunk)
            ]
        except KeyboardInterrupt:  # stopped: what Dask says while the cluster closes
            logging.getLogger("distributed").setLevel(logging.CRITICAL)  # (killed workers,
            raise  # keys it could not gather) is the stop itself, not news
        finally:
            dask_client.close()
    if lost:
        count = sum(len(chunk) for chunk, _ in lost)
        kept = (
            f"; the {len(rows)} finished rows are kept in {partial.path}, "
            "--resume runs the missing points"
            if partial is not None
            else ""
        )
        raise SimulationError(
            f"{count} of {len(points)} sweep points were lost ({lost[0][1]}){kept}"
        )
    return pd.DataFrame([rows[i] for i in range(len(points))])


def failure_reasons(table: pd.DataFrame) -> list[tuple[int, str]]:
    """The failed rows' errors grouped by reason (numbers aside), most frequent first:
    ``[(count, first error of that reason), ...]``."""
    failed = table[table["status"] != "ok"]["error"].fillna("").astype(str)
    groups, first = Counter(), {}
    for error in failed:
        reason = re.sub(r"(?<![\w.])[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?", "#", error)
        groups[reason] += 1
        first.setdefault(reason, error or "(no error message)")
    return [(count, first[reason]) for reason, count in groups.most_common()]


PARTIAL_FORMAT = "cosim-sweep-partial/1"


def partial_path(out: Path) -> Path:
    """Where the rows of the sweep writing ``out`` are kept until it is complete."""
    out = Path(out)
    if out.name in ("", "..", "."):
        out = out.resolve()
    return out.with_name(f"{out.name}.partial.jsonl")


def sweep_fingerprint(scenario, vary: dict, fixed: dict | None, step_s) -> dict:
    """What a partial file must have been written for, to be resumed: the grid,
    the fixed overrides, the step and the scenario's content (not where it was read from)."""
    content = {k: v for k, v in dataclasses.asdict(scenario).items() if k != "source"}
    digest = hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[
        :16
    ]
    return {
        "scenario": scenario.name,
        "scenario_sha256": digest,
        "vary": vary,
        "fixed": fixed or {},
        "step_s": step_s,
    }


class PartialRows:
    """The finished rows of a sweep in a JSON-lines file: a header line (the sweep's
    fingerprint), then one line per grid point ``{"point": i, "row": {...}}``,
    appended, flushed and fsynced as tasks finish.  A line cut short by a kill is
    dropped on resume (that point runs again); a point is never written twice."""

    def __init__(self, path: Path, fingerprint: dict, rows: dict[int, dict] | None = None):
        self.path, self.fingerprint, self.rows = Path(path), fingerprint, dict(rows or {})
        self._handle = None

    @classmethod
    def start(
        cls, path: Path, fingerprint: dict, resume: bool, option: str = "--resume"
    ) -> PartialRows:
        """The partial rows at ``path``: none for a new sweep (the file must not exist:
        cosim never writes over a file, and an earlier sweep's rows are kept until
        resumed or removed), those of an earlier run of the same sweep with ``resume``."""
        path = Path(path)
        if not (path.exists() or path.is_symlink()):
            return cls(path, fingerprint)
        header, rows, _ = cls._read(path)
        if header is None:
            raise ConfigError(
                f"{path}: exists and is not a partial sweep of cosim's; move it away, "
                f"cosim never writes over other files"
            )
        if not resume:
            raise ConfigError(
                f"{path}: holds {len(rows)} finished rows of an earlier sweep; add --resume to run "
                f"only the missing points, or remove the file to start again"
            )
        if header.get("sweep") != json.loads(json.dumps(fingerprint)):
            raise ConfigError(
                f"{option}: {path} was written by another sweep (scenario, --vary, --set or --step "
                f"differ); remove it to start again"
            )
        return cls(path, fingerprint, rows)

    @staticmethod
    def _read(path: Path):
        """(header or None if not ours, {point: row}, byte length of the complete lines)."""
        try:
            data = path.read_bytes() if path.is_file() and not path.is_symlink() else b""
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from None
        lines, good, rows, header = data.split(b"\n"), 0, {}, None
        for number, line in enumerate(
            lines[:-1]
        ):  # the last piece has no newline: cut short, or empty
            try:
                record = json.loads(line)
            except ValueError:
                break
            if number == 0:
                if not isinstance(record, dict) or record.get("format") != PARTIAL_FORMAT:
                    return None, {}, 0
                header = record
            elif (
                isinstance(record, dict)
                and isinstance(record.get("point"), int)
                and isinstance(record.get("row"), dict)
            ):
                rows.setdefault(record["point"], record["row"])
            else:
                break
            good += len(line) + 1
        return header, rows, good

    def append(self, rows: dict[int, dict]):
        """Append the rows of grid points not yet written, durably."""
        fresh = {i: row for i, row in rows.items() if i not in self.rows}
        if self._handle is None:
            self._open()
        for i, row in fresh.items():
            self._handle.write(json.dumps({"point": i, "row": row}) + "\n")
            self.rows[i] = row
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def _open(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            _, _, good = self._read(self.path)
            self._handle = open(self.path, "r+", encoding="utf-8")
            self._handle.truncate(good)  # a line cut short by a kill
            self._handle.seek(good)
        else:
            self._handle = open(self.path, "x", encoding="utf-8")
            self._handle.write(
                json.dumps({"format": PARTIAL_FORMAT, "sweep": self.fingerprint}) + "\n"
            )

    def close(self):
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def remove(self):
        """The sweep is complete and written: its partial rows are no longer needed."""
        self.close()
        if self.path.is_file():
            self.path.unlink()


def write_plots(table: pd.DataFrame, keys: list[str], metric: str, folder) -> list[str]:
    """The sweep's figures in ``folder``: ``metric`` against the first varied key (one line
    per value of a second key) and, with exactly two varied keys, their heat map.
    Returns the file names written."""
    names = [f"{metric}_vs_{keys[0]}.png"]
    _save(lambda fig: draw_plot(table, keys, metric, fig), Path(folder) / names[0], (7, 4))
    if len(keys) == 2:
        names.append(f"{metric}_map_{keys[0]}_{keys[1]}.png")
        _save(
            lambda fig: draw_heat_map(table, keys, metric, fig),
            Path(folder) / names[1],
            (7, 5),
        )
    return names


def _save(draw, path, size):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=size)
    draw(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": "cosim"})
    plt.close(fig)


def varied_keys(table: pd.DataFrame) -> list[str]:
    """The varied parameters of a sweep table: its ``COMPONENT.PARAM`` columns (a metric's
    or a balance term's name has no dot)."""
    return [c for c in table.columns if "." in c]


def draw_plot(table: pd.DataFrame, keys: list[str], metric: str, fig):
    """``metric`` (auto-scaled unit) against ``keys[0]``: points coloured by
    ``pendulum_regime`` if present, one line per value of ``keys[1]`` if given; log or
    symmetric log axes where the values span decades or change sign, human labels."""
    from .display.colour_scale import axis_scale, tick_text
    from .display.labels import axis_label, metric_label, parameter_axis

    ok = table[table["status"] == "ok"].sort_values(keys)
    label, unit = metric_label(metric)
    factor, ylabel = axis_label(label, ok[metric].to_numpy(), unit)
    x_factor, xlabel = parameter_axis(keys[0], ok[keys[0]].to_numpy())
    ax = fig.add_subplot(111)
    if len(keys) > 1:
        legend_factor, legend_title = parameter_axis(keys[1], ok[keys[1]].to_numpy())
        for k, (value, part) in enumerate(ok.groupby(keys[1])):
            ax.plot(
                part[keys[0]] / x_factor,
                part[metric] / factor,
                "o-",
                ms=4,
                color=f"C{k % 10}",
                label=tick_text(value / legend_factor),
            )
        ax.legend(title=legend_title, fontsize=8)
    else:
        ax.plot(ok[keys[0]] / x_factor, ok[metric] / factor, color="0.6", lw=0.8)
        groups = ok.groupby("pendulum_regime") if "pendulum_regime" in ok else [(None, ok)]
        for regime, part in groups:
            ax.plot(part[keys[0]] / x_factor, part[metric] / factor, "o", ms=4, label=regime)
        if "pendulum_regime" in ok:
            ax.legend(title="regime")
    axis_scale(ax, "x", ok[keys[0]].to_numpy() / x_factor)
    axis_scale(ax, "y", ok[metric].to_numpy() / factor)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


SURPLUS = "energy_surplus_J"
"""The metric whose zero is the break-even contour: the change of the stored energy."""


def grid_of(table: pd.DataFrame, keys: list[str], column: str) -> pd.DataFrame:
    """``column`` of the ok points over the grid of two varied keys (``keys[1]`` rows,
    ``keys[0]`` columns, every value of the sweep in order; NaN where a point failed)."""
    ok = table[table["status"] == "ok"]
    values = ok.pivot_table(index=keys[1], columns=keys[0], values=column, aggfunc="mean")
    return values.reindex(
        index=sorted(table[keys[1]].unique()), columns=sorted(table[keys[0]].unique())
    )


def draw_heat_map(table: pd.DataFrame, keys: list[str], metric: str, fig):
    """``metric`` over the grid of two varied keys: ``keys[0]`` across, ``keys[1]`` up, one
    equal cell per grid point (the grid may be spaced unevenly, e.g. in decades), colour =
    the metric (auto-scaled unit; log, signed or symmetric log scale where its values need
    it, :mod:`cosim.display.colour_scale`), its value written in the cell while the grid
    is small; failed points are left blank.  Where the energy surplus changes sign over the
    grid, the break-even contour (surplus = 0) is drawn through the cells' centres, linear
    between neighbouring cells."""
    from .display.colour_scale import colour_scale, tick_text
    from .display.labels import axis_label, metric_label, parameter_axis

    grid_values = grid_of(table, keys, metric)
    label, unit = metric_label(metric)
    factor, bar_label = axis_label(label, grid_values.to_numpy(), unit)
    shown = np.ma.masked_invalid(grid_values.to_numpy(dtype=float) / factor)
    scale = colour_scale(shown.compressed())
    ax = fig.add_subplot(111)
    mesh = ax.pcolormesh(shown, cmap=scale.cmap, norm=scale.norm)
    bar = fig.colorbar(mesh, ax=ax, label=bar_label + _scale_note(scale.kind))
    if scale.ticks is not None:
        bar.set_ticks(scale.ticks, labels=[tick_text(t) for t in scale.ticks])
    if shown.size <= 150:
        for (row, col), value in np.ndenumerate(shown.filled(np.nan)):
            if np.isfinite(value):
                shade = mesh.norm(value)  # white text on the dark ends of the colour map
                dark = shade < 0.6 if scale.cmap == "viridis" else abs(shade - 0.5) > 0.3
                colour = "white" if dark else "black"
                ax.text(
                    col + 0.5, row + 0.5, tick_text(value), ha="center", va="center", color=colour
                )
    even = _break_even(ax, table, keys)
    for axis, values, key, name in (
        (ax.xaxis, grid_values.columns, keys[0], "x"),
        (ax.yaxis, grid_values.index, keys[1], "y"),
    ):
        axis_factor, axis_text = parameter_axis(key, values.to_numpy())
        axis.set_ticks(np.arange(len(values)) + 0.5, [tick_text(v / axis_factor) for v in values])
        (ax.set_xlabel if name == "x" else ax.set_ylabel)(axis_text)
    dashed = "\ndashed: break-even, energy surplus = 0" if even else ""
    ax.set_title(f"{label} over the sweep{dashed}", fontsize=10)


def _scale_note(kind: str) -> str:
    return {"log": ", log scale", "symlog": ", symmetric log scale"}.get(kind, "")


def _break_even(ax, table: pd.DataFrame, keys: list[str]) -> bool:
    """The contour surplus = 0 over the grid's cell centres, when the surplus has both
    signs at its points; True when drawn."""
    if SURPLUS not in table:
        return False
    surplus = grid_of(table, keys, SURPLUS).to_numpy(dtype=float)
    finite = surplus[np.isfinite(surplus)]
    if min(surplus.shape) < 2 or not (finite.size and finite.min() < 0.0 < finite.max()):
        return False
    rows, cols = surplus.shape
    ax.contour(
        np.arange(cols) + 0.5,
        np.arange(rows) + 0.5,
        np.ma.masked_invalid(surplus),
        levels=[0.0],
        colors="black",
        linewidths=2.0,
        linestyles="--",
    )
    return True


def default_metric(table: pd.DataFrame) -> str | None:
    """The metric a sweep plots unless told: the first of PLOT_METRICS (the mean harvested
    power first) that the sweep's rows hold."""
    return next((m for m in PLOT_METRICS if m in table and table[m].notna().any()), None)
