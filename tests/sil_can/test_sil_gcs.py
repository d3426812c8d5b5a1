"""A pymavlink ground station against a running SIL (paced at real time): heartbeat, the full
parameter list, sets within and outside the bounds, arm/disarm, mode, telemetry rates, tlog."""

from __future__ import annotations

import json
import time

import pytest
from pymavlink import mavutil

from autopilot.params import PARAM_TABLE
from tests.support.sil_util import CASE_I, PY, Procs, recv_match, wait_file

M = mavutil.mavlink


@pytest.fixture(scope="module")
def sil(tmp_path_factory):
    out = tmp_path_factory.mktemp("gcs")
    procs = Procs()
    p = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=12", "--speed=1",
                     "--no-plots", f"--out={out}"])
    ports = wait_file(out / "ports.json", proc=p)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{ports['gcs_port']}",
                                     source_system=255, source_component=190)
    gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    yield gcs, p, out
    gcs.close()
    procs.close()


_recv = recv_match


TEXTS: list[str] = []


def _set(gcs, name, value):
    """PARAM_SET; returns the PARAM_VALUE answer (STATUSTEXTs on the way go to TEXTS)."""
    gcs.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)

    def ok(m):
        if m.get_type() == "STATUSTEXT":
            TEXTS.append(m.text)
        return m.get_type() == "PARAM_VALUE" and m.param_id == name

    return _recv(gcs, ["PARAM_VALUE", "STATUSTEXT"], cond=ok)


def test_gcs_session(sil):
    gcs, proc, out = sil
    hb = _recv(gcs, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 1)
    assert hb is not None and hb.type == M.MAV_TYPE_SUBMARINE
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 2
    assert hb.system_status == M.MAV_STATE_ACTIVE

    # full parameter list
    gcs.mav.param_request_list_send(1, 1)
    got = {}
    end = time.monotonic() + 3
    while len(got) < len(PARAM_TABLE) and time.monotonic() < end:
        m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if m is not None:
            got[m.param_id] = m
    assert set(got) == set(PARAM_TABLE)
    assert {m.param_count for m in got.values()} == {len(PARAM_TABLE)}
    assert sorted(m.param_index for m in got.values()) == list(range(len(PARAM_TABLE)))
    assert got["GUID_K1"].param_value == pytest.approx(1.5)
    assert got["CTRL_TYPE"].param_type == M.MAV_PARAM_TYPE_INT32

    # read one, set within and outside the bounds
    gcs.mav.param_request_read_send(1, 1, b"ADAP_ETA1", -1)
    m = _recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "ADAP_ETA1")
    assert m.param_value == pytest.approx(PARAM_TABLE["ADAP_ETA1"].default)
    assert _set(gcs, "GUID_K1", 2.0).param_value == pytest.approx(2.0)
    m = _set(gcs, "GUID_K1", 1000.0)  # max is 100
    assert m.param_value == pytest.approx(2.0)
    assert any("refused" in t and "GUID_K1" in t for t in TEXTS), TEXTS
    assert _set(gcs, "GUID_K1", float("nan")).param_value == pytest.approx(2.0)
    assert _set(gcs, "GUID_K1", 1.5).param_value == pytest.approx(1.5)

    # disarm, arm
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK")
    assert ack.command == M.MAV_CMD_COMPONENT_ARM_DISARM and ack.result == M.MAV_RESULT_ACCEPTED
    hb = _recv(gcs, "HEARTBEAT", cond=lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None and hb.system_status == M.MAV_STATE_STANDBY
    fin = _recv(gcs, "NAMED_VALUE_FLOAT", cond=lambda m: m.name == "FIN_CMD")
    assert fin.value == 0.0
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hb = _recv(gcs, "HEARTBEAT", cond=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None

    # telemetry rates over 3 s (simulation paced at real time)
    counts: dict[str, int] = {}
    t0 = time.monotonic()
    while time.monotonic() - t0 < 3.0:
        m = gcs.recv_match(blocking=True, timeout=0.1)
        if m is not None:
            key = m.get_type() if m.get_type() != "NAMED_VALUE_FLOAT" else m.name
            counts[key] = counts.get(key, 0) + 1
    assert 2 <= counts.get("HEARTBEAT", 0) <= 4
    assert 2 <= counts.get("SYS_STATUS", 0) <= 4
    for k in ("ATTITUDE", "LOCAL_POSITION_NED", "FIN_CMD", "FIN_ANG", "Z_E", "DEBUG_FLOAT_ARRAY"):
        assert 24 <= counts.get(k, 0) <= 36, (k, counts)

    # modes are what the vehicle does (docs/gcs.md): ACRO (1) is not a law switch, ALT_HOLD (2,
    # the depth path it follows) is accepted, SET_MODE message too; unknown command
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0,
                              M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED
    gcs.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 2)  # SET_MODE message too
    ack = _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == M.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert _recv(gcs, "HEARTBEAT", cond=lambda m: m.custom_mode == 2) is not None
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0,
                              M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 7, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == M.MAV_CMD_NAV_TAKEOFF)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED

    # the run completes; the tlog holds the session
    assert proc.wait(30) == 0, proc.communicate()
    s = json.loads((out / "summary.json").read_text())
    assert s["finite"] and s["sil"]["ok"]
    conn = mavutil.mavlink_connection(str(out / "autopilot" / "autopilot.tlog"))
    types = set()
    while (m := conn.recv_match()) is not None:
        types.add(m.get_type())
    assert {"PARAM_SET", "PARAM_VALUE", "COMMAND_LONG", "COMMAND_ACK", "HEARTBEAT", "ODOMETRY",
            "HIL_ACTUATOR_CONTROLS", "STATUSTEXT", "SYS_STATUS", "ATTITUDE"} <= types
