"""autopilot.ccore only finds and loads the built C library (issue 23, item 3): importing or
loading it runs no make and reads nothing of tools/; a missing, stale, foreign or broken
library is one CCoreUnavailable (an OSError), which auv-sim run --core c and auv-sil --core c
report as one line with exit 2. The library itself is built by tools/setup and, for the tests,
by tests/support/cbuild.py."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot import ccore
from tests.support.cbuild import require_c_core

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable

#: run in a child: import ccore, load both builds, then load with $AUV_CORE_LIB missing; every
#: file opened, every process started (audit events) and every module from tools/ is reported
_PROBE = r"""
import json, os, sys
ROOT, missing = sys.argv[1], sys.argv[2]
opened, spawned = [], []
def hook(ev, args):
    if ev == "open" and isinstance(args[0], (str, bytes, os.PathLike)):
        opened.append(os.path.abspath(os.fsdecode(args[0])))
    elif ev in ("subprocess.Popen", "os.system", "os.exec", "os.posix_spawn", "os.spawn",
                "os.fork", "os.forkpty"):
        spawned.append(ev)
sys.addaudithook(hook)
import autopilot.ccore as c
after_import = list(opened)
loaded = [c.load(r).real for r in ("double", "float")]
os.environ["AUV_CORE_LIB"] = missing
c._libs.clear()
try:
    c.load("double")
    err = None
except c.CCoreUnavailable as exc:
    err = str(exc)
tools = os.path.join(ROOT, "tools") + os.sep
mods = [m for m, v in sys.modules.items()
        if (getattr(v, "__file__", None) or "").startswith(tools)]
print(json.dumps({"opened_at_import": after_import, "opened": opened, "spawned": spawned,
                  "loaded": loaded, "err": err, "tools_modules": mods}))
