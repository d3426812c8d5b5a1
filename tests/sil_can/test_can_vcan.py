"""Fin servo on a REAL SocketCAN bus: ``auv-servo`` as its own process, commanded over vcan0 by
this test process through the autopilot's ServoLink.

Skipped (with the reason) unless the interface exists: ``AUV_CAN_CHANNEL`` (default vcan0).
On a kernel without CAN, tests/sil_can/test_can_uml.py runs this file inside tools/with-vcan.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.support.require import native_vcan_mark

CHANNEL = os.environ.get("AUV_CAN_CHANNEL", "vcan0")
ROOT = Path(__file__).resolve().parents[2]
#: how late (wall s) a real-time detection may come beyond its stated time (scheduling, UML)
SLACK = float(os.environ.get("AUV_CAN_SLACK", "0.3"))


def vcan_missing() -> str | None:
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no AF_CAN"
    if not os.path.exists(f"/sys/class/net/{CHANNEL}"):
        return (f"no {CHANNEL} interface (tools/with-vcan provides one; tests/sil_can/test_can_uml.py "
                "runs this file through it)")
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        s.bind((CHANNEL,))
        s.close()
    except OSError as exc:
        return f"cannot open a CAN_RAW socket on {CHANNEL}: {exc}"
    return None


REASON = vcan_missing()
if REASON:
    print(f"\ntests/sil_can/test_can_vcan.py skipped: {REASON}")
pytestmark = native_vcan_mark(REASON)  # without vcan0: run by tests/sil_can/test_can_uml.py in UML

if REASON is None:
    import can

    from autopilot.params import Params
    from autopilot.runtime import servo_codec as sc
    from autopilot.runtime.servo_link import ServoLink, open_bus
    from autopilot.supervisor import (
        SupervisorInput,
        SupervisorState,
        Trigger,
        fin_reference,
        supervise,
    )
    from sim_plant.processes.servo_node import ServoConfig, ServoModel

    #: the supervisor's servo triggers and the servo's reported states, by the names used here
    TRIGGERS = {Trigger.SERVO_SILENT: "silent", Trigger.SERVO_FOLLOW: "not_following",
                Trigger.SERVO_FAULT: "servo_fault"}
    STATES = {sc.STATE_TIMEOUT: "servo_timeout", sc.STATE_SAFE: "servo_safe"}


class Servo:
    """An auv-servo process on the bus."""

    def __init__(self, tmp: Path, *args: str, name: str = "servo") -> None:
        self.ready = tmp / f"{name}.ready"
        self.log = tmp / f"{name}.log"
        self.summary = tmp / f"{name}.json"
        cmd = [sys.executable, "-m", "sim_plant.processes.servo_node", "--interface", "socketcan",
               "--channel", CHANNEL, "--ready-file", str(self.ready), "--log", str(self.log),
               "--summary", str(self.summary), *args]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True)
        t0 = time.monotonic()
        while not self.ready.exists():
            if self.proc.poll() is not None:
                raise AssertionError(f"auv-servo exited {self.proc.returncode}: "
                                     f"{self.proc.stderr.read()}")
            assert time.monotonic() - t0 < 20, "auv-servo did not get ready"
            time.sleep(0.01)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(5)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.stderr.close()


@pytest.fixture
def servos(tmp_path):
    made: list[Servo] = []

    def start(*args: str, name: str = "servo") -> Servo:
        s = Servo(tmp_path, *args, name=name)
        made.append(s)
        return s

    yield start
    for s in made:
        s.stop()


@pytest.fixture
def bus():
    b = open_bus("socketcan", CHANNEL)
    yield b
    b.shutdown()


def drive(link: ServoLink, duration: float, cmd_fn, period: float = 0.005, hook=None,
          params=None):
    """Real-time autopilot loop: command at 1/period Hz, poll, and the failsafe supervisor fed
    as the runtime feeds it (the expected fin angle: the commands through the nominal lag).
    Returns the statuses (t, Status), the first time each servo trigger went up or the servo
    first reported TIMEOUT / SAFE (names in TRIGGERS, STATES), and the supervisor's events."""
    p = params or Params()
    lim = math.radians(p.fin_dc_max_deg)
    s = SupervisorState()
    t0 = time.monotonic()
    got: list[tuple[float, object]] = []
    first: dict[str, float] = {}
    events: list[str] = []
    k = 0
    ref = cmd = 0.0
    last = 0.0
    while True:
        now = time.monotonic() - t0
        if now >= duration:
            return got, first, events
        if hook is not None:
            hook(now)
        ref = fin_reference(ref, cmd, now - last, p.fin_lambda_s, lim)
        last = now
        c = cmd_fn(now)
        if c is not None:
            cmd = math.radians(c)
            link.send_command(cmd, now, step=k)
        new = link.poll(now)
        got.extend((now, st) for st in new)
        for st in new:
            name = STATES.get(st.state)
            if name is not None and name not in first:
                first[name] = now
        stt = link.status
        s, d = supervise(p, s, SupervisorInput(
            now, True, now, servo_link=True, servo_t=link.t_status, servo_cmd=ref,
            servo_meas=link.fin_angle_rad or 0.0, servo_fault=bool(stt is not None and stt.faults)))
        events.extend(d.events)
        for trig in d.active:
            name = TRIGGERS.get(trig)
            if name is not None and name not in first:
                first[name] = now
        k += 1
        delay = t0 + k * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)


