"""The compiled engine: a system of kernel blocks stepped by one generated numba loop.

:func:`compiled_master` turns a :class:`~cosim.system.System` whose components
are all :class:`~cosim.kernel.KernelBlock` s into a :class:`CompiledMaster`.
Its loop is emitted from the same :class:`~cosim.plan.Plan` that the
:class:`~cosim.master.Master` interprets — the stepping order, Jacobi or
Gauss-Seidel, the direct-feedthrough refresh after each step, iterate groups
stepped with rollback until their coupling agrees to the tolerance, the units'
conversions on connections, the finite / divergence check of every output after
every step — but as straight-line code: every block's ``p``, ``x``, ``u`` and
``y`` live at fixed offsets of four flat float64 arrays, a connection is an
index copy ``U[i] = Y[j]`` (``Y[j] * factor + offset`` between units), and each
block is a call of its kernel (a staged kernel's stage, :class:`~cosim.kernel.Staged`, only
after its inputs changed: a block's outputs are not evaluated again either while its
state and inputs kept their values).  Initialisation,
restoring states and the ledger stay in Python (the Master's own code): the
loop takes over the arrays once the system is initialised and hands them back
at the end, so the blocks, ``master.values`` and snapshots are as after a
Python run.

The loop's source is generated per system structure and written to the cache
folder (:mod:`cosim.cache`), keyed by its own text and the source of every
kernel module, so a new process loads it compiled from numba's disk cache.
A batch runs its variants in parallel (``numba.prange``), each variant's loop
sequential in time.
"""

from __future__ import annotations

import sys

import numpy as np

from . import cache
from .block import Capability
from .errors import SimulationError
from .master import Master
from .plan import Iterate, Plan, Read, Step, Write
from .recording import RECORD_STEP, Recorder

STATUS_NOT_FINITE, STATUS_NO_CONVERGENCE = 1, 2  # a variant's status[0]; 0: it ran through
CHUNK_STEPS = (
    200_000  # steps per call of the loop (~0.1 s): Ctrl-C and progress reports between calls;
)
# a call costs ~20 us of argument checks, so calls are few


def unsupported_components(system) -> list[str]:
    """Names of the components that have no kernel (an FMU, a user's Python block)."""
    return [n for n, c in system.components.items() if Capability.KERNEL not in c.capabilities]


