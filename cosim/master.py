"""Fixed-step co-simulation master: Jacobi or Gauss-Seidel, with recording.

Each macro step, blocks advance from t to t + h with their inputs held:

* ``jacobi``: every block takes its inputs from the outputs at t, all step
  (they could run in parallel);
* ``gauss-seidel``: blocks step one after the other in the system's stepping
  order, each taking the freshest outputs of the blocks before it.

After the step, outputs with direct feedthrough are refreshed in dependency
order so every recorded value and every input of the next step is consistent
at t + h.

Strongly coupled groups (``iterate``) are stepped as one unit: their members
step in order, then the step is rolled back (get/set state) and repeated with
the members' latest outputs until the inputs they used agree with the outputs
they produced (relative ``tolerance``), i.e. the coupling is solved
implicitly at the end of the step.  See docs/coupling.md.  A non-finite value or one
beyond ``divergence_limit`` stops the run with a :class:`~cosim.errors.SimulationError`
naming the variable and time.
"""

from __future__ import annotations

import ctypes
import math
import time as wallclock
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
import pandas as pd

from .block import Value
from .errors import ConfigError, SimulationError, StopRequested
from .recording import Recorder
from .system import System, VariableRef

if TYPE_CHECKING:
    from .fmu import SteppingPlan

ALGORITHMS = ("jacobi", "gauss-seidel")

Unit: TypeAlias = str | tuple[str, ...]
"""What the master steps as one: a component, or an iterated group of them (by name)."""
RecordKey: TypeAlias = tuple[str, str, str]
"""A recorded variable: (component, variable, causality)."""


