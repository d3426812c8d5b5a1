"""The full-disk attack (issue 22, item 7), against real ``auv-sil`` runs.

The issue measured: on a 3 MB tmpfs the autopilot died at 7.5 s with two chained tracebacks
(``tlog.write``, OSError 28), with 200 KB at 0 steps, and auv-sil left a 0-byte
``summary.json.tmp``. Here each attack flies Case I in lockstep for FLIGHT_S simulated seconds
(MAVLink-only chain) with the autopilot's output folder (``OUT/autopilot``) on

* a 200 KB tmpfs and a 3 MB tmpfs (the issue's sizes; the logs fill them during the flight),
* a tmpfs filled to the last block before the flight starts (a full disk, as ``/dev/full``),

and once with the whole ``--out`` on a 3 MB tmpfs (auv-sil's merged log cannot be written
either). Measured: the steps the plant flew against the steps expected (its own log, on a disk
with room), the failsafe events of the autopilot (none may be caused by the disk), the exit
statuses, and what the autopilot dropped as counted (its summary's ``logging.dropped``) and said
(its stderr: one line per file). tmpfs needs root (``mount -t tmpfs``): without it an attack is
a row that did not hold, saying so.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

from . import Result

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
FLIGHT_S = 20.0
RATE_HZ = 200.0
CASE_I = ["--controller=saturated", "--initial=-4,15,0"]
AREA = "disk"


@contextlib.contextmanager
def _tmpfs(where: Path, size: str) -> Iterator[None]:
    """A tmpfs of ``size`` mounted on ``where`` (made) for the block. Raises OSError."""
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise OSError(f"mount -t tmpfs failed: {r.stderr.strip() or r.returncode} (root needed)")
    try:
        yield
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _fill(where: Path) -> int:
    """Fill the file system of ``where`` to its last block; returns the bytes written."""
    n = 0
    with open(where / "filler", "wb", buffering=0) as f:
        block = b"\0" * 4096
        try:
            while True:
                n += f.write(block)
        except OSError:
            pass
        try:
            while True:  # the last partial block
                n += f.write(b"\0")
        except OSError:
            pass
    return n


def _sil(out: Path) -> subprocess.CompletedProcess:
    argv = [PY, "-m", "sim_plant.processes.sil", *CASE_I, f"--duration={FLIGHT_S!r}", f"--out={out}",
            "--no-plots", "--quiet"]
    return subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=ROOT)


def _load(p: Path) -> dict | None:
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def _steps(out: Path, ap: dict | None) -> tuple[int, str]:
    """The steps flown and by whose count: the plant's summary, else the rows the autopilot's
    loop made (its summary's ``logging.rows_flown``), else the rows of the plant's log."""
    ps = _load(out / "plant" / "plant_summary.json")
    if ps is not None and isinstance(ps.get("steps"), int):
        return ps["steps"], "plant's summary"
    n = (ap or {}).get("logging", {}).get("rows_flown")
    if isinstance(n, int):
        return n, "autopilot's rows; the plant's summary was not written"
    try:
        with open(out / "plant" / "plant.csv") as f:
            return max(0, sum(1 for ln in f if ln.endswith("\n")) - 1), "plant's log"
    except OSError:
        return 0, "nothing recorded"


def _measure(name: str, out: Path, r: subprocess.CompletedProcess) -> list[Result]:
    """The rows of one flight."""
    expected = int(round(FLIGHT_S * RATE_HZ))
    ap = _load(out / "autopilot" / "summary.json")
    steps, whose = _steps(out, ap)
    ap_err = (out / "autopilot.log").read_text() if (out / "autopilot.log").exists() else ""
    rows = [Result(AREA, name, f"steps flown / expected ({whose})",
                   f"{steps} / {expected}", f"{expected} / {expected}", steps == expected)]
    if ap is not None:
        evs = list(ap.get("failsafe", {}).get("events", []))
        n_rt = ap.get("runtime", {}).get("failsafe_events", 0)
        value = "; ".join(evs) if evs else "none"
        if n_rt:
            value += f"; runtime sensor failsafes {n_rt}"
        rows.append(Result(AREA, name, "failsafe events (autopilot)", value, "none",
                           not evs and not n_rt))
        dropped = ap.get("logging", {}).get("dropped", {})
        parts = []
        said_once = True
        for f, d in sorted(dropped.items()):
            unit = next((k[8:] for k in d if k.startswith("written_")), "records")
            parts.append(f"{f}: {d.get('written_' + unit)} {unit} kept, "
                         f"{d.get('dropped_' + unit)} dropped")
            said_once &= sum(f"{f}: " in ln and "stopped writing it" in ln
                             for ln in ap_err.splitlines()) == 1
        rows.append(Result(AREA, name, "log rows dropped, counted and said (once per file)",
                           "; ".join(parts) or "nothing dropped",
                           "counted in summary.json, one stderr line per file", said_once))
    else:
        told = "summary.json: not written" in ap_err
        rows.append(Result(AREA, name, "autopilot summary.json", "not written" + (
            ", said on stderr" if told else ", NOT said"), "written, or said once",
            told))
    tmp_left = [str(p.relative_to(out)) for p in out.rglob("*.tmp")]
    m = re.search(r"auv-autopilot (exited with status -?\d+|was killed by \w+)",
                  r.stdout + r.stderr)
    ap_exit = m.group(1) if m else "exited with status 0"  # (a completed run says nothing)
    tb = "Traceback" in ap_err or "Traceback" in r.stderr
    rows.append(Result(AREA, name, "exit status (auv-sil; autopilot)",
                       f"auv-sil {r.returncode}; autopilot {ap_exit}"
                       + ("; a traceback" if tb else "")
                       + (f"; left {tmp_left}" if tmp_left else ""),
                       "0 (1 when the merged log cannot be written), no traceback, no .tmp",
                       not tb and not tmp_left and r.returncode in (0, 1)))
    return rows


def _on_tmpfs(out: Path, name: str, size: str, fill: bool = False,
              whole: bool = False) -> list[Result]:
    run = out / name
    if run.exists():
        subprocess.run(["umount", "-l", str(run / "autopilot")], capture_output=True)
        subprocess.run(["umount", "-l", str(run)], capture_output=True)
    run.mkdir(parents=True, exist_ok=True)
    where = run if whole else run / "autopilot"
    label = (f"auv-sil --out on a {size} tmpfs" if whole else
             f"autopilot output on a {size} tmpfs" + (", full before the flight" if fill else ""))
    try:
        with _tmpfs(where, size):
            if fill:
                _fill(where)
            r = _sil(run)
            rows = _measure(label, run, r)
            if whole:
                merged = (run / "log.csv").exists()
                said = sum(ln.startswith("auv-sil: error: ")
                           for ln in r.stderr.splitlines()) == 1
                rows.append(Result(AREA, label, "merged log.csv",
                                   "written" if merged else ("not written, said in one line"
                                                             if said else "not written, NOT said"),
                                   "written, or one line and exit 1", merged or
                                   (said and r.returncode == 1)))
            _keep_copies(run, where)
            return rows
    except (OSError, subprocess.TimeoutExpired) as exc:
        return [Result(AREA, label, "attack ran", f"no: {exc}", "yes", False)]


def _keep_copies(run: Path, where: Path) -> None:
    """Copy the small files of the tmpfs out before it is unmounted (for the record)."""
    keep = run.parent / f"{run.name}.kept"
    keep.mkdir(exist_ok=True)
    for p in where.glob("*.json"):
        try:
            (keep / p.name).write_bytes(p.read_bytes())
        except OSError:
            pass


def attacks(out: Path) -> list[Result]:
    """The full-disk attacks into folders under ``out`` (see the module doc)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return [Result(AREA, "full log disk (tmpfs)", "attack ran", "no: needs root to mount "
                       "a tmpfs", "yes", False)]
    rows: list[Result] = []
    rows += _on_tmpfs(out, "tmpfs_200k", "200k")
    rows += _on_tmpfs(out, "tmpfs_3m", "3m")
    rows += _on_tmpfs(out, "tmpfs_full", "256k", fill=True)
    rows += _on_tmpfs(out, "tmpfs_3m_whole_out", "3m", whole=True)
    return rows


if __name__ == "__main__":  # python tools/attacks/disk.py [OUT] (from the repository)
    for row in attacks(Path(sys.argv[1] if len(sys.argv) > 1 else "out/attacks/disk")):
        print(" | ".join(str(x) for x in row))
