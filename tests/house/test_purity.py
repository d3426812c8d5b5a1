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


# --- the flight software as a whole (autopilot/, the runtime included) -----------------------
#: what the flight software must never import: the simulator and the simulator's dependencies
NOT_FLIGHT = {"sim_plant", "matplotlib", "dask", "distributed", "scipy"}


def _imports(path: pathlib.Path) -> list[str]:
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append(node.module)
    return out


def test_flight_software_imports_nothing_of_the_simulator() -> None:
    """Every module under autopilot/ (the runtime and the C binding included), at any nesting
    (function-level imports too)."""
    mods = list(CORE_DIR.rglob("*.py"))
    assert any(p.parent.name == "runtime" for p in mods)
    for path in mods:
        for n in _imports(path):
            assert n.split(".")[0] not in NOT_FLIGHT, f"{path.relative_to(CORE_DIR)} imports {n}"


_BLOCKER = r"""
import importlib.abc, sys
BLOCK = {"sim_plant", "matplotlib", "dask", "distributed", "scipy"}
class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCK:
            raise ImportError(f"{name} is not a flight dependency")
        return None
sys.meta_path.insert(0, Blocker())
"""


def test_every_flight_module_imports_without_the_simulator() -> None:
    code = _BLOCKER + (
        "import pkgutil, importlib, autopilot\n"
        "names = [m.name for m in pkgutil.walk_packages(autopilot.__path__, 'autopilot.')]\n"
        "for n in names: importlib.import_module(n)\n"
        "print(len(names))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.strip()) >= 15


def test_autopilot_flies_without_the_simulator(tmp_path: pathlib.Path) -> None:
    """auv-autopilot with sim_plant and matplotlib unimportable in its process flies a lockstep
    run against auv-plant (a separate process) to the end."""
    import json

    from tests.support.sil_util import wait_file

    ready = tmp_path / "ready.json"
    code = _BLOCKER + (
        "from autopilot.runtime.main import main\n"
        f"sys.exit(main(['--duration=1', '--arm', '--plant-port=0', '--gcs-port=0', "
        f"'--ready-file={ready}', '--out={tmp_path / 'ap'}']))\n"
    )
    ap = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    try:
        port = wait_file(ready, 60.0, ap)["plant_port"]
        pl = subprocess.run([sys.executable, "-m", "sim_plant.processes.plant_node", "--duration=1",
                             f"--autopilot=127.0.0.1:{port}", f"--out={tmp_path / 'pl'}"],
                            capture_output=True, text=True, timeout=120)
        assert pl.returncode == 0, pl.stderr
        assert ap.wait(60) == 0, ap.stderr.read()
    finally:
        if ap.poll() is None:
            ap.kill()
    s = json.loads((tmp_path / "ap" / "summary.json").read_text())
    assert s["steps"] == 200 and s["finite"]
