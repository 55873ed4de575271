"""Regime-aware least-squares calibration of free parameters against a bench table.

For free parameters ``p`` (each with bounds) and the rows ``i`` of a :class:`BenchTable`,
the residual of a row is the log ratio of the model's metric to the measurement::

    r_i(p) = ln(V_model,i(p) / V_measured,i)                 a reading
    r_i(p) = max(0, ln(V_model,i(p) / V_floor))              a censored reading (an upper bound)

and :func:`calibrate` minimises sum r_i^2 with :func:`scipy.optimize.least_squares` (trust
region, bounds).  A parameter whose bounds span a decade or more is fitted in log space.  A
regime that differs from the measured one (SV / AP / SR) is not differentiable, so it is kept
out of the least squares: it chooses the start among a coarse grid (each mismatch costs 1,
the cost of a factor e in voltage) and is reported per row.

Several tables can be fitted at once (:func:`calibrate_tables`), each on its own scenario
(e.g. Table 3.5 on the simple bench at constant speed, Table 3.8 on the double bench under the
half-sine drive): their residuals are stacked into one least squares, and only the free
parameters are shared.  A free or fixed parameter is applied to every scenario that has it
(the double pendulum's second joint exists in one of them only) and must exist in one at least.

Every evaluation is a batch per table: the point and its finite-difference neighbours, each at
every row of the table, are one :func:`cosim.run.run_batch` call on the compiled engine.

Confidence intervals are the linearised ones: covariance s^2 (J^T J)^-1 with
s^2 = sum r^2 / (m - k) (m rows, k parameters), J the Jacobian in the fitted (log or linear)
coordinates, 95 % as +-t sigma (Student's t quantile at m - k degrees of freedom: a table of 7
rows leaves few) mapped back to the parameter's unit.  With m <= k, or a
singular J^T J (a parameter the data does not see), the interval is unbounded (inf) and said
to be so.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import least_squares
from scipy.stats import t as student_t

from ..errors import ConfigError, SimulationError
from .data import BenchTable

REGIME_MISMATCH_COST = 1.0  # per row, in units of r^2 (a factor e in voltage)
FD_STEP = 0.02  # finite-difference step, as a fraction of the fitted coordinate's span
SMALLEST_V = 1e-6  # [V] a model voltage below this counts as this (a stuck pendulum gives 0)


@dataclass(frozen=True)
class FreeParameter:
    """A parameter the fit may move: ``key`` = ``component.parameter``, bounds in its unit."""

    key: str
    low: float
    high: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ConfigError(
                f"--free {self.key}: bounds must be finite with LOW < HIGH, got "
                f"{self.low:g}:{self.high:g}"
            )

    @classmethod
    def parse(cls, text: str) -> FreeParameter:
        """``"pendulum.damping_Nms_per_rad=1e-7:1e-4"`` -> a FreeParameter."""
        key, eq, span = text.partition("=")
        low, colon, high = span.partition(":")
        if not eq or not colon or "." not in key:
            raise ConfigError(f"--free {text!r}: expected COMPONENT.PARAM=LOW:HIGH")
        try:
            return cls(key.strip(), float(low), float(high))
        except ValueError:
            raise ConfigError(f"--free {text!r}: LOW and HIGH must be numbers") from None

    @property
    def logarithmic(self) -> bool:
        """Fitted in log space: positive bounds a decade or more apart."""
        return self.low > 0 and self.high / self.low >= 10

    def to_fit(self, value: float) -> float:
        return math.log(value) if self.logarithmic else value

    def from_fit(self, z: float) -> float:
        return math.exp(z) if self.logarithmic else z

    def fit_bounds(self) -> tuple[float, float]:
        return self.to_fit(self.low), self.to_fit(self.high)


@dataclass(frozen=True)
class Dataset:
    """A table and the scenario (a loaded :class:`cosim.scenario.Scenario`) whose runs
    reproduce its rows."""

    scenario: Any
    table: BenchTable


@dataclass
class Calibration:
    """A fit's outcome: values with 95 % intervals (in each parameter's unit), the residual
    per row of every table (``rows``, its column ``table`` names the table), the tables and
    the scenarios they were fitted on (``data``: (scenario name, table) pairs), and what it
    cost."""

    data: list[tuple[str, BenchTable]]
    free: list[FreeParameter]
    values: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    rows: pd.DataFrame
    start: dict[str, float]
    wall_time_s: float
    runs: int
    message: str
    before: pd.DataFrame | None = None  # the rows at the scenario's own values

    @property
    def rms_log_residual(self) -> float:
        """Root mean square of the rows' log residuals (0: every row matched)."""
        return float(np.sqrt(np.mean(self.rows["residual"] ** 2)))

    @property
    def regime_mismatches(self) -> int:
        """Rows whose model regime differs from the measured one."""
        return int((~self.rows["regime_match"]).sum())

    def misses(self, factor: float) -> list[str]:
        """The rows where the model is more than ``factor`` from the reading (above the floor
        for a censored one) or in another regime."""
        rows = self.rows
        above = np.exp(rows["residual"].abs()) > factor
        return list(rows["condition"][above | ~rows["regime_match"]])

    def pinned(self, key: str) -> bool:
        """True if the data pins ``key``: its 95 % interval reaches neither bound."""
        low, high = self.intervals[key]
        bound = next(p for p in self.free if p.key == key)
        return bound.low < low and high < bound.high

    def table_rows(
        self, frame: pd.DataFrame | None = None
    ) -> list[tuple[BenchTable, pd.DataFrame]]:
        """Per table, its rows of ``frame`` (default: the fitted ``rows``)."""
        frame = self.rows if frame is None else frame
        return [
            (table, frame[frame["table"] == table.name].reset_index(drop=True))
            for _, table in self.data
        ]

    def reference(self) -> str:
        """The provenance text of a fitted value: the data and the fit's residual."""
        fitted = " and ".join(f"{table.source} on {name}" for name, table in self.data)
        return (
            f"fitted to {fitted} (rms log residual "
            f"{self.rms_log_residual:.3g}, {self.regime_mismatches} regime mismatch(es))"
        )


