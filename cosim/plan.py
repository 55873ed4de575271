"""The macro step as data: what one step from t to t + h does, written once.

:func:`make_plan` turns a :class:`~cosim.system.System` and an algorithm into a
:class:`Plan`, which three engines follow: the Python master interprets it over the
blocks (:meth:`cosim.master.Master.step`), the FMU loop over FMU handles
(``cosim.master._FMULoop``) and the compiled engine emits code from it
(:func:`cosim.engine.generate`).  None of them orders, exchanges or iterates on its own.

A step is a sequence of operations on components:

* :class:`Write` -- set a component's connected inputs from their sources' latest
  outputs, each converted to the input's unit (:class:`Link`: ``factor * value + offset``,
  from :mod:`cosim.units`);
* :class:`Step` -- advance it from t to t + h with its inputs held;
* :class:`Read` -- get its outputs;
* :class:`Iterate` -- a strongly coupled group (``iterate``): refresh its members'
  feed-through outputs (``start``), keep their states, then repeat ``advance``
  (each member written, stepped, read) and ``refresh`` with the states rolled back
  until every input the members used agrees with the one their sources now give
  (:meth:`Plan.converged`, relative ``tolerance``), at most ``max_iterations`` times.

Polynomial inputs (``input_order`` 1 or 2; 0, the default, holds every input): a block
that declares :attr:`~cosim.block.Block.input_derivatives` takes those inputs as
polynomials over the step from its start -- each written with its source's value at t,
and its derivative inputs with the source's own output connected there (an exact
derivative, e.g. a wheel's speed for its angle), else with the slope (and curvature) of
the polynomial through the source's values at t + h (when it stepped before: an
interpolation) or t and the steps before (an extrapolation), lower while the run has not
yet that many (:class:`Link` ``weights``; the values kept are :attr:`Plan.history`).  The
block integrates the polynomial instead of a held value: the coupling's order rises by
one or two (docs/coupling.md).  fmi2SetRealInputDerivatives and FMI 3's intermediate
update are the FMI forms of the same; the members of an iterated group keep held inputs.

``jacobi``: every single component is written from the outputs at t, the groups
iterate, then the singles step and are read (they could run in parallel).
``gauss-seidel``: in the system's stepping order each component is written, stepped and
read, taking the freshest outputs of those before it.  Either way the step ends with the
direct feed-through outputs refreshed (:attr:`Plan.refresh`: written and read in dependency
order), so that every recorded value and every input of the next step is consistent at
t + h, and with the checks: every output's magnitude within its limit
(:attr:`Plan.limits`; NaN never is).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np

from .block import Capability, Value
from .errors import ConfigError
from .system import System, VariableRef

ALGORITHMS = ("jacobi", "gauss-seidel")

Unit: TypeAlias = str | tuple[str, ...]
"""What a step handles as one: a component, or an iterated group of them (by name)."""


INPUT_ORDERS = (0, 1, 2)
Terms: TypeAlias = tuple[tuple[float, int], ...]
"""A linear combination of a source's values: (coefficient, slot) pairs, slot 0 its latest
value, 1 its value at the step's start t, 2 at t - h, 3 at t - 2h."""
AT_START: tuple[Terms, ...] = (((1.0, 1),),)


