"""auv-sil never crashes and never loses a run (issue 10, items 5b and 6): an unusable --out,
an absurd --duration, two runs on one --out, a SIGKILLed auv-sil, a full disk, the failsafe
summary line, the key pass-through options. Bad input: one line on stderr, exit 2."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PY = sys.executable
REPO = Path(__file__).resolve().parents[2]


def _in_process(argv: list[str], capsys) -> tuple[int, list[str]]:
    from sim_plant.processes import sil

    rc = sil.main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, [ln for ln in err.splitlines() if ln.strip()]


def _one_line(rc: int, lines: list[str], *words: str) -> None:
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0].startswith("auv-sil: error: "), lines
    for w in words:
        assert w in lines[0], lines


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        st = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return st.rsplit(")", 1)[1].split()[0] != "Z"


# --- 1. --out ----------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["file", "dev_null", "proc", "under_a_file"])
def test_unusable_out_is_one_line(tmp_path: Path, kind: str, capsys) -> None:
    f = tmp_path / "f"
    f.write_text("not a folder\n")
    out = {"file": f, "dev_null": Path("/dev/null"), "proc": Path("/proc"),
           "under_a_file": f / "sub"}[kind]
    rc, lines = _in_process(["--duration=1", "--no-plots", f"--out={out}"], capsys)
    _one_line(rc, lines, str(out))
    assert f.read_text() == "not a folder\n"


def test_read_only_out_is_one_line(tmp_path: Path) -> None:
    """A folder without write permission (chmod 555). Root writes there anyway, so as root the
    run is made without CAP_DAC_OVERRIDE (setpriv drops it from the bounding set): a real
    permission check, not a simulated one."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    pre: list[str] = []
    if os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        assert setpriv, "running as root: setpriv (util-linux) is needed to drop DAC override"
        pre = [setpriv, "--bounding-set=-dac_override,-dac_read_search"]
    try:
        r = subprocess.run([*pre, PY, "-m", "sim_plant.processes.sil", "--duration=1", "--no-plots",
                            f"--out={ro}"], capture_output=True, text=True, timeout=60, cwd=REPO)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        _one_line(r.returncode, lines, str(ro), "Permission denied")
        assert os.listdir(ro) == []
    finally:
        ro.chmod(0o755)


# --- 2. --duration -----------------------------------------------------------------------------
@pytest.mark.parametrize("dur", ["1e-9", "0", "-1", "nan", "inf", "-inf", "1e300", "86401",
                                 "0.004"])
def test_absurd_duration_is_one_line(tmp_path: Path, dur: str, capsys) -> None:
    rc, lines = _in_process([f"--duration={dur}", "--no-plots", f"--out={tmp_path / 'o'}"],
                            capsys)
    _one_line(rc, lines, "duration", "86400")
    assert not (tmp_path / "o").exists()
    if dur in ("1e-9", "0", "0.004"):  # states the lower bound: one period at 200 Hz
        assert "control period" in lines[0] and "0.005" in lines[0], lines


# --- 5. the lock -------------------------------------------------------------------------------
def test_a_second_run_on_the_same_out_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "o"
    a = subprocess.Popen([PY, "-m", "sim_plant.processes.sil", "--duration=4", "--speed=2", "--no-plots",
                          "--quiet", f"--out={out}"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        end = time.monotonic() + 60
        while not (out / "ports.json").exists():  # run A is flying
            assert a.poll() is None and time.monotonic() < end, a.communicate()
            time.sleep(0.05)
        b = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--duration=1", "--no-plots",
                            f"--out={out}"], capture_output=True, text=True, timeout=60, cwd=REPO)
        lines = [ln for ln in b.stderr.splitlines() if ln.strip()]
        _one_line(b.returncode, lines, f"{out} is in use by auv-sil pid {a.pid}")
        ao, ae = a.communicate(timeout=120)
    finally:
        if a.poll() is None:
            a.kill()
            a.communicate()
    assert a.returncode == 0, ae  # run A was not disturbed
    assert "failsafe: none" in ao.splitlines()  # and a clean run says so
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 800 and s["sil"]["ok"] is True
    # the lock went with run A: the folder is free again
    c = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--duration=0.5", "--no-plots", "--quiet",
                        f"--out={out}"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert c.returncode == 0, c.stderr


