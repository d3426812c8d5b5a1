"""issue #22 items 14 and 9 (decode_canlog): the CAN logs' time stamps and direction flags on
both profiles, their determinism, and tools/decode_canlog.py on DroneCAN and authenticated
logs. In process: the links and servo nodes on python-can's virtual bus or the in-process
wire; candump-format logs through python-can's Logger (can.CanutilsLogWriter)."""

from __future__ import annotations

import math
import subprocess
import sys
import time
import uuid
from pathlib import Path

import can
import dronecan
import pytest

from autopilot.runtime import dronecan_node as dn
from autopilot.runtime import servo_codec as sc
from autopilot.runtime.dronecan_link import DronecanLink
from autopilot.runtime.servo_link import ServoLink
from sim_plant.models.servo_chain import _Wire
from sim_plant.processes.servo_dronecan import DronecanServoNode
from sim_plant.processes.servo_node import ServoConfig, ServoModel, ServoNode
from sim_plant.processes.servo_node import main as servo_main

ROOT = Path(__file__).resolve().parents[2]
H = 0.005
EPOCH = 1767225600  # 2026-01-01 00:00:00 UTC
KEY = b"\x5a" * 32


def _lockstep(tmp: Path, protocol: str, n: int = 40, key: bytes | None = None,
              epoch: int | None = EPOCH) -> tuple[Path, Path]:
    """n lockstep steps autopilot link <-> servo node in process, each with its own
    candump log (autopilot.log, servo.log), stamped with ``epoch``."""
    ap_log, sv_log = can.Logger(str(tmp / "autopilot.log")), can.Logger(str(tmp / "servo.log"))
    wire = _Wire()
    model = ServoModel(ServoConfig(), ())
    if protocol == "dbc":
        link = ServoLink(None, lockstep=True, log=ap_log, key=key, log_epoch_s=epoch)
        node = ServoNode(wire, model, period_s=H, lockstep=True, log=sv_log, key=key)
    else:
        link = DronecanLink(None, lockstep=True, log=ap_log, log_epoch_s=epoch)
        node = DronecanServoNode(wire, model, period_s=H, lockstep=True, log=sv_log)
    node.log_epoch_s = epoch
    for k in range(n):
        t = k * H
        wire.sent.clear()
        link.send_command(math.radians(8.0), t, step=k)
        out = link.last_frames if protocol == "dronecan" else [
            f for f in (link.last_frame, link.last_auth_frame) if f is not None]
        for m in out:
            node.handle_lockstep(m, t)
        for m in wire.sent:
            link.handle(m, (k + 1) * H)
    ap_log.stop()
    sv_log.stop()
    return tmp / "autopilot.log", tmp / "servo.log"


def _lines(p: Path) -> list[tuple[float, int, str]]:
    """(time stamp [s], frame id, direction flag) of each candump line."""
    out = []
    for ln in p.read_text().splitlines():
        ts, _chan, frame, flag = ln.split()
        out.append((float(ts.strip("()")), int(frame.split("#")[0], 16), flag))
    return out


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
def test_lockstep_logs_are_stamped_epoch_plus_simulated_time(tmp_path, protocol) -> None:
    """Like the tlogs: the epoch (--tlog-epoch / SOURCE_DATE_EPOCH) + the simulated time, not
    1970; the last frame at about n h after the epoch."""
    for p in _lockstep(tmp_path, protocol):
        ts = [t for t, _, _ in _lines(p)]
        assert ts and min(ts) >= EPOCH and max(ts) <= EPOCH + 41 * H + 1e-6, (p.name, ts[:3])
        assert ts == sorted(ts)


def test_lockstep_dbc_direction_flags(tmp_path) -> None:
    """DBC: the autopilot's FIN_CMD is sent (T), FIN_STATUS received (R); the servo's log the
    other way round."""
    ap, sv = (_lines(p) for p in _lockstep(tmp_path, "dbc"))
    assert {f for _, i, f in ap if i == sc.CMD_ID} == {"T"}
    assert {f for _, i, f in ap if i in (sc.STATUS_ID, sc.HEARTBEAT_ID)} == {"R"}
    assert {f for _, i, f in sv if i == sc.CMD_ID} == {"R"}
    assert {f for _, i, f in sv if i in (sc.STATUS_ID, sc.HEARTBEAT_ID)} == {"T"}