def calibrate(
    scenario,
    table: BenchTable,
    free: Sequence[FreeParameter],
    grid_points: int = 3,
    max_evaluations: int = 12,
    step_s: float | None = None,
    fixed: Mapping[str, float] | None = None,
) -> Calibration:
    """Fit ``free`` so that ``scenario`` reproduces ``table`` (module docstring).

    ``grid_points`` values per parameter form the coarse start grid (evaluated as one
    batch); ``max_evaluations`` bounds the least-squares evaluations (each a batch of
    1 + len(free) points at every row); ``fixed``: overrides applied to every run."""
    return calibrate_tables(
        [Dataset(scenario, table)], free, grid_points, max_evaluations, step_s, fixed
    )


def calibrate_tables(
    data: Sequence[Dataset],
    free: Sequence[FreeParameter],
    grid_points: int = 3,
    max_evaluations: int = 12,
    step_s: float | None = None,
    fixed: Mapping[str, float] | None = None,
) -> Calibration:
    """Fit ``free`` so that every dataset's scenario reproduces its table, jointly (one least
    squares over all their rows; arguments as :func:`calibrate`)."""
    free = list(free)
    if not free:
        raise ConfigError("calibrate: name at least one free parameter (--free C.P=LOW:HIGH)")
    if not data:
        raise ConfigError("calibrate: name at least one table (--data TABLE)")
    names = [d.table.name for d in data]
    if len(set(names)) < len(names):
        raise ConfigError(f"calibrate: a table is named twice ({', '.join(names)})")
    problem = _Joint(data, free, step_s, dict(fixed or {}))
    started = time.perf_counter()
    before = problem.rows(problem.evaluate([{}])[0])  # each scenario at its own values
    z0 = problem.best_start(grid_points)
    fit = least_squares(
        problem.residuals,
        z0,
        jac=problem.jacobian,
        bounds=tuple(np.array(b) for b in zip(*(p.fit_bounds() for p in free))),
        max_nfev=max_evaluations,
        x_scale=np.array([b - a for a, b in (p.fit_bounds() for p in free)]),
    )
    # the least squares sees no regime: keep its point only if it is no worse counting them
    candidates = [fit.x, z0]
    evaluated = [problem.rows(e) for e in problem.evaluate([problem.point(c) for c in candidates])]
    best = int(np.argmin([problem.cost(rows) for rows in evaluated]))
    z, rows, values = candidates[best], evaluated[best], problem.point(candidates[best])
    return Calibration(
        data=[(d.scenario.name, d.table) for d in data],
        free=free,
        values=values,
        intervals=_intervals(free, z, problem.jacobian(z), rows["residual"].to_numpy()),
        rows=rows,
        start={p.key: p.from_fit(zi) for p, zi in zip(free, z0)},
        wall_time_s=time.perf_counter() - started,
        runs=problem.runs,
        message=str(fit.message),
        before=before,
    )