@dataclass(frozen=True)
class Link:
    """A connected input: ``input = factor * source + offset`` in the input's unit; with
    ``weights``, of a combination of the source's values instead (a polynomial input)."""

    input: VariableRef
    source: VariableRef
    factor: float = 1.0
    offset: float = 0.0
    # per history level (the steps done, at most len - 1): the terms, divided by h**power;
    # () the latest value; a derivative (power > 0) takes the factor, not the offset
    weights: tuple[Terms, ...] = ()
    power: int = 0

    @property
    def converts(self) -> bool:
        """True when the units differ (a plain copy otherwise: it keeps -0.0 as it is)."""
        return (self.factor, self.offset) != (1.0, 0.0)

    def convert(self, value: Value) -> Value:
        """The source's ``value`` (or combination) in the input's unit."""
        if self.power:
            return value * self.factor if self.factor != 1.0 else value
        return value * self.factor + self.offset if self.converts else value

    def expression(self, source: str) -> str:
        """The conversion as Python source, of the source's value spelled ``source``."""
        if self.power:
            return f"{source} * {self.factor!r}" if self.factor != 1.0 else source
        return f"{source} * {self.factor!r} + {self.offset!r}" if self.converts else source

    def terms(self, steps_done: int) -> Terms:
        """The combination used after ``steps_done`` steps (lower orders while the source's
        history is shorter)."""
        return self.weights[min(steps_done, len(self.weights) - 1)]

    def combine(self, slots: Sequence[Value], steps_done: int, h: float) -> Value:
        """The combination of the source's values ``slots`` (latest, at t, t - h, t - 2h),
        converted; term by term from the left, as :meth:`combination_source` spells it."""
        total: Value = 0.0
        for k, (coefficient, slot) in enumerate(self.terms(steps_done)):
            term = coefficient * slots[slot]
            total = term if k == 0 else total + term
        if self.power:
            total = total / (h if self.power == 1 else h * h)
        return self.convert(total)

    def combination_source(self, steps_done: int, slots: Sequence[str]) -> str:
        """:meth:`combine` as Python source, the slots spelled ``slots``."""
        terms = self.terms(steps_done)
        total = " + ".join(f"{c!r} * {slots[slot]}" for c, slot in terms) or "0.0"
        if self.power:
            total = f"({total}) / {'h' if self.power == 1 else '(h * h)'}"
        return self.expression(f"({total})")


@dataclass(frozen=True)
class Write:
    """Set ``component``'s connected inputs (:attr:`Plan.links`) from their sources;
    ``polynomial``: the step's write of a block with polynomial inputs
    (:attr:`Plan.polynomial`)."""

    component: str
    polynomial: bool = False


@dataclass(frozen=True)
class Step:
    """Advance ``component`` from t to t + h with its inputs held."""

    component: str


@dataclass(frozen=True)
class Read:
    """Get ``component``'s outputs."""

    component: str


@dataclass(frozen=True)
class Iterate:
    """A group stepped with rollback until its coupling agrees (see the module docstring)."""

    members: tuple[str, ...]
    unit: int  # its position in Plan.units (an error names the group)
    start: tuple[Operation, ...]
    advance: tuple[Operation, ...]
    refresh: tuple[Operation, ...]
    links: tuple[Link, ...]  # the members' connected inputs: what must agree


Operation: TypeAlias = Write | Step | Read | Iterate


@dataclass(frozen=True)
class Plan:
    """One macro step of a system under an algorithm (see the module docstring)."""

    algorithm: str
    units: tuple[Unit, ...]  # the stepping order, each iterated group as one unit
    links: Mapping[str, tuple[Link, ...]]  # per component: its connected inputs
    outputs: Mapping[str, tuple[str, ...]]  # per component: the outputs a Read gets
    step: tuple[Operation, ...]  # from t to t + h
    refresh: tuple[Operation, ...]  # then the feed-through outputs, in dependency order
    tolerance: float  # relative, of an iterated group's inputs
    max_iterations: int
    limits: Mapping[VariableRef, float]  # per output: the largest magnitude it may reach
    # polynomial inputs (input_order > 0): per component written with them, the links of its
    # step's write; the sources whose values at t, t - h, t - 2h are kept
    polynomial: Mapping[str, tuple[Link, ...]] = dataclasses.field(default_factory=dict)
    history: tuple[VariableRef, ...] = ()
    # the compiled engine's loop modules of this plan, per layout of the blocks' arrays
    # (cosim.engine.load_loop): kept with the plan, which make_plan keeps per structure
    loops: dict[Hashable, object] = dataclasses.field(
        default_factory=dict, compare=False, repr=False
    )

    def links_of(self, write: Write) -> tuple[Link, ...]:
        """The links a write sets."""
        return self.polynomial[write.component] if write.polynomial else self.links[write.component]

    @property
    def groups(self) -> list[Iterate]:
        """The iterated groups, in stepping order."""
        return [op for op in self.step if isinstance(op, Iterate)]

    @property
    def smallest_limit(self) -> float:
        return min(self.limits.values(), default=math.inf)

    @functools.cached_property
    def link_into(self) -> dict[VariableRef, Link]:
        """Per connected input: its link."""
        return {link.input: link for links in self.links.values() for link in links}

    def converged(self, used: Value, now: Value) -> bool:
        """An iterated input agrees: the value a member stepped with (``used``) against the
        one its source now gives (``now``), relative to ``now``."""
        return bool(np.all(np.abs(used - now) <= self.tolerance * (np.abs(now) + 1e-30)))

    def convergence_source(self, used: str, now: str) -> str:
        """:meth:`converged` as Python source, of two scalars spelled ``used`` and ``now``."""
        return f"abs({used} - {now}) <= tolerance * (abs({now}) + 1e-30)"


