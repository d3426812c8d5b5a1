"""Run tests/test_can_vcan.py and tests/test_sil_can_vcan.py on real SocketCAN even when this
kernel has none: through
tools/with-vcan (a User-Mode Linux guest with vcan0, see ../shared/notes/vcan-uml.md).

Skipped when vcan0 exists here (then test_can_vcan.py runs natively in this same session), when
already inside the guest, or when no guest can be had (not root and no linux.uml), with the
reason. ``AUV_CAN_UML=0`` skips it too.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _skip_reason() -> str | None:
    if os.environ.get("AUV_CAN_UML") == "0":
        return "AUV_CAN_UML=0"
    if os.environ.get("WITH_VCAN_GUEST"):
        return "already inside the tools/with-vcan guest"
    if os.path.exists("/sys/class/net/vcan0"):
        return "vcan0 exists on this kernel: tests/test_can_vcan.py runs natively"
    if shutil.which("linux.uml") is None and (os.geteuid() != 0 or shutil.which("apt-get") is None):
        return "no vcan0, no linux.uml and cannot install user-mode-linux (not root)"
    return None


def test_vcan_integration_suite_through_with_vcan() -> None:
    reason = _skip_reason()
    if reason:
        print(f"tests/test_can_uml.py skipped: {reason}")
        pytest.skip(reason)
    t0 = time.monotonic()
    r = subprocess.run(
        [str(ROOT / "tools" / "with-vcan"), "--timeout", "400", "--", sys.executable, "-m",
         "pytest", "-q", "-p", "no:cacheprovider", "-rs", "tests/test_can_vcan.py",
         "tests/test_sil_can_vcan.py"],
        cwd=ROOT, capture_output=True, text=True, timeout=460)
    dt = time.monotonic() - t0
    print(r.stdout[-3000:], r.stderr[-2000:], f"({dt:.1f} s)")
    assert "mode=" in r.stderr
    assert r.returncode == 0, f"with-vcan status {r.returncode}\n{r.stdout}\n{r.stderr}"
    assert "passed" in r.stdout and "skipped" not in r.stdout, r.stdout
