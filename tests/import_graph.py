"""The import graph of ``cosim/``, read from the source (AST), not by importing it.

A *room* is a top-level module (``cosim/run.py`` -> ``run``) or subpackage (``cosim/budget/``
-> ``budget``); the package's own ``__init__``/``__main__`` are left out.  Every import
counts, a lazy one inside a function too, except those under ``if TYPE_CHECKING:``
(annotations only, never executed).

* ``modules``: the imports between modules (``cosim.budget.table`` and ``cosim.budget.html``
  are two nodes);
* ``rooms``: the same, folded to rooms (imports inside one room dropped);
* a room's *layer* is 0 if it imports no other room, else one more than the highest layer
  among the rooms it imports.  Where imports close a cycle, the lazy ones in it (inside a
  function, run after the import) are left out of the layering: they are the imports that
  *climb*, from a lower layer to a higher one.  A cycle of module-level imports, which Python
  must resolve at import time, is folded into one layer;
* a *cycle* is a strongly connected set of two or more nodes.

``python tests/import_graph.py`` prints the figures.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "cosim"
TOP_LEVEL = {"__init__", "__main__"}


@dataclass(frozen=True)
class Import:
    source: str  # dotted module names, "cosim." left off
    target: str
    eager: bool  # at module level (not inside a function)


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _walk(node: ast.AST, eager: bool) -> Iterator[tuple[ast.AST, bool]]:
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child):
            for other in child.orelse:
                yield from _walk(other, eager)
            continue
        inner = eager and not isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
        yield child, inner
        yield from _walk(child, inner)


def _targets(node: ast.Import | ast.ImportFrom, module: str, package: bool, known: set[str]):
    """The cosim modules ``node`` names, relative to ``module`` (``package``: an __init__)."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = module.split(".") if module else []
        if node.level:
            base = base[: len(base) - node.level + (1 if package else 0)]
            prefix = ".".join([*base, *([node.module] if node.module else [])])
        else:
            prefix = node.module or ""
            if not prefix.startswith("cosim"):
                return []
            prefix = prefix.removeprefix("cosim").removeprefix(".")
        # "from . import ledger" names a module; "from .x import f" names x
        names = [f"{prefix}.{a.name}".strip(".") for a in node.names]
        names = [n if n in known else prefix for n in names]
        return [n for n in names if n in known]
    return [n.removeprefix("cosim.") for n in names if n.startswith("cosim.") and n[6:] in known]


def imports() -> list[Import]:
    files = sorted(PACKAGE.rglob("*.py"))
    known = {module_name(f) for f in files}
    found = []
    for path in files:
        module = module_name(path)
        tree = ast.parse(path.read_text(), str(path))
        for node, eager in _walk(tree, True):
            if isinstance(node, ast.Import | ast.ImportFrom):
                for target in _targets(node, module, path.name == "__init__.py", known):
                    if target != module:
                        found.append(Import(module, target, eager))
    return found


def room(module: str) -> str:
    return module.split(".")[0] if module else ""


def room_imports(found: list[Import]) -> set[Import]:
    folded = {Import(room(i.source), room(i.target), i.eager) for i in found}
    return {
        i for i in folded if i.source != i.target and not {i.source, i.target} & (TOP_LEVEL | {""})
    }


def cycles(edges: set[tuple[str, str]]) -> list[set[str]]:
    """The strongly connected sets of two or more nodes (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = set()
            while True:
                w = stack.pop()
                part.add(w)
                if w == v:
                    break
            if len(part) > 1:
                found.append(part)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _together(cycle_of: dict[str, int], a: str, b: str) -> bool:
    return a in cycle_of and cycle_of[a] == cycle_of.get(b)


def layers(found: set[Import]) -> dict[str, int]:
    """Each room's layer: 0 if it imports no other room, else one above the highest room it
    imports.  Where the imports close a cycle, its lazy imports are the ones left out (they
    climb); an eager cycle, which Python itself must resolve, shares one layer."""
    eager = {(i.source, i.target) for i in found if i.eager}
    every = {(i.source, i.target) for i in found}
    cyclic = {r: k for k, part in enumerate(cycles(every)) for r in part}
    kept = {(a, b) for a, b in every if (a, b) in eager or not _together(cyclic, a, b)}
    rooms = {r for e in every for r in e}
    group = {r: frozenset({r}) for r in rooms}
    for part in cycles(kept):
        for r in part:
            group[r] = frozenset(part)
    below: dict[frozenset[str], set[frozenset[str]]] = {g: set() for g in group.values()}
    for a, b in kept:
        if group[a] != group[b]:
            below[group[a]].add(group[b])
    depth: dict[frozenset[str], int] = {}

    def level(g: frozenset[str]) -> int:
        if g not in depth:
            depth[g] = 1 + max((level(h) for h in below[g]), default=-1)
        return depth[g]

    return {r: level(group[r]) for r in rooms}


def climbs(found: set[Import]) -> list[Import]:
    layer = layers(found)
    pairs = {(i.source, i.target) for i in found if layer[i.target] > layer[i.source]}
    return [Import(a, b, False) for a, b in sorted(pairs)]


def main() -> None:
    found = imports()
    between = room_imports(found)
    edges = {(i.source, i.target) for i in between}
    layer = layers(between)
    module_edges = {(i.source, i.target) for i in found}
    print(f"modules: {len({m for e in module_edges for m in e})}, imports {len(module_edges)}")
    print(f"  cycles: {cycles(module_edges) or 'none'}")
    print(f"rooms: {len(layer)} on {max(layer.values()) + 1} layers, imports {len(edges)}")
    print(f"  cycles: {cycles(edges) or 'none'}")
    up = climbs(between)
    print(f"  climbing imports: {len(up)}")
    for i in up:
        print(f"    {i.source} ({layer[i.source]}) -> {i.target} ({layer[i.target]})")


if __name__ == "__main__":
    main()
