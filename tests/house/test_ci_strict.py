"""The CI switch AUV_CI_STRICT=1 (tests/conftest.py, tests/support/require.py): a test that would skip
for a missing tool fails instead, with the same reason; deliberate skips and xfails stay.

Each case runs pytest in a subprocess on generated test files, with this suite's own
tests/conftest.py loaded as a plugin, once without the switch and once with it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]  # tests.conftest and tests.support import from here
NO_TOOL = "auv-no-such-tool-3f9c"

CASES = f'''
import pytest
from tests.support.require import covered_by, needs_module, needs_tool, not_missing, require

def test_needs_tool():
    needs_tool("{NO_TOOL}", "{NO_TOOL} is not installed")

def test_require_path():
    require("/nonexistent/{NO_TOOL}.h", "lib{NO_TOOL}-dev is not installed")

def test_needs_module():
    needs_module("auv_no_such_module_3f9c", "auv_no_such_module_3f9c not installed")

def test_plain_skip():  # an ad-hoc pytest.skip: counted as a missing tool
    pytest.skip("plain skip: no widget")

def test_importorskip():
    pytest.importorskip("auv_no_such_module_3f9c", reason="importorskip: no module")

@pytest.mark.skipif(True, reason="skipif mark: no gadget")
def test_skipif_mark():
    pass

@pytest.fixture(scope="module")
def tool():
    pytest.skip("fixture: no compiler")

def test_fixture_skip(tool):
    pass

def test_deliberate():
    not_missing("deliberate: runs elsewhere")

@pytest.mark.xfail(reason="known", strict=True)
def test_xfail():
    assert False

def test_passes():
    assert True

@covered_by("{{here}}/test_other.py", "no bus here")
def test_covered_by_a_collected_file():
    pass

@covered_by("{{here}}/test_absent.py", "no bus here")
def test_covered_by_a_file_not_in_the_run():
    pass
'''

MODULE_LEVEL = f'''
from tests.support.require import needs_tool
needs_tool("{NO_TOOL}", "module level: {NO_TOOL} absent", module=True)

def test_never_collected():
    pass
'''

FUNCTION_LEVEL = {
    "test_needs_tool": f"{NO_TOOL} is not installed",
    "test_require_path": f"lib{NO_TOOL}-dev is not installed",
    "test_needs_module": "auv_no_such_module_3f9c not installed",
    "test_plain_skip": "plain skip: no widget",
    "test_importorskip": "importorskip: no module",
    "test_skipif_mark": "skipif mark: no gadget",
    "test_fixture_skip": "fixture: no compiler",
    "test_covered_by_a_file_not_in_the_run": "test_absent.py, which would run it elsewhere",
}


def run_pytest(tmp: Path, strict: bool, *files: str) -> tuple[int, dict[str, tuple[str, str]]]:
    """Exit status and {test name: (outcome, message)} of a pytest run on ``files``."""
    env = {k: v for k, v in os.environ.items() if k != "AUV_CI_STRICT"}
    if strict:
        env["AUV_CI_STRICT"] = "1"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    xml = tmp / f"junit-{int(strict)}.xml"
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "tests.conftest",
         "-c", str(tmp / "pytest.ini"), "--rootdir", str(tmp), f"--junitxml={xml}", *files],
        cwd=tmp, env=env, capture_output=True, text=True, timeout=120)
    print(r.stdout[-3000:], r.stderr[-2000:])
    out = {}
    for case in ET.parse(xml).getroot().iter("testcase"):
        kids = [k for k in case if k.tag in ("failure", "error", "skipped")]
        outcome, msg = ((kids[0].tag, f"{kids[0].get('message', '')}\n{kids[0].text or ''}")
                        if kids else ("passed", ""))
        out[case.get("name") or case.get("classname")] = (outcome, msg)
    return r.returncode, out


@pytest.fixture
def cases(tmp_path: Path) -> Path:
    (tmp_path / "pytest.ini").write_text("[pytest]\n")
    (tmp_path / "test_cases.py").write_text(
        textwrap.dedent(CASES).replace("{here}", str(tmp_path)))
    (tmp_path / "test_other.py").write_text("def test_other():\n    assert True\n")
    (tmp_path / "test_module_level.py").write_text(textwrap.dedent(MODULE_LEVEL))
    return tmp_path


def test_without_the_switch_a_missing_tool_skips(cases: Path) -> None:
    rc, out = run_pytest(cases, False, "test_cases.py", "test_other.py")
    assert rc == 0, out
    for name, reason in FUNCTION_LEVEL.items():
        assert out[name][0] == "skipped" and reason in out[name][1], (name, out[name])
    assert out["test_deliberate"][0] == "skipped"
    assert out["test_covered_by_a_collected_file"][0] == "skipped"
    assert out["test_xfail"][0] == "skipped"  # junit reports an xfail as skipped
    assert out["test_passes"][0] == "passed" and out["test_other"][0] == "passed"


def test_with_the_switch_a_missing_tool_fails_with_the_reason(cases: Path) -> None:
    rc, out = run_pytest(cases, True, "test_cases.py", "test_other.py")
    assert rc == 1, out
    for name, reason in FUNCTION_LEVEL.items():
        outcome, msg = out[name]
        assert outcome in ("failure", "error"), (name, out[name])  # error: fixture / setup
        assert "AUV_CI_STRICT=1" in msg and reason in msg, (name, msg)
    # not about a missing tool: still skipped / xfailed / passed
    assert out["test_deliberate"][0] == "skipped"
    assert "NotMissing: deliberate: runs elsewhere" in out["test_deliberate"][1]
    assert out["test_covered_by_a_collected_file"][0] == "skipped"
    assert "covered by" in out["test_covered_by_a_collected_file"][1]
    assert out["test_xfail"][0] == "skipped"
    assert out["test_passes"][0] == "passed" and out["test_other"][0] == "passed"


def test_a_module_level_skip_is_a_collection_error_under_the_switch(cases: Path) -> None:
    rc, out = run_pytest(cases, False, "test_module_level.py")
    assert rc in (0, 5) and [o for o, _ in out.values()] == ["skipped"], out
    rc, out = run_pytest(cases, True, "test_module_level.py")
    assert rc != 0 and len(out) == 1, out
    (outcome, msg), = out.values()
    assert outcome == "error" and f"module level: {NO_TOOL} absent" in msg, out
