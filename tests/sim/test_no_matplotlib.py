"""A flight-only install (no matplotlib) still runs auv-sil and auv-sim (issue #22 item 15).

Before: ``pip install .`` (no ``sim`` extra) made ``auv-sil`` exit with a matplotlib traceback
unless given ``--no-plots``. Now the plotting entry points say one line, ``plots need the sim
extra``, and the run goes on without plots (exit 0). matplotlib is made unimportable in the
child by a ``sitecustomize`` (on PYTHONPATH) that puts a finder raising ImportError for it on
``sys.meta_path``; nothing is uninstalled."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from autopilot.record import read_log_csv

LINE = "plots need the sim extra"
_BLOCKER = '''
import sys


class _NoMatplotlib:
    """A flight-only install: matplotlib is not there."""

    def find_spec(self, name, path=None, target=None):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(f"No module named {name!r} (blocked by the test)")
        return None


sys.meta_path.insert(0, _NoMatplotlib())
'''


def _env(tmp_path: Path) -> dict:
    d = tmp_path / "site"
    d.mkdir(parents=True)
    (d / "sitecustomize.py").write_text(_BLOCKER)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(d), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _run(argv, env) -> subprocess.CompletedProcess:
    return subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)


def test_the_blocker_blocks(tmp_path):
    r = _run([sys.executable, "-c", "import matplotlib"], _env(tmp_path))
    assert r.returncode != 0 and "blocked by the test" in r.stderr


def test_auv_sil_without_matplotlib_flies_and_says_one_line(tmp_path):
    out = tmp_path / "sil"
    r = _run([sys.executable, "-m", "sim_plant.processes.sil", "--duration=0.5", f"--out={out}"],
             _env(tmp_path / "e"))
    assert r.returncode == 0, r.stderr
    assert r.stderr.count(LINE) == 1, r.stderr
    assert "Traceback" not in r.stderr
    _, rows = read_log_csv(out / "log.csv")  # the run went on: every step merged
    assert len(rows) == 100 and np.isfinite(rows).any()
    assert (out / "summary.json").exists() and not list(out.glob("*.png"))


def test_auv_sim_plots_without_matplotlib_say_one_line(tmp_path):
    out = tmp_path / "sim"
    r = _run([sys.executable, "-m", "sim_plant.cli", "run", "--duration=0.5", "--plots",
              f"--out={out}"], _env(tmp_path / "e"))
    assert r.returncode == 0, r.stderr
    assert r.stderr.count(LINE) == 1 and "Traceback" not in r.stderr, r.stderr
    _, rows = read_log_csv(out / "log.csv")
    assert len(rows) == 100 and not list(out.glob("*.png"))