def test_lockstep_over_vcan_is_exact_and_deterministic(servos, bus, tmp_path) -> None:
    h = 0.005
    logs = []
    for run in range(2):
        srv = servos("--clock", "lockstep", "--period", str(h), "--rate-limit", "80",
                     "--duration", "0.6", "--tlog-epoch", "1767225600", name=f"ls{run}")
        link = ServoLink(bus, lockstep=True)
        ref = ServoModel(ServoConfig(rate_limit_dps=80.0))
        for k in range(120):
            t = k * h
            cmd = 20.0 if k < 60 else -25.0  # a step, then a reversal beyond the 0.5 s mark
            link.send_command(math.radians(cmd), t, step=k)
            st = link.wait_step(k + 1, t + h, wall_timeout_s=5.0)
            ref.command(t, cmd, True)
            ref.advance(t + h)
            assert st is not None, f"no status for step {k + 1}"
            assert st.meas_deg == round(ref.x, 2), (k, st.meas_deg, ref.x)
            assert st.state == sc.STATE_ENABLED and st.tracked_deg == cmd
        # the rate limit: 80 deg/s, i.e. 0.4 deg per step, until |e| < R lambda = 8 deg
        assert srv.proc.wait(10) == 0  # --duration 0.6 s of simulated time reached
        summary = json.loads(srv.summary.read_text())
        assert summary["rx_counters"]["ok"] == 120
        assert sum(summary["rx_counters"][r] for r in sc.REJECT_REASONS) == 0
        logs.append(srv.log.read_bytes())
    assert logs[0] == logs[1], "lockstep CAN logs differ between two identical runs"
    text = logs[0].decode()
    assert text.count(" 201#") == 120 and text.count(" 181#") == 120
    # the log decodes with the DBC
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "decode_canlog.py"),
                        str(tmp_path / "ls0.log")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "FIN_STATUS" in r.stdout and "MEAS_ANGLE=" in r.stdout and "bad_crc" not in r.stdout


def test_realtime_lag_rate_limit_timeout_and_safe_angle(servos, bus) -> None:
    servos("--period", "0.005", "--rate-limit", "100", "--timeout", "0.15",
           "--safe-angle", "-4")
    # silent only after 0.5 s without status: a loaded machine may pause a process for 0.1 s
    link = ServoLink(bus)
    got, first, _ = drive(link, 1.4, lambda t: 25.0 if t < 0.6 else None,
                          params=Params().replace(fs_srv_tmo_s=0.5))
    on = [(t, s) for t, s in got if s.state == sc.STATE_ENABLED]
    assert len(on) > 50
    # the response follows the lag with the ramp: compare with the model at t -+ 25 ms
    for t, s in on:
        lo = ServoModel(ServoConfig(rate_limit_dps=100.0, cmd_timeout_s=10.0))
        lo.command(0.0, 25.0, True)
        lo.advance(max(0.0, t - 0.025))
        hi = ServoModel(ServoConfig(rate_limit_dps=100.0, cmd_timeout_s=10.0))
        hi.command(0.0, 25.0, True)
        hi.advance(t + 0.025)
        assert lo.x - 0.02 <= s.meas_deg <= hi.x + 0.02, (t, s.meas_deg, lo.x, hi.x)
    # ramp phase: never faster than 100 deg/s between consecutive statuses. t is when the
    # link polled a status, not when the servo sent it: statuses read in one poll share a t,
    # and a servo process paused by a loaded machine covers the missed periods in its next
    # status (a CI run under UML: 1.36 deg in one status after a 13 ms pause). So each step is
    # bounded by the ramp over the poll interval plus the 25 ms the envelope above allows; an
    # unlimited servo (25 deg in one status) still fails
    for (t1, a), (t2, b) in zip(on, on[1:], strict=False):
        assert b.meas_deg - a.meas_deg <= 100.0 * (max(t2 - t1, 0.0) + 0.025) + 0.6
    assert max(s.meas_deg for _, s in on) > 24.0
    # after the last command (0.6 s) the servo times out at 0.75 s and goes to -4 deg
    late = [(t, s) for t, s in got if t > 0.6 + 0.15 + 0.05]
    assert late and all(s.state == sc.STATE_TIMEOUT for _, s in late)
    assert all(s.tracked_deg == -4.0 for _, s in late)
    # ramp 29 deg at 100 deg/s down to |e| = 10 deg (0.19 s), then the lag: 0.1 deg at 1.4 s
    assert late[-1][1].meas_deg == pytest.approx(-4.0, abs=0.3)
    assert 0.6 + 0.15 - 0.02 <= first["servo_timeout"] <= 0.6 + 0.15 + SLACK, first
    assert "silent" not in first