def compare(scenario, table: BenchTable, overrides: Mapping[str, float] | None = None):
    """The rows of ``table`` beside what ``scenario`` (with ``overrides``) gives at each: the
    model's value, its ratio and log residual to the reading, and both regimes."""
    overrides = dict(overrides or {})
    problem = _Problem(scenario, table, set(overrides), None, overrides)
    return problem.rows(problem.evaluate([{}])[0])


def _parameters_of(scenario, keys: Sequence[str]) -> set[str]:
    """The ``component.parameter`` keys that ``scenario`` has."""
    components = scenario.build().components
    return {
        key
        for key in keys
        if key.partition(".")[0] in components
        and key.partition(".")[2] in components[key.partition(".")[0]].params
    }


class _Problem:
    """One table's model evaluated at parameter points, as batches of compiled runs.
    ``keys``: the free and fixed parameters this scenario has (the others are not applied)."""

    def __init__(self, scenario, table: BenchTable, keys: set[str], step_s, fixed):
        self.scenario, self.table, self.keys, self.step_s = scenario, table, keys, step_s
        self.conditions = [
            {**{k: v for k, v in fixed.items() if k in keys}, **row} for row in table.conditions()
        ]
        clash = (keys - set(fixed)) & set(self.conditions[0])
        if clash:
            raise ConfigError(
                f"calibrate: {', '.join(sorted(clash))} is set by each row of {table.name} "
                f"(its test condition) and cannot be free"
            )
        self.measured = table.frame[table.measured].to_numpy(dtype=float)
        self.censored = np.array(table.censored())
        self.regimes = table.regimes()
        self.runs = 0

    def evaluate(self, points: Sequence[dict[str, float]]) -> list[pd.DataFrame]:
        """Per point: the model's metric and regime at every row of the table."""
        from ..run import run_batch

        variants = [
            {**{k: v for k, v in point.items() if k in self.keys}, **row}
            for point in points
            for row in self.conditions
        ]
        results = run_batch(self.scenario, variants, step_s=self.step_s, engine="auto")
        self.runs += len(variants)
        n = len(self.conditions)
        out = []
        for k in range(len(points)):
            chunk = results[k * n : (k + 1) * n]
            model = np.array([float(r.metrics[self.table.metric]) for r in chunk])
            if not np.all(np.isfinite(model) & (model >= 0)):
                raise SimulationError(
                    f"calibrate: {self.table.metric} is not a number >= 0 at {points[k]}"
                )
            regime = [str(r.metrics.get("pendulum_regime", "")) for r in chunk]
            out.append(pd.DataFrame({"model": model, "model_regime": regime}))
        return out

    def rows(self, evaluated: pd.DataFrame) -> pd.DataFrame:
        """The table's rows beside the model's values, with their residuals."""
        frame = pd.DataFrame(
            {
                "table": self.table.name,
                "condition": [self.table.label(i) for i in range(len(self.measured))],
                "measured_V": self.measured,
                "model_V": evaluated["model"].to_numpy(),
                "censored": self.censored,
            }
        )
        frame["ratio"] = frame["model_V"] / frame["measured_V"]
        frame["residual"] = self.residual(frame["model_V"].to_numpy())
        frame["measured_regime"] = self.regimes or ""
        frame["model_regime"] = evaluated["model_regime"].to_numpy()
        frame["regime_match"] = (
            frame["measured_regime"] == frame["model_regime"] if self.regimes else True
        )
        return frame

    def residual(self, model: np.ndarray) -> np.ndarray:
        """Per row, the log residual of the model's values ``model`` [V]."""
        # a swing that sticks for good gives 0 V: below any floor, and far below a reading
        model = np.maximum(model, SMALLEST_V)
        floor = self.table.floor_V or 0.0
        free_rows = np.log(model / self.measured)
        bounded = np.maximum(0.0, np.log(model / floor)) if floor else free_rows
        return np.where(self.censored, bounded, free_rows)