class CompiledMaster(Master):
    """A :class:`Master` whose stepping runs in the system's compiled loop."""

    def __init__(self, system, step_s, algorithm="gauss-seidel", **options):
        super().__init__(system, step_s, algorithm, **options)
        missing = unsupported_components(system)
        if missing:
            raise ValueError(f"no kernel for {', '.join(missing)}: use the Python Master")
        self.layout = Layout(system)
        self._loop = None

    def loop(self):
        """The compiled loop module (generated and compiled on first use, then cached)."""
        if self._loop is None:
            self._loop = load_loop(self.layout, self.plan)
        return self._loop

    def prepare(self):
        """Generate or load the loop, and compile it (or load it from numba's cache) with a
        call of zero steps, so that a run's wall time is the stepping alone.  Once per loop
        and process: then it is compiled, and the call would only cost a run's fixed time."""
        called = (self.loop().__name__, bool(self.system.batch_shape))
        if called in _CALLED:
            return
        self._call(
            self.layout.pack(self),
            0,
            0,
            0,
            [],
            Recorder([], 0, 1, self.n_variants, self.h),
            np.zeros((self.n_variants, 4)),
        )
        _CALLED.add(called)

    def _call(self, arrays, k0, k1, n_steps, keys, recorder, status):
        module = self.loop()
        limits = np.array([self.limits[key] for key in self.layout.outputs])
        sample = (self.layout.sample_index(keys), self.layout.sample_conversion(keys, self.plan))
        head = (*arrays, self.t0, self.h, k0, k1, n_steps, limits, self.tolerance)
        head = (*head, self.max_iterations, *sample, recorder.every)
        tail = (recorder.rows, recorder.low, recorder.high, recorder.times, recorder.row)
        tail = (*tail, recorder.stats, status)
        try:
            if self.system.batch_shape:
                module.run_batch(*head, *tail)
            else:  # the one variant's rows: a wrapper's compile would cost ~1.5 s CPU cold
                recorder.row[0] = module.step_range(*head, *(a[0] for a in tail))
        except ZeroDivisionError:  # numba's Python error model: a kernel divided by zero
            raise SimulationError(
                f"a component's kernel divided by zero between t = {self.t0 + k0 * self.h:.6g} s "
                f"and {self.t0 + k1 * self.h:.6g} s (--engine python names it)"
            ) from None

    def _run_steps(self, n_steps, keys, recorder, progress):
        arrays = self.layout.pack(self)
        status = np.zeros((self.n_variants, 4))
        for k0 in range(0, n_steps, CHUNK_STEPS):
            k1 = min(n_steps, k0 + CHUNK_STEPS)
            self._call(arrays, k0, k1, n_steps, keys, recorder, status)
            if status[:, 0].any():
                self._finish(arrays, status, k1)
                self._raise(status)
            if progress:
                progress(k1, n_steps)
        self._finish(arrays, status, n_steps)

    def _finish(self, arrays, status, steps_done):
        failed = status[:, 0] != 0
        steps = int(status[failed, 1].min()) if failed.any() else steps_done
        self.steps = steps
        self.time = self.t0 + steps * self.h
        self.iterations += int(status[:, 3].sum())
        self.layout.unpack(self, arrays)

    def _raise(self, status):
        failed = np.flatnonzero(status[:, 0])
        v = failed[np.argmin(status[failed, 1])]
        code, step, index = int(status[v, 0]), int(status[v, 1]), int(status[v, 2])
        t = self.t0 + step * self.h
        if code == STATUS_NO_CONVERGENCE:
            group = self.units[index]
            raise SimulationError(
                f"iterate group {list(group)} did not converge in {self.max_iterations} "
                f"iterations at t = {self.t0 + (step - 1) * self.h:.6g} s"
            )
        self.check_finite()  # names the variable, from the values handed back
        raise AssertionError(
            f"the compiled loop stopped at t = {t:.6g} s on a value the master accepts"
        )