def test_lock_out_in_process(tmp_path: Path) -> None:
    from sim_plant.cli import UsageError
    from sim_plant.processes.sil import LOCK_NAME, lock_out

    fd = lock_out(tmp_path / "o")
    try:
        assert (tmp_path / "o" / LOCK_NAME).read_text() == f"{os.getpid()}\n"
        with pytest.raises(UsageError, match=f"is in use by auv-sil pid {os.getpid()}"):
            lock_out(tmp_path / "o")  # flock: a second open file description conflicts
    finally:
        os.close(fd)
    os.close(lock_out(tmp_path / "o"))


# --- 6. kill -9 auv-sil ------------------------------------------------------------------------
def test_children_die_with_a_killed_auv_sil(tmp_path: Path) -> None:
    out = tmp_path / "o"
    p = subprocess.Popen([PY, "-m", "sim_plant.processes.sil", "--duration=60", "--speed=1", "--no-plots",
                          f"--out={out}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         cwd=REPO)
    pids: list[int] = []
    try:
        end = time.monotonic() + 60
        while True:
            try:
                ports = json.loads((out / "ports.json").read_text())
                break
            except (OSError, ValueError):
                assert p.poll() is None and time.monotonic() < end
                time.sleep(0.05)
        pids = [ports["autopilot_pid"], ports["plant_pid"]]
        assert all(_alive(q) for q in pids)
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        end = time.monotonic() + 5.0
        while any(_alive(q) for q in pids) and time.monotonic() < end:
            time.sleep(0.05)
        assert not [q for q in pids if _alive(q)], "children outlived auv-sil"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        for q in pids:  # never leave them behind, even when the test fails
            try:
                os.killpg(q, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


def test_die_with_parent_preexec_sets_the_death_signal() -> None:
    """The child's PR_GET_PDEATHSIG is SIGTERM (what the servo child gets too: same Child)."""
    from sim_plant.processes.sil_supervise import die_with_parent

    code = ("import ctypes, signal; s = ctypes.c_int(); "
            "ctypes.CDLL(None).prctl(2, ctypes.byref(s), 0, 0, 0); print(s.value)")
    r = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=30,
                       preexec_fn=die_with_parent())
    assert int(r.stdout) == signal.SIGTERM, r.stderr


# --- 7. a full disk ----------------------------------------------------------------------------
def test_full_disk_in_the_finish_step(tmp_path: Path) -> None:
    """summary.json's temporary file is /dev/full (ENOSPC on write, no root needed): one line
    names the file and the error, exit 1, the children's exits and the summary line are still
    printed, the merged log.csv written before stays whole, no empty summary.json."""
    out = tmp_path / "o"
    out.mkdir()
    (out / "summary.json.tmp").symlink_to("/dev/full")
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--duration=1", "--no-plots", "--quiet",
                        f"--out={out}"], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("auv-sil: error:")]
    assert len(err) == 1 and "summary.json" in err[0] and "No space left on device" in err[0], \
        r.stderr
    assert re.search(r"auv-sil: children: .*auv-autopilot exited with status 0", r.stderr), \
        r.stderr
    assert "steps at 200 Hz" in r.stdout and "failsafe: none" in r.stdout
    assert not (out / "summary.json").exists()
    lines = (out / "log.csv").read_text().splitlines()
    assert len(lines) == 1 + 200 and lines[-1].startswith("0.995,")


def test_full_disk_for_the_log_still_writes_the_summary(tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "log.csv.tmp").symlink_to("/dev/full")
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--duration=1", "--no-plots", "--quiet",
                        f"--out={out}"], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert r.returncode == 1 and "log.csv" in r.stderr and "Traceback" not in r.stderr, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 200 and "No space left" in s["outputs_error"]
    assert not (out / "log.csv").exists()


