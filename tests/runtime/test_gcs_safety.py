"""Issue 22, item 2: no unauthenticated control without a word, no safety change while armed.

Before, from another host (``--gcs-bind 0.0.0.0``, no key) FS_ACT_ENV = 0, FS_PITCH_DEG = 90,
FS_DEPTH_MAX_M = 10000, FIN_DC_MAX_DEG = 0.1 and SB_ALT_M = 50 were taken while armed, without a
trace: the vehicle dove from 15 to 33 m and the run said ``failsafe: none``. Now the rows marked
``armed_lock`` in params.toml are refused while armed (PARAM_ERROR PERMISSION_DENIED) unless
GCS_ARMED_EDIT = 1, every change is recorded (summary.json ``param_changes``), a non-loopback
bind without a key is warned about, and ``--gcs-require-signing`` / GCS_REQ_SIGN refuse
unsigned commands (docs/gcs.md, "Parameters", "Signing")."""

from __future__ import annotations

import json
import subprocess
import threading
import time

import numpy as np

from autopilot.params import PARAM_TABLE
from autopilot.record import read_log_csv
from autopilot.runtime.loop import Autopilot, RuntimeConfig, gcs_bind_warning
from autopilot.runtime.mavlink_codec import mavlink
from sim_plant.closed_loop import RunSpec, run
from sim_plant.link import link_scenario
from tests.support.sil_util import CASE_I, Peer, Procs, autopilot_argv, sil_under_attack, wait_file

M = mavlink
#: the issue's tampering, in its order (each would be taken before)
TAMPER = (("FS_ACT_ENV", 0.0), ("FS_PITCH_DEG", 90.0), ("FS_DEPTH_MAX_M", 10000.0),
          ("FIN_DC_MAX_DEG", 0.1), ("SB_ALT_M", 50.0), ("GCS_ARMED_EDIT", 1.0),
          ("GCS_REQ_SIGN", 1.0))


def test_the_table_marks_the_safety_rows():
    locked = {n for n, d in PARAM_TABLE.items() if d.armed_lock}
    assert {n for n in PARAM_TABLE if n.startswith("FS_")} <= locked
    assert {"FIN_DC_MAX_DEG", "SB_ALT_M", "GCS_ARMED_EDIT", "GCS_REQ_SIGN"} <= locked
    assert not PARAM_TABLE["GUID_K1"].armed_lock


def _set(peer: Peer, addr, name: str, value: float) -> None:
    peer.send(M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32),
              addr)


def _service(ap: Autopilot, ticks: int = 3) -> None:
    for _ in range(ticks):
        time.sleep(0.01)
        ap.gcs.tick()
        ap._service_gcs()


def test_armed_lock_and_the_record_in_process():
    """Disarmed a safety row is taken (and recorded with its source); armed it is refused with
    PARAM_ERROR PERMISSION_DENIED and the unchanged value (recorded as refused); GCS_ARMED_EDIT
    set before arming allows it; a plain row is taken armed."""
    ap = Autopilot(RuntimeConfig(plant_port=0, gcs_port=0))
    peer = Peer(255, 190)
    addr = ("127.0.0.1", ap.gcs.ep.port)
    try:
        _set(peer, addr, "FS_PITCH_DEG", 30.0)
        _service(ap)
        assert ap.params["FS_PITCH_DEG"] == 30.0
        ap.arm(force=True)
        peer.recv(0.05)
        for name, value in TAMPER:
            _set(peer, addr, name, value)
        _service(ap, 8)
        got = peer.recv(0.1)
        errors = [m for m in got if m.get_type() == "PARAM_ERROR"]
        assert sorted(e.param_id for e in errors) == sorted(n for n, _ in TAMPER)
        assert {e.error for e in errors} == {M.MAV_PARAM_ERROR_PERMISSION_DENIED}
        texts = "".join(m.text for m in got if m.get_type() == "STATUSTEXT")  # chunks joined
        assert "FS_ACT_ENV is a safety parameter: disarm first" in texts, texts
        for name, _ in TAMPER:
            want = 30.0 if name == "FS_PITCH_DEG" else PARAM_TABLE[name].default
            assert ap.params[name] == want, name
        _set(peer, addr, "GUID_K1", 2.0)  # not a safety row: taken armed
        _service(ap)
        assert ap.params["GUID_K1"] == 2.0
        ap.disarm("test")
        _set(peer, addr, "GCS_ARMED_EDIT", 1.0)
        _service(ap)
        ap.arm(force=True)
        _set(peer, addr, "FS_PITCH_DEG", 40.0)
        _service(ap)
        assert ap.params["FS_PITCH_DEG"] == 40.0
        changes = ap.param_change_list()
    finally:
        peer.close()
        ap.close()
    src = f"127.0.0.1:{peer.port} sys 255 comp 190"
    assert changes[0] == {"t": 0.0, "name": "FS_PITCH_DEG", "new": 30.0,
                          "old": PARAM_TABLE["FS_PITCH_DEG"].default,
                          "source": src, "accepted": True}
    refused = [c for c in changes if not c["accepted"]]
    assert [c["name"] for c in refused] == [n for n, _ in TAMPER]
    assert all("disarm first" in c["reason"] and c["source"] == src for c in refused)
    assert [c["name"] for c in changes if c["accepted"]] == [
        "FS_PITCH_DEG", "GUID_K1", "GCS_ARMED_EDIT", "FS_PITCH_DEG"]