class Layout:
    """Offsets of every block's p, x, u, y in the flat arrays P, X, U, Y."""

    def __init__(self, system):
        self.system = system
        self.names = list(system.components)
        self.outputs = [(n, v) for n in self.names for v in system.components[n].names("output")]
        self.inputs = [(n, v) for n in self.names for v in system.components[n].names("input")]
        self.y_index = {key: i for i, key in enumerate(self.outputs)}
        self.u_index = {key: i for i, key in enumerate(self.inputs)}
        self.y_range = self._ranges(lambda c: len(c.names("output")))
        self.u_range = self._ranges(lambda c: len(c.names("input")))

    def _ranges(self, size):
        ranges, offset = {}, 0
        for n in self.names:
            k = size(self.system.components[n])
            ranges[n], offset = (offset, offset + k), offset + k
        return ranges

    def key(self) -> tuple:
        """What :func:`generate` reads of the blocks beyond the plan's structure: per
        component its kernel and the lengths of its p and x."""
        comps = self.system.components
        return tuple(
            (*comps[n].kernel_for(), comps[n].p.shape[-1], comps[n].x.shape[-1]) for n in self.names
        )

    def p_range(self):
        return self._ranges(lambda c: c.p.shape[-1])

    def x_range(self):
        return self._ranges(lambda c: c.x.shape[-1])

    def pack(self, master):
        """P, X, U, Y from the initialised blocks and master.values, H from master.history
        (the polynomial inputs' sources at t, t - h, t - 2h), rows per variant."""
        if not master.system.batch_shape:
            return self._pack_one(master)
        comps, n = self.system.components, master.n_variants
        arrays = []
        for part in (lambda c: c.p, lambda c: c.x, lambda c: c.input_vector()):
            blocks = [
                np.asarray(part(comps[name]), dtype=float).reshape(n, -1) for name in self.names
            ]
            arrays.append(np.ascontiguousarray(np.concatenate(blocks, axis=1)))
        values = [
            np.broadcast_to(
                np.asarray(master.values[key], dtype=float), master.system.batch_shape
            ).reshape(n)
            for key in self.outputs
        ]
        arrays.append(np.ascontiguousarray(np.stack(values, axis=1)))
        history = [
            np.broadcast_to(np.asarray(value, dtype=float), master.system.batch_shape).reshape(n)
            for ref in master.plan.history
            for value in master.history[ref]
        ]
        arrays.append(
            np.ascontiguousarray(np.stack(history, axis=1)) if history else np.zeros((n, 0))
        )
        return arrays

    def _pack_one(self, master):
        """:meth:`pack` of an unbatched system, the same 1-D arrays without the batch's
        reshapes and broadcasts (they were a twentieth of a one-step run)."""
        comps = self.system.components
        arrays = [
            np.concatenate([np.asarray(part(comps[n]), dtype=float).ravel() for n in self.names])
            for part in (lambda c: c.p, lambda c: c.x, lambda c: c.input_vector())
        ]
        arrays.append(np.array([master.values[key] for key in self.outputs], dtype=float))
        history = [value for ref in master.plan.history for value in master.history[ref]]
        arrays.append(np.array(history, dtype=float))
        return arrays

    def unpack(self, master, arrays):
        """Hand the arrays back: block states and inputs, master.values, block times."""
        comps, batch = self.system.components, master.system.batch_shape
        P, X, U, Y, H = (a.reshape(master.n_variants, -1) for a in arrays)
        x_range = self.x_range()
        for name in self.names:
            comp = comps[name]
            a, b = x_range[name]
            comp.state["x"] = X[:, a:b].copy() if batch else X[0, a:b].copy()
            for var in comp.names("input"):
                value = U[:, self.u_index[(name, var)]]
                comp.inputs[var] = value.reshape(batch).copy() if batch else np.float64(value[0])
            comp.time = master.time
        for j, key in enumerate(self.outputs):
            master.values[key] = Y[:, j].reshape(batch).copy() if batch else np.float64(Y[0, j])
        for i, ref in enumerate(master.plan.history):
            master.history[ref] = [
                H[:, 3 * i + s].reshape(batch).copy() if batch else np.float64(H[0, 3 * i + s])
                for s in range(3)
            ]

    def sample_conversion(self, keys, plan) -> np.ndarray:
        """Per recorded key converted to its unit (a connected input whose link converts,
        Master._converted_input): (its position, factor, offset); the others are left as
        they are (-0.0 stays), and the loop does not look at them (a test per key and step
        cost ~15 % of the default chain's step)."""
        links = [plan.link_into.get((c, v)) if kind == "input" else None for c, v, kind in keys]
        return np.array(
            [
                (j, link.factor, link.offset)
                for j, link in enumerate(links)
                if link and link.converts
            ],
            dtype=float,
        ).reshape(-1, 3)

    def sample_index(self, keys) -> np.ndarray:
        """Per recorded key: >= 0 an index into Y, < 0 an index -1 - i into U."""
        source_of = self.system.source_of
        index = []
        for c, v, kind in keys:
            if kind == "output":
                index.append(self.y_index[(c, v)])
            elif (c, v) in source_of:
                index.append(self.y_index[source_of[(c, v)]])
            else:
                index.append(-1 - self.u_index[(c, v)])
        return np.array(index, dtype=np.int64)


_LOADED: dict[str, object] = {}  # per loop source: its module, loaded in this process
_CALLED: set[tuple[str, bool]] = set()  # (loop module, batched) called in this process


def load_loop(layout: Layout, plan: Plan):
    """The compiled loop module of this system structure (from the cache if there).  A plan
    kept per structure (:func:`cosim.plan.make_plan`) keeps its loops per layout key
    (:meth:`Layout.key`): a run of a structure this process has loaded before looks it up
    without generating its source (~0.1 ms of a run's fixed cost)."""
    key = layout.key()
    module = plan.loops.get(key)
    if module is None:
        module = _loaded(layout, plan)
        if len(plan.loops) >= _LOOPS_PER_PLAN:
            plan.loops.clear()
        plan.loops[key] = module
    return module


_LOOPS_PER_PLAN = 16  # layouts (lengths of p and x) per plan


