"""A system: named components and the connections between them (output -> input).

Building a :class:`System` validates the wiring and derives what the master
needs: the Gauss-Seidel stepping order, the order in which direct-feedthrough
outputs are refreshed, and the power bonds the ledger checks.  Every wiring
mistake is a :class:`~cosim.errors.ConfigError` naming the culprit.
"""

from __future__ import annotations

import threading
from collections import defaultdict, deque
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TypeAlias, TypeVar

from . import units
from .block import (
    Block,
    Capability,
    Component,
    Variable,
    check_capabilities,
    parse_ledger_name,
)
from .errors import ConfigError

VariableRef: TypeAlias = tuple[str, str]
"""A variable of a system: (component name, variable name)."""
PortRef: TypeAlias = tuple[str, str]
"""A power port of a system: (component name, port name)."""
Bond: TypeAlias = tuple[PortRef, PortRef]
_Node = TypeVar("_Node", bound=Hashable)


@dataclass(frozen=True)
class Connection:
    """``src`` output of one component drives ``dst`` input of another: (component, variable)."""

    src: VariableRef
    dst: VariableRef

    def __str__(self) -> str:
        return f"{'.'.join(self.src)} -> {'.'.join(self.dst)}"


def _split(ref: str) -> VariableRef:
    comp, dot, var = ref.strip().partition(".")
    if not dot or not comp or not var:
        raise ConfigError(f"connection end {ref!r} must look like 'component.variable'")
    return comp, var


def expand_connection(text: str, components: Mapping[str, Component]) -> list[Connection]:
    """``'a.x -> b.y'`` is one connection; ``'a -> b'`` connects every output of
    ``a`` to the input of ``b`` with the same name."""
    left, arrow, right = text.partition("->")
    if not arrow:
        raise ConfigError(f"connection {text!r} must look like 'a.x -> b.y' or 'a -> b'")
    left, right = left.strip(), right.strip()
    if "." in left or "." in right:
        return [Connection(_split(left), _split(right))]
    for comp in (left, right):
        if comp not in components:
            raise ConfigError(
                f"connection {text!r}: unknown component {comp!r}; "
                f"components: {', '.join(components)}"
            )
    inputs = set(components[right].names("input"))
    pairs = [
        Connection((left, n), (right, n)) for n in components[left].names("output") if n in inputs
    ]
    if not pairs:
        raise ConfigError(
            f"connection {text!r}: no output of {left!r} has the name of an input of {right!r}"
        )
    return pairs


