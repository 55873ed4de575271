"""Fixed-step co-simulation master: Jacobi or Gauss-Seidel, with recording.

The master interprets the step's :class:`~cosim.plan.Plan` (:mod:`cosim.plan`, where
the exchange is written); the FMU loop (:class:`_FMULoop`) follows the same plan over
FMU handles.  Each macro step, blocks advance from t to t + h with their inputs held:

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
implicitly at the end of the step.  With ``input_order`` 1 or 2, the blocks that declare
input derivatives take their inputs as polynomials over the step (:mod:`cosim.plan`).
See docs/coupling.md.  A non-finite value or one
beyond ``divergence_limit`` stops the run with a :class:`~cosim.errors.SimulationError`
naming the variable and time.
"""

from __future__ import annotations

import ctypes
import math
import time as wallclock
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
import pandas as pd

from .block import Capability, Value, optional_method
from .errors import ConfigError, SimulationError, StopRequested
from .plan import ALGORITHMS as ALGORITHMS  # where the commands find them
from .plan import Iterate, Link, Operation, Read, Step, Write, make_plan
from .recording import Recorder
from .system import System, VariableRef

if TYPE_CHECKING:
    from .fmi import SteppingPlan

RecordKey: TypeAlias = tuple[str, str, str]
"""A recorded variable: (component, variable, causality)."""


# the order of a run of operations on one block (or FMU)
_RANK: dict[type, int] = {Write: 0, Step: 1, Read: 2}


class _OnBlock:
    """A run of the plan's operations on one block (a write, a step, a read, in that order,
    any of them), made as one call of :meth:`Master._on_block` with what it needs looked up
    once: for its write, its connected inputs as (input, source) and the converted ones as
    (input, link), or that they are polynomial (:meth:`Master._polynomial`), and the last
    inputs written; whether it steps; the keys of the outputs it reads in :attr:`Master.values`."""

    __slots__ = (
        "name",
        "block",
        "rank",
        "sources",
        "conversions",
        "polynomial",
        "written",
        "step",
        "keys",
    )

    def __init__(self, name: str, block: Any) -> None:
        self.name, self.block, self.rank = name, block, -1
        self.sources: list[tuple[str, VariableRef]] | None = None  # None: no write
        self.conversions: list[tuple[str, Link]] = []
        self.polynomial = False
        self.written: dict[str, Value] = {}
        self.step = False
        self.keys: dict[str, VariableRef] | None = None


class _GroupCalls:
    """An iterated group's operations as calls (:meth:`Master._calls`): its ``start``, and
    each iteration's ``advance`` and ``refresh``; and the writes of its ``advance`` by member,
    whose inputs :meth:`Master._step_group` compares with the sources' new outputs."""

    def __init__(self, master: Master, group: Iterate) -> None:
        self.group, self.start = group, master._calls(group.start)
        advance = master._calls(group.advance)
        self.iteration = advance + master._calls(group.refresh)
        self.written = {
            call.name: call
            for _, call in advance
            if isinstance(call, _OnBlock) and call.sources is not None
        }


