"""The test suite's layout (issue 23, item 6): tests in folders by layer, the shared helpers in
tests/support/ only, and no ``sys.path`` surgery in tools/ or tests/ (the packages come from
the project's install; a tool's own folder is on its path when it runs as a script; the tests
import ``tests.support`` and ``tools`` from the repository root, which pytest puts first)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAYERS = {"core", "runtime", "sim", "c", "sil_can", "studies", "house"}


def _sys_path_edits(path: Path) -> list[int]:
    """The lines of ``path`` that change ``sys.path`` (insert, append, extend, assignment)."""
    tree = ast.parse(path.read_text(), str(path))
    lines = []
    for node in ast.walk(tree):
        target = None
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            target = node.func.value
        elif isinstance(node, (ast.Assign, ast.AugAssign)):
            target = node.targets[0] if isinstance(node, ast.Assign) else node.target
        if (isinstance(target, ast.Attribute) and target.attr == "path"
                and isinstance(target.value, ast.Name) and target.value.id == "sys"):
            lines.append(node.lineno)
    return sorted(lines)


def test_the_scan_sees_each_form(tmp_path: Path) -> None:
    f = tmp_path / "x.py"
    f.write_text("import sys\nsys.path.insert(0, 'a')\nsys.path.append('b')\nsys.path = []\n"
                 "sys.path += ['c']\nprint(sys.path)\n")
    assert _sys_path_edits(f) == [2, 3, 4, 5]


def test_no_sys_path_edits_in_tools_or_tests() -> None:
    found = {str(p.relative_to(ROOT)): n for p in sorted([*(ROOT / "tools").rglob("*.py"),
                                                         *(ROOT / "tests").rglob("*.py")])
             if (n := _sys_path_edits(p))}
    assert not found, found


def test_tests_sit_in_their_layers() -> None:
    tests = ROOT / "tests"
    assert not list(tests.glob("test_*.py")), "a test file outside the layer folders"
    folders = {p.name for p in tests.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert folders == LAYERS | {"support"}, folders
    for layer in LAYERS:
        assert list((tests / layer).glob("test_*.py")), f"tests/{layer}/ holds no test"
    # one helper place: no test imports another test module
    for p in tests.rglob("test_*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert not node.module.split(".")[-1].startswith("test_"), (p, node.module)
