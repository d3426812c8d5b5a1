"""Tests that need a tool: skip locally, FAIL in CI (``AUV_CI_STRICT=1``, set by ``.ci/run``).

The rule lives in tests/conftest.py (hooks on every test and every collected module): under
``AUV_CI_STRICT=1`` any skip becomes a failure with the same reason, unless it was raised as a
:class:`NotMissing` skip (a deliberate skip that is not about a missing tool). So the plain
``pytest.skip(...)``, ``pytest.importorskip(...)`` and ``pytest.mark.skipif(...)`` already in
the suite need no change, and a skip added later without thinking fails CI rather than hiding a
layer. This module holds the helpers:

- :func:`require` / :func:`needs_tool` / :func:`needs_module`: skip (strict: fail) when a
  condition is false, an executable or file is absent, a module cannot be imported;
- :func:`not_missing` / :class:`NotMissing`: the deliberate skips, kept under strict mode;
- :func:`covered_by`: a module mark for tests whose resource (vcan0) is missing here but which
  another test runs elsewhere (tests/sil_can/test_can_uml.py runs the vcan files in a UML guest): a
  deliberate skip when that other test is in the same run and can run, else a missing tool;
- :func:`uml_unavailable`: whether tests/sil_can/test_can_uml.py can run, and why not.
"""

from __future__ import annotations

import importlib
import os
import shutil
from pathlib import Path
from types import ModuleType
from typing import NoReturn

import pytest

#: the switch: every skip for a missing tool fails instead
STRICT = os.environ.get("AUV_CI_STRICT") == "1"
STRICT_PREFIX = "AUV_CI_STRICT=1 turns this skip for a missing tool into a failure: "


class NotMissing(pytest.skip.Exception):
    """A skip that is not about a missing tool (a deliberate opt-out, a test run elsewhere):
    stays a skip under AUV_CI_STRICT=1. Reported as "NotMissing: reason"."""


NotMissing.__module__ = "builtins"  # as pytest does for Skipped: "NotMissing: ..." in reports


def missing(reason: str, *, module: bool = False) -> NoReturn:
    """Skip for a missing tool (a failure under AUV_CI_STRICT=1, see tests/conftest.py)."""
    __tracebackhide__ = True  # the skip is reported at the caller
    pytest.skip(reason, allow_module_level=module)


def not_missing(reason: str, *, module: bool = False) -> NoReturn:
    """Skip for a reason other than a missing tool: stays a skip under AUV_CI_STRICT=1."""
    __tracebackhide__ = True  # the skip is reported at the caller
    raise NotMissing(reason, allow_module_level=module)


def require(condition_or_tool: bool | str, reason: str, *, module: bool = False) -> None:
    """Go on if ``condition_or_tool`` holds (a string: an executable on PATH or an existing
    path), else skip with ``reason`` (fail under AUV_CI_STRICT=1)."""
    __tracebackhide__ = True  # the skip is reported at the caller
    if isinstance(condition_or_tool, str):
        ok = shutil.which(condition_or_tool) is not None or Path(condition_or_tool).exists()
    else:
        ok = bool(condition_or_tool)
    if not ok:
        missing(reason, module=module)


def needs_tool(name: str, reason: str | None = None, *, module: bool = False) -> str:
    """The path of executable (or file) ``name``; skip (strict: fail) when it is absent."""
    __tracebackhide__ = True  # the skip is reported at the caller
    found = shutil.which(name) or (name if Path(name).exists() else None)
    if found is None:
        missing(reason or f"{name} is not installed (./tools/setup --test installs the tools)",
                module=module)
    return found


def needs_module(name: str, reason: str | None = None, *, module: bool = False) -> ModuleType:
    """Module ``name`` imported; skip (strict: fail) when it cannot be imported."""
    __tracebackhide__ = True  # the skip is reported at the caller
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        missing(reason or f"cannot import {name}: {exc}", module=module)


def covered_by(path: str, reason: str) -> pytest.MarkDecorator:
    """Mark for a module whose resource is missing here but that ``path`` (a test file of this
    suite) runs elsewhere. At setup (tests/conftest.py): a :class:`NotMissing` skip when
    ``path`` is collected in the same session, else a skip for a missing tool."""
    return pytest.mark.auv_covered_by(path=path, reason=reason)


def uml_unavailable() -> tuple[str, str] | None:
    """Why tests/sil_can/test_can_uml.py cannot run its User-Mode Linux guest, as (kind, reason), kind
    ``"not_missing"`` (opted out, not needed) or ``"missing"`` (no way to get a guest);
    ``None`` when it can run."""
    if os.environ.get("AUV_CAN_UML") == "0":
        return "not_missing", "AUV_CAN_UML=0"
    if os.environ.get("WITH_VCAN_GUEST"):
        return "not_missing", "already inside the tools/with-vcan guest"
    if os.path.exists("/sys/class/net/vcan0"):
        return "not_missing", "vcan0 exists on this kernel: the vcan tests run natively"
    if shutil.which("linux.uml") is None and (os.geteuid() != 0 or shutil.which("apt-get") is None):
        return "missing", ("no vcan0, no linux.uml and cannot install user-mode-linux (not root); "
                           "./tools/setup installs it")
    return None


def native_vcan_mark(reason: str | None) -> list[pytest.MarkDecorator]:
    """``pytestmark`` of a file that needs vcan0 natively (tests/sil_can/test_can_vcan.py,
    tests/sil_can/test_sil_can_vcan.py), given why vcan0 is unusable here (``None``: usable). Without
    vcan0 the file is covered by tests/sil_can/test_can_uml.py, which runs it in a UML guest, when that
    guest can be had; otherwise it is a missing tool (strict: fail)."""
    if reason is None:
        return []
    if uml_unavailable() is None:
        return [covered_by("tests/sil_can/test_can_uml.py", reason)]
    return [pytest.mark.skipif(True, reason=reason)]