def test_stuck_fault_is_found_by_the_supervisor(servos, bus) -> None:
    servos("--period", "0.005", "--fault", "stuck@0.3")
    p = Params().replace(fs_srv_err_deg=5.0, fs_srv_err_s=0.3)
    link = ServoLink(bus)
    got, first, _ = drive(link, 1.3, lambda t: 0.0 if t < 0.5 else 20.0, params=p)
    # the fin froze at 0 deg at 0.3 s; the command steps to 20 deg at 0.5 s; the expected
    # (lagged) angle leaves the 5 deg band after lambda ln(20 / 15) and the supervisor raises
    # SERVO_FOLLOW once that lasts 0.3 s
    t_err = 0.5 + p.fin_lambda_s * math.log(20.0 / 15.0)
    assert "not_following" in first, first
    assert t_err + 0.3 - 0.01 <= first["not_following"] <= t_err + 0.3 + SLACK, first
    assert all(abs(s.meas_deg) < 0.01 for t, s in got if t > 0.35)
    assert "servo_fault" not in first and "silent" not in first  # a hidden fault


def test_reported_stuck_fault_and_self_protection(servos, bus) -> None:
    servos("--period", "0.005", "--fault", "stuck@0.2", "--report-faults")
    link = ServoLink(bus)
    got, first, _ = drive(link, 1.2, lambda t: 0.0 if t < 0.3 else 15.0)
    assert 0.2 - 0.01 <= first["servo_fault"] <= 0.2 + SLACK, first
    faults = [s.faults for t, s in got if t > 0.35]
    assert all(f & sc.FAULT_STUCK and f & sc.FAULT_ANY for f in faults)
    assert any(f & sc.FAULT_OVERCURRENT for f in faults)
    # overcurrent from 0.3 s on: SAFE latched 0.5 s later
    assert 0.8 - 0.02 <= first["servo_safe"] <= 0.8 + SLACK, first


def test_silent_fault_is_found_by_the_supervisor(servos, bus) -> None:
    servos("--period", "0.005", "--fault", "silent@0.4")
    link = ServoLink(bus)
    got, first, _ = drive(link, 0.8, lambda t: 10.0, params=Params().replace(fs_srv_tmo_s=0.1))
    assert got and max(t for t, _ in got) < 0.4 + SLACK
    assert 0.4 + 0.1 - 0.01 <= first["silent"] <= 0.4 + 0.1 + SLACK, first


def test_killing_the_servo_raises_the_silent_failsafe(servos, bus) -> None:
    srv = servos("--period", "0.005")
    link = ServoLink(bus)
    killed: list[float] = []

    def hook(now: float) -> None:
        if now >= 0.4 and not killed:
            srv.proc.kill()
            srv.proc.wait(5)
            killed.append(now)

    got, first, events = drive(link, 0.8, lambda t: 5.0, hook=hook,
                               params=Params().replace(fs_srv_tmo_s=0.1))
    assert killed and got
    assert "silent" in first and "not_following" not in first
    assert killed[0] + 0.1 - 0.01 <= first["silent"] <= killed[0] + 0.1 + SLACK, (killed, first)
    assert any(e.startswith("FAILSAFE SERVO_SILENT") for e in events), events
    assert not any(e.startswith("RECOVERED SERVO_SILENT") for e in events), events