def make_plan(
    system: System,
    algorithm: str = "gauss-seidel",
    iterate: Iterable[Iterable[str]] = (),
    tolerance: float = 1e-9,
    max_iterations: int = 50,
    divergence_limit: float = 1e9,
    limits: Mapping[str, object] | None = None,
    input_order: int = 0,
) -> Plan:
    """The plan of ``system``'s macro step (ConfigError naming a wrong algorithm, iterate
    group, limit or input order).  Kept per structure and options in a process
    (:func:`_plan_key`): a run builds its system anew, and the same plan carries the
    compiled loop it was found to need (:attr:`Plan.loops`)."""
    groups = tuple(tuple(g) for g in iterate)
    options = (algorithm, groups, tolerance, max_iterations, divergence_limit, limits, input_order)
    key = _plan_key(system, *options)
    with _PLANS_LOCK:  # systems are built in threads too (a Dask worker's)
        kept = _PLANS.get(key) if key is not None else None
    if kept is not None:
        return kept[1]
    plan = _derived_plan(system, *options)
    if key is not None:
        # the entry keeps the declared variables alive: their ids in the key are not reused
        declared = [tuple(c._vars.values()) for c in system.components.values()]  # type: ignore[attr-defined]
        with _PLANS_LOCK:
            if len(_PLANS) >= _PLANS_KEPT:
                del _PLANS[next(iter(_PLANS))]  # the oldest
            _PLANS[key] = (declared, plan)
    return plan


_PLANS: dict[Hashable, tuple[list[tuple[object, ...]], Plan]] = {}
_PLANS_KEPT = 64  # structures and options
_PLANS_LOCK = threading.Lock()


def _plan_key(system: System, *options: object) -> Hashable | None:
    """Everything :func:`_derived_plan` reads: the system's structure (its components'
    declared variables by identity: :attr:`System.structure`), their unit conversions,
    orders, input derivatives and whether they roll back, and the options; the numbers by
    their ``repr`` (-0.0, NaN and True stay apart from 0.0, each other and 1).  None (derive
    afresh) when the system has no structure key or an option is not made of plain values
    (whose ``repr`` is the value: a NumPy array's may be cut short)."""
    if system.structure is None or not _plain(options):
        return None
    comps = system.components.values()
    try:
        return (
            system.structure,
            tuple(system.feedthrough_order),
            tuple(system.stepping_order),
            tuple(
                (Capability.STATE in c.capabilities, *c.input_derivatives.items()) for c in comps
            ),
            repr((tuple(system.conversions.items()), options)),
        )
    except TypeError:  # an unhashable input derivative
        return None


def _plain(value: object) -> bool:
    """Whether ``value`` is made of str, int, float, bool and None, in tuples and dicts."""
    kind = type(value)
    if kind in (tuple, list):
        return all(map(_plain, value))  # type: ignore[call-overload]
    if kind is dict:
        return all(map(_plain, value.items()))  # type: ignore[attr-defined]
    return kind in (str, int, float, bool, type(None))


