"""A ground station on the network (issue 13): ``--gcs-bind``, the mission protocol's
answers, COMMAND_INT. A pymavlink GCS against a lockstep ``auv-sil`` paced at real time."""

from __future__ import annotations

import json
import subprocess

import pytest
from pymavlink import mavutil

from tests.support.net import host_address as _host_address
from tests.support.net import host_addresses as _host_addresses
from tests.support.sil_util import CASE_I, PY, Procs, autopilot_argv, recv_match, wait_file

M = mavutil.mavlink
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED


_recv = recv_match


def _gcs(addr: str, port: int):
    g = mavutil.mavlink_connection(f"udpout:{addr}:{port}", source_system=255,
                                   source_component=190)
    g.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return g


@pytest.fixture(scope="module")
def sil(tmp_path_factory):
    """auv-sil, disarmed, its GCS socket on every interface."""
    host = _host_address()
    out = tmp_path_factory.mktemp("gcsnet")
    procs = Procs()
    p = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=8", "--speed=1",
                     "--no-arm", "--no-plots", "--gcs-bind=0.0.0.0", f"--out={out}"])
    ports = wait_file(out / "ports.json", proc=p)
    gcs = _gcs("127.0.0.1", ports["gcs_port"])
    yield gcs, host, ports["gcs_port"], p, out
    gcs.close()
    procs.close()


def test_heartbeats_on_a_host_address(sil):
    gcs, host, port, _p, _out = sil
    remote = _gcs(host, port)
    try:
        hb = _recv(remote, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 1)
        assert hb is not None, f"no HEARTBEAT through {host}:{port}"
        assert hb.type == M.MAV_TYPE_SUBMARINE
    finally:
        remote.close()


def test_mission_list_is_empty(sil):
    gcs = sil[0]
    for mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE,
                  M.MAV_MISSION_TYPE_RALLY):
        gcs.mav.mission_request_list_send(1, 1, mtype)
        m = _recv(gcs, "MISSION_COUNT", cond=lambda m, t=mtype: m.mission_type == t)
        assert m is not None, f"no MISSION_COUNT for mission_type {mtype}"
        assert m.count == 0
        assert (m.target_system, m.target_component) == (255, 190)


def test_mission_upload_answers(sil):
    """A mission upload is answered to the sender (issue 25: missions are held; the protocol
    is tests/runtime/test_gcs_mission.py's): the request of item 0; a fence upload:
    UNSUPPORTED, and nothing asks for its items."""
    gcs = sil[0]
    gcs.mav.mission_count_send(1, 1, 3, M.MAV_MISSION_TYPE_MISSION)
    m = _recv(gcs, "MISSION_REQUEST_INT", cond=lambda m: m.mission_type == 0)
    assert m is not None and m.seq == 0 and (m.target_system, m.target_component) == (255, 190)
    gcs.mav.mission_ack_send(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, 0)  # the GCS cancels
    gcs.mav.mission_count_send(1, 1, 3, M.MAV_MISSION_TYPE_FENCE)
    m = _recv(gcs, "MISSION_ACK", cond=lambda m: m.mission_type == M.MAV_MISSION_TYPE_FENCE)
    assert m is not None, "no MISSION_ACK for the fence"
    assert m.type == M.MAV_MISSION_UNSUPPORTED
    assert (m.target_system, m.target_component) == (255, 190)
    # nothing asks for the fence's items (no MISSION_REQUEST_INT follows the refusal)
    assert _recv(gcs, ["MISSION_REQUEST_INT", "MISSION_REQUEST"], timeout=0.5) is None


def test_command_int_arm_disarm(sil):
    gcs = sil[0]
    assert _recv(gcs, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 1
                 and not m.base_mode & ARMED) is not None  # started disarmed (--no-arm)
    gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert _recv(gcs, "HEARTBEAT", cond=lambda m: m.base_mode & ARMED) is not None
    # the other commands of COMMAND_LONG: mode, request message, unknown
    # (modes: docs/gcs.md; ACRO is no law switch, ALT_HOLD the mode it is in)
    gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_DO_SET_MODE, 0, 0,
                             M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
    gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_DO_SET_MODE, 0, 0,
                             M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 2, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert _recv(gcs, "HEARTBEAT", cond=lambda m: m.custom_mode == 2) is not None
    gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_REQUEST_MESSAGE, 0, 0,
                             M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    assert _recv(gcs, "AUTOPILOT_VERSION") is not None
    gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_NAV_TAKEOFF)
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
    gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert _recv(gcs, "HEARTBEAT", cond=lambda m: not m.base_mode & ARMED) is not None


def test_sil_completes(sil):
    _gcs_, _host, port, p, out = sil
    stdout, stderr = p.communicate(timeout=30)
    assert p.returncode == 0, stderr
    assert f"GCS listening on 0.0.0.0:{port}" in stderr, stderr
    assert json.loads((out / "summary.json").read_text())["steps"] > 0
    log = (out / "autopilot.log").read_text()
    assert f"auv-autopilot: GCS listening on 0.0.0.0:{port}" in log, log


@pytest.mark.parametrize("bind", ["127.0.0.1", "host"])
def test_listening_line(tmp_path, bind):
    addr = _host_address() if bind == "host" else bind
    p = Procs()
    try:
        proc = p.start(autopilot_argv(tmp_path, f"--gcs-bind={addr}"))
        port = wait_file(tmp_path / "ready.json", proc=proc)["gcs_port"]
        # the socket listens on addr: a datagram there reaches it
        g = _gcs(addr, port)
        g.close()
        proc.terminate()
        _out, err = proc.communicate(timeout=10)
    finally:
        p.close()
    assert f"auv-autopilot: GCS listening on {addr}:{port}\n" in err, err


@pytest.mark.parametrize("bind, why", [
    ("localhost", "not an IPv4 address"),
    ("300.1.2.3", "not an IPv4 address"),
    ("", "not an IPv4 address"),
    ("::1", "not an IPv4 address"),
    ("203.0.113.77", "not an address of this host"),
])
def test_bad_gcs_bind(tmp_path, bind, why):
    if bind == "203.0.113.77" and bind in _host_addresses():
        pytest.fail("203.0.113.77 (TEST-NET-3) is an address of this host")
    r = subprocess.run(autopilot_argv(tmp_path, f"--gcs-bind={bind}"), capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("auv-autopilot: error: --gcs-bind") and why in lines[0], lines
    assert not (tmp_path / "ready.json").exists()
