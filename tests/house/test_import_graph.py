"""No import circles among the project's modules; the flight software imports nothing of the
simulator or of tools/ (issue 23, item 4).

The graph is read from the source with :mod:`ast`, not from a running interpreter, so every
import counts: module-level ones and those inside functions, methods or ``try`` blocks (a
function-level import hides a circle until the function runs; it does not remove it). What is
an edge, from module M:

- ``import a.b.c`` and ``from a.b.c import X``: M -> a.b.c (a package's node is its
  ``__init__.py``);
- ``from a.b import c``: M -> a.b.c when ``a/b/c.py`` (or ``a/b/c/``) exists, else M -> a.b
  (where the name c is defined: the package's ``__init__``);
- relative imports are resolved against M's package (``from . import x`` in a package's
  ``__init__`` is relative to that package);
- imports under ``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``) are skipped: they never run.

The parent packages an import initialises on the way (``a``, ``a.b`` for ``a.b.c``, and ``a.b``
for ``from a.b import c`` when c is a module) are not edges: every module depends on its own
packages that way, so a package's ``__init__`` importing one of its modules would otherwise be a
circle with every sibling module that says ``from . import other``. Only modules of
``autopilot/`` and ``sim_plant/`` are nodes; third-party and standard-library imports are
dropped.
"""

from __future__ import annotations

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[2]
PACKAGES = ("autopilot", "sim_plant")


def module_name(path: pathlib.Path) -> str:
    """The dotted name of a source file under ROOT (a package's ``__init__.py`` is the
    package)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules() -> dict[str, pathlib.Path]:
    """Every module of the project packages, by dotted name."""
    out: dict[str, pathlib.Path] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            out[module_name(path)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    """Whether an ``if`` test is ``TYPE_CHECKING`` or ``typing.TYPE_CHECKING``."""
    if isinstance(test, ast.Name):
        return test.id == "TYPE_CHECKING"
    return isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"


class _ImportCollector(ast.NodeVisitor):
    """Collects ``(level, module, names)`` of every import that can run, at any nesting."""

    def __init__(self) -> None:
        self.found: list[tuple[int, str | None, list[str]]] = []

    def visit_If(self, node: ast.If) -> None:  # noqa: N802 (ast.NodeVisitor's naming)
        """Skip the body of ``if TYPE_CHECKING:`` (its ``else`` runs and is kept)."""
        if _is_type_checking(node.test):
            for child in node.orelse:
                self.visit(child)
            return
        self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:  # noqa: N802
        """``import a.b.c [as x]``: the module a.b.c."""
        for alias in node.names:
            self.found.append((0, alias.name, []))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:  # noqa: N802
        """``from [.]*mod import names``."""
        self.found.append((node.level, node.module, [a.name for a in node.names]))


def imports_of(source: str) -> list[tuple[int, str | None, list[str]]]:
    """The imports in ``source`` that can run: ``(level, module, names)``."""
    collector = _ImportCollector()
    collector.visit(ast.parse(source))
    return collector.found


def _resolve(importer: str, is_package: bool, level: int, module: str | None) -> str:
    """The absolute name ``from <level dots><module>`` means inside ``importer``."""
    if level == 0:
        assert module is not None
        return module
    base = importer.split(".")
    if not is_package:
        base = base[:-1]  # a module's package
    if level > 1:
        base = base[: len(base) - (level - 1)]
    assert base, f"{importer}: relative import beyond the top-level package"
    return ".".join(base + ([module] if module else []))


def edges_of(importer: str, path: pathlib.Path, known: set[str]) -> set[str]:
    """The project modules ``importer`` (at ``path``) imports, by the rules of the module
    docstring."""
    is_package = path.name == "__init__.py"
    out: set[str] = set()
    for level, module, names in imports_of(path.read_text()):
        target = _resolve(importer, is_package, level, module)
        if not names:  # import a.b.c
            out.add(target)
        for name in names:
            sub = f"{target}.{name}"
            out.add(sub if sub in known else target)
    out.discard(importer)
    return out & known


def import_graph() -> dict[str, set[str]]:
    """The project's import graph: module -> the project modules it imports."""
    mods = project_modules()
    known = set(mods)
    return {name: edges_of(name, path, known) for name, path in mods.items()}


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            comp = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                comp.append(top)
                if top == node:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(out)


def find_cycles(graph: dict[str, set[str]], limit: int = 200) -> list[list[str]]:
    """Every elementary circle of the graph (up to ``limit``) as a chain ``[a, b, ..., a]``
    starting at its smallest module name: each start s of a component is searched for paths
    back to s through larger names only, so each circle is found once."""
    cycles: list[list[str]] = []
    for comp in strongly_connected(graph):
        members = set(comp)
        for start in comp:
            allowed = {m for m in members if m >= start}

            def walk(node: str, path: list[str], start: str = start,
                     allowed: set[str] = allowed) -> None:
                for nxt in sorted(graph[node] & allowed):
                    if nxt == start:
                        cycles.append(path + [start])
                    elif nxt not in path and len(cycles) < limit:
                        walk(nxt, path + [nxt])

            walk(start, [start])
    return cycles[:limit]


