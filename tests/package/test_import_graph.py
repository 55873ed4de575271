"""The import graph of cosim/ (tests/import_graph.py reads it from the AST): no cycle between
modules, runs below budgets, and no new cycle between rooms."""

from import_graph import Import, climbs, cycles, imports, layers, room_imports

KNOWN_ROOM_CYCLES: list[set[str]] = []
"""Cycles between rooms left for now (none between modules): a new one fails the test."""


def test_the_reader_finds_eager_and_lazy_imports():
    found = set(imports())
    assert Import("run", "ledger", True) in found  # "from . import ledger" names the module
    assert Import("run", "engine", False) in found  # inside run()
    assert Import("budget.chain", "run", False) in found  # "from ..run import", lazily
    assert not any(i.target == "accuracy" and i.source == "run" and i.eager for i in found)


def test_cycles_and_layers_of_a_known_graph():
    edges = {("a", "b"), ("b", "c"), ("c", "a"), ("c", "d"), ("e", "d")}
    assert cycles(edges) == [{"a", "b", "c"}]
    graph = {Import("a", "b", True), Import("b", "c", True), Import("c", "a", False)}
    graph |= {Import("c", "d", True)}
    assert layers(graph) == {"d": 0, "c": 1, "b": 2, "a": 3}  # the lazy c -> a climbs
    assert climbs(graph) == [Import("c", "a", False)]


def test_no_module_imports_itself_through_others():
    assert cycles({(i.source, i.target) for i in imports()}) == []


def test_runs_do_not_reach_budgets():
    """A budget is built on runs: nothing a run imports, directly or not, is in budget/."""
    edges = {(i.source, i.target) for i in imports()}
    reached, todo = set(), ["run"]
    while todo:
        module = todo.pop()
        for a, b in edges:
            if a == module and b not in reached:
                reached.add(b)
                todo.append(b)
    assert "ledger" in reached and not [m for m in reached if m.startswith("budget")]


def test_no_new_cycle_between_rooms():
    found = cycles({(i.source, i.target) for i in room_imports(imports())})
    assert [c for c in found if c not in KNOWN_ROOM_CYCLES] == []


def test_no_room_imports_from_a_room_above_it():
    """The last climbing import, sweep -> budget (its plots' labels), went with cosim.display."""
    assert climbs(room_imports(imports())) == []