"""


def _env(**over: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ccore.LIB_ENV.values()}
    env.update(over)
    return env


def test_import_and_load_run_no_make_and_read_nothing_of_tools(tmp_path: Path) -> None:
    """A fake make first on PATH records any call: importing ccore, loading both builds and
    failing on a missing $AUV_CORE_LIB call none, start no process and open no file of tools/
    (the old import ran gen_c_params.py by path and make -C firmware_c shared)."""
    require_c_core(module=False)
    calls = tmp_path / "make_calls"
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "make").write_text(f"#!/bin/sh\necho \"$@\" >> {calls}\nexit 1\n")
    (fake / "make").chmod(0o755)
    missing = tmp_path / "nowhere" / "libauvcore_double.so"
    r = subprocess.run([PY, "-c", _PROBE, str(ROOT), str(missing)], capture_output=True,
                       text=True, timeout=60, cwd=tmp_path,
                       env=_env(PATH=f"{fake}{os.pathsep}{os.environ.get('PATH', '')}"))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert not calls.exists(), calls.read_text()
    assert out["spawned"] == []
    tools = str(ROOT / "tools") + os.sep
    assert [p for p in out["opened"] if p.startswith(tools)] == []
    assert out["tools_modules"] == []
    # nothing of firmware_c is opened at import either (the library only when loaded)
    assert [p for p in out["opened_at_import"] if "firmware_c" in p] == []
    assert out["loaded"] == ["double", "float"]
    assert out["err"] is not None and str(missing) in out["err"]
    assert "make -C firmware_c shared" in out["err"] and "\n" not in out["err"]


@pytest.mark.parametrize("cmd", [["sim_plant.cli", "run"], ["sim_plant.processes.sil"]],
                         ids=["auv-sim-run", "auv-sil"])
def test_cli_core_c_without_library_is_one_line_exit_2(tmp_path: Path, cmd: list[str]) -> None:
    """$AUV_CORE_LIB names a missing file: one line on stderr naming it and what to run, exit 2,
    and auv-sil starts no child (its --out is not even created)."""
    missing = tmp_path / "libauvcore_double.so"
    out = tmp_path / "out"
    r = subprocess.run([PY, "-m", *cmd, "--core", "c", "--duration", "1", "--out", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path,
                       env=_env(AUV_CORE_LIB=str(missing)))
    prog = "auv-sim" if cmd[0] == "sim_plant.cli" else "auv-sil"
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"{prog}: error: the C core is not built")
    assert str(missing) in lines[0] and "make -C firmware_c shared" in lines[0]
    if prog == "auv-sil":
        assert not out.exists()


def _fake_tree(tmp_path: Path) -> Path:
    """A firmware_c with one source and a copy of the real double library in build/."""
    require_c_core(module=False)
    fw = tmp_path / "firmware_c"
    (fw / "src").mkdir(parents=True)
    (fw / "build").mkdir()
    (fw / "src" / "auv_core.c").write_text("/* a source */\n")
    shutil.copy2(ccore.FIRMWARE_DIR / "build" / "libauvcore_double.so", fw / "build")
    return fw


def test_a_build_older_than_a_source_is_refused(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    fw = _fake_tree(tmp_path)
    so = fw / "build" / "libauvcore_double.so"
    monkeypatch.setattr(ccore, "FIRMWARE_DIR", fw)
    monkeypatch.delenv("AUV_CORE_LIB", raising=False)
    os.utime(so, (1_000_000, 1_000_000))
    with pytest.raises(ccore.CCoreUnavailable, match=r"stale .*src/auv_core\.c"):
        ccore.CLib("double")
    os.utime(fw / "src" / "auv_core.c", (999_000, 999_000))
    assert ccore.CLib("double").so == so  # up to date again: loads


def test_an_explicit_library_is_found_and_not_dated(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """$AUV_CORE_LIB as a directory or a file; an installed library has no sources beside it:
    its age is not checked."""
    fw = _fake_tree(tmp_path)
    so = fw / "build" / "libauvcore_double.so"
    os.utime(so, (1_000_000, 1_000_000))  # older than every source of the repository
    monkeypatch.setenv("AUV_CORE_LIB", str(fw / "build"))
    assert ccore.lib_path("double") == so
    assert ccore.CLib("double").so == so
    monkeypatch.setenv("AUV_CORE_LIB", str(so))
    assert ccore.lib_path("double") == so
    assert ccore.lib_path("float") == ccore.FIRMWARE_DIR / "build" / "libauvcore_float.so"
    monkeypatch.setenv("AUV_CORE_LIB_FLOAT", str(tmp_path))
    assert ccore.lib_path("float") == tmp_path / "libauvcore_float.so"


def test_a_file_that_is_no_library_is_refused(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    bad = tmp_path / "libauvcore_double.so"
    bad.write_bytes(b"not an ELF file\n")
    monkeypatch.setenv("AUV_CORE_LIB", str(bad))
    with pytest.raises(ccore.CCoreUnavailable, match="cannot be loaded"):
        ccore.CLib("double")


@pytest.mark.parametrize("real", ["double", "float"])
def test_a_library_of_another_parameter_table_is_refused(real: str,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """params.toml changed (one default, one bound) but the library was not rebuilt."""
    require_c_core(module=False)
    so = ccore.FIRMWARE_DIR / "build" / f"libauvcore_{real}.so"
    assert ccore.param_table_mismatches(ccore.CLib(real, path=so).lib, real) == []
    table = dict(ccore.PARAM_TABLE)
    name = "FLT_Z_S"
    table[name] = dataclasses.replace(table[name], default=table[name].default + 0.25)
    monkeypatch.setattr(ccore, "PARAM_TABLE", table)
    with pytest.raises(ccore.CCoreUnavailable, match=rf"another parameter table.*{name} default"):
        ccore.CLib(real, path=so)
    table[name] = dataclasses.replace(ccore.PARAM_TABLE[name], default=table[name].default - 0.25,
                                      max=table[name].max * 2)
    with pytest.raises(ccore.CCoreUnavailable, match=rf"{name} max"):
        ccore.CLib(real, path=so)


def test_a_library_of_another_abi_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """A mirror that no longer matches the library's offsetof table (a member dropped)."""
    require_c_core(module=False)
    so = ccore.FIRMWARE_DIR / "build" / "libauvcore_double.so"
    real_structs = ccore._structs

    def short(real_t):
        s = real_structs(real_t)
        s["Meas"] = type("Meas_", (ccore.ct.Structure,),
                         {"_fields_": s["Meas"]._fields_[:-1]})
        return s

    monkeypatch.setattr(ccore, "_structs", short)
    with pytest.raises(ccore.CCoreUnavailable, match=r"another ABI.*auv_measurement"):
        ccore.CLib("double", path=so)