# --- the graph reader itself -------------------------------------------------------------------
def test_reader_sees_function_level_relative_and_skips_type_checking(tmp_path: pathlib.Path) -> None:
    """The rules on a small package: a function-level relative import is an edge, a
    ``TYPE_CHECKING`` one is not, ``from . import mod`` reaches the module, and a circle is
    reported as a chain."""
    src = (
        "from typing import TYPE_CHECKING\n"
        "import os\n"
        "if TYPE_CHECKING:\n    from .c import C\n"
        "def f():\n    from . import b\n    return b\n"
    )
    assert imports_of(src) == [(0, "typing", ["TYPE_CHECKING"]), (0, "os", []), (1, None, ["b"])]
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text(src)
    (pkg / "b.py").write_text("from . import VERSION\ndef g():\n    import p.a\n")
    (pkg / "c.py").write_text("from .a import f\n")
    known = {"p", "p.a", "p.b", "p.c"}
    assert _resolve("p.a", False, 1, None) == "p"
    assert _resolve("p.sub", True, 1, "x") == "p.sub.x"
    assert _resolve("p.sub.m", False, 2, "x") == "p.x"
    edges = {"p.a": edges_of("p.a", pkg / "a.py", known),
             "p.b": edges_of("p.b", pkg / "b.py", known),
             "p.c": {"p.a"}}
    assert edges["p.a"] == {"p.b"}  # not p.c: that import is TYPE_CHECKING only
    assert edges["p.b"] == {"p", "p.a"}  # VERSION is a name of p's __init__
    assert find_cycles(edges) == [["p.a", "p.b", "p.a"]]
    # two circles through one module, and one through three: each reported once
    g = {"a": {"b", "c"}, "b": {"a"}, "c": {"d"}, "d": {"a"}, "e": {"a"}}
    assert find_cycles(g) == [["a", "b", "a"], ["a", "c", "d", "a"]]
    assert strongly_connected(g) == [["a", "b", "c", "d"]]


def test_the_graph_is_the_whole_project() -> None:
    """The graph holds every module and the imports it should (a reader that saw nothing would
    find no circle)."""
    graph = import_graph()
    assert len(graph) >= 60, sorted(graph)
    # a module-level import, a function-level one, a relative one
    assert "autopilot.cycle" in graph["sim_plant.closed_loop"]
    assert "autopilot.runtime.servo_codec" in graph["sim_plant.processes.harness._bus"]
    assert "autopilot.core" in graph["autopilot"]
    assert sum(len(v) for v in graph.values()) >= 200


# --- the properties --------------------------------------------------------------------------
def test_no_import_circles() -> None:
    """No circle among the modules of autopilot/ and sim_plant/, function-level imports
    included."""
    graph = import_graph()
    cycles = sorted(find_cycles(graph), key=lambda c: (len(c), c))  # the shortest first
    groups = strongly_connected(graph)
    assert not cycles, (
        f"{len(cycles)} import circle(s) (at most 200 listed) in {len(groups)} group(s) of "
        "modules importing each other:\n" + "\n".join(" <-> ".join(g) for g in groups)
        + "\nthe circles:\n" + "\n".join(" -> ".join(c) for c in cycles))


#: top-level names the flight software must never import (tests/house/test_purity.py holds the
#: simulator's third-party dependencies)
NOT_FLIGHT = {"sim_plant", "tools"}


def test_flight_software_imports_neither_simulator_nor_tools() -> None:
    """No module under autopilot/ imports sim_plant or tools, at any nesting."""
    bad = []
    for name, path in project_modules().items():
        if not name.startswith("autopilot"):
            continue
        for level, module, _names in imports_of(path.read_text()):
            if level == 0 and module and module.split(".")[0] in NOT_FLIGHT:
                bad.append(f"{name} imports {module}")
    assert not bad, bad


#: a string that names tools/ or a module or file of it as a whole (a path part ``"tools"``,
#: ``"tools/x.py"``, ``"tools.x"``, ``"gen_c_params.py"``), as loading one by path or by name
#: needs; a message or docstring that mentions ``python tools/gen_c_params.py`` is not one
_TOOLS_NAME = re.compile(r"(\.{1,2}/)?tools/?|(\.{1,2}/)?tools/\S+|tools(\.\w+)+|gen_c_params(\.py)?")


def tool_references(source: str) -> list[str]:
    """The string constants of ``source`` that name tools/ or a part of it (see _TOOLS_NAME)."""
    return [n.value for n in ast.walk(ast.parse(source))
            if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and _TOOLS_NAME.fullmatch(n.value.strip())]


def test_flight_software_loads_no_tool_by_path() -> None:
    """No module under autopilot/ loads tools/gen_c_params.py (or any file of tools/) by path or
    by name: the flight software installs alone, without the repository's tools/ (issue 23
    item 3)."""
    planted = 'gen = ROOT / "tools" / "gen_c_params.py"\nspec = spec_from_file_location("g", gen)\n'
    assert sorted(tool_references(planted)) == ["gen_c_params.py", "tools"]
    assert tool_references('raise E("regenerate (python tools/gen_c_params.py) and ...")') == []
    bad = {name: refs for name, path in project_modules().items()
           if name.startswith("autopilot") and (refs := tool_references(path.read_text()))}
    assert not bad, f"autopilot/ names files of tools/: {bad}"