def test_bad_frames_on_the_wire_are_counted_by_the_servo(servos, bus) -> None:
    srv = servos("--period", "0.005")
    link = ServoLink(bus)
    link.send_command(0.1, 0.0)
    good = link.last_frame
    bad = [
        can.Message(arbitration_id=sc.CMD_ID, data=bytes(good.data[:7]), is_extended_id=False),
        can.Message(arbitration_id=sc.CMD_ID, data=bytes(good.data), is_extended_id=True),
        can.Message(arbitration_id=sc.CMD_ID, data=bytes(good.data), is_extended_id=False),
        can.Message(arbitration_id=sc.CMD_ID, data=bytes(good.data[:7]) + b"\x00",
                    is_extended_id=False),
        can.Message(arbitration_id=0x321, data=bytes(8), is_extended_id=False),
        can.Message(arbitration_id=sc.CMD_ID, is_remote_frame=True, dlc=8, is_extended_id=False),
    ]
    for m in bad:
        bus.send(m)
        time.sleep(0.002)
    time.sleep(0.1)
    assert srv.stop() == 0
    c = json.loads(srv.summary.read_text())["rx_counters"]
    assert c["ok"] == 1
    assert (c["wrong_length"], c["extended_id"], c["repeated_counter"], c["bad_crc"],
            c["unknown_id"], c["remote_frame"]) == (1, 1, 1, 1, 1, 1)


def test_one_spoofed_far_step_frame_on_the_wire_locks_nothing_out(servos, bus, tmp_path) -> None:
    """docs/can-security.md on real SocketCAN: auv-servo in lockstep, a second socket forges
    one FIN_CMD 10**6 steps ahead mid-run; every genuine command is answered exactly, the servo
    counts the conflict and the autopilot's link learns of it twice (the foreign FIN_CMD it
    receives, the servo's FIN_ALERT). (``--on-conflict refuse``: the command guard alone; the
    default SAFE latch on a second commander is tests/sil_can/test_can_takeover.py's.)"""
    h = 0.005
    srv = servos("--clock", "lockstep", "--period", str(h), "--duration", str(60 * h),
                 "--on-conflict", "refuse")
    link = ServoLink(bus, lockstep=True)
    ref = ServoModel(ServoConfig())
    evil = open_bus("socketcan", CHANNEL)
    try:
        for k in range(60):
            t = k * h
            if k == 30:
                data = sc.encode_command(sc.Command(30.0, True, link.counter, k + 10**6, True))
                evil.send(can.Message(arbitration_id=sc.CMD_ID, data=data, is_extended_id=False))
                time.sleep(0.01)
            link.send_command(math.radians(6.0), t, step=k)
            st = link.wait_step(k + 1, t + h, wall_timeout_s=5.0)
            ref.command(t, 6.0, True)
            ref.advance(t + h)
            assert st is not None and st.meas_deg == round(ref.x, 2), (k, st)
    finally:
        evil.shutdown()
    assert srv.proc.wait(10) == 0
    summary = json.loads(srv.summary.read_text())
    assert summary["guard"]["far_step"] == 1 and summary["guard"]["conflicts"] == 1
    assert summary["conflict"]["cmd"] is True
    s = link.stats()
    assert link.conflict and s["conflict_foreign_cmd"] == 1 and s["conflict_servo_reported"] == 1


def test_authenticated_lockstep_over_vcan(servos, bus, tmp_path) -> None:
    key = tmp_path / "can.key"
    key.write_text("a passphrase for the fin servo\n")
    h = 0.005
    srv = servos("--clock", "lockstep", "--period", str(h), "--duration", str(40 * h),
                 "--can-key", str(key))
    from autopilot.runtime.servo_link import load_can_key

    link = ServoLink(bus, lockstep=True, key=load_can_key(str(key)))
    for k in range(40):
        link.send_command(math.radians(4.0), k * h, step=k)
        assert link.wait_step(k + 1, (k + 1) * h, wall_timeout_s=5.0) is not None, k
    assert srv.proc.wait(10) == 0
    summary = json.loads(srv.summary.read_text())
    assert summary["auth"]["auth_ok"] == 40 and summary["auth"]["auth_bad_mac"] == 0
    assert link.verifier.counts["auth_ok"] >= 40 and not link.conflict
