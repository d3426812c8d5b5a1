"""Run tests/sil_can/test_can_vcan.py, tests/sil_can/test_sil_can_vcan.py and tests/sil_can/test_dronecan_vcan.py on
real SocketCAN even when this
kernel has none: through
tools/with-vcan (a User-Mode Linux guest with vcan0, see ../shared/notes/vcan-uml.md).

Skipped, deliberately (a skip that stays one under AUV_CI_STRICT=1), when vcan0 exists here
(then those files run natively in this same session), when already inside the guest, or with
``AUV_CAN_UML=0`` (then, without native vcan0, the two files skip for a missing vcan0 and fail
under AUV_CI_STRICT=1). Skipped for a missing tool (a failure under AUV_CI_STRICT=1) when no
guest can be had (not root and no linux.uml, or tools/with-vcan exits 125), with the reason.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from tests.support.require import missing, not_missing, uml_unavailable

ROOT = Path(__file__).resolve().parents[2]
#: the files run in the guest
GUEST_FILES = ("tests/sil_can/test_can_vcan.py", "tests/sil_can/test_sil_can_vcan.py",
               "tests/sil_can/test_dronecan_vcan.py")
#: s: the guest suite alone takes about 350 s; beside the rest of the suite (in the background,
#: below) it may take longer
GUEST_TIMEOUT_S = 900


class GuestRun:
    """The guest suite as a child process, its output in temporary files (started at
    collection by tests/conftest.py when this test is in the run, so that the guest's ~6
    minutes overlap the rest of the suite on the second core; otherwise by the test itself)."""

    def __init__(self) -> None:
        self.out = tempfile.TemporaryFile(mode="w+")
        self.err = tempfile.TemporaryFile(mode="w+")
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(
            [str(ROOT / "tools" / "with-vcan"), "--timeout", str(GUEST_TIMEOUT_S), "--",
             sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs",
             *GUEST_FILES], cwd=ROOT, stdout=self.out, stderr=self.err, text=True,
            start_new_session=True)

    def result(self) -> tuple[int, str, str, float]:
        """Wait for it: (status, stdout, stderr, wall seconds since its start)."""
        try:
            rc = self.proc.wait(timeout=GUEST_TIMEOUT_S + 60)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, 9)
            rc = self.proc.wait()
        dt = time.monotonic() - self.t0
        self.out.seek(0)
        self.err.seek(0)
        return rc, self.out.read(), self.err.read(), dt

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, 9)
            self.proc.wait()


def test_vcan_integration_suite_through_with_vcan(request: pytest.FixtureRequest) -> None:
    why = uml_unavailable()
    if why:
        kind, reason = why
        print(f"tests/sil_can/test_can_uml.py skipped: {reason}")
        (not_missing if kind == "not_missing" else missing)(reason)
    run = getattr(request.config, "_auv_uml_run", None) or GuestRun()
    rc, out, err, dt = run.result()
    print(out[-3000:], err[-2000:], f"({dt:.1f} s)")
    if rc == 125:  # tools/with-vcan: no vcan0 can be had here (reason on stderr)
        missing(f"tools/with-vcan found no way to a vcan0: {err.strip()[-500:]}")
    if "with-vcan: mode=native" in err:  # root on a kernel with vcan: it made vcan0
        assert "with-vcan: native vcan0" in err, err
    else:
        assert "with-vcan: mode=uml" in err, err
        boot = re.search(r"^with-vcan: UML guest booted in (\d+\.\d) s \(vcan0 up\)$",
                         err, re.M)
        assert boot and 0.0 < float(boot.group(1)) < dt, err
    assert rc == 0, f"with-vcan status {rc}\n{out}\n{err}"
    assert "passed" in out and "skipped" not in out, out