def _loaded(layout: Layout, plan: Plan):
    """The loop module of :func:`generate`'s source (loaded once per source in a process: the
    key's hashing of the package's sources took ~2 ms of a 13 ms run, and the kernels this
    process imported are the ones its numba dispatchers run whatever the files say now)."""
    source, modules = generate(layout, plan)
    if source in _LOADED:
        return _LOADED[source]
    # numba's cache of the loop only checks the loop's own file: the key carries every
    # file a kernel may call into (the kernels' modules and the whole component tree)
    kernel_sources = (
        cache.source_of(
            *(sys.modules[m] for m in sorted(modules)),
            sys.modules[__name__],
            sys.modules["cosim.recording"],
        )
        + cache.package_source()
    )
    module = cache.generated_module("cosim_loop_" + cache.key(source, kernel_sources), source)
    _LOADED[source] = module
    return module


def _kernel_ref(function):
    """(module, name) under which a kernel function can be imported."""
    py = function.py_func
    module = sys.modules[py.__module__]
    if getattr(module, py.__name__, None) is not function:
        raise ValueError(f"kernel {py.__module__}.{py.__qualname__} is not a module-level function")
    return py.__module__, py.__name__


def generate(layout: Layout, plan: Plan) -> tuple[str, set]:
    """Python source of the loop of this system (see the module docstring), emitted from
    its ``plan`` (:mod:`cosim.plan`): each operation as straight-line code."""
    comps = layout.system.components
    p_range, x_range = layout.p_range(), layout.x_range()
    imports, modules = [], set()
    index = {n: b for b, n in enumerate(layout.names)}
    staged = {}  # per block with a staged kernel: the size of its w
    for name, b in index.items():
        kernel = comps[name].kernel_for()
        roles = [("out", kernel.outputs), ("adv", kernel.advance)]
        if kernel.staged is not None:
            staged[b] = kernel.staged.size
            roles = [("stg", kernel.staged.stage), ("out", kernel.staged.outputs)]
            roles.append(("adv", kernel.staged.advance))
        for role, function in roles:
            module, fname = _kernel_ref(function)
            modules.add(module)
            imports.append(f"from {module} import {fname} as k{b}_{role}")

    def views(n):
        b = index[n]
        (pa, pb), (xa, xb), (ua, ub), (ya, yb) = (
            p_range[n],
            x_range[n],
            layout.u_range[n],
            layout.y_range[n],
        )
        return [
            f"p{b} = P[{pa}:{pb}]",
            f"x{b} = X[{xa}:{xb}]",
            f"u{b} = U[{ua}:{ub}]",
            f"y{b} = Y[{ya}:{yb}]",
        ]

    def converted(link):
        """The link's source value in its input's unit, as an expression."""
        return link.expression(f"Y[{layout.y_index[link.source]}]")

    # outputs are a pure function of (p, x, u): a block whose state has not moved and whose
    # inputs kept their values (bit for bit, the sign of zero included) since its last
    # outputs call is not evaluated again (fresh<b>); the values are the ones it would give
    def value_of(link):
        """Lines that set v to the link's value: its source's latest, or a polynomial's
        combination at the history level min(k, levels - 1) (cosim.plan.Link)."""
        if not link.weights:
            return [f"v = {converted(link)}"]
        i = 3 * plan.history.index(link.source)
        slots = (f"Y[{layout.y_index[link.source]}]", f"H[{i}]", f"H[{i + 1}]", f"H[{i + 2}]")
        levels = len(link.weights)
        lines = []
        for level in range(levels - 1, 0, -1):
            lines.append(f"{'if' if level == levels - 1 else 'elif'} k >= {level}:")
            lines.append(f"    v = {link.combination_source(level, slots)}")
        value = f"v = {link.combination_source(0, slots)}"
        return lines + (["else:", "    " + value] if levels > 1 else [value])

    def changed(b):
        """What a change of block b's inputs invalidates: its outputs, and its stage."""
        return [f"fresh{b} = False", *([f"staged{b} = False"] if b in staged else [])]

    def copy_input(link):
        u = layout.u_index[link.input]
        return [
            *value_of(link),
            f"if v != U[{u}] or "
            f"(v == 0.0 and math.copysign(1.0, v) != math.copysign(1.0, U[{u}])):",
            f"    U[{u}] = v",
            *("    " + line for line in changed(index[link.input[0]])),
        ]

    constants: dict[tuple, int] = {}  # (sources, inputs) of a copy loop: its number

    def write(op):
        """The links' copies; the plain ones (the source's latest value, unconverted) of a
        write as one loop over constant index tuples: straight-line copies were half of the
        loop's compile (~1 s CPU cold for the WLTC chain), for the same per-step time."""
        links = plan.links_of(op)
        plain = [link for link in links if not link.weights and link.expression("s") == "s"]
        if len(plain) < 2:
            return [line for link in links for line in copy_input(link)]
        lines = [line for link in links if link not in plain for line in copy_input(link)]
        key = (
            tuple(layout.y_index[link.source] for link in plain),
            tuple(layout.u_index[link.input] for link in plain),
        )
        c = constants.setdefault(key, len(constants))
        return [
            f"for j in range({len(plain)}):",
            f"    v = Y[SOURCES{c}[j]]",
            f"    u = INPUTS{c}[j]",
            "    if v != U[u] or (v == 0.0 and math.copysign(1.0, v) != math.copysign(1.0, U[u])):",
            "        U[u] = v",
            *("        " + line for line in changed(index[op.component])),
        ] + lines

    def stage(b):
        """Lines that bring block b's stage up to date with its inputs, and the argument
        its staged functions take it by."""
        if b not in staged:
            return [], ""
        return [
            f"if not staged{b}:",
            f"    k{b}_stg(p{b}, u{b}, w{b})",
            f"    staged{b} = True",
        ], f"w{b}, "

    def read(n):
        b = index[n]
        lines, w = stage(b)
        return [
            f"if not fresh{b}:",
            *("    " + line for line in lines),
            f"    k{b}_out(p{b}, x{b}, u{b}, {w}y{b})",
            f"    fresh{b} = True",
        ]

    def advance(n):
        b = index[n]
        lines, w = stage(b)
        return [*lines, f"k{b}_adv(p{b}, x{b}, u{b}, {w}t, h)", f"fresh{b} = False"]

    allocations = []

    def copy_range(target, start, source, first, n):
        """Lines copying source[first:first + n] into target[start:start + n] element by
        element: a slice assignment from an array makes numba compile its shape-mismatch
        message (f-strings, str of tuples), ~2.5 s CPU of a cold WLTC compile."""
        return [
            f"for i_copy in range({n}):",
            f"    {target}[{start} + i_copy] = {source}[{first} + i_copy]",
        ]

    def iterate(group):
        """The group's step with rollback (Master._step_group); the inputs each member
        steps with kept in used<g>, its states in s<g>_<b>."""
        g = plan.groups.index(group)
        saved = [(x_range[n], f"s{g}_{index[n]}") for n in group.members]
        lines = lines_of(group.start)
        lines += [line for (a, b), var in saved for line in copy_range(var, 0, "X", a, b - a)]
        lines += ["converged = False", "for it in range(1, max_iterations + 1):"]
        body, used = [], {}
        for op in group.advance:
            body += lines_of((op,))
            if isinstance(op, Write):
                for link in plan.links[op.component]:
                    used[link.input] = len(used)
                    body.append(f"used{g}[{used[link.input]}] = U[{layout.u_index[link.input]}]")
        body += lines_of(group.refresh)
        checks = [
            plan.convergence_source(f"used{g}[{used[link.input]}]", f"({converted(link)})")
            for link in group.links
        ]
        body.append(f"if {' and '.join(checks) or 'True'}:")
        body += ["    iterations += it", "    converged = True", "    break"]
        body += [line for (a, b), var in saved for line in copy_range("X", a, var, 0, b - a)]
        body += [f"fresh{index[n]} = False" for n in group.members]
        lines += ["    " + line for line in body]
        lines += [
            "if not converged:",
            f"    status[0] = {STATUS_NO_CONVERGENCE}",
            "    status[1] = k + 1",
            f"    status[2] = {group.unit}",
            "    status[3] += iterations",
            "    return row",
        ]
        allocations.append(f"used{g} = np.empty({max(len(used), 1)})")
        allocations.extend(f"{var} = np.empty({b - a})" for (a, b), var in saved)
        return lines

    emit = {Step: advance, Read: read}

    def lines_of(operations):
        lines = []
        for op in operations:
            if isinstance(op, Iterate):
                lines += iterate(op)
            else:
                lines += write(op) if isinstance(op, Write) else emit[type(op)](op.component)
        return lines

    # the polynomial inputs' sources: their values at t, t - h, t - 2h (Master._shift_history)
    step = []
    for i, ref in enumerate(plan.history):
        j = 3 * i
        step += [f"H[{j + 2}] = H[{j + 1}]", f"H[{j + 1}] = H[{j}]"]
        step += [f"H[{j}] = Y[{layout.y_index[ref]}]"]
    step += lines_of(plan.step)
    step += ["t = t0 + (k + 1) * h"]
    step += lines_of(plan.refresh)
    n_y = len(layout.outputs)
    # the limit check without an early exit compiles to a vector loop: the WLTC chain's
    # 66 outputs cost ~40 ns a step less (0.96 -> 0.92 us); a failed check searches again
    step += [
        "outside = False",
        f"for j in range({n_y}):",
        "    outside |= not abs(Y[j]) <= limit[j]",
        "if outside:",
        f"    for j in range({n_y}):",
        "        if not abs(Y[j]) <= limit[j]:",
        f"            status[0] = {STATUS_NOT_FINITE}",
        "            status[1] = k + 1",
        "            status[2] = j",
        "            status[3] += iterations",
        "            return row",
        "for j in range(n_rec):",
        "    i = sample_index[j]",
        "    sample[j] = Y[i] if i >= 0 else U[-1 - i]",
        "for c in range(sample_conversion.shape[0]):",
        "    j = int(sample_conversion[c, 0])",
        "    sample[j] = sample[j] * sample_conversion[c, 1] + sample_conversion[c, 2]",
        "k_done = k + 1",
        *RECORD_STEP.splitlines(),
    ]
    setup = [line for n in layout.names for line in views(n)]
    setup += [f"w{b} = np.empty({size})" for b, size in staged.items()]
    body = "\n".join("        " + line for line in step)
    signature = (
        "P, X, U, Y, H, t0, h, k0, k1, n_steps, limit, tolerance, max_iterations, sample_index, "
        "sample_conversion, every, rows, low, high, times, row, stats, status"
    )
    source = f'''"""Generated by cosim.engine: the compiled step loop of one system structure
(components {", ".join(layout.names)}; {plan.algorithm}).  Do not edit: regenerated on change."""
import math

import numpy as np
from numba import njit, prange
{chr(10).join(imports)}
{chr(10).join(f"SOURCES{c} = {y}{chr(10)}INPUTS{c} = {u}" for (y, u), c in constants.items())}


@njit(cache=True)
def step_range({signature}):
    """Steps k0 + 1 .. k1 of one variant; returns the next recording row."""
{chr(10).join("    " + line for line in setup)}
{chr(10).join("    " + line for line in allocations)}
    n_rec = sample_index.shape[0]
    sample = np.empty(n_rec)
{chr(10).join(f"    fresh{b} = False" for b in index.values())}
{chr(10).join(f"    staged{b} = False" for b in staged)}
    iterations = 0
    for k in range(k0, k1):
        t = t0 + k * h
{body}
    status[3] += iterations
    return row


@njit(cache=True, parallel=True)
def run_batch({signature}):
    for v in prange(P.shape[0]):
        row[v] = step_range(P[v], X[v], U[v], Y[v], H[v], t0, h, k0, k1, n_steps, limit, tolerance,
                            max_iterations, sample_index, sample_conversion, every, rows[v],
                            low[v], high[v], times[v], row[v], stats[v], status[v])
'''
    # iterate and lines_of call each other: their closures are a reference cycle that would
    # keep the layout, plan and system alive until the cyclic collector runs (~0.2-0.5 ms of
    # a run's fixed cost, mostly full collections)
    lines_of = None
    return source, modules


def compiled_master(system, step_s, algorithm="gauss-seidel", **options) -> CompiledMaster:
    """A :class:`CompiledMaster` for ``system`` (ValueError if a component has no kernel)."""
    return CompiledMaster(system, step_s, algorithm, **options)