def test_lockstep_dronecan_direction_flags(tmp_path) -> None:
    """DroneCAN: each node's own frames (its node id in the low 7 bits) are T, the other
    node's R (in process the frame objects are shared: logging must not take the flag from
    the object another node set)."""
    ap, sv = (_lines(p) for p in _lockstep(tmp_path, "dronecan"))
    for log, me in ((ap, 10), (sv, 20)):
        assert {f for _, i, f in log if i & 0x7F == me} == {"T"}
        assert {f for _, i, f in log if i & 0x7F != me} == {"R"}


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
def test_lockstep_logs_are_byte_identical_run_to_run(tmp_path, protocol) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = _lockstep(tmp_path / "a", protocol)
    b = _lockstep(tmp_path / "b", protocol)
    for x, y in zip(a, b, strict=True):
        assert x.read_bytes() == y.read_bytes() and x.stat().st_size > 0


def _virtual_pair() -> tuple[can.BusABC, can.BusABC]:
    ch = f"log-{uuid.uuid4().hex}"
    return can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
def test_realtime_sent_and_received_frames_are_on_the_wall_clock(tmp_path, protocol) -> None:
    """Real time: the autopilot's own frames were stamped with its time since start (0.5 s
    here: 1970), received frames with the interface's wall-clock stamp. Both on the wall
    clock now, and flagged T / R."""
    mine, other = _virtual_pair()
    log = can.Logger(str(tmp_path / "rt.log"))
    if protocol == "dbc":
        link = ServoLink(mine, lockstep=False, log=log)
        status = sc.encode_status(sc.Status(1.0, 1.0, sc.STATE_ENABLED, 0, 0, 0))
        reply = [can.Message(arbitration_id=sc.STATUS_ID, data=status, is_extended_id=False)]
    else:
        from autopilot.runtime import dronecan_codec as dc

        link = DronecanLink(mine, lockstep=False, log=log)
        reply = dc.encode_status(1, 0.01, 0.0, source=20, transfer_id=0)
    t0 = time.time()
    link.send_command(math.radians(2.0), 0.5, step=0)  # 0.5 s after the autopilot started
    for m in reply:
        other.send(m)
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and link.status is None:
        link.poll(0.51)
    t1 = time.time()
    log.stop()
    rows = _lines(tmp_path / "rt.log")
    mine.shutdown()
    other.shutdown()
    sent = [r for r in rows if r[2] == "T"]
    got = [r for r in rows if r[2] == "R"]
    assert sent and got, rows
    for t, _, _ in rows:
        assert t0 - 0.01 <= t <= t1 + 0.01, (t, t0, t1)


def test_autopilot_hands_its_tlog_epoch_to_the_can_log(tmp_path) -> None:
    """auv-autopilot in lockstep: the CAN link stamps its log with the tlogs' epoch; on
    DroneCAN it takes DC_CMD_TYPE / DC_CMD_SCALE_DEG and refuses RestartNode while armed."""
    from autopilot.runtime.loop import Autopilot, RuntimeConfig

    for proto in ("dbc", "dronecan"):
        rc = RuntimeConfig(servo=True, servo_protocol=proto, can_interface="virtual",
                           can_channel=f"ap-{uuid.uuid4().hex}", out=str(tmp_path / proto),
                           plant_port=0, gcs_port=0, tlog_epoch_s=EPOCH, arm=True,
                           params={"DC_CMD_TYPE": 0, "DC_CMD_SCALE_DEG": 25.0})
        ap = Autopilot(rc)
        try:
            assert ap.servo.log_epoch_s == EPOCH
            if proto == "dronecan":
                assert ap.servo.command_type == 0
                assert ap.servo.unitless_rad == pytest.approx(math.radians(25.0))
                assert ap.servo.armed() is True
                ap.armed = False
                assert ap.servo.armed() is False
        finally:
            ap.close()


def test_servo_tlog_epoch_option(tmp_path) -> None:
    """auv-servo --tlog-epoch: the lockstep CAN log's epoch; bad values: one line, exit 2."""
    assert servo_main(["--tlog-epoch=abc", "--clock=lockstep", "--interface=virtual",
                       "--channel=x"]) == 2