def test_gcs_req_sign_refuses_unsigned_commands():
    """GCS_REQ_SIGN = 1 (here set at run time, no key: the link becomes read-only): an unsigned
    arm command gets COMMAND_ACK DENIED and the vehicle stays disarmed; an unsigned PARAM_SET
    gets PARAM_ERROR PERMISSION_DENIED; reads are still answered."""
    ap = Autopilot(RuntimeConfig(plant_port=0, gcs_port=0))
    peer = Peer(255, 190)
    addr = ("127.0.0.1", ap.gcs.ep.port)
    try:
        _set(peer, addr, "GCS_REQ_SIGN", 1.0)
        _service(ap)
        assert ap.params["GCS_REQ_SIGN"] == 1.0
        peer.recv(0.05)
        peer.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0,
                                                 21196.0, 0, 0, 0, 0, 0), addr)
        _set(peer, addr, "GUID_K1", 2.0)
        peer.send(M.MAVLink_param_request_read_message(1, 1, b"GUID_K1", -1), addr)
        _service(ap)
        got = peer.recv(0.1)
    finally:
        peer.close()
        ap.close()
    acks = [m for m in got if m.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [
        (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_DENIED)]
    assert not ap.armed and ap.params["GUID_K1"] == PARAM_TABLE["GUID_K1"].default
    errs = [m for m in got if m.get_type() == "PARAM_ERROR"]
    assert [(e.param_id, e.error) for e in errs] == [
        ("GUID_K1", M.MAV_PARAM_ERROR_PERMISSION_DENIED)]
    assert any(m.get_type() == "PARAM_VALUE" and m.param_id == "GUID_K1" for m in got)
    assert ap.gcs.rx_limit["unsigned_refused"] == 2
    assert ap.param_change_list()[-1]["reason"] == "GUID_K1: unsigned: GCS_REQ_SIGN = 1"


def test_signed_commands_pass_the_switch(tmp_path):
    """With the key and GCS_REQ_SIGN = 1, a signed PARAM_SET is taken."""
    key = bytes(range(32))
    ap = Autopilot(RuntimeConfig(plant_port=0, gcs_port=0, signing_key=key,
                                 params={"GCS_REQ_SIGN": 1}))
    peer = Peer(255, 190)
    peer.mav.signing.secret_key = key
    peer.mav.signing.sign_outgoing = True
    peer.mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    addr = ("127.0.0.1", ap.gcs.ep.port)
    try:
        _set(peer, addr, "GUID_K1", 2.0)
        _service(ap)
        assert ap.params["GUID_K1"] == 2.0
    finally:
        peer.close()
        ap.close()


def test_require_signing_without_a_key_is_a_usage_error(tmp_path):
    for extra in (["--gcs-require-signing"], ["--param=GCS_REQ_SIGN=1"]):
        r = subprocess.run(autopilot_argv(tmp_path, *extra), capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("auv-autopilot: error: ")
        assert "needs --signing-key" in lines[0], lines


def test_network_bind_without_a_key_is_warned(tmp_path):
    assert gcs_bind_warning("127.0.0.1", False) == ""
    assert gcs_bind_warning("0.0.0.0", True) == ""
    procs = Procs()
    p = procs.start(autopilot_argv(tmp_path, "--gcs-bind=0.0.0.0"))
    try:
        wait_file(tmp_path / "ready.json", proc=p)
        p.terminate()
        _out, err = p.communicate(timeout=10)
    finally:
        procs.close()
    warn = [ln for ln in err.splitlines() if ln.startswith("auv-autopilot: warning: ")]
    assert len(warn) == 1 and "0.0.0.0 without --signing-key" in warn[0], err


# --- the vehicle: the tampering during a flight --------------------------------------
def _tamper(addr, stop: threading.Event, answers: list) -> None:
    peer = Peer(255, 190)
    try:
        while not stop.is_set():
            for name, value in TAMPER:
                _set(peer, addr, name, value)
            answers += peer.recv(0.2)
    finally:
        peer.close()


def test_tampering_while_armed_changes_no_flight(tmp_path):
    """auv-sil, armed, lockstep paced at real time, 3 s of Case I, the issue's tampering sent
    over and over from the start: the flight is byte for byte the in-process run's (before:
    FIN_DC_MAX_DEG = 0.1 was taken and the fin went slack), every attempt was refused with
    PERMISSION_DENIED and is listed in the summary with its source."""
    rc, stdout, stderr, answers = sil_under_attack(
        [*CASE_I, "--duration=3", "--speed=1", "--no-plots"], tmp_path, _tamper)
    assert rc == 0, stderr
    ref = run(link_scenario(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                    duration_s=3.0)))
    _cols, data = read_log_csv(tmp_path / "log.csv")
    assert np.array_equal(data, ref.data, equal_nan=True)
    errs = [m for m in answers if m.get_type() == "PARAM_ERROR"]
    assert errs and {e.error for e in errs} == {M.MAV_PARAM_ERROR_PERMISSION_DENIED}
    s = json.loads((tmp_path / "autopilot" / "summary.json").read_text())
    assert s["param_changes_total"]["accepted"] == 0
    assert s["param_changes_total"]["refused"] >= len(TAMPER)
    assert {c["name"] for c in s["param_changes"]} == {n for n, _ in TAMPER}
    assert "parameter changes: 0 accepted" in stdout, stdout
