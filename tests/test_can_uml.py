"""Run tests/test_can_vcan.py, tests/test_sil_can_vcan.py and tests/test_dronecan_vcan.py on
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

import re
import subprocess
import sys
import time
from pathlib import Path

from _require import missing, not_missing, uml_unavailable

ROOT = Path(__file__).resolve().parents[1]


def test_vcan_integration_suite_through_with_vcan() -> None:
    why = uml_unavailable()
    if why:
        kind, reason = why
        print(f"tests/test_can_uml.py skipped: {reason}")
        (not_missing if kind == "not_missing" else missing)(reason)
    t0 = time.monotonic()
    r = subprocess.run(
        [str(ROOT / "tools" / "with-vcan"), "--timeout", "400", "--", sys.executable, "-m",
         "pytest", "-q", "-p", "no:cacheprovider", "-rs", "tests/test_can_vcan.py",
         "tests/test_sil_can_vcan.py", "tests/test_dronecan_vcan.py"],
        cwd=ROOT, capture_output=True, text=True, timeout=460)
    dt = time.monotonic() - t0
    print(r.stdout[-3000:], r.stderr[-2000:], f"({dt:.1f} s)")
    if r.returncode == 125:  # tools/with-vcan: no vcan0 can be had here (reason on stderr)
        missing(f"tools/with-vcan found no way to a vcan0: {r.stderr.strip()[-500:]}")
    if "with-vcan: mode=native" in r.stderr:  # root on a kernel with vcan: it made vcan0
        assert "with-vcan: native vcan0" in r.stderr, r.stderr
    else:
        assert "with-vcan: mode=uml" in r.stderr, r.stderr
        boot = re.search(r"^with-vcan: UML guest booted in (\d+\.\d) s \(vcan0 up\)$",
                         r.stderr, re.M)
        assert boot and 0.0 < float(boot.group(1)) < dt, r.stderr
    assert r.returncode == 0, f"with-vcan status {r.returncode}\n{r.stdout}\n{r.stderr}"
    assert "passed" in r.stdout and "skipped" not in r.stdout, r.stdout
