"""The C core's shared libraries for the tests: ``make -C firmware_c shared``, once per test
process. :mod:`autopilot.ccore` only loads them (it never builds), so the suite builds what it
flies itself: tests/conftest.py's session fixture for every file (subprocess runs of
``--core c`` too), and :func:`require_c_core` at the top of the files that load the library at
collection (tests/test_c_*.py), so that each of them also runs alone.

make is serialised across test processes by a lock file (several pytest runs in one working
tree must not write the same ``.so`` at once); make itself rebuilds only what is stale.
"""

from __future__ import annotations

import fcntl
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.support import require as _require

FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "firmware_c"
TARGET = "shared"  # build/libauvcore_{double,float}.so, what autopilot.ccore loads
#: this process's build: [] not tried yet, [None] built, [(why, tool_missing)] not built
_outcome: list[tuple[str, bool] | None] = []


def build() -> tuple[str, bool] | None:
    """Run ``make -C firmware_c shared`` once in this process. None when the libraries are up
    to date, else ``(why, tool_missing)``: make or a C compiler is absent (True), or the build
    failed (False, the tail of make's output in ``why``)."""
    if _outcome:
        return _outcome[0]
    res: tuple[str, bool] | None
    if shutil.which("make") is None:
        res = ("make is not installed (./tools/setup --test installs the C tools)", True)
    elif shutil.which("cc") is None and shutil.which("gcc") is None:
        res = ("no C compiler (cc / gcc; ./tools/setup --test installs it)", True)
    else:
        (FIRMWARE_DIR / "build").mkdir(exist_ok=True)
        with open(FIRMWARE_DIR / "build" / ".make.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            r = subprocess.run(["make", "-C", str(FIRMWARE_DIR), TARGET], capture_output=True,
                               text=True, timeout=600)
        tail = "\n".join((r.stdout + r.stderr).strip().splitlines()[-30:])
        res = None if r.returncode == 0 else (
            f"make -C firmware_c {TARGET} failed (exit {r.returncode}):\n{tail}", False)
    _outcome.append(res)
    return res


def require_c_core(*, module: bool = True) -> None:
    """The C core's libraries are built (:func:`build`), else: a missing tool skips (fails
    under AUV_CI_STRICT=1), a failed build fails. ``module``: called at a module's top."""
    __tracebackhide__ = True
    res = build()
    if res is None:
        return
    why, tool_missing = res
    if tool_missing:
        _require.missing(f"the C core cannot be built: {why}", module=module)
    pytest.fail(why, pytrace=False)
