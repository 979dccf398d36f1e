"""The import graph of ``src/admittance``: no circle in the core, and the core never imports a front end.

The graph is built with :mod:`ast` from every module's imports, at module level and inside functions
(an import inside a function that dodges a circle at load time is still a circle). Imports under
``if TYPE_CHECKING:`` are left out: they never run, and a result type named in an annotation is not
a dependency of the code (``feedforward/free_drive.py`` names the ``FeedforwardDesign`` that
``feedforward/design.py``, its caller, defines).

The front ends (the command line, the TOML format, robots, sweeps, export, report) sit on top of the
core, and in layers among themselves: the command line (the ``cli/`` package, one module per command)
on top; the add-on commands it dispatches to (``robots/cli.py``, ``sweep/command.py``) below it; the
shared front-end layer (``frontend.py``: console, JSON encoding, output directories, verdict wording,
table formatting) below them all. Nothing imports a layer above its own.

There is no circle among the front ends either.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "admittance"

#: The front ends: modules and subpackages built on the core (everything else is the core). The package's
#: ``__init__`` reaches the add-ons only through its table of lazy names (``importlib``, not an import statement).
FRONT_ENDS = ("admittance.__main__", "admittance.cli", "admittance.frontend", "admittance.config", "admittance.robots",
              "admittance.sweep", "admittance.report", "admittance.export")

#: The layers of the command line, top first: the ``cli`` package (and ``python -m admittance``), the add-on
#: commands it hands robots and sweeps to, the shared front-end layer they all import.
COMMAND_LINE = ("admittance.__main__", "admittance.cli")
ADD_ON_COMMANDS = ("admittance.robots.cli", "admittance.robots.guarded_cli", "admittance.sweep.command")
SHARED_LAYER = "admittance.frontend"



def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement, at any depth, except those under ``if TYPE_CHECKING:``."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def import_graph() -> dict[str, set[str]]:
    """Module -> the modules of the package it imports (``from . import x`` counts as ``x`` when it is one)."""
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in _imports(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                # ``from pkg import sub`` imports the module ``pkg.sub`` when there is one, else names of ``pkg``.
                targets = [f"{target}.{a.name}" if f"{target}.{a.name}" in paths else target for a in node.names]
            deps.update(t for t in targets if t in paths and t != name)
        graph[name] = deps
    return graph


def circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = set()
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.add(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        found.append(frozenset(component))
    return found


def _within(module: str, packages: tuple[str, ...]) -> bool:
    return any(module == f or module.startswith(f + ".") for f in packages)


def is_front_end(module: str) -> bool:
    return _within(module, FRONT_ENDS)


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    """Every module ``start`` imports, directly or through others."""
    seen: set[str] = set()
    todo = [start]
    while todo:
        for w in graph[todo.pop()]:
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_graph_sees_the_imports(graph):
    # The graph is not empty by accident: known edges at module level, inside a function, and relative.
    assert "admittance.problem" in graph["admittance.builders"]
    assert "admittance.freedrive" in graph["admittance.closedloop"]  # an import inside a function
    assert "admittance.examples" in graph["admittance"]  # ``from . import examples``
    assert "admittance._svec" in graph["admittance._conic"] and "admittance._svec" in graph["admittance._ipm_cones"]
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [frozenset("abc")]


def test_no_circle_in_the_core(graph):
    core = {m: {d for d in deps if not is_front_end(d)} for m, deps in graph.items() if not is_front_end(m)}
    assert circles(core) == []


def test_no_circle_anywhere(graph):
    # the front ends too (issue #22: the cli <-> robots/cli <-> sweep/command and config <-> robots/config
    # circles are gone)
    assert circles(graph) == []


def test_the_core_does_not_import_a_front_end(graph):
    upward = sorted((m, d) for m, deps in graph.items() if not is_front_end(m) for d in deps if is_front_end(d))
    assert upward == []


def test_the_command_line_is_the_top_layer(graph):
    # Only the ``cli`` package itself (and ``python -m admittance``) imports a module of the ``cli`` package.
    assert "admittance.cli.commands" in graph["admittance.cli"]  # the graph sees the package's modules
    upward = sorted((m, d) for m, deps in graph.items() if not _within(m, COMMAND_LINE)
                    for d in deps if _within(d, COMMAND_LINE))
    assert upward == []


def test_the_add_on_commands_are_imported_by_the_command_line_only(graph):
    assert "admittance.sweep.command" in graph["admittance.cli.commands"]
    upward = sorted((m, d) for m, deps in graph.items() if not _within(m, COMMAND_LINE + ADD_ON_COMMANDS)
                    for d in deps if d in ADD_ON_COMMANDS)
    assert upward == []


def test_the_shared_layer_is_below_every_command(graph):
    # The add-ons use the shared layer, and it reaches none of the commands, not even through other modules.
    for add_on in ADD_ON_COMMANDS:
        assert SHARED_LAYER in graph[add_on], add_on
    above = sorted(m for m in reachable(graph, SHARED_LAYER) if _within(m, COMMAND_LINE + ADD_ON_COMMANDS))
    assert above == []
