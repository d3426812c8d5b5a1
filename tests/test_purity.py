"""The core is pure: no socket, pymavlink or python-can anywhere in it."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import autopilot

FORBIDDEN = {"socket", "pymavlink", "can", "serial", "asyncio", "selectors", "subprocess"}
CORE_DIR = pathlib.Path(autopilot.__file__).parent
#: Modules of the package that are not the core: the I/O runtime and the C binding's loader.
NOT_CORE = {"runtime", "ccore.py"}


def core_modules() -> list[pathlib.Path]:
    return [p for p in CORE_DIR.rglob("*.py") if p.relative_to(CORE_DIR).parts[0] not in NOT_CORE]


def test_core_source_imports_no_io() -> None:
    mods = core_modules()
    assert len(mods) >= 6, mods
    for path in mods:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for n in names:
                assert n.split(".")[0] not in FORBIDDEN, f"{path.name} imports {n}"


def test_importing_core_loads_no_io_module() -> None:
    code = (
        "import sys, autopilot, autopilot.core, autopilot.guidance, autopilot.fuzzy;"
        "bad = [m for m in ('socket', 'pymavlink', 'can') if m in sys.modules];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
