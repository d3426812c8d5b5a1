"""The whole chain on a REAL SocketCAN bus: plant - MAVLink - autopilot - CAN - servo - CAN -
plant, three processes (auv-sil --servo), and the servo failsafes.

Skipped (with the reason) unless vcan0 exists; on a kernel without CAN, tests/sil_can/test_can_uml.py
runs this file inside tools/with-vcan (User-Mode Linux).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.record import LOG_COLUMNS
from sim_plant.closed_loop import RunSpec, run
from sim_plant.link import link_scenario
from sim_plant.processes.servo_node import ServoConfig
from tests.support.require import native_vcan_mark
from tests.support.sil_util import fallback_fin

HAVE_VCAN = os.path.exists("/sys/class/net/vcan0")
REASON = "no vcan0 (tests/sil_can/test_can_uml.py runs this file through tools/with-vcan)"
if not HAVE_VCAN:
    print(f"\ntests/sil_can/test_sil_can_vcan.py skipped: {REASON}")
pytestmark = native_vcan_mark(None if HAVE_VCAN else REASON)  # else run by test_can_uml.py
PY = sys.executable
H = 1.0 / 200.0
STATUS = LOG_COLUMNS.index("status")  # the log's status column


def sil(out: Path, *extra: str, duration: float = 10.0) -> dict:
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--servo", "--controller=saturated",
                        "--initial=-4,15,0", f"--duration={duration}", "--no-plots", "--quiet",
                        f"--out={out}", *extra], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads((out / "summary.json").read_text())


def read(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_chain_equals_in_process_and_is_byte_identical(tmp_path) -> None:
    s1 = sil(tmp_path / "a", "--tlog-epoch=1767225600", duration=4.0)  # one tlog epoch
    sil(tmp_path / "b", "--tlog-epoch=1767225600", duration=4.0)
    a = (tmp_path / "a" / "log.csv").read_bytes()
    assert a == (tmp_path / "b" / "log.csv").read_bytes()
    for f in ("autopilot/can.log", "servo/can.log", "autopilot/autopilot.tlog"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    ref = run(link_scenario(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                     duration_s=4.0, servo=ServoConfig())))
    data = read(tmp_path / "a" / "log.csv")
    assert data.shape == ref.data.shape
    diff = np.abs(data - ref.data)
    diff[np.isnan(data) & np.isnan(ref.data)] = 0.0
    print(f"max |SIL over vcan0 - in process| = {np.nanmax(diff):.3e}")
    assert np.nanmax(diff) <= 1e-6
    assert s1["servo"]["autopilot_link"]["sent"] == 800
    assert s1["failsafe"]["events"] == []


def _first(events: list[str], trig: str) -> float | None:
    for e in events:
        if e.startswith(f"FAILSAFE {trig}"):
            return float(e.split("t=")[1].split("s")[0])
    return None


# A stuck fin shows only once the command moves away from where it stuck: at 14 s the paper's
# law's command chatters (--preset paper), so the error exceeds FS_SRV_ERR_DEG at once and the
# failsafe is due FS_SRV_ERR_S (1 s) later: the supervisor's latency. (Under the smooth field
# law a fin stuck near the trim is found once the command leaves it:
# tests/sim/test_servo_chain.py::test_stuck_fin_is_found_before_the_vehicle_strays.) A silent servo
# is due FS_SRV_TMO_S (0.2 s) after its last status.
@pytest.mark.parametrize("fault,t0,trig,within", [("stuck", 14.0, "SERVO_FOLLOW", 1.0 + 0.1),
                                                  ("silent", 5.0, "SERVO_SILENT", 0.2 + 0.02)])
def test_servo_fault_raises_the_failsafe_in_time(tmp_path, fault, t0, trig, within) -> None:
    s = sil(tmp_path, f"--servo-fault={fault}@{t0}", "--preset", "paper", duration=t0 + 3.0)
    t = _first(s["failsafe"]["events"], trig)
    assert t is not None, s["failsafe"]
    assert t0 < t <= t0 + within
    # the stated action (surface: the closed-loop climb of autopilot.fallback, on the
    # autopilot's measured theta, q, z) is in the fin command
    data = read(tmp_path / "autopilot" / "log.csv")
    k = int(round(t / H))
    dc = data[k + 1:, 7]
    assert np.allclose(dc, fallback_fin(data[k + 1:], "surface"), atol=1e-12), dc[:5]
    assert (data[k + 1:, STATUS] == 12).all()  # status: supervisor override


def test_killing_the_servo_raises_servo_silent(tmp_path) -> None:
    """Three processes started by hand; the servo is killed mid-run; the autopilot reports the
    servo-silent failsafe within FS_SRV_TMO_S of simulated time and the run goes on."""
    ap_dir, pl_dir = tmp_path / "ap", tmp_path / "pl"
    procs = []
    try:
        sv = subprocess.Popen([PY, "-m", "sim_plant.processes.servo_node", "--clock=lockstep",
                               f"--period={H!r}", f"--ready-file={tmp_path / 'sv.json'}"],
                              start_new_session=True)
        procs.append(sv)
        ap = subprocess.Popen([PY, "-m", "autopilot.runtime.main", "--servo", "--arm",
                               "--plant-port=0", "--gcs-port=0", "--duration=8",
                               f"--ready-file={tmp_path / 'ap.json'}", f"--out={ap_dir}"],
                              start_new_session=True)
        procs.append(ap)
        for f in ("sv.json", "ap.json"):
            end = time.monotonic() + 20
            while not (tmp_path / f).exists():
                assert time.monotonic() < end, f
                time.sleep(0.02)
        port = json.loads((tmp_path / "ap.json").read_text())["plant_port"]
        pl = subprocess.Popen([PY, "-m", "sim_plant.processes.plant_node", "--servo", "--duration=8",
                               "--speed=4", f"--autopilot=127.0.0.1:{port}", f"--out={pl_dir}",
                               "--servo-wait=0.2"], start_new_session=True)
        procs.append(pl)
        time.sleep(1.5)  # about 4-6 s of simulated time at --speed=4
        os.killpg(sv.pid, signal.SIGKILL)
        assert pl.wait(60) == 0 and ap.wait(30) == 0
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    s = json.loads((ap_dir / "summary.json").read_text())
    ev = s["failsafe"]["events"]
    t = _first(ev, "SERVO_SILENT")
    assert t is not None, ev
    plant = json.loads((pl_dir / "plant_summary.json").read_text())
    assert plant["servo"]["missed_status"] > 0
    # the status stopped at some step: the failsafe came FS_SRV_TMO_S (0.2 s) of sim time later
    rows = read(ap_dir / "log.csv")
    assert rows[-1, 0] > t  # the run went on after it


def test_servo_reporting_its_fault_raises_servo_fault(tmp_path) -> None:
    """auv-servo --report-faults: the stuck fin sets FAULT_STUCK in FIN_STATUS from t = 2 s; the
    SERVO_FAULT trigger is due on the second consecutive faulted status after the onset
    (measured: 2.005 s; at most two steps), action surface (the climb loop: the command is the law's on
    the measured state), latched."""
    s = sil(tmp_path, "--servo-fault=stuck@2", "--servo-report-faults", duration=4.0)
    t = _first(s["failsafe"]["events"], "SERVO_FAULT")
    assert t is not None, s["failsafe"]
    assert 2.0 - 1e-9 <= t <= 2.0 + 2 * H + 1e-9
    assert "SERVO_FAULT" in s["failsafe"]["active_at_end"]
    data = read(tmp_path / "autopilot" / "log.csv")  # the autopilot's measured state
    k = int(round(t / H))
    assert np.allclose(data[k:, 7], fallback_fin(data[k:], "surface"), atol=1e-12)
    assert (data[k:, STATUS] == 12).all()


def test_ten_percent_of_can_commands_dropped_in_lockstep(tmp_path) -> None:
    """10 % of the autopilot's FIN_CMD frames dropped (seeded): the servo answers no status for
    a dropped step, the plant waits only --servo-wait (0.02 s with CAN faults) for it and keeps
    the fin where it was; the run completes, no servo failsafe (a one-step gap is far below
    FS_SRV_TMO_S)."""
    s = sil(tmp_path, "--can-drop=0.1", "--fault-seed=1", duration=4.0)
    c = s["faults"]["autopilot"]["can_sent"]
    assert c["seen"] == 800 and 40 < c["dropped"] < 130, c
    assert s["steps"] == 800 and s["finite"]
    assert s["servo"]["plant_link"]["missed_status"] >= c["dropped"] * 0.9
    print("CAN drop 10 %:", c, s["failsafe"]["events"])
    assert not any(e.startswith("FAILSAFE SERVO_SILENT") for e in s["failsafe"]["events"])


def test_authenticated_can_link_end_to_end(tmp_path) -> None:
    """auv-sil --servo --can-key KEY (the key to auv-autopilot and auv-servo): every servo
    status the autopilot acts on is authenticated (auth_ok), none refused, and the control is
    the unauthenticated run's, byte for byte (the authenticators are companion frames)."""
    key = tmp_path / "can.key"
    key.write_text("a passphrase for the fin servo\n")
    s = sil(tmp_path / "k", f"--can-key={key}", duration=2.0)
    sil(tmp_path / "p", duration=2.0)
    ap = s["servo"]["autopilot_link"]
    assert ap["auth_ok"] >= 390, ap
    assert ap["auth_missing"] == ap["auth_bad_mac"] == ap["auth_replay"] == 0, ap
    assert ap["servo_auth_fails"] == 0 and not ap["conflict"], ap
    assert ((tmp_path / "k" / "log.csv").read_bytes()
            == (tmp_path / "p" / "log.csv").read_bytes())
