"""Bad ports and paths given to ``auv-autopilot`` and ``auv-plant`` (issue 10 item 6): one clear
line on stderr, exit status 2, no traceback; checked before anything runs."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

PY = sys.executable
AP = [PY, "-m", "autopilot.runtime.main", "--plant-port=0", "--gcs-port=0"]
PLANT = [PY, "-m", "sim_plant.processes.plant_node", "--autopilot=127.0.0.1:9", "--duration=0.1"]


@pytest.fixture(scope="module")
def busy_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s.getsockname()[1]
    s.close()


def read_only_dir(tmp: Path) -> Path:
    """A directory this process cannot write into (root writes anywhere but sysfs)."""
    if os.geteuid() == 0:
        return Path("/sys/kernel")
    d = tmp / "ro"
    d.mkdir(exist_ok=True)
    d.chmod(0o555)
    return d


def _cases(kind: str, tmp: Path, busy: int) -> list[list[str]]:
    adir = tmp / "adir"
    adir.mkdir(exist_ok=True)
    afile = tmp / "afile"
    afile.write_text("x")
    ro = read_only_dir(tmp)
    paths_out = [f"--out={afile}", "--out=/dev/null", "--out=/proc/x", f"--out={ro}"]
    if kind == "autopilot":
        return [["--plant-port=text"], ["--plant-port=70000"], ["--plant-port=-1"],
                ["--gcs-port=65536"], [f"--plant-port={busy}"], [f"--gcs-port={busy}"],
                [f"--ready-file={adir}"], ["--ready-file=/proc/x/ready.json"],
                ["--ready-file=/dev/null/ready.json"], [f"--ready-file={ro / 'r.json'}"],
                [f"--progress-file={adir}"], ["--progress-file=/proc/x"],
                *[[p] for p in paths_out]]
    return [["--port=text"], ["--port=70000"], ["--port=-5"], [f"--port={busy}"],
            ["--autopilot=127.0.0.1:70000"], ["--autopilot=nohost"],
            [f"--state-file={adir}"], ["--state-file=/proc/x/s.bin"],
            [f"--resume={adir}"], *[[p] for p in paths_out]]


N_AP, N_PLANT = 16, 13


@pytest.mark.parametrize("kind, i", [("autopilot", i) for i in range(N_AP)]
                         + [("plant", i) for i in range(N_PLANT)])
def test_bad_port_or_path_is_one_line_and_status_2(tmp_path, busy_port, kind, i):
    cases = _cases(kind, tmp_path, busy_port)
    assert len(cases) == (N_AP if kind == "autopilot" else N_PLANT)
    args = cases[i]
    prog = "auv-autopilot" if kind == "autopilot" else "auv-plant"
    try:
        r = subprocess.run((AP if kind == "autopilot" else PLANT) + args, capture_output=True,
                           text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{prog} {args}: ran instead of refusing the option")
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (args, r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, (args, r.stderr)
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error:"), (args, r.stderr)