class Master:
    """Steps a :class:`System` with a fixed macro step ``h`` [s], following its
    :class:`~cosim.plan.Plan` (:attr:`plan`).

    What other engines of the same system read (the FMU loop, the compiled engine):
    :attr:`values` (every output's latest value, by (component, variable)), :attr:`exact`
    (the outputs not held as float64, by kind), :meth:`read` and :meth:`check_finite`,
    :attr:`active` (the block an error names), :attr:`stopped_by`, :attr:`steps` and
    :attr:`time`, and while recording :attr:`record_every`, :attr:`exact_columns`,
    :attr:`exact_rows` and :attr:`exact_kept` (the recorded values kept exact)."""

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
        input_order: int = 0,
    ) -> None:
        if not step_s > 0:
            raise ConfigError(f"macro step must be > 0 s, got {step_s}")
        self.system, self.h, self.algorithm = system, float(step_s), algorithm
        self.divergence_limit = divergence_limit
        self.plan = make_plan(
            system,
            algorithm,
            iterate,
            tolerance,
            max_iterations,
            divergence_limit,
            limits,
            input_order,
        )
        self.limits = self.plan.limits
        self._smallest_limit = self.plan.smallest_limit
        self.values: dict[VariableRef, Value] = {}
        self.time = self.t0 = 0.0
        self.steps = 0
        # per component: its connected inputs as (input, source), and the converted ones
        # as (input, link): a plain copy is a dict lookup, a conversion its link's
        self._inputs_of = {
            n: [(link.input[1], link.source) for link in links]
            for n, links in self.plan.links.items()
        }
        self._conversions = {
            n: [(link.input[1], link) for link in links if link.converts]
            for n, links in self.plan.links.items()
        }
        self._keys = {
            n: {v: (n, v) for v in comp.names("output")} for n, comp in system.components.items()
        }
        self.tolerance, self.max_iterations = self.plan.tolerance, self.plan.max_iterations
        self.units = list(self.plan.units)
        # the step's operations as calls (:meth:`_calls`): the dispatch on the operation's
        # type done once, not at every step
        self._step_calls = self._calls(self.plan.step + self.plan.refresh)
        # per source of a polynomial input: its values at t, t - h, t - 2h (cosim.plan)
        self.history: dict[VariableRef, list[Value]] = {}
        self.iterations = 0
        self.active = "the master"
        self.stopped_by: StopRequested | None = None  # a block that ended the run early
        # values not held as float64 (an FMU's exact integers, strings, bytes): never in the
        # finite check, recorded as they are (bytes as hex): the recorded ones' positions
        # among the recorded keys, their values at each row and at the latest step
        self.exact_columns: list[int] = []
        self.exact_rows: list[list[object]] = []
        self._exact_latest: list[object] | None = None
        self._exact_samples = 0
        self.exact_kept: list[Any] | None = None  # or the exact recorded values by column
        self._observed: dict[str, list[str]] = {}  # recorded variables read from blocks
        self._copies: list[VariableRef | None] = []  # per recorded key (:meth:`_copied_refs`)
        self.record_every = 1
        self.exact = {
            (n, v): kind for n, comp in system.components.items() for v, kind in comp.exact.items()
        }

    # -- the plan's operations over the blocks ------------------------------------
    def _perform(self, operations: Sequence[Operation], t: float, h: float) -> None:
        """Do the plan's ``operations`` on the blocks, for the step from ``t``."""
        for call, arg in self._calls(operations):
            call(self, arg, t, h)

    def _calls(self, operations: Sequence[Operation]) -> list[tuple[Callable[..., None], Any]]:
        """The plan's ``operations`` as calls ``(function, argument)``, each made as
        ``function(master, argument, t, h)``: each run of a write, a step and a read of one
        block (in that order, any of them) one call of :meth:`_on_block`, an iterated group
        one of :meth:`_step_group`.  The class's functions, not bound methods, which would
        keep the master (and its blocks) in a cycle."""
        cls = type(self)
        calls: list[tuple[Callable[..., None], Any]] = []
        for op in operations:
            if isinstance(op, Iterate):
                calls.append((cls._step_group, _GroupCalls(self, op)))
                continue
            last = calls[-1][1] if calls else None
            if not (
                isinstance(last, _OnBlock)
                and last.name == op.component
                and _RANK[type(op)] > last.rank
            ):
                last = _OnBlock(op.component, self.system.components[op.component])
                calls.append((cls._on_block, last))
            last.rank = _RANK[type(op)]
            if isinstance(op, Write):
                last.sources, last.polynomial = self._inputs_of[op.component], op.polynomial
                last.conversions = self._conversions[op.component]
            elif isinstance(op, Step):
                last.step = True
            else:
                last.keys = self._keys[op.component]
        return calls

    def _on_block(self, call: _OnBlock, t: float, h: float) -> None:
        """A run of operations on one block (:class:`_OnBlock`), for the step from ``t``."""
        name, block = call.name, call.block
        self.active = name  # named if a conversion overflows or the block's NumPy raises
        if (sources := call.sources) is not None:
            if call.polynomial:
                inputs = self._polynomial(name)
            else:  # from the sources' latest values, in the input's units
                inputs, latest = {}, self.values
                for var, src in sources:
                    inputs[var] = latest[src]
                for var, link in call.conversions:
                    inputs[var] = link.convert(inputs[var])
            block.set_inputs(inputs)
            call.written = inputs
        if call.step:
            try:
                block.do_step(t, h)
            except StopRequested as request:  # the others finish this step; the run ends after
                self.stopped_by = self.stopped_by or request
        if (keys := call.keys) is not None:
            values = self.values
            for var, value in block.get_outputs().items():  # a loop: no comprehension's call
                values[keys[var]] = value

    def _polynomial(self, name: str) -> dict[str, Value]:
        """The step's inputs of a block with polynomial inputs (:attr:`Plan.polynomial`)."""
        inputs = {}
        for link in self.plan.polynomial[name]:
            value = self.values[link.source]
            inputs[link.input[1]] = (
                link.combine((value, *self.history[link.source]), self.steps, self.h)
                if link.weights
                else link.convert(value)
            )
        return inputs

    def _start_history(self) -> None:
        """The polynomial inputs' sources have no past yet: every slot their present value."""
        self.history = {ref: [self.values[ref]] * 3 for ref in self.plan.history}

    def _shift_history(self) -> None:
        """A step on: each source's values at t, t - h, t - 2h."""
        for ref, slots in self.history.items():
            slots[2], slots[1], slots[0] = slots[1], slots[0], self.values[ref]

    def read(self, name: str) -> None:
        """Get ``name``'s outputs into :attr:`values`."""
        self.active = name  # named if a block's NumPy raises a floating-point error
        keys, values = self._keys[name], self.values
        for var, value in self.system.components[name].get_outputs().items():
            values[keys[var]] = value

    def _refresh_feedthrough(self) -> None:
        self._perform(self.plan.refresh, self.time, self.h)

    def _step_group(self, calls: _GroupCalls, t: float, h: float) -> None:
        """Repeat the group's step with rollback until its coupling is consistent."""
        comps, group = self.system.components, calls.group
        for call, arg in calls.start:
            call(self, arg, t, h)
        saved = {n: comps[n].get_state() for n in group.members}
        for k in range(1, self.max_iterations + 1):
            for call, arg in calls.iteration:
                call(self, arg, t, h)
            used = calls.written  # the inputs each member stepped with
            if all(
                self._agrees(link, used[link.input[0]].written[link.input[1]])
                for link in group.links
            ):
                self.iterations += k
                return
            for n in group.members:
                comps[n].set_state(saved[n])
        raise SimulationError(
            f"iterate group {list(group.members)} did not converge in {self.max_iterations} "
            f"iterations at t = {t:.6g} s"
        )

    def _agrees(self, link: Link, used: Value) -> bool:
        self.active = link.input[0]  # named if the conversion overflows
        return self.plan.converged(used, link.convert(self.values[link.source]))

    def check_finite(self) -> None:
        """Every float output within its limit (:attr:`Plan.limits`), else a
        SimulationError naming the first one that is not and the time."""
        # one cheap sum bounds every magnitude and catches NaN and inf; only when it
        # exceeds the smallest limit are the values searched (the sum may, while no value does)
        values = (
            [v for k, v in self.values.items() if k not in self.exact]
            if self.exact
            else self.values.values()
        )
        try:  # np.float64 is a float: its magnitude and the sum in C, ~2x faster than abs()
            total = sum(map(float.__abs__, values))  # type: ignore[arg-type]  # a Value
        except TypeError:  # an array (a batch) or an int
            total = sum(map(abs, values))  # type: ignore[arg-type]  # abs of a Value
            if self.system.batch_shape:
                total = np.max(total)
        if total <= self._smallest_limit:  # False for NaN
            return
        for key, value in self.values.items():
            if key in self.exact:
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
                self.read(name)
        self._refresh_feedthrough()
        self._perform([Write(name) for name in order], self.time, self.h)
        self._start_history()
        self.check_finite()

    def resume(self) -> None:
        """Start a new run where the last one ended: the blocks keep their state (nothing is
        initialised), the outputs are made consistent again as after :meth:`restore`."""
        self.t0 = self.time
        self.steps = 0
        self.stopped_by = None
        self.restore({})
        self.check_finite()

    def restore(self, states: Mapping[str, Any]) -> None:
        """Set the named components' snapshots (from another run) and make the
        outputs consistent again; inputs this system leaves unconnected go back to
        their constants or start values (a parked node no longer sees the last vehicle speed)."""
        for name, snapshot in states.items():
            comp = self.system.components[name]
            comp.set_state(snapshot)
            comp.set_inputs(
                {
                    v: np.asarray(comp.constant_inputs.get(v, comp.variable(v).start), dtype=float)
                    for v in comp.names("input")
                    if (name, v) not in self.system.source_of
                }
            )
        for name in self.system.stepping_order:
            self.read(name)
        self._refresh_feedthrough()
        self._perform([Write(name) for name in self.system.stepping_order], self.time, self.h)
        self._start_history()

    def step(self) -> None:
        """One macro step from :attr:`time`: the plan's operations, then the checks."""
        t, h = self.time, self.h
        if self.history:
            self._shift_history()
        # the refresh too: an error in it is "in the step from t"
        for call, arg in self._step_calls:  # _perform inline: ~10 % of a step
            call(self, arg, t, h)
        self.steps += 1
        self.time = self.t0 + self.steps * h  # no round-off drift from summing h
        self.check_finite()

    def run(
        self,
        duration_s: float,
        record: Sequence[str] = (),
        record_every: int = 1,
        on_start: Callable[[Master], object] | None = None,
        t0: float = 0.0,
        states: Mapping[str, Any] | None = None,
        progress: Callable[[int, int], object] | None = None,
        resume: bool = False,
    ) -> pd.DataFrame | list[pd.DataFrame]:
        """Initialise at ``t0``, step ``duration_s`` and return the recorded variables
        (``'component.variable'``, outputs or inputs) as a DataFrame indexed by time [s]
        (a batched system: a list of them, one per variant, in flattened batch order),
        a row every ``record_every`` steps and at the end; ``self.recordings`` holds
        their envelopes and full-rate statistics too (:mod:`cosim.recording`).
        ``states`` (``{name: get_state() snapshot}``) continues those components
        from an earlier run; ``resume`` continues this master's own last run from where it
        ended, without initialising anything (``t0`` and ``states`` are then not used: an FMU
        keeps its instance, whose snapshots a new instance could not take);
        ``on_start(master)`` is called once the system is initialised;
        ``progress(steps_done, n_steps)`` about a thousand times over the run.
        A block that asks to stop (:class:`~cosim.errors.StopRequested`, e.g. an FMU's
        terminate request) ends the run after that step, which is recorded; ``self.stopped_by``
        then says who and when."""
        keys = [self._record_key(r) for r in record]
        self._observed = self._observed_by_block(keys)
        self._copies = self._copied_refs(keys)
        self.record_every = max(1, int(record_every))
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
                if resume:
                    self.resume()
                else:
                    self.initialize(t0)
                    if states:
                        self.restore(states)
                self.check_blocks(self.t0 + duration_s)
                self.prepare()
                if on_start:
                    on_start(self)
                recorder = Recorder(
                    record, n_steps, max(1, int(record_every)), self.n_variants, self.h
                )
                self.exact_columns = [i for i, (c, v, _) in enumerate(keys) if (c, v) in self.exact]
                self.exact_rows, self._exact_latest, self._exact_samples = [], None, 0
                self.exact_kept = None
                recorder.start(self.time, self._samples(keys))
                start = wallclock.perf_counter()
                self._run_steps(n_steps, keys, recorder, progress)
                self.wall_time_s = wallclock.perf_counter() - start
            except (FloatingPointError, ZeroDivisionError) as exc:
                raise SimulationError(
                    f"{self.active}: {type(exc).__name__} ({exc}) in the step from "
                    f"t = {self.time:.6g} s"
                ) from None
        self.recordings = recorder.recordings()
        self._put_exact(keys, self.recordings[0].series)
        self.exact_rows = []
        series = [r.series for r in self.recordings]
        return series if self.system.batch_shape else series[0]

    def check_blocks(self, t_end: float) -> None:
        """Before stepping, ask the blocks that have limits: a horizon (a replayed profile
        must reach ``t_end``), a step (a sampled controller needs whole periods per step)."""
        for comp in self.system.components.values():
            if check_horizon := optional_method(comp, Capability.CHECK_HORIZON):
                check_horizon(t_end)
            if check_step := optional_method(comp, Capability.CHECK_STEP):
                check_step(self.h)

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
        block asks to stop).  Unbatched, the samples are recorded a block of steps at a time
        (:meth:`Recorder.add_steps`: a compiled call per step cost more than the step)."""
        report_every = max(1, n_steps // 1000) if progress else n_steps + 1
        chunked = bool(keys) and not self.system.batch_shape
        samples = np.empty((_FMULoop.CHUNK if chunked else 0, len(keys)))
        times = np.empty(len(samples))
        done = 0  # steps recorded
        for k in range(1, n_steps + 1):
            self.step()
            if self.stopped_by is not None:
                n_steps = k
                recorder.end_at(k)  # this step is the last row
            if chunked:
                samples[k - 1 - done], times[k - 1 - done] = self._sample_values(keys), self.time
                if k - done == len(samples) or k == n_steps:
                    recorder.add_steps(done + 1, times[: k - done], samples[: k - done])
                    done = k
            elif keys:
                recorder.add(k, self.time, self._samples(keys))
            if progress and (k % report_every == 0 or k == n_steps):
                progress(k, n_steps)
            if self.stopped_by is not None:
                break
        return n_steps

    def _record_key(self, ref: str) -> RecordKey:
        comp, _, var = ref.partition(".")
        block = self.system.components.get(comp)
        if block is not None and var in block.observables:  # an FMU's local, read from it
            return comp, var, "observed"
        kind = self.system.variable(comp, var).causality
        if kind == "parameter":
            raise ConfigError(f"cannot record parameter {ref}")
        return comp, var, kind

    def _keep_exact(self, values: list[Any]) -> None:
        """Keep the exact recorded values of this sample (the k-th: a row's if k is a
        multiple of the interval, else maybe the last step's); NaN in place of text."""
        exact = [values[i] for i in self.exact_columns]
        if self._exact_samples % self.record_every == 0:
            self.exact_rows.append(exact)
            self._exact_latest = None
        else:
            self._exact_latest = exact
        self._exact_samples += 1
        for i in self.exact_columns:
            if isinstance(values[i], (str, bytes)):
                values[i] = np.nan

    def _put_exact(self, keys: Sequence[RecordKey], series: pd.DataFrame) -> None:
        """Replace the float64 copies of the exact columns by their values (one per row)."""
        rows = self.exact_rows + ([self._exact_latest] if self._exact_latest is not None else [])
        columns = self.exact_kept  # the FMU loop's, one per column
        if columns is None:
            columns = [[row[j] for row in rows] for j in range(len(self.exact_columns))]
        for j, i in enumerate(self.exact_columns):
            c, v, _ = keys[i]
            kind = self.exact[(c, v)]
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

    def _copied_refs(self, keys: Sequence[RecordKey]) -> list[VariableRef | None]:
        """Per recorded key, the entry of :attr:`values` it records as it is (an output's own,
        a connected input's source when its link does not convert), else None."""
        refs: list[VariableRef | None] = []
        for c, v, kind in keys:
            connected = kind == "input" and (c, v) in self.system.source_of
            link = self.plan.link_into[(c, v)] if connected else None
            if kind == "output":
                refs.append((c, v))
            elif link is not None and not link.converts:
                refs.append(link.source)
            else:
                refs.append(None)
        return refs

    def _converted_input(self, c: str, v: str) -> Value:
        """A connected input's value now, from its source, in the input's own unit."""
        link = self.plan.link_into[(c, v)]
        return link.convert(self.values[link.source])

    def _samples(self, keys: Sequence[RecordKey]) -> np.ndarray:
        """The recorded values now, one row per variant: ``(n_variants, len(keys))``."""
        values = self._sample_values(keys)
        if not self.system.batch_shape:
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

    def _sample_values(self, keys: Sequence[RecordKey]) -> list[Any]:
        """The recorded values now, by key (unbatched: the exact ones kept, text as NaN)."""
        # a connected input is sampled from its source: the value it takes at this
        # time, not the one held over the previous step
        comps, source_of, latest = self.system.components, self.system.source_of, self.values
        observed = self._observe() if self._observed else {}
        values = [
            latest[ref]
            if ref is not None
            else observed[(c, v)]
            if kind == "observed"
            else self._converted_input(c, v)
            if (c, v) in source_of
            else comps[c].inputs[v]
            for ref, (c, v, kind) in zip(self._copies, keys)
        ]
        if self.exact_columns and not self.system.batch_shape:
            self._keep_exact(values)
        return values


class _FMUPort:
    """One FMU of an :class:`_FMULoop`: the plan's operations on it as direct FMI calls.
    :meth:`call` gives the call ``(t, h)`` of a run of them: its connected inputs written
    from the loop's array (``links``: input index, source index, factor, offset), its step,
    its outputs read into the array, or several of these in that order."""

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
        self._write = self._writer()

    def call(self, kinds: tuple[type, ...]) -> Callable[[float, float], None] | None:
        """The call of a run of operations on this FMU (:class:`~cosim.plan.Write`,
        :class:`~cosim.plan.Step`, :class:`~cosim.plan.Read`, in that order); None when it
        does nothing: a write without connected inputs, or a refresh (write, read) of an
        FMU without them, whose outputs stand since they were read after its step."""
        do_step, read, master, write = self.plan.do_step, self.read, self.master, self._write
        if write is None:
            if kinds in ((Write,), (Write, Read)):  # a refresh: its outputs stand
                return None
            kinds = tuple(k for k in kinds if k is not Write)
        # closures, not methods: a step of a lone FMU is a few hundred nanoseconds of Python

        def step(t: float, h: float) -> None:
            try:
                do_step(t, h)
            except StopRequested as request:  # the others finish this step; the run ends after
                master.stopped_by = master.stopped_by or request

        def write_step(t: float, h: float) -> None:
            write()  # type: ignore[misc]  # not None here
            step(t, h)

        def advance(t: float, h: float) -> None:
            write_step(t, h)
            read()

        def advance_alone(t: float, h: float) -> None:  # no input
            step(t, h)
            read()

        def write_read(t: float, h: float) -> None:
            write()  # type: ignore[misc]
            read()

        calls: dict[tuple[type, ...], Callable[[float, float], None]] = {
            (Write, Step, Read): advance,
            (Step, Read): advance_alone,
            (Write, Step): write_step,
            (Write, Read): write_read,
            (Write,): lambda t, h: write(),  # type: ignore[misc]
            (Step,): step,
            (Read,): lambda t, h: read(),
        }
        if kinds not in calls:
            raise AssertionError(f"{self.name}: no FMU call for the operations {kinds}")
        return calls[kinds]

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
                    master.active = name  # as NumPy's overflow in Master._on_block
                    raise FloatingPointError("overflow encountered in multiply")
            put()

        return write


class _FMULoop:
    """:meth:`Master.step` for a system of FMUs alone, through their direct FMI calls
    (:class:`cosim.fmi.stepping.SteppingPlan`) set up once per run: every FMU's outputs that float64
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
        from .fmi import FMUBlock, SteppingPlan

        system = master.system
        comps = system.components
        if (
            system.batch_shape
            or type(master).step is not Master.step
            or master.plan.groups
            or master.plan.polynomial  # no FMU declares input derivatives (cosim.plan)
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
        order = [ref for ref in refs if ref not in m.exact]
        self.n_outputs = len(order)  # checked
        order += [ref for ref in refs if ref in m.exact]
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
            plan_links = m.plan.links[name]
            links = [
                (i, self.index[link.source], link.factor, link.offset)
                for i, link in enumerate(plan_links)
            ]
            inputs = [link.input[1] for link in plan_links]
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
            link = m.plan.link_into.get((c, v)) if kind == "input" else None
            if link is not None and link.converts:
                self.converted.append((col, link.factor, link.offset))
        # the exact recorded columns (Master._keep_exact): a 64-bit integer's or a text's
        # value kept at each row, an integer of up to 32 bits from its float64 row after the
        # run, an unconnected input's constant
        self.kept: list[list[Any]] = []  # per exact column kept at each row: its values
        self.captures: list[tuple[list[Any], list[Any], int]] = []  # (kept, values, position)
        for slot, col in enumerate(m.exact_columns):
            c, v, _ = self.keys[col]
            kept = [m.exact_rows[0][slot]] if (c, v) in self.latest else []
            self.kept.append(kept)
            if (c, v) in self.latest:
                self.captures.append((kept, *self.latest[(c, v)]))

    def _calls(self, operations: Sequence[Operation]) -> list[Callable[[float, float], None]]:
        """The plan's operations as calls of the FMUs: each run of operations on one FMU
        as one call (:meth:`_FMUPort.call`)."""
        if any(isinstance(op, Iterate) for op in operations):
            raise AssertionError("the FMU loop steps no iterated group")  # build() said None
        runs: list[tuple[str, list[type]]] = []  # (FMU, kinds): write, step, read in order
        for op in operations:
            kind, name = type(op), op.component  # type: ignore[union-attr]  # no Iterate
            last = runs[-1] if runs else None
            if last is None or last[0] != name or _RANK[kind] <= _RANK[last[1][-1]]:
                runs.append((name, [kind]))
            else:
                last[1].append(kind)
        calls = [self.ports[name].call(tuple(kinds)) for name, kinds in runs]
        return [call for call in calls if call is not None]

    def run(
        self,
        n_steps: int,
        recorder: Recorder,
        progress: Callable[[int, int], object] | None,
    ) -> int:
        """Step ``n_steps`` (fewer when a block asks to stop); the steps done."""
        m, h, t0, ports = self.master, self.master.h, self.master.t0, self.ports
        calls = self._calls(m.plan.step + m.plan.refresh)
        outputs, limit, state, observers = (
            self._outputs,
            m.plan.smallest_limit,
            self.state,
            self.observers,
        )
        chunk = np.empty((self.CHUNK, len(state))) if self.keys else None
        captures, every, checked = self.captures, m.record_every, self.n_outputs > 0
        report_every = max(1, n_steps // 1000) if progress else n_steps + 1
        done = 0  # steps recorded
        try:
            for k in range(1, n_steps + 1):
                t = t0 + (k - 1) * h
                for call in calls:
                    call(t, h)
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
            m.read(name)
        if m.exact_columns:
            self._exact_columns_of_run(recorder)
        return n_steps

    def _exact_columns_of_run(self, recorder: Recorder) -> None:
        """The exact recorded values of this run by column (:meth:`Master._put_exact`)."""
        m, rows = self.master, recorder.rows[0]
        columns = []
        for kept, col in zip(self.kept, m.exact_columns):
            if kept:  # kept at each row
                columns.append(kept)
            elif col in self.constants:  # an unconnected input
                columns.append([m.exact_rows[0][len(columns)]] * len(rows))
            else:  # an integer exact in float64 (up to 32 bits)
                columns.append(rows[:, col].astype(np.int64))
        m.exact_kept = columns

    def _search(self) -> None:
        """The master's own finite check (naming the variable and its limit), on fresh values."""
        for name in self.ports:
            self.master.read(name)
        self.master.check_finite()

    def _flush(self, recorder: Recorder, k_first: int, rows: np.ndarray) -> None:
        # C order whatever the columns (indexing gives F order for some): one compiled
        # specialization of the recorder serves every system, none is loaded on a first run
        samples = rows.take(self.columns, axis=1)
        for col, factor, offset in self.converted:  # as Master._converted_input
            samples[:, col] = samples[:, col] * factor + offset
        for col, value in self.constants.items():
            samples[:, col] = value
        ts = self.master.t0 + np.arange(k_first, k_first + len(rows)) * self.master.h
        recorder.add_steps(k_first, ts, samples)


def _nothing() -> None:
    """A reader of no variables."""
