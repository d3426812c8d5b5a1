"""auv-sil tells what it does: each process's start, the GCS port as soon as it is bound, and on a
terminal a progress line (simulated time, real-time factor)."""

from __future__ import annotations

import os
import pty
import re
import subprocess
import sys
import time
from pathlib import Path


def test_sil_prints_starts_ports_and_progress_on_a_terminal(tmp_path: Path) -> None:
    master, slave = pty.openpty()
    p = subprocess.Popen([sys.executable, "-m", "sim_plant.processes.sil", "--duration=6", "--speed=3",
                          "--no-plots", f"--out={tmp_path / 'o'}"], stdin=subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    buf = b""
    end = time.monotonic() + 120
    while time.monotonic() < end:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        buf += chunk
    out, _ = p.communicate(timeout=60)
    os.close(master)
    text = buf.decode(errors="replace")
    assert p.returncode == 0, text
    assert "started auv-autopilot" in text and "started auv-plant" in text
    port = re.search(r"auv-autopilot ready: plant UDP port (\d+), GCS UDP port (\d+)", text)
    assert port, text
    # the progress line shows simulated time moving and a real-time factor near the pace (x3)
    ts = [float(v) for v in re.findall(r"t = ([0-9.]+) / 6 s simulated", text)]
    assert len(ts) >= 2 and ts == sorted(ts) and ts[-1] > ts[0], text
    assert re.search(r"x[0-9.]+ real time", text)
    assert b"settle" in out  # the summary still goes to stdout


def test_sil_is_quiet_without_a_terminal(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "sim_plant.processes.sil", "--duration=1", "--no-plots",
                        f"--out={tmp_path / 'o'}"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "started auv-plant" in r.stderr and "GCS UDP port" in r.stderr
    assert "simulated," not in r.stderr  # no progress line in a log file