class _Joint:
    """Every table's :class:`_Problem`, with the free parameters shared: residuals, rows and
    regimes stacked in the order of the datasets."""

    def __init__(self, data: Sequence[Dataset], free: list[FreeParameter], step_s, fixed):
        self.free = free
        keys = [p.key for p in free] + list(fixed)
        has = [_parameters_of(d.scenario, keys) for d in data]
        for key in keys:
            if not any(key in h for h in has):
                option = "--free" if key in {p.key for p in free} else "--set"
                where = ", ".join(d.scenario.name for d in data)
                raise ConfigError(f"{option} {key}: {where} has no such component parameter")
        self.problems = [_Problem(d.scenario, d.table, h, step_s, fixed) for d, h in zip(data, has)]
        self._cache: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = {}

    @property
    def runs(self) -> int:
        return sum(p.runs for p in self.problems)

    def evaluate(self, points: Sequence[dict[str, float]]) -> list[list[pd.DataFrame]]:
        """Per point, per table: the model's metric and regime at every row (one batch per
        table)."""
        per_table = [problem.evaluate(points) for problem in self.problems]
        return [list(evaluated) for evaluated in zip(*per_table)]

    def rows(self, evaluated: list[pd.DataFrame]) -> pd.DataFrame:
        """Every table's rows beside the model's values, stacked."""
        return pd.concat([p.rows(e) for p, e in zip(self.problems, evaluated)], ignore_index=True)

    def _residual(self, evaluated: list[pd.DataFrame]) -> np.ndarray:
        return np.concatenate(
            [p.residual(e["model"].to_numpy()) for p, e in zip(self.problems, evaluated)]
        )

    def point(self, z: Sequence[float]) -> dict[str, float]:
        return {p.key: p.from_fit(float(zi)) for p, zi in zip(self.free, z)}

    @staticmethod
    def cost(rows: pd.DataFrame) -> float:
        """sum r^2 of ``rows`` plus REGIME_MISMATCH_COST per row in the wrong regime."""
        mismatches = int((~rows["regime_match"]).sum())
        return float(np.sum(rows["residual"] ** 2)) + REGIME_MISMATCH_COST * mismatches

    def best_start(self, grid_points: int) -> np.ndarray:
        """The point of least :meth:`cost` on a grid of ``grid_points`` per parameter
        (evaluated as one batch)."""
        axes = [np.linspace(*p.fit_bounds(), grid_points + 2)[1:-1] for p in self.free]
        grid = [np.array(z) for z in itertools.product(*axes)]
        evaluated = self.evaluate([self.point(z) for z in grid])
        return grid[int(np.argmin([self.cost(self.rows(e)) for e in evaluated]))]

    def _with_neighbours(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals at ``z`` and their forward-difference Jacobian, from one batch."""
        key = tuple(float(v) for v in z)
        if key not in self._cache:
            steps = [
                FD_STEP * (b - a) * (1 if zi + FD_STEP * (b - a) <= b else -1)
                for zi, (a, b) in zip(z, (p.fit_bounds() for p in self.free))
            ]
            points = [z] + [z + np.eye(len(z))[j] * s for j, s in enumerate(steps)]
            evaluated = self.evaluate([self.point(p) for p in points])
            residuals = [self._residual(e) for e in evaluated]
            jac = np.column_stack([(r - residuals[0]) / s for r, s in zip(residuals[1:], steps)])
            self._cache[key] = residuals[0], jac
        return self._cache[key]

    def residuals(self, z: np.ndarray) -> np.ndarray:
        return self._with_neighbours(z)[0]

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        return self._with_neighbours(z)[1]


def _intervals(
    free: list[FreeParameter], z: np.ndarray, jac: np.ndarray, residual: np.ndarray
) -> dict[str, tuple[float, float]]:
    """Linearised 95 % intervals, mapped from the fitted coordinates to each unit and clipped
    to the bounds; a parameter the data cannot pin (m <= k, or J^T J singular) gets its whole
    bounds (:meth:`Calibration.pinned` tells)."""
    m, k = jac.shape
    information = jac.T @ jac
    if m <= k or np.linalg.cond(information) > 1e12:
        return {p.key: (p.low, p.high) for p in free}
    sigma = np.sqrt(np.diag(np.linalg.inv(information)) * float(residual @ residual) / (m - k))
    quantile = float(student_t.ppf(0.975, m - k))
    clipped = {}
    for p, zi, si in zip(free, z, sigma):
        low, high = p.fit_bounds()
        clipped[p.key] = (
            p.from_fit(max(low, zi - quantile * si)),
            p.from_fit(min(high, zi + quantile * si)),
        )
    return clipped
