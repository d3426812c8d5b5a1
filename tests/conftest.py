"""Shared test helpers, and the CI switch: under ``AUV_CI_STRICT=1`` (set by ``.ci/run``) a
test that skips for a missing tool FAILS with the same reason (tests/support/require.py)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from autopilot import Params, core
from autopilot.params import preset_values
from tests.support import cbuild as _cbuild
from tests.support import require as _require

_COLLECTED = pytest.StashKey[set]()
_TOOL_SKIPS = pytest.StashKey[list]()


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "auv_covered_by(path, reason): the resource is missing here but the test "
        "file `path` runs this one elsewhere (tests/support/require.py: covered_by)")
    config.stash[_TOOL_SKIPS] = []


def _strict(rep: pytest.TestReport | pytest.CollectReport, excinfo, config) -> None:
    """A skip for a missing tool: a failure with the same reason under AUV_CI_STRICT=1, noted
    for the summary otherwise. Deliberate skips (_require.NotMissing) and xfails stay."""
    if not rep.skipped or hasattr(rep, "wasxfail"):
        return
    if excinfo is not None and excinfo.errisinstance(_require.NotMissing):
        return
    lr = rep.longrepr
    reason = lr[2] if isinstance(lr, tuple) else str(lr)
    reason = reason.removeprefix("Skipped: ")
    if _require.STRICT:
        rep.outcome = "failed"
        rep.longrepr = _require.STRICT_PREFIX + reason
    else:
        config.stash.get(_TOOL_SKIPS, []).append(reason)


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    rep = yield
    _strict(rep, call.excinfo, item.config)
    return rep


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_make_collect_report(collector: pytest.Collector):
    rep = yield
    call = getattr(rep, "call", None)
    _strict(rep, call.excinfo if call is not None else None, collector.config)
    return rep


def pytest_collection_finish(session: pytest.Session) -> None:
    session.config.stash[_COLLECTED] = {Path(i.path).resolve() for i in session.items}


_UML_TEST = "test_can_uml.py::test_vcan_integration_suite_through_with_vcan"


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config,
                                  items: list[pytest.Item]) -> None:
    """tests/sil_can/test_can_uml.py's guest suite (about 6 minutes in a User-Mode Linux guest, mostly
    one core) starts now, in the background, and its test runs last and waits for it: the
    rest of the suite runs meanwhile on the other core. ``AUV_UML_BACKGROUND=0``: it runs in
    its place, in the foreground. Under pytest-xdist (``-n``: every worker collects the whole
    suite, in the same order) it runs in the foreground of the worker it goes to, and goes
    first, so that its six minutes start at once and the other workers share the rest."""
    uml = [i for i in items if i.nodeid.endswith(_UML_TEST)]
    if uml and hasattr(config, "workerinput"):  # a pytest-xdist worker
        items[:] = uml + [i for i in items if i not in uml]
        return
    if not uml or len(items) == 1 or os.environ.get("AUV_UML_BACKGROUND") == "0":
        return
    if _require.uml_unavailable() is not None:
        return
    items[:] = [i for i in items if i not in uml] + uml
    mod = uml[0].module
    config._auv_uml_run = mod.GuestRun()  # type: ignore[attr-defined]


def pytest_unconfigure(config: pytest.Config) -> None:
    run = getattr(config, "_auv_uml_run", None)
    if run is not None:  # an interrupted session: no guest left behind
        run.stop()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    m = item.get_closest_marker("auv_covered_by")
    if m is None:
        return
    path, reason = m.kwargs["path"], m.kwargs["reason"]
    if (Path(__file__).resolve().parents[1] / path) in item.config.stash.get(_COLLECTED, set()):
        raise _require.NotMissing(f"{reason}; covered by {path}, which runs this file elsewhere",
                                  _use_item_location=True)
    raise pytest.skip.Exception(
        f"{reason} (and {path}, which would run it elsewhere, is not in this run)",
        _use_item_location=True)


def pytest_terminal_summary(terminalreporter, exitstatus, config: pytest.Config) -> None:
    skips = config.stash.get(_TOOL_SKIPS, [])
    if skips and not _require.STRICT:
        terminalreporter.write_line(
            f"{len(skips)} skipped for a missing tool (reasons: -rs); AUV_CI_STRICT=1 (CI: "
            ".ci/run) makes them fail", yellow=True)


@pytest.fixture(scope="session", autouse=True)
def _c_core_built() -> None:
    """``make -C firmware_c shared`` once per session (tests/support/cbuild.py): autopilot.ccore only
    loads the library, never builds it. A missing tool or a failed build fails or skips only
    the tests that load the library (their CCoreUnavailable, or _cbuild.require_c_core)."""
    _cbuild.build()


@pytest.fixture
def cfg_factory():
    def make(ctrl: str = "saturated", preset: str = "paper", **over: float) -> core.CoreConfig:
        """A config of the controller ``ctrl`` with the table's ``preset`` (the paper's law by
        default: these tests check its equations) and the overrides ``over``."""
        p = preset_values(preset)
        p["CTRL_TYPE"] = core.controller_id(ctrl)
        p.update(over)
        return core.make_config(Params(p))

    return make


def close(a: float, b: float, rel: float = 1e-12, abs_: float = 1e-12) -> bool:
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


@pytest.fixture
def procs():
    """Child processes started in their own process groups, all killed at the end of the test
    (``_sil_util.Procs``)."""
    from tests.support.sil_util import Procs

    p = Procs()
    yield p
    p.close()