class Master:
    """Steps a :class:`System` with a fixed macro step ``h`` [s]."""

    def __init__(
        self,
        system: System,
        step_s: float,
        algorithm: str = "gauss-seidel",
        divergence_limit: float = 1e9,
        iterate: Iterable[Iterable[str]] = (),
        tolerance: float = 1e-9,
        max_iterations: int = 50,
        limits: Mapping[str, object] | None = None,
    ) -> None:
        if algorithm not in ALGORITHMS:
            raise ConfigError(f"algorithm {algorithm!r} not in {ALGORITHMS}")
        if not step_s > 0:
            raise ConfigError(f"macro step must be > 0 s, got {step_s}")
        self.system, self.h, self.algorithm = system, float(step_s), algorithm
        self.divergence_limit = divergence_limit
        self.limits = self._limits(limits or {})
        self._smallest_limit = min(self.limits.values(), default=divergence_limit)
        self.values: dict[VariableRef, Value] = {}
        self.time = self.t0 = 0.0
        self.steps = 0
        self._inputs_of = {
            n: [(c.dst[1], c.src) for c in system.connections if c.dst[0] == n]
            for n in system.components
        }
        conversions = getattr(system, "conversions", {})
        self._conversion_of: dict[VariableRef, tuple[float, float]] = dict(conversions)
        self._conversions = {  # component -> [(input, (factor, offset))] (cosim.units)
            n: [(var, factor_offset) for (c, var), factor_offset in conversions.items() if c == n]
            for n in {c for c, _ in conversions}
        }
        self._keys = {
            n: {v: (n, v) for v in comp.names("output")} for n, comp in system.components.items()
        }
        self.tolerance, self.max_iterations = float(tolerance), int(max_iterations)
        self.units = self._stepping_units([list(g) for g in iterate])
        self.iterations = 0
        self._active = "the master"
        self.stopped_by: StopRequested | None = None  # a block that ended the run early
        # values not held as float64 (an FMU's exact integers, strings, bytes): never in the
        # finite check, recorded as they are (bytes as hex): the recorded ones' positions
        # among the recorded keys, their values at each row and at the latest step
        self._exact_columns: list[int] = []
        self._exact_rows: list[list[object]] = []
        self._exact_latest: list[object] | None = None
        self._exact_samples = 0
        self._exact_kept: list[Any] | None = None  # or the exact recorded values by column
        self._observed: dict[str, list[str]] = {}  # recorded variables read from blocks
        self._record_every = 1
        self._exact = {
            (n, v): kind
            for n, comp in system.components.items()
            for v, kind in getattr(comp, "exact", {}).items()
        }

    def _limits(self, overrides: Mapping[str, object]) -> dict[VariableRef, float]:
        """Per output (comp, var): its divergence limit; ``overrides`` ({'comp.var': limit},
        a scenario's [limits]) win over the declarations, which win over the global one."""
        limits: dict[VariableRef, float] = {}
        for name, block in self.system.components.items():
            for var in block.names("output"):
                declared = getattr(block.variable(var), "limit", None)
                limits[(name, var)] = self.divergence_limit if declared is None else float(declared)
        for ref, value in overrides.items():
            comp, _, var = ref.partition(".")
            if self.system.variable(comp, var).causality != "output":
                raise ConfigError(f"[limits] {ref}: a limit applies to an output")
            if not (isinstance(value, (int, float)) and value > 0):
                raise ConfigError(
                    f"[limits] {ref}: must be a number > 0 (inf allowed), got {value!r}"
                )
            limits[(comp, var)] = float(value)
        return limits

    def _stepping_units(self, groups: list[list[str]]) -> list[Unit]:
        """The stepping order with each iterated group as one unit, at its first member."""
        seen: dict[str, list[str]] = {}
        for group in groups:
            for name in group:
                if name not in self.system.components:
                    raise ConfigError(
                        f"iterate group {group}: unknown component {name!r}; "
                        f"components: {', '.join(self.system.components)}"
                    )
                if name in seen:
                    raise ConfigError(f"component {name!r} is in two iterate groups")
                seen[name] = group
        order, units = self.system.stepping_order, list[Unit]()
        for name in order:
            unit: Unit = name if name not in seen else tuple(n for n in order if n in seen[name])
            if unit not in units:
                units.append(unit)
        return units

    # -- plumbing ----------------------------------------------------------------
    def _gather(self, name: str) -> dict[str, Value]:
        values = {var: self.values[src] for var, src in self._inputs_of[name]}
        for var, (factor, offset) in self._conversions.get(name, ()):  # to the input's unit
            self._active = name  # named if the conversion overflows
            values[var] = values[var] * factor + offset
        return values

    def _read(self, name: str) -> None:
        self._active = name  # named if a block's NumPy raises a floating-point error
        keys = self._keys[name]
        self.values.update(
            {keys[var]: value for var, value in self.system.components[name].get_outputs().items()}
        )

    def _refresh_feedthrough(self, members: Collection[str] | None = None) -> None:
        for name in self.system.feedthrough_order:
            if members is None or name in members:
                self.system.components[name].set_inputs(self._gather(name))
                self._read(name)

    def _advance(self, name: str, t: float, h: float) -> dict[str, Value]:
        inputs = self._gather(name)
        self.system.components[name].set_inputs(inputs)
        self._do_step(name, t, h)
        self._read(name)
        return inputs

    def _do_step(self, name: str, t: float, h: float) -> None:
        self._active = name
        try:
            self.system.components[name].do_step(t, h)
        except StopRequested as request:  # the others finish this step; the run ends after it
            self.stopped_by = self.stopped_by or request

    def _step_group(self, group: Sequence[str], t: float, h: float) -> None:
        """Repeat the group's step with rollback until its coupling is consistent."""
        comps = self.system.components
        # start from outputs consistent with the fresh inputs from upstream
        self._refresh_feedthrough(group)
        saved = {n: comps[n].get_state() for n in group}
        for k in range(1, self.max_iterations + 1):
            used = {n: self._advance(n, t, h) for n in group}
            self._refresh_feedthrough(group)
            if all(self._agree(used[n], self._gather(n)) for n in group):
                self.iterations += k
                return
            for n in group:
                comps[n].set_state(saved[n])
        raise SimulationError(
            f"iterate group {list(group)} did not converge in {self.max_iterations} "
            f"iterations at t = {t:.6g} s"
        )

    def _agree(self, used: Mapping[str, Value], now: Mapping[str, Value]) -> bool:
        return all(
            np.all(np.abs(used[k] - now[k]) <= self.tolerance * (np.abs(now[k]) + 1e-30))
            for k in used
        )

    def _check_finite(self) -> None:
        # one cheap sum bounds every magnitude and catches NaN and inf; only when it
        # exceeds the smallest limit are the values searched (the sum may, while no value does)
        values = (
            [v for k, v in self.values.items() if k not in self._exact]
            if self._exact
            else self.values.values()
        )
        total = sum(map(abs, values))  # type: ignore[arg-type]  # abs of a Value
        if self.system.batch_shape:
            total = np.max(total)
        if total <= self._smallest_limit:  # False for NaN
            return
        for key, value in self.values.items():
            if key in self._exact:
                continue
            limit = self.limits[key]
            if not np.all(np.abs(value) <= limit):
                finite = np.all(np.isfinite(value)) or (
                    limit == math.inf and not np.any(np.isnan(value))
                )
                what = f"diverged beyond {limit:g}" if finite else "is not finite"
                raise SimulationError(
                    f"{'.'.join(key)} {what} at t = {self.time:.6g} s (value {value})"
                )

    # -- life cycle ----------------------------------------------------------------
    def initialize(self, t0: float = 0.0) -> None:
        """Initialise every block, then make all outputs consistent at ``t0``."""
        self.time = self.t0 = float(t0)
        self.steps = 0
        self.stopped_by = None
        comps, order = self.system.components, self.system.stepping_order
        for name in order:
            comps[name].initialize(self.time)
        # a block with direct feedthrough and an input without start value (it must
        # be connected) cannot answer before its inputs are set: the refresh reads it
        for name in order:
            comp = comps[name]
            if name not in self.system.feedthrough_order or all(
                comp.variable(v).start is not None for v in comp.names("input")
            ):
                self._read(name)
        self._refresh_feedthrough()
        for name in order:
            comps[name].set_inputs(self._gather(name))
        self._check_finite()

    def restore(self, states: Mapping[str, Any]) -> None:
        """Set the named components' snapshots (from another run) and make the
        outputs consistent again; inputs this system leaves unconnected go back to
        their constants or start values (a parked node no longer sees the last vehicle speed)."""
        for name, snapshot in states.items():
            comp = self.system.components[name]
            comp.set_state(snapshot)
            constants = getattr(comp, "constant_inputs", {})
            comp.set_inputs(
                {
                    v: np.asarray(constants.get(v, comp.variable(v).start), dtype=float)
                    for v in comp.names("input")
                    if (name, v) not in self.system.source_of
                }
            )
        for name in self.system.stepping_order:
            self._read(name)
        self._refresh_feedthrough()
        for name in self.system.stepping_order:
            self.system.components[name].set_inputs(self._gather(name))

    def step(self) -> None:
        comps, t, h = self.system.components, self.time, self.h
        if self.algorithm == "jacobi":
            # groups first: they only read the others' outputs at t, which stay until all have
            # stepped
            inputs = {n: self._gather(n) for n in self.units if isinstance(n, str)}
            for group in (u for u in self.units if not isinstance(u, str)):
                self._step_group(group, t, h)
            for name, values in inputs.items():
                comps[name].set_inputs(values)
                self._do_step(name, t, h)
            for name in inputs:
                self._read(name)
        else:
            for unit in self.units:
                if isinstance(unit, str):
                    self._advance(unit, t, h)
                else:
                    self._step_group(unit, t, h)
        self._refresh_feedthrough()  # still this step: an error in it is "in the step from t"
        self.steps += 1
        self.time = self.t0 + self.steps * h  # no round-off drift from summing h
        self._check_finite()

    def run(
        self,
        duration_s: float,
        record: Sequence[str] = (),
        record_every: int = 1,
        on_start: Callable[[Master], object] | None = None,
        t0: float = 0.0,
        states: Mapping[str, Any] | None = None,
        progress: Callable[[int, int], object] | None = None,
    ) -> pd.DataFrame | list[pd.DataFrame]:
        """Initialise at ``t0``, step ``duration_s`` and return the recorded variables
        (``'component.variable'``, outputs or inputs) as a DataFrame indexed by time [s]
        (a batched system: a list of them, one per variant, in flattened batch order),
        a row every ``record_every`` steps and at the end; ``self.recordings`` holds
        their envelopes and full-rate statistics too (:mod:`cosim.recording`).
        ``states`` (``{name: get_state() snapshot}``) continues those components
        from an earlier run; ``on_start(master)`` is called once the system is initialised;
        ``progress(steps_done, n_steps)`` about a thousand times over the run.
        A block that asks to stop (:class:`~cosim.errors.StopRequested`, e.g. an FMU's
        terminate request) ends the run after that step, which is recorded; ``self.stopped_by``
        then says who and when."""
        keys = [self._record_key(r) for r in record]
        self._observed = self._observed_by_block(keys)
        self._record_every = max(1, int(record_every))
        n_steps = int(round(duration_s / self.h))
        if not math.isclose(n_steps * self.h, duration_s, rel_tol=1e-9, abs_tol=1e-12):
            n = max(1, n_steps)
            raise ConfigError(
                f"duration {duration_s:g} s is not a multiple of the macro step {self.h:g} s: "
                f"e.g. --duration {n * self.h:g} or --step {duration_s / n:.6g}"
            )
        # a NumPy floating-point problem in a Python block (overflow, 0/0) is an error naming it,
        # not a warning on stderr beside garbage (compiled kernels give inf / NaN: the finite check)
        with np.errstate(over="raise", divide="raise", invalid="raise"):
            try:
                self.initialize(t0)
                if states:
                    self.restore(states)
                self.check_blocks(t0 + duration_s)
                self.prepare()
                if on_start:
                    on_start(self)
                recorder = Recorder(
                    record, n_steps, max(1, int(record_every)), self.n_variants, self.h
                )
                self._exact_columns = [
                    i for i, (c, v, _) in enumerate(keys) if (c, v) in self._exact
                ]
                self._exact_rows, self._exact_latest, self._exact_samples = [], None, 0
                self._exact_kept = None
                recorder.start(self.time, self._samples(keys))
                start = wallclock.perf_counter()
                self._run_steps(n_steps, keys, recorder, progress)
                self.wall_time_s = wallclock.perf_counter() - start
            except (FloatingPointError, ZeroDivisionError) as exc:
                raise SimulationError(
                    f"{self._active}: {type(exc).__name__} ({exc}) in the step from "
                    f"t = {self.time:.6g} s"
                ) from None
        self.recordings = recorder.recordings()
        self._put_exact(keys, self.recordings[0].series)
        self._exact_rows = []
        series = [r.series for r in self.recordings]
        return series if self.system.batch_shape else series[0]

    def check_blocks(self, t_end: float) -> None:
        """Before stepping, ask the blocks that have limits: a horizon (a replayed profile
        must reach ``t_end``), a step (a sampled controller needs whole periods per step)."""
        for comp in self.system.components.values():
            if hasattr(comp, "check_horizon"):
                comp.check_horizon(t_end)
            if hasattr(comp, "check_step"):
                comp.check_step(self.h)

    def prepare(self) -> None:
        """Get ready to step (the compiled engine loads its loop here, outside the timed run)."""

    @property
    def n_variants(self) -> int:
        return int(np.prod(self.system.batch_shape)) if self.system.batch_shape else 1

    def _run_steps(
        self,
        n_steps: int,
        keys: Sequence[RecordKey],
        recorder: Recorder,
        progress: Callable[[int, int], object] | None,
    ) -> None:
        fmus = _FMULoop.build(self, keys)  # a system of FMUs alone: their direct calls
        if fmus is not None:
            n_steps = fmus.run(n_steps, recorder, progress)
        else:
            n_steps = self._step_blocks(n_steps, keys, recorder, progress)
        if not keys:  # the rows' times
            recorder.times[:, 1:] = (
                self.t0
                + np.minimum(np.arange(1, recorder.times.shape[1]) * recorder.every, n_steps)
                * self.h
            )

    def _step_blocks(
        self,
        n_steps: int,
        keys: Sequence[RecordKey],
        recorder: Recorder,
        progress: Callable[[int, int], object] | None,
    ) -> int:
        """Step through the block protocol (:meth:`step`); the steps done (fewer when a
        block asks to stop)."""
        report_every = max(1, n_steps // 1000) if progress else n_steps + 1
        for k in range(1, n_steps + 1):
            self.step()
            if self.stopped_by is not None:
                n_steps = k
                recorder.end_at(k)  # this step is the last row
            if keys:
                recorder.add(k, self.time, self._samples(keys))
            if progress and (k % report_every == 0 or k == n_steps):
                progress(k, n_steps)
            if self.stopped_by is not None:
                break
        return n_steps

    def _record_key(self, ref: str) -> RecordKey:
        comp, _, var = ref.partition(".")
        block = self.system.components.get(comp)
        if var in getattr(block, "observables", ()):  # an FMU's local, read from the FMU
            return comp, var, "observed"
        kind = self.system.variable(comp, var).causality
        if kind == "parameter":
            raise ConfigError(f"cannot record parameter {ref}")
        return comp, var, kind

    def _keep_exact(self, values: list[Any]) -> None:
        """Keep the exact recorded values of this sample (the k-th: a row's if k is a
        multiple of the interval, else maybe the last step's); NaN in place of text."""
        exact = [values[i] for i in self._exact_columns]
        if self._exact_samples % self._record_every == 0:
            self._exact_rows.append(exact)
            self._exact_latest = None
        else:
            self._exact_latest = exact
        self._exact_samples += 1
        for i in self._exact_columns:
            if isinstance(values[i], (str, bytes)):
                values[i] = np.nan

    def _put_exact(self, keys: Sequence[RecordKey], series: pd.DataFrame) -> None:
        """Replace the float64 copies of the exact columns by their values (one per row)."""
        rows = self._exact_rows + ([self._exact_latest] if self._exact_latest is not None else [])
        columns = self._exact_kept  # the FMU loop's, one per column
        if columns is None:
            columns = [[row[j] for row in rows] for j in range(len(self._exact_columns))]
        for j, i in enumerate(self._exact_columns):
            c, v, _ = keys[i]
            kind = self._exact[(c, v)]
            if kind in ("int", "uint64"):
                dtype = np.int64 if kind == "int" else np.uint64
                series[f"{c}.{v}"] = np.array(columns[j], dtype=dtype)
            else:
                values = [x.hex() if isinstance(x, bytes) else x for x in columns[j]]
                series[f"{c}.{v}"] = pd.Series(values, index=series.index, dtype=object)

    def _observed_by_block(self, keys: Sequence[RecordKey]) -> dict[str, list[str]]:
        """The recorded variables read from their blocks (an FMU's locals), by block."""
        wanted: dict[str, list[str]] = {}
        for c, v, kind in keys:
            if kind == "observed":
                wanted.setdefault(c, []).append(v)
        return wanted

    def _observe(self) -> dict[VariableRef, Value]:
        """The observed recorded variables now, one call per block."""
        comps = self.system.components
        return {
            (c, v): value
            for c, names in self._observed.items()
            for v, value in zip(names, comps[c].observe(names))  # type: ignore[attr-defined]
        }

    def _converted_input(self, c: str, v: str) -> Value:
        """A connected input's value now, from its source, in the input's own unit."""
        value = self.values[self.system.source_of[(c, v)]]
        if (c, v) in self._conversion_of:
            factor, offset = self._conversion_of[(c, v)]
            return value * factor + offset
        return value

    def _samples(self, keys: Sequence[RecordKey]) -> np.ndarray:
        """The recorded values now, one row per variant: ``(n_variants, len(keys))``."""
        # a connected input is sampled from its source: the value it takes at this
        # time, not the one held over the previous step
        comps, source_of = self.system.components, self.system.source_of
        observed = self._observe() if self._observed else {}
        values = [
            self.values[(c, v)]
            if kind == "output"
            else observed[(c, v)]
            if kind == "observed"
            else self._converted_input(c, v)
            if (c, v) in source_of
            else comps[c].inputs[v]
            for c, v, kind in keys
        ]
        if not self.system.batch_shape:
            if self._exact_columns:
                self._keep_exact(values)
            return np.array([values], dtype=float)
        n = self.n_variants
        return (
            np.stack(
                [
                    np.broadcast_to(np.asarray(v, dtype=float), self.system.batch_shape).reshape(n)
                    for v in values
                ],
                axis=1,
            )
            if values
            else np.empty((n, 0))
        )


class _FMUPort:
    """One FMU of an :class:`_FMULoop`: its connected inputs written from the loop's array
    (``links``: input index, source index, factor, offset), then its step (:attr:`step`),
    its outputs read (:attr:`read`), or both (:attr:`advance`), or a refresh after the
    step (:attr:`refresh`: inputs written, outputs read)."""

    def __init__(
        self,
        master: Master,
        name: str,
        plan: SteppingPlan,
        read: Callable[[], None],
        inputs: Sequence[str],
        links: Sequence[tuple[int, int, float, float]],
        state: Any,
    ) -> None:
        self.master, self.name, self.plan, self.read = master, name, plan, read
        self.inputs, self.values = list(inputs), np.zeros(len(inputs))
        self._state = state  # a ctypes view of the loop's array: its items are Python floats
        # plain copies and converted ones (cosim.units' factor and offset), kept apart
        self._copies = [(i, j) for i, j, f, o in links if (f, o) == (1.0, 0.0)]
        self._converted = [link for link in links if (link[2], link[3]) != (1.0, 0.0)]
        self.step, self.advance, self.refresh = self._calls()

    def _calls(
        self,
    ) -> tuple[Callable[[float, float], None], Callable[[float, float], None], Callable[[], None]]:
        do_step, read, master = self.plan.do_step, self.read, self.master
        write = self._writer()
        # closures, not methods: a step of a lone FMU is a few hundred nanoseconds of Python

        def step(t: float, h: float) -> None:
            if write is not None:
                write()
            try:
                do_step(t, h)
            except StopRequested as request:  # the others finish this step; the run ends after
                master.stopped_by = master.stopped_by or request

        def advance(t: float, h: float) -> None:
            step(t, h)
            read()

        def advance_alone(t: float, h: float) -> None:  # no input
            try:
                do_step(t, h)
            except StopRequested as request:
                master.stopped_by = master.stopped_by or request
            read()

        def refresh() -> None:
            if write is not None:
                write()
            read()

        return step, advance if write is not None else advance_alone, refresh

    def _writer(self) -> Callable[[], None] | None:
        """The inputs' transfer from the loop's array to the FMU, None without inputs."""
        if not self.inputs:
            return None
        put = self.plan.writer(self.inputs, self.values)
        state, copies, converted = self._state, self._copies, self._converted
        inputs = (ctypes.c_double * len(self.inputs)).from_buffer(self.values.data)
        master, name = self.master, self.name

        def write() -> None:
            for i, j in copies:
                inputs[i] = state[j]
            for i, j, factor, offset in converted:
                value = inputs[i] = state[j] * factor + offset
                if not math.isfinite(value) and math.isfinite(state[j]):
                    master._active = name  # as NumPy's overflow in Master._gather
                    raise FloatingPointError("overflow encountered in multiply")
            put()

        return write


class _FMULoop:
    """:meth:`Master.step` for a system of FMUs alone, through their direct FMI calls
    (:class:`cosim.fmu.SteppingPlan`) set up once per run: every FMU's outputs that float64
    holds exactly (floats, Booleans, integers up to 32 bits) read into one array, and the
    recorded locals after them; inputs written from it (unit conversions as factor and
    offset); the finite check one sum over the float outputs (the master's own check
    searches them only when the sum exceeds the smallest limit); the recorded rows handed to
    the recording a block of steps at a time; recorded 64-bit integers and text read at each
    sample and kept exact at each row.  Same results as the block protocol.  :meth:`build`
    gives None for any other system (another kind of block, an iterated group, a batch, a
    connection of anything but float64 inputs from outputs float64 holds): the master then
    steps it through the block protocol."""

    CHUNK = 1024  # steps per call of the compiled recording

    def __init__(self, master: Master, keys: Sequence[RecordKey]) -> None:
        self.master, self.keys = master, keys
        self.ports: dict[str, _FMUPort] = {}
        self.latest: dict[VariableRef, tuple[list[Any], int]] = {}  # (values, position)

    @classmethod
    def build(cls, master: Master, keys: Sequence[RecordKey]) -> _FMULoop | None:
        from .fmu import FMUBlock, SteppingPlan

        system = master.system
        comps = system.components
        if (
            system.batch_shape
            or type(master).step is not Master.step
            or not all(isinstance(u, str) for u in master.units)
            or not all(type(b) is FMUBlock for b in comps.values())
        ):
            return None
        fmus: dict[str, FMUBlock] = comps  # type: ignore[assignment]  # checked above
        sources = set(system.source_of.values())
        if any(not fmus[c].float_exact(v) for c, v in sources):
            return None  # a 64-bit integer or text connected: through the block protocol
        if any(fmus[c].fmi_type(v) not in SteppingPlan.FLOAT64 for c, v in system.source_of):
            return None  # an integer input: rounded and range-checked by FMUBlock.set_inputs
        outputs = {n: [v for v in b.names("output") if b.float_exact(v)] for n, b in fmus.items()}
        sampled = [(c, v) for c, v, kind in keys if kind in ("output", "observed")]
        observed = {  # read when sampled: the recorded float64-exact locals
            n: list(dict.fromkeys(v for c, v, kind in keys if kind == "observed" and c == n))
            for n in fmus
        }
        others = {  # read when sampled through the block protocol: 64-bit integers, text
            n: list(dict.fromkeys(v for c, v in sampled if c == n and not fmus[n].float_exact(v)))
            for n in fmus
        }
        for n, names in observed.items():
            observed[n] = [v for v in names if fmus[n].float_exact(v)]
        return cls(master, keys)._layout(fmus, outputs, observed, others)

    def _layout(
        self,
        fmus: Mapping[str, Any],
        outputs: Mapping[str, list[str]],
        observed: Mapping[str, list[str]],
        others: Mapping[str, list[str]],
    ) -> _FMULoop:
        """The array of the values read: every FMU's outputs that the finite check covers
        (not the exact integers), then the other outputs, then the observed locals, then
        the float64 copies of recorded 64-bit integers and text (NaN)."""
        m = self.master
        refs = [(n, v) for n in fmus for v in outputs[n]]
        order = [ref for ref in refs if ref not in m._exact]
        self.n_outputs = len(order)  # checked
        order += [ref for ref in refs if ref in m._exact]
        starts = [float(m.values[ref]) for ref in order]  # the outputs at the start
        order += [(n, v) for n in fmus for v in observed[n]]
        order += [(n, v) for n in fmus for v in others[n]]
        self.state = np.zeros(max(1, len(order)))  # a column to index when only constants
        self.state[: len(starts)] = starts
        self.index = {ref: i for i, ref in enumerate(order)}
        self._state = (ctypes.c_double * len(order)).from_buffer(self.state.data)
        self._outputs = (ctypes.c_double * self.n_outputs).from_buffer(self.state.data)
        self.observers = []
        for name, fmu in fmus.items():
            plan, names = fmu.stepping_plan(), outputs[name]
            at = [self.index[(name, v)] for v in names]
            read = plan.reader(names, self.state, at) if names else _nothing
            links = [
                (i, self.index[src], *m._conversion_of.get((name, var), (1.0, 0.0)))
                for i, (var, src) in enumerate(m._inputs_of[name])
            ]
            inputs = [var for var, _ in m._inputs_of[name]]
            self.ports[name] = _FMUPort(m, name, plan, read, inputs, links, self._state)
            if observed[name]:
                at = [self.index[(name, v)] for v in observed[name]]
                self.observers.append(plan.reader(observed[name], self.state, at))
            if others[name]:
                self.observers.append(self._sampler(name, fmu, others[name]))
        self._columns()
        return self

    def _sampler(self, name: str, fmu: Any, names: list[str]) -> Callable[[], None]:
        """A read of ``names`` (64-bit integers, text) through the block protocol, their
        float64 copies into the array (text as NaN), the values kept for the exact rows."""
        state, places = self._state, [self.index[(name, v)] for v in names]
        texts = [fmu.exact.get(v) in ("str", "bytes") for v in names]
        latest: list[Any] = []  # the values of the last sample
        for position, v in enumerate(names):
            self.latest[(name, v)] = (latest, position)
        read = fmu._reader(names, arrays=False)  # names checked when recording started

        def sample() -> None:
            latest[:] = read()
            for i, text, value in zip(places, texts, latest):
                state[i] = math.nan if text else float(value)

        return sample

    def _columns(self) -> None:
        """Each recorded column from the array: an index (a connected input: its source's,
        with a factor and an offset if converted), or a constant (an unconnected input)."""
        m, comps = self.master, self.master.system.components
        self.columns: list[int] = []
        # the converted columns only: x * 1.0 + 0.0 would record an output's -0.0 as 0.0
        self.converted: list[tuple[int, float, float]] = []  # (column, factor, offset)
        self.constants: dict[int, float] = {}
        for col, (c, v, kind) in enumerate(self.keys):
            if kind == "input" and (c, v) not in m.system.source_of:
                value = comps[c].inputs[v]
                text = isinstance(value, (str, bytes))
                self.constants[col] = math.nan if text else float(np.asarray(value, dtype=float))
            ref = m.system.source_of.get((c, v), (c, v)) if kind == "input" else (c, v)
            self.columns.append(self.index.get(ref, 0))
            if kind == "input" and (c, v) in m._conversion_of:
                self.converted.append((col, *m._conversion_of[(c, v)]))
        # the exact recorded columns (Master._keep_exact): a 64-bit integer's or a text's
        # value kept at each row, an integer of up to 32 bits from its float64 row after the
        # run, an unconnected input's constant
        self.kept: list[list[Any]] = []  # per exact column kept at each row: its values
        self.captures: list[tuple[list[Any], list[Any], int]] = []  # (kept, values, position)
        for slot, col in enumerate(m._exact_columns):
            c, v, _ = self.keys[col]
            kept = [m._exact_rows[0][slot]] if (c, v) in self.latest else []
            self.kept.append(kept)
            if (c, v) in self.latest:
                self.captures.append((kept, *self.latest[(c, v)]))

    def run(
        self,
        n_steps: int,
        recorder: Recorder,
        progress: Callable[[int, int], object] | None,
    ) -> int:
        """Step ``n_steps`` (fewer when a block asks to stop); the steps done."""
        m, h, t0, ports = self.master, self.master.h, self.master.t0, self.ports
        if m.algorithm == "jacobi":  # all step on the outputs at t, then all are read
            stepping = [ports[n].step for n in m.units if isinstance(n, str)]
            reading = [ports[n].read for n in m.units if isinstance(n, str)]
        else:
            stepping = [ports[n].advance for n in m.units if isinstance(n, str)]
            reading = []
        # an FMU without connected inputs has nothing to refresh: its outputs stand
        refreshing = [ports[n].refresh for n in m.system.feedthrough_order if ports[n].inputs]
        outputs, limit, state, observers = (
            self._outputs,
            m._smallest_limit,
            self.state,
            self.observers,
        )
        chunk = np.empty((self.CHUNK, len(state))) if self.keys else None
        captures, every, checked = self.captures, m._record_every, self.n_outputs > 0
        report_every = max(1, n_steps // 1000) if progress else n_steps + 1
        done = 0  # steps recorded
        try:
            for k in range(1, n_steps + 1):
                t = t0 + (k - 1) * h
                for step in stepping:
                    step(t, h)
                for read in reading:
                    read()
                for refresh in refreshing:
                    refresh()
                m.steps, m.time = k, t0 + k * h
                if checked and not sum(map(abs, outputs)) <= limit:  # False for NaN
                    self._search()
                if m.stopped_by is not None:
                    n_steps = k
                    recorder.end_at(k)  # this step is the last row
                if chunk is not None:
                    for observe in observers:
                        observe()
                    chunk[k - 1 - done] = state
                    if captures and (k % every == 0 or k == n_steps):  # a row's exact values
                        for kept, values, position in captures:
                            kept.append(values[position])
                    if k - done == self.CHUNK or k == n_steps:
                        self._flush(recorder, done + 1, chunk[: k - done])
                        done = k
                if progress and (k % report_every == 0 or k == n_steps):
                    progress(k, n_steps)
                if m.stopped_by is not None:
                    break
        finally:
            for port in ports.values():
                port.plan.hold(port.inputs, port.values)
        for name in ports:  # master.values as the block protocol leaves them
            m._read(name)
        if m._exact_columns:
            self._exact_rows(recorder)
        return n_steps

    def _exact_rows(self, recorder: Recorder) -> None:
        """The exact recorded values of this run by column (:meth:`Master._put_exact`)."""
        m, rows = self.master, recorder.rows[0]
        columns = []
        for kept, col in zip(self.kept, m._exact_columns):
            if kept:  # kept at each row
                columns.append(kept)
            elif col in self.constants:  # an unconnected input
                columns.append([m._exact_rows[0][len(columns)]] * len(rows))
            else:  # an integer exact in float64 (up to 32 bits)
                columns.append(rows[:, col].astype(np.int64))
        m._exact_kept = columns

    def _search(self) -> None:
        """The master's own finite check (naming the variable and its limit), on fresh values."""
        for name in self.ports:
            self.master._read(name)
        self.master._check_finite()

    def _flush(self, recorder: Recorder, k_first: int, rows: np.ndarray) -> None:
        samples = rows[:, self.columns]
        for col, factor, offset in self.converted:  # as Master._converted_input
            samples[:, col] = samples[:, col] * factor + offset
        for col, value in self.constants.items():
            samples[:, col] = value
        ts = self.master.t0 + np.arange(k_first, k_first + len(rows)) * self.master.h
        recorder.add_steps(k_first, ts, samples)


def _nothing() -> None:
    """A reader of no variables."""
