"""Processor in the loop: the C core as firmware on an emulated Cortex-M4F (QEMU mps2-an386)
flies the simulated vehicle (``auv-sil --autopilot pil``), on what the vehicle does.

* Case I and the four Case II states: the firmware's closed loop against ``auv-plant`` is held
  to the host's float build flown in process through the same link encoding (``auv-sim run
  --core c --c-real float --link-encoding float32``): the depth within 0.02 m all along, peak
  command and IAE(z_e) within 1 % (newlib's ``sinf``/``expf``/``atan2f`` are not glibc's: the
  last bits differ, docs/pil.md). QEMU's UART carries about 70 samples per wall second, so CI
  flies the first DURATION_S of each state (the approach, where the law works hardest); the
  60 s flights with the settle times are ``tools/pil_equivalence.py`` (figures in docs/pil.md);
* two PIL runs give byte-identical logs;
* the firmware watchdog: the plant stopped (SIGSTOP) for 1.5 s, the firmware's fin command goes
  neutral within FS_SENS_TMO_S + the stated margin, and the run goes on when the plant does.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from autopilot.params import Params
from autopilot.record import LOG_COLUMNS, read_log_csv
from tests.support.require import needs_tool
from tests.support.sil_util import PY

needs_tool("qemu-system-arm", "qemu-system-arm is not installed (firmware_c/setup.sh installs it)",
           module=True)
needs_tool("arm-none-eabi-gcc", "arm-none-eabi-gcc is not installed (firmware_c/setup.sh)",
           module=True)

#: simulated seconds of each equivalence run in CI (about 10 s of wall time each: QEMU's UART
#: takes ~50 us per byte, 266 bytes per sample)
DURATION_S = 3.0
EPOCH = "1767225600"  # one tlog epoch for the runs compared byte for byte
#: wall seconds the watchdog may take beyond FS_SENS_TMO_S: its 1 ms SysTick, QEMU's timer
#: and the bridge's reading on a loaded 2-core machine (measured: docs/pil.md)
WATCHDOG_MARGIN_S = 0.25


_spec = importlib.util.spec_from_file_location(
    "pil_equivalence", Path(__file__).resolve().parents[2] / "tools" / "pil_equivalence.py")
eq = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(eq)  # the comparison of tools/pil_equivalence.py, one definition


def pil(out, initial, duration=DURATION_S, *extra, timeout=300) -> subprocess.CompletedProcess:
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--autopilot=pil", "--controller=saturated",
                        f"--initial={initial}", f"--duration={duration}", f"--out={out}",
                        "--no-plots", *extra], capture_output=True, text=True, timeout=timeout,
                       env=dict(os.environ, SOURCE_DATE_EPOCH=EPOCH))
    return r


STATES = eq.STATES


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    d = tmp_path_factory.mktemp("pil")
    runs = {}
    for name, s in STATES.items():
        out = d / name
        r = pil(out, ",".join(repr(v) for v in s))
        assert r.returncode == 0, r.stderr + r.stdout
        runs[name] = (out, r.stdout)
    return runs


@pytest.mark.parametrize("name", list(STATES))
def test_firmware_flies_within_tolerance_of_the_host_float_build(flights, name):
    out, stdout = flights[name]
    assert "PIL (lockstep)" in stdout and "failsafe: none" in stdout, stdout
    ref = eq.host_float(STATES[name], DURATION_S)
    cols, data = read_log_csv(out / "log.csv")
    assert tuple(cols) == LOG_COLUMNS
    s = json.loads((out / "summary.json").read_text())
    c = eq.compare(s, data, ref)
    # the vehicle: its true depth follows the host float build's within 0.02 m at every step,
    # peak command and IAE(z_e) within 1 %, neither settled yet after DURATION_S
    assert c["ok"], c
    assert c["max_dz_m"] <= 0.02 and c["settle_s"] == (None, None)
    # the firmware stepped every sample and refused nothing; its stack stayed in its region
    fw = s["firmware"]
    assert fw["counters"]["RX_SAMPLE"] == data.shape[0]
    assert s["bad_input"]["total"] == 0 and s["finite"]
    assert 0 < fw["stack_max_bytes"] < 16384


def test_two_pil_runs_are_byte_identical(flights):
    """Case II's state 1 is Case I's initial state (sim_plant.studies.paper): the fixture flew the same
    run twice."""
    assert STATES["case1"] == STATES["case2_state1"]
    a, b = flights["case1"][0], flights["case2_state1"][0]
    for f in ("log.csv", "autopilot/log.csv"):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    # and what the firmware sent: every command and row (not its clock: the heartbeats, the
    # counters' time stamps, the rows' SysTick counts and the sequence numbers move with it)
    assert firmware_answers(a) == firmware_answers(b)


def firmware_answers(out) -> list[tuple]:
    """From ``autopilot/uart.tlog``: each HIL_ACTUATOR_CONTROLS (time, command, flags) and each
    AUV_ROW (time, data[0..24]: the command, status and the law's terms)."""
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(out / "autopilot" / "uart.tlog"))
    got = []
    while (m := mlog.recv_match(type=["HIL_ACTUATOR_CONTROLS", "DEBUG_FLOAT_ARRAY"])) is not None:
        if m.get_type() == "HIL_ACTUATOR_CONTROLS":
            got.append((m.time_usec, m.controls[0], m.flags))
        else:
            got.append((m.time_usec, tuple(m.data[:25])))
    assert len(got) == 2 * int(DURATION_S * 200)
    return got