# --- tools/decode_canlog.py ----------------------------------------------------------------

def _decode(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "tools" / "decode_canlog.py"), *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)


def test_decode_dronecan_log(tmp_path) -> None:
    """Every DroneCAN frame decoded with pydronecan: message or service, the data type's name,
    the source node, the transfer id, the fields; a multi-frame transfer on its last frame."""
    ap, _ = _lockstep(tmp_path, "dronecan", n=3)
    # a GetNodeInfo request and its response in the same log
    req = dn.encode_request(dronecan.uavcan.protocol.GetNodeInfo.Request(), source=100,
                            dest=10, transfer_id=2)
    link = DronecanLink(None, lockstep=True, node_id=10)
    answer: list = []
    link._send = lambda frames: answer.extend(frames)
    for m in req:
        link.handle(m, 0.0)
    with can.Logger(str(tmp_path / "svc.log")) as lg:
        for m in req + answer:
            lg(m)
    r = _decode(str(ap))
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "uavcan.equipment.actuator.ArrayCommand" in out and "uavcan.protocol.NodeStatus" in out
    assert "uavcan.equipment.actuator.Status" in out
    assert "src=10" in out and "tid=0" in out and "command_type=1" in out
    assert "position=" in out and "uptime_sec=" in out
    r = _decode(str(tmp_path / "svc.log"))
    assert r.returncode == 0, r.stderr
    assert "uavcan.protocol.GetNodeInfo" in r.stdout and "request" in r.stdout
    assert "response" in r.stdout and "org.auv.autopilot" in r.stdout
    assert "dst=10" in r.stdout and "dst=100" in r.stdout


def test_decode_can_key_log_with_and_without_the_key(tmp_path) -> None:
    """An authenticated (--can-key) log: the authenticator frames shown as such (unverified
    without the key); with --can-key FILE each verified (auth_ok). Before: a KeyError
    traceback whenever an authenticator's last byte happened to equal the DBC CRC."""
    ap, _ = _lockstep(tmp_path, "dbc", n=30, key=KEY)
    with open(ap, "a") as f:  # an authenticator whose last byte is the CRC of its id
        d = bytearray(b"\x01\x02\x03\x04\x05\x06\x07\x00")
        d[7] = sc._crc_of(sc.CMD_AUTH_ID, bytes(d))
        f.write(f"({EPOCH + 1}.000000) vcan0 301#{bytes(d).hex().upper()} T\n")
    n_auth = sum(f" {i:03X}#" in ln for ln in ap.read_text().splitlines()
                 for i in sc.AUTH_IDS)
    r = _decode(str(ap))
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    auth = [ln for ln in r.stdout.splitlines() if "FIN_CMD_AUTH" in ln or "FIN_SRV_AUTH" in ln]
    assert n_auth > 60 and len(auth) == n_auth, (n_auth, auth[:3])
    assert all("unverified" in ln for ln in auth), auth[:3]
    kf = tmp_path / "key"
    kf.write_bytes(KEY)
    r = _decode(str(ap), f"--can-key={kf}")
    assert r.returncode == 0, r.stderr
    auth = [ln for ln in r.stdout.splitlines() if "_AUTH" in ln]
    assert sum("auth_ok" in ln for ln in auth) == n_auth - 1, auth[:3]
    assert "auth_bad_mac" in auth[-1], auth[-1]  # the appended one: no frame it verifies
    wrong = tmp_path / "wrong"
    wrong.write_bytes(b"\x11" * 32)
    r = _decode(str(ap), f"--can-key={wrong}")
    assert r.returncode == 0 and "auth_ok" not in r.stdout


@pytest.mark.parametrize("content,args", [
    (None, []), ("not a can log at all\n", []), ("(1.0) vcan0 201#ZZ T\n", []),
    ("", ["--can-key=/nonexistent/key"])])
def test_decode_bad_input_is_one_line_and_exit_2(tmp_path, content, args) -> None:
    p = tmp_path / "x.log"
    if content is not None:
        p.write_text(content)
    r = _decode(str(p), *args)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
