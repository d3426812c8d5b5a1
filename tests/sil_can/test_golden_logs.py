"""No behaviour change: lockstep logs are byte-identical to those recorded before the refactor of
issue 9 (tests/vectors/golden_logs.json, written by tools/golden_logs.py).

The fingerprints belong to the numerical libraries of the machine that recorded them (numpy,
libm); re-record them only for an intended change of behaviour, and say why in the commit. The
CAN chain's fingerprint (needs vcan) is checked by ``tools/golden_logs.py --check`` itself."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NO_VCAN = "sim_case1,sim_noise_servo_f32,sim_unsat_rate,sim_backstepping,sim_c_core,sil_case1,sil_faults"


def test_lockstep_logs_are_those_recorded_before_the_refactor() -> None:
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "golden_logs.py"), "--check",
                        str(ROOT / "tests" / "vectors" / "golden_logs.json"), "--only", NO_VCAN],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "identical" in r.stdout