class System:
    """Components (blocks or FMUs, by name) and validated connections.

    With ``require_connected`` (what a scenario file builds), every input must be
    connected, declared optional, or named in ``constants`` (``{(comp, var)}``: set by
    the scenario); a system built from Python leaves unconnected inputs at their start values.
    """

    def __init__(
        self,
        components: Mapping[str, Component],
        connections: Iterable[str | Connection],
        constants: Iterable[VariableRef] = (),
        require_connected: bool = False,
    ) -> None:
        self.components = dict(components)
        for name, comp in self.components.items():
            check_capabilities(name, comp)
        shapes = {tuple(c.batch_shape) for c in self.components.values()}
        if len(shapes) > 1:
            raise ConfigError(
                "components step different batch shapes: "
                + ", ".join(f"{n} {tuple(c.batch_shape)}" for n, c in self.components.items())
            )
        self.batch_shape: tuple[int, ...] = shapes.pop() if shapes else ()
        conns: list[Connection] = []
        for c in connections:
            conns.extend(expand_connection(c, self.components) if isinstance(c, str) else [c])
        self.connections = conns
        self.source_of: dict[VariableRef, VariableRef] = {}
        # input -> (factor, offset): its source's value converted to its unit (cosim.units)
        self.conversions: dict[VariableRef, tuple[float, float]] = {}
        for c in conns:
            self._check(c)
        self.constants = set(constants)
        self._check_unconnected_inputs(require_connected)
        # what the orders, bonds and a plan (cosim.plan.make_plan) derive from; None when
        # they are derived afresh
        self.structure = _structure(self)
        self.feedthrough_order, self.stepping_order, self.bonds = self._graphs()

    def by_role(self, role: str) -> list[str]:
        """The names of the components that declare ``role`` (:data:`cosim.block.ROLES`),
        in the system's order."""
        return [n for n, c in self.components.items() if c.role == role]

    # -- validation ------------------------------------------------------------
    def variable(self, comp: str, var: str) -> Variable:
        """The declaration of ``comp.var``; ConfigError naming what is unknown."""
        if comp not in self.components:
            raise ConfigError(
                f"unknown component {comp!r}; components: {', '.join(self.components)}"
            )
        return self.components[comp].variable(var)

    def _check(self, c: Connection) -> None:
        src, dst = self.variable(*c.src), self.variable(*c.dst)
        if src.causality != "output":
            raise ConfigError(
                f"connection {c}: {'.'.join(c.src)} is a {src.causality}, not an output"
            )
        if dst.causality == "output":
            raise ConfigError(
                f"connection {c} connects two outputs; the right side must be an input"
            )
        if dst.causality != "input":
            raise ConfigError(
                f"connection {c}: {'.'.join(c.dst)} is a {dst.causality}, not an input"
            )
        # the same unit converts nothing (the test, the connection's text and the ends'
        # capabilities cost ~2 us a connection, and every run builds its system)
        converts = (
            None
            if src.unit == dst.unit
            else units.conversion(
                str(c),
                src.unit,
                dst.unit,
                self.components[c.src[0]].unit_definitions,
                self.components[c.dst[0]].unit_definitions,
                any(
                    Capability.UNIT_DEFINITIONS in self.components[end[0]].capabilities
                    for end in (c.src, c.dst)
                ),
            )
        )
        if converts:
            self.conversions[c.dst] = converts
        if c.dst in self.source_of:
            raise ConfigError(
                f"input {'.'.join(c.dst)} is connected twice "
                f"(from {'.'.join(self.source_of[c.dst])} and {'.'.join(c.src)})"
            )
        self.source_of[c.dst] = c.src

    def _check_unconnected_inputs(self, require_connected: bool) -> None:
        for name, comp in self.components.items():
            for var in comp.names("input"):
                if (name, var) in self.source_of or (name, var) in self.constants:
                    continue
                declared = comp.variable(var)
                if declared.start is None:
                    raise ConfigError(f"input {name}.{var} is not connected and has no start value")
                if require_connected and not declared.optional:
                    raise ConfigError(
                        f"input {name}.{var} ({declared.description}) is not connected: "
                        f"connect it, or set it in the scenario: [components.{name}] "
                        f"inputs = {{ {var} = VALUE }}"
                    )

    # -- graphs ------------------------------------------------------------------
    def _graphs(self) -> tuple[list[str], list[str], list[Bond]]:
        """The feedthrough and stepping orders and the bonds, derived once per structure
        (:func:`_structure`) in a process: a run builds its system anew (~0.1 ms of it)."""
        key = self.structure
        with _GRAPHS_LOCK:  # systems are built in threads too (a Dask worker's)
            kept = _GRAPHS.get(key) if key is not None else None
        if kept is None:
            graphs = (self._feedthrough_order(), self._gauss_seidel_order(), self._bonds())
            if key is None:
                return graphs
            blocks = self.components.values()
            kept = ([tuple(b._vars.values()) for b in blocks], graphs)  # type: ignore[attr-defined]
            with _GRAPHS_LOCK:
                if len(_GRAPHS) >= _GRAPHS_KEPT:
                    del _GRAPHS[next(iter(_GRAPHS))]  # the oldest
                _GRAPHS[key] = kept
        ft, stepping, bonds = kept[1]
        return list(ft), list(stepping), list(bonds)

    def _feedthrough_order(self) -> list[str]:
        """Components with direct feedthrough, ordered so each sees fresh inputs;
        a cycle through direct dependencies is an algebraic loop."""
        graph: defaultdict[VariableRef, set[VariableRef]] = defaultdict(set)
        for c in self.connections:
            graph[c.src].add(c.dst)
        for name, block in self.components.items():
            for out_name, deps in block.output_dependencies().items():
                for d in deps:
                    graph[(name, d)].add((name, out_name))
        order = _toposort(
            graph,
            on_cycle=lambda cycle: ConfigError(
                "algebraic loop through direct dependencies: "
                + " -> ".join(".".join(v) for v in cycle)
            ),
        )
        seen: set[str] = set()
        result: list[str] = []
        has_ft = {
            name: any(block.output_dependencies().values())
            for name, block in self.components.items()
        }
        for comp, var in order:
            if (
                has_ft[comp]
                and comp not in seen
                and self.components[comp].variable(var).causality == "output"
            ):
                seen.add(comp)
                result.append(comp)
        return result

    def _gauss_seidel_order(self) -> list[str]:
        """Upstream first: strongly connected groups in topological order; inside a
        group breadth-first from the members fed from outside it, one after the
        other in declaration order."""
        names = list(self.components)
        edges: defaultdict[str, set[str]] = defaultdict(set)
        for c in self.connections:
            if c.src[0] != c.dst[0]:
                edges[c.src[0]].add(c.dst[0])
        groups = _strongly_connected(names, edges)
        group_of = {n: i for i, g in enumerate(groups) for n in g}
        dag: defaultdict[int, set[int]] = defaultdict(set)
        for a in names:
            for b in edges[a]:
                if group_of[a] != group_of[b]:
                    dag[group_of[a]].add(group_of[b])
        group_order = _toposort({i: dag[i] for i in range(len(groups))}, on_cycle=None)
        order: list[str] = []
        for gi in group_order:
            group = groups[gi]
            fed = [
                n
                for n in names
                if n in group and any(a not in group and n in edges[a] for a in names)
            ]
            seen: set[str] = set()
            # one entry at a time: a loop fed at several members (a chain whose last block
            # also reads an outside signal) is stepped along the first entry's flow
            for entry in fed or [min(group, key=names.index)]:
                queue = deque([entry])
                while queue:
                    n = queue.popleft()
                    if n in seen:
                        continue
                    seen.add(n)
                    order.append(n)
                    queue.extend(sorted((b for b in edges[n] if b in group), key=names.index))
            order.extend(n for n in names if n in group and n not in seen)
        return order

    def _bonds(self) -> list[Bond]:
        """Pairs of power ports joined by connections: ((comp, port), (comp, port))."""
        bonds: set[Bond] = set()
        ports: dict[str, list[str]] = {}  # per component, parsed once (every system built)
        for c in self.connections:
            src, dst = self._port_of(*c.src, ports), self._port_of(*c.dst, ports)
            if src and dst:
                bonds.add((min(src, dst), max(src, dst)))
        return sorted(bonds)

    def _port_of(self, comp: str, var: str, ports: dict[str, list[str]]) -> PortRef | None:
        """The power port of ``comp`` that ``var`` belongs to; ``ports``: the ports found so far."""
        if comp not in ports:
            ledger = (parse_ledger_name(n) for n in self.components[comp].names("output"))
            ports[comp] = [mech for kind, mech in filter(None, ledger) if kind == "port"]
        match = [p for p in ports[comp] if var.startswith(p + "_")]
        return (comp, match[0]) if match else None