# --- 8. the failsafe summary line -----------------------------------------------------------
def test_the_summary_line_names_every_failsafe_event(tmp_path: Path) -> None:
    """A pitch bound of 5 deg (PITCH, latched: SURFACE) and the navigation frozen over
    [3, 4.5) s (SENSOR at 3.5 s, RECOVERED at 6.5 s): one line names them in time order, exit 0,
    and the events are in summary.json as well."""
    out = tmp_path / "o"
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--controller=saturated",
                        "--initial=-4,15,0", "--duration=7", "--no-plots", "--quiet",
                        "--param=FS_PITCH_DEG=5", "--sensor-freeze=3,4.5", f"--out={out}"],
                       capture_output=True, text=True, timeout=180, cwd=REPO)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    ev = s["failsafe"]["events"]
    tp = next(float(e.split("t=")[1].split("s")[0]) for e in ev if e.startswith("FAILSAFE PITCH"))
    ts = next(float(e.split("t=")[1].split("s")[0]) for e in ev if e.startswith("FAILSAFE SENSOR"))
    tr = next(float(e.split("t=")[1].split("s")[0]) for e in ev
              if e.startswith("RECOVERED SENSOR"))
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("failsafe:")]
    assert len(line) == 1, r.stdout
    assert line[0].startswith(f"failsafe: PITCH at {tp:.3f} s -> SURFACE; "), line
    assert f"SENSOR at {ts:.3f} s -> " in line[0] and f"RECOVERED SENSOR at {tr:.3f} s" in line[0]
    assert line[0].index("PITCH") < line[0].index(f"SENSOR at {ts:.3f}") < line[0].index(
        "RECOVERED")
    assert s["failsafe_summary"] == line[0]


def test_failsafe_line_formats_runtime_and_operator_events() -> None:
    from sim_plant.summary_text import failsafe_line

    assert failsafe_line({}) == "failsafe: none"
    s = {"failsafe": {"events": ["FAILSAFE HEIGHT at t=2.000s: action SURFACE",
                                 "CLEARED HEIGHT by operator at t=9.000s"]},
         "events": [{"t": 3.0, "text": "sensor failsafe: no valid sensor data for 0.51 s; fin "
                     "neutral"}, {"t": 4.5, "text": "sensor data back: failsafe cleared"},
                    {"t": 1.0, "text": "armed"}]}
    assert failsafe_line(s) == (
        "failsafe: HEIGHT at 2.000 s -> SURFACE; SENSOR LOSS (runtime) at 3.000 s -> NEUTRAL; "
        "RECOVERED SENSOR LOSS (runtime) at 4.500 s; CLEARED HEIGHT by operator at 9.000 s")


# --- 9. the key pass-through options ---------------------------------------------------------
def test_key_options_reach_the_right_children(tmp_path: Path) -> None:
    from sim_plant.processes.sil import build_parser
    from sim_plant.processes.sil_supervise import autopilot_argv, plant_argv, servo_argv
    from sim_plant.scenario import Scenario

    pk, ck = tmp_path / "plant.key", tmp_path / "can.key"
    pk.write_bytes(b"\x01" * 32)
    ck.write_bytes(b"\x02" * 16)
    a = build_parser().parse_args([f"--out={tmp_path}", f"--plant-signing-key={pk}",
                                   f"--can-key={ck}", "--servo"])
    sc = Scenario(servo=True)
    ap = autopilot_argv(a, tmp_path / "s.toml", tmp_path, False)
    pl = plant_argv(a, tmp_path / "s.toml", tmp_path, 14555)
    sv = servo_argv(a, sc, tmp_path)
    assert f"--plant-signing-key={pk}" in ap and f"--can-key={ck}" in ap
    assert f"--signing-key={pk}" in pl and not any("can-key" in x for x in pl)
    assert f"--can-key={ck}" in sv and not any("signing" in x for x in sv)
    # without the options: the command lines the children take today, unchanged
    b = build_parser().parse_args([f"--out={tmp_path}"])
    for argv in (autopilot_argv(b, tmp_path / "s.toml", tmp_path, False),
                 plant_argv(b, tmp_path / "s.toml", tmp_path, 14555), servo_argv(b, sc, tmp_path)):
        assert not [x for x in argv if x.startswith(("--signing-key", "--plant-signing-key",
                                                     "--can-key"))], argv


@pytest.mark.parametrize("opt", ["--plant-signing-key", "--can-key", "--signing-key"])
@pytest.mark.parametrize("kind", ["missing", "folder"])
def test_unreadable_key_file_is_one_line(tmp_path: Path, opt: str, kind: str, capsys) -> None:
    key = tmp_path / "nope.key" if kind == "missing" else tmp_path
    rc, lines = _in_process(["--duration=1", "--no-plots", f"--out={tmp_path / 'o'}",
                             f"{opt}={key}"], capsys)
    _one_line(rc, lines, opt, str(key))
    assert not (tmp_path / "o").exists()