def test_the_watchdog_puts_the_fin_neutral_when_the_plant_stops(tmp_path):
    """The plant frozen for 1.5 s of wall time (SIGSTOP) at t >= 1 s: the firmware's command
    goes to 0 within FS_SENS_TMO_S + WATCHDOG_MARGIN_S of the last sample, is repeated while the
    plant is silent, and the run goes on to its end when the plant resumes."""
    out = tmp_path / "wd"
    p = subprocess.Popen([PY, "-m", "sim_plant.processes.sil", "--autopilot=pil", "--controller=saturated",
                          "--initial=-4,15,0", "--duration=3", f"--out={out}", "--no-plots"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        pid = None
        while time.monotonic() < deadline:
            try:
                pid = json.loads((out / "ports.json").read_text())["plant_pid"]
                prog = json.loads((out / "autopilot_progress.json").read_text())
                if prog["t"] >= 1.0:
                    break
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.02)
        assert pid is not None, "the run did not start"
        os.kill(pid, signal.SIGSTOP)
        time.sleep(1.5)
        os.kill(pid, signal.SIGCONT)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
    assert p.returncode == 0, stderr
    s = json.loads((out / "summary.json").read_text())
    trips = s["firmware"]["watchdog_trips"]
    assert len(trips) == 1, trips
    tmo = Params({}).fs_sens_tmo_s
    after = trips[0]["wall_s_after_last_sample"]
    assert tmo - 0.01 <= after <= tmo + WATCHDOG_MARGIN_S, after
    assert trips[0]["value_rad"] == 0.0
    assert 8 <= trips[0]["commands"] <= 16  # ~10 Hz over the remaining ~1 s of silence
    assert s["firmware"]["counters"]["WDG_TRIPS"] == 1
    assert "SENSOR LOSS" in stdout
    # and the vehicle flew on: every step of the 3 s is in the log, the run converging
    _, data = read_log_csv(out / "log.csv")
    assert data.shape[0] == 600
    assert abs(data[-1, LOG_COLUMNS.index("z_e")]) < abs(data[0, LOG_COLUMNS.index("z_e")])


@pytest.mark.parametrize("extra, says", [
    (["--servo"], "CAN servo"),
    (["--param", "GUID_K1=2.0"], "GUID_K1"),
    (["--clock=realtime"], "lockstep only"),
    (["--udp-drop=0.1"], "--udp-drop"),
])
def test_what_the_firmware_does_not_have_is_refused_in_one_line(tmp_path, extra, says):
    r = pil(tmp_path / "x", "-4,15,0", 1.0, *extra, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], r.stderr