_Structure: TypeAlias = tuple[
    tuple[tuple[str | int, ...], ...], tuple[tuple[VariableRef, VariableRef], ...]
]
_GRAPHS: dict[
    _Structure, tuple[list[tuple[Variable, ...]], tuple[list[str], list[str], list[Bond]]]
] = {}
_GRAPHS_KEPT = 64  # structures
_GRAPHS_LOCK = threading.Lock()


def _structure(system: System) -> _Structure | None:
    """What a system's orders and bonds derive from: its connections, and its components'
    names and declared variables, these by identity (a block's are its class's; the entry of
    :data:`_GRAPHS` keeps them alive, so an id is not reused).  None if a component is not a
    :class:`~cosim.block.Block` that answers ``names``, ``variable`` and
    ``output_dependencies`` from them."""
    parts: list[tuple[str | int, ...]] = []
    for name, comp in system.components.items():
        kind = type(comp)
        if not (
            isinstance(comp, Block)
            and kind.names is Block.names
            and kind.variable is Block.variable
            and kind.output_dependencies is Block.output_dependencies
        ):
            return None
        parts.append((name, *map(id, comp._vars.values())))
    # the connections as tuples: a Connection's hash and == are Python code (a key is hashed
    # and compared at every lookup)
    return tuple(parts), tuple((c.src, c.dst) for c in system.connections)


def _toposort(
    graph: Mapping[_Node, Iterable[_Node]],
    on_cycle: Callable[[list[_Node]], Exception] | None,
) -> list[_Node]:
    """Depth-first topological order of a dict-of-sets graph (keys and targets)."""
    nodes = list(dict.fromkeys([*graph, *(v for targets in graph.values() for v in targets)]))
    rank = {node: k for k, node in enumerate(nodes)}  # nodes.index without the search
    state: dict[_Node, str] = {}
    order: list[_Node] = []

    def visit(node: _Node, path: list[_Node]) -> None:
        if state.get(node) == "done":
            return
        if state.get(node) == "active":
            if on_cycle:
                raise on_cycle(path[path.index(node) :])  # path ends with node again
            return
        state[node] = "active"
        for nxt in sorted(graph.get(node, ()), key=rank.__getitem__):
            visit(nxt, path + [nxt])
        state[node] = "done"
        order.append(node)

    for node in nodes:
        visit(node, [node])
    return order[::-1]


def _strongly_connected(names: Sequence[str], edges: Mapping[str, set[str]]) -> list[set[str]]:
    """Tarjan's algorithm; returns the groups as sets."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[set[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group: set[str] = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.add(w)
                if w == v:
                    break
            groups.append(group)

    for v in names:
        if v not in index:
            connect(v)
    return groups