def _derived_plan(
    system: System,
    algorithm: str,
    iterate: tuple[tuple[str, ...], ...],
    tolerance: float,
    max_iterations: int,
    divergence_limit: float,
    limits: Mapping[str, object] | None,
    input_order: int,
) -> Plan:
    """:func:`make_plan` derived afresh."""
    if algorithm not in ALGORITHMS:
        raise ConfigError(f"algorithm {algorithm!r} not in {ALGORITHMS}")
    if isinstance(input_order, bool) or input_order not in INPUT_ORDERS:
        raise ConfigError(f"[coupling] input_order = {input_order!r}: not one of {INPUT_ORDERS}")
    links = {
        name: tuple(
            Link(c.dst, c.src, *system.conversions.get(c.dst, (1.0, 0.0)))
            for c in system.connections
            if c.dst[0] == name
        )
        for name in system.components
    }
    units = stepping_units(system, [list(g) for g in iterate])
    refresh = feedthrough_refresh(system.feedthrough_order)
    groups = {
        u: iterate_group(u, units.index(u), system.feedthrough_order, links)
        for u in units
        if not isinstance(u, str)
    }
    singles = [u for u in units if isinstance(u, str)]
    step: list[Operation] = []
    if algorithm == "jacobi":
        # the singles take the outputs at t; the groups only read the others' outputs at t,
        # which stay until the singles are read
        step += [Write(n) for n in singles]
        step += groups.values()
        step += [Step(n) for n in singles]
        step += [Read(n) for n in singles]
    else:
        for unit in units:
            step += advance(unit) if isinstance(unit, str) else [groups[unit]]
    polynomial = polynomial_links(system, links, step, input_order)
    step = [
        Write(op.component, True) if isinstance(op, Write) and op.component in polynomial else op
        for op in step
    ]
    return Plan(
        algorithm=algorithm,
        units=tuple(units),
        links=links,
        outputs={n: tuple(c.names("output")) for n, c in system.components.items()},
        step=tuple(step),
        refresh=refresh,
        tolerance=float(tolerance),
        max_iterations=int(max_iterations),
        limits=output_limits(system, divergence_limit, limits or {}),
        polynomial=polynomial,
        history=tuple(
            dict.fromkeys(link.source for ls in polynomial.values() for link in ls if link.weights)
        ),
    )


# the derivatives of a source's polynomial over the step, per order (1, 2) and per history
# level, when it stepped before the write (its latest value is at t + h: an interpolation)
# and when not (at t: an extrapolation)
_INTERPOLATED: dict[int, dict[int, tuple[Terms, ...]]] = {
    1: {1: (((1.0, 0), (-1.0, 1)),)},
    2: {
        1: (((1.0, 0), (-1.0, 1)), ((0.5, 0), (-0.5, 2))),
        2: ((), ((1.0, 0), (-2.0, 1), (1.0, 2))),
    },
}
_EXTRAPOLATED: dict[int, dict[int, tuple[Terms, ...]]] = {
    1: {1: ((), ((1.0, 1), (-1.0, 2)))},
    2: {
        1: ((), ((1.0, 1), (-1.0, 2)), ((1.5, 1), (-2.0, 2), (0.5, 3))),
        2: ((), (), ((1.0, 1), (-2.0, 2), (1.0, 3))),
    },
}


