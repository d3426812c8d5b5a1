"""A short real-time SIL run: the monotonic-clock loop reports overruns and jitter."""

from __future__ import annotations

import json
import subprocess

from tests.support.sil_util import CASE_I, PY


def test_realtime_run_reports_loop_statistics(tmp_path):
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=3", "--clock=realtime",
                        "--no-plots", f"--out={tmp_path}"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    rt = s["realtime"]
    assert 500 <= rt["ticks"] <= 601
    assert isinstance(rt["overruns"], int) and rt["overruns"] >= 0
    for k in ("p50", "p99", "max"):
        assert rt["wake_lateness_us"][k] >= 0
        assert rt["period_jitter_us"][k] >= 0
    assert 2.5 < rt["wall_s"] < 4.0
    assert s["finite"] and s["steps"] > 250
    assert "real-time loop" in r.stdout