def polynomial_links(
    system: System,
    links: Mapping[str, tuple[Link, ...]],
    step: Sequence[Operation],
    input_order: int,
) -> dict[str, tuple[Link, ...]]:
    """Per single component that declares input derivatives, the links of its step's write
    when ``input_order`` > 0 (module docstring): its declared inputs at the step's start,
    their unconnected derivative inputs from the sources' polynomials."""
    if not input_order:
        return {}
    stepped: set[str] = set()  # the components stepped before each write
    before: dict[str, set[str]] = {}
    for op in step:
        if isinstance(op, Write):
            before[op.component] = set(stepped)
        elif isinstance(op, Step):
            stepped.add(op.component)
        elif isinstance(op, Iterate):
            stepped.update(op.members)
    result = {}
    for name, own in links.items():
        declared = system.components[name].input_derivatives
        if not declared or name not in before:  # none, or in an iterated group
            continue
        into = {link.input[1]: link for link in own}
        replaced = dict(into)
        for var, derivatives in declared.items():
            link = into.get(var)
            if link is None:  # a constant
                continue
            replaced[var] = dataclasses.replace(link, weights=AT_START)
            fresh = link.source[0] in before[name]
            for power, derivative in enumerate(derivatives, 1):
                system.variable(name, derivative)  # declared (ConfigError otherwise)
                if derivative in into:  # the source's own derivative, at the start too
                    replaced[derivative] = dataclasses.replace(into[derivative], weights=AT_START)
                elif derivative not in replaced and power <= input_order:
                    table = (_INTERPOLATED if fresh else _EXTRAPOLATED)[input_order][power]
                    replaced[derivative] = Link(
                        (name, derivative), link.source, link.factor, 0.0, table, power
                    )
        result[name] = tuple(replaced.values())
    return result


def advance(name: str) -> list[Operation]:
    """A component's own step: written, stepped, read."""
    return [Write(name), Step(name), Read(name)]


def feedthrough_refresh(
    feedthrough_order: Sequence[str], members: Sequence[str] | None = None
) -> tuple[Operation, ...]:
    """The feed-through components (of ``members`` only, if given) written and read in
    dependency order."""
    return tuple(
        op
        for n in feedthrough_order
        if members is None or n in members
        for op in (Write(n), Read(n))
    )


def iterate_group(
    members: tuple[str, ...],
    unit: int,
    feedthrough_order: Sequence[str],
    links: Mapping[str, tuple[Link, ...]],
) -> Iterate:
    refresh = feedthrough_refresh(feedthrough_order, members)
    return Iterate(
        members=members,
        unit=unit,
        start=refresh,  # outputs consistent with the fresh inputs from upstream
        advance=tuple(op for n in members for op in advance(n)),
        refresh=refresh,
        links=tuple(link for n in members for link in links[n]),
    )


def stepping_units(system: System, groups: list[list[str]]) -> list[Unit]:
    """The stepping order with each iterated group as one unit, at its first member."""
    seen: dict[str, list[str]] = {}
    for group in groups:
        for name in group:
            if name not in system.components:
                raise ConfigError(
                    f"iterate group {group}: unknown component {name!r}; "
                    f"components: {', '.join(system.components)}"
                )
            if name in seen:
                raise ConfigError(f"component {name!r} is in two iterate groups")
            if Capability.STATE not in system.components[name].capabilities:
                raise ConfigError(
                    f"iterate group {group}: component {name!r} cannot roll a step back "
                    "(no Capability.STATE: an FMU without canGetAndSetFMUstate); "
                    "take it out of the group"
                )
            seen[name] = group
    order, units = system.stepping_order, list[Unit]()
    for name in order:
        unit: Unit = name if name not in seen else tuple(n for n in order if n in seen[name])
        if unit not in units:
            units.append(unit)
    return units


def output_limits(
    system: System, divergence_limit: float, overrides: Mapping[str, object]
) -> dict[VariableRef, float]:
    """Per output (comp, var): its divergence limit; ``overrides`` ({'comp.var': limit},
    a scenario's [limits]) win over the declarations, which win over the global one."""
    limits: dict[VariableRef, float] = {}
    for name, block in system.components.items():
        for var in block.names("output"):
            declared = block.variable(var).limit
            limits[(name, var)] = divergence_limit if declared is None else float(declared)
    for ref, value in overrides.items():
        comp, _, var = ref.partition(".")
        if system.variable(comp, var).causality != "output":
            raise ConfigError(f"[limits] {ref}: a limit applies to an output")
        if not (isinstance(value, (int, float)) and value > 0):
            raise ConfigError(f"[limits] {ref}: must be a number > 0 (inf allowed), got {value!r}")
        limits[(comp, var)] = float(value)
    return limits
