"""Telemetry rates set by a ground station (docs/gcs.md, "Rates"): MAV_CMD_SET_MESSAGE_INTERVAL
(COMMAND_LONG and COMMAND_INT) with COMMAND_ACK, MAV_CMD_GET_MESSAGE_INTERVAL -> MESSAGE_INTERVAL,
the legacy REQUEST_DATA_STREAM (ArduPilot's stream ids), the bound; the rate a pymavlink client
actually receives is measured before and after each change (a SIL paced at real time). And the
tlog holds the telemetry at its rates when no GCS is there at all."""

from __future__ import annotations

import json
import time

import pytest
from pymavlink import mavutil

from autopilot.runtime.gcs_port import MAX_TELEMETRY_HZ
from tests.support.sil_util import CASE_I, PY, Procs, recv_match, wait_file

M = mavutil.mavlink
ATT = M.MAVLINK_MSG_ID_ATTITUDE


@pytest.fixture(scope="module")
def sil(tmp_path_factory):
    out = tmp_path_factory.mktemp("rates")
    procs = Procs()
    p = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=30", "--speed=1",
                     "--no-plots", f"--out={out}"])
    ports = wait_file(out / "ports.json", proc=p)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{ports['gcs_port']}",
                                     source_system=255, source_component=190)
    gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    assert recv_match(gcs, "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 1) is not None
    yield gcs, p, out
    gcs.close()
    procs.close()


def _rates(gcs, seconds: float) -> dict[str, float]:
    """Messages per second received over ``seconds`` (NAMED_VALUE_FLOAT by name)."""
    counts: dict[str, int] = {}
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = gcs.recv_match(blocking=True, timeout=0.05)
        if m is not None:
            k = m.name if m.get_type() == "NAMED_VALUE_FLOAT" else m.get_type()
            counts[k] = counts.get(k, 0) + 1
    return {k: v / seconds for k, v in counts.items()}


def _drain(gcs, seconds: float = 0.3) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        gcs.recv_match(blocking=True, timeout=0.05)


def _ack(gcs, command):
    m = recv_match(gcs, "COMMAND_ACK", cond=lambda m: m.command == command)
    assert m is not None, f"no COMMAND_ACK for {command}"
    return m.result


def _set_interval(gcs, msg_id, us, use_int=False):
    if use_int:
        gcs.mav.command_int_send(1, 1, 0, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0, msg_id, us,
                                 0, 0, 0, 0, 0)
    else:
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, us,
                                  0, 0, 0, 0, 0)
    return _ack(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL)


def _get_interval(gcs, msg_id):
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, msg_id, 0, 0, 0, 0, 0, 0)
    m = recv_match(gcs, "MESSAGE_INTERVAL", cond=lambda m: m.message_id == msg_id)
    assert m is not None
    assert _ack(gcs, M.MAV_CMD_GET_MESSAGE_INTERVAL) == M.MAV_RESULT_ACCEPTED
    return m.interval_us


MEASURED: dict[str, float] = {}


def test_message_interval(sil):
    gcs = sil[0]
    before = _rates(gcs, 2.0)
    MEASURED["ATTITUDE default"] = before.get("ATTITUDE", 0)
    assert 8 <= before.get("ATTITUDE", 0) <= 12, before
    assert _get_interval(gcs, ATT) == 100_000

    # 25 Hz (COMMAND_LONG), measured
    assert _set_interval(gcs, ATT, 40_000) == M.MAV_RESULT_ACCEPTED
    _drain(gcs)
    r = _rates(gcs, 2.0)
    MEASURED["ATTITUDE at 40000 us"] = r.get("ATTITUDE", 0)
    assert 21 <= r.get("ATTITUDE", 0) <= 29, r
    assert 8 <= r.get("LOCAL_POSITION_NED", 0) <= 12, r  # the others unchanged
    assert _get_interval(gcs, ATT) == 40_000

    # above the bound: refused, with the bound said; the rate stays
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, ATT, 10_000, 0, 0, 0, 0,
                              0)
    texts = []
    ack = recv_match(gcs, ["COMMAND_ACK", "STATUSTEXT"],
                     cond=lambda m: texts.append(getattr(m, "text", "")) or
                     m.get_type() == "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_DENIED
    assert any(f"at most {MAX_TELEMETRY_HZ:g} Hz" in t for t in texts), texts
    assert _get_interval(gcs, ATT) == 40_000

    # stop (COMMAND_INT), then the default again
    assert _set_interval(gcs, ATT, -1, use_int=True) == M.MAV_RESULT_ACCEPTED
    _drain(gcs)
    r = _rates(gcs, 1.5)
    MEASURED["ATTITUDE stopped"] = r.get("ATTITUDE", 0)
    assert "ATTITUDE" not in r and r.get("LOCAL_POSITION_NED", 0) > 5, r
    assert _get_interval(gcs, ATT) == -1
    assert _set_interval(gcs, ATT, 0) == M.MAV_RESULT_ACCEPTED
    _drain(gcs)
    r = _rates(gcs, 2.0)
    MEASURED["ATTITUDE back to default"] = r.get("ATTITUDE", 0)
    assert 8 <= r.get("ATTITUDE", 0) <= 12, r

    # NAMED_VALUE_FLOAT: all four names at once; HEARTBEAT cannot be stopped; a message that
    # is not telemetry here
    assert _set_interval(gcs, M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, 200_000) == \
        M.MAV_RESULT_ACCEPTED
    _drain(gcs)
    r = _rates(gcs, 2.0)
    for k in ("FIN_CMD", "FIN_ANG", "Z_E", "V_E"):
        assert 4 <= r.get(k, 0) <= 6, (k, r)
    assert 8 <= r.get("DEBUG_FLOAT_ARRAY", 0) <= 12, r
    assert _set_interval(gcs, M.MAVLINK_MSG_ID_HEARTBEAT, -1) == M.MAV_RESULT_DENIED
    assert _set_interval(gcs, M.MAVLINK_MSG_ID_GPS_RAW_INT, 100_000) == M.MAV_RESULT_DENIED
    assert _get_interval(gcs, M.MAVLINK_MSG_ID_GPS_RAW_INT) == 0  # not sent by this autopilot
    assert _set_interval(gcs, M.MAVLINK_MSG_ID_HEARTBEAT, 500_000) == M.MAV_RESULT_ACCEPTED
    r = _rates(gcs, 2.0)
    assert 1.5 <= r.get("HEARTBEAT", 0) <= 2.5, r
    assert _set_interval(gcs, M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, 0) == M.MAV_RESULT_ACCEPTED
    print("measured [Hz]:", MEASURED)


def test_request_data_stream(sil):
    gcs = sil[0]
    # legacy ArduPilot streams: EXTRA1 = ATTITUDE at 2 Hz, RAW_CONTROLLER stopped
    gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 2, 1)
    gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_RAW_CONTROLLER, 0, 0)
    _drain(gcs, 0.5)
    r = _rates(gcs, 3.0)
    MEASURED["ATTITUDE by EXTRA1 at 2 Hz"] = r.get("ATTITUDE", 0)
    assert 1.3 <= r.get("ATTITUDE", 0) <= 2.7, r
    for k in ("FIN_CMD", "Z_E", "DEBUG_FLOAT_ARRAY"):
        assert k not in r, (k, r)
    assert 8 <= r.get("LOCAL_POSITION_NED", 0) <= 12, r
    # ALL at 200 Hz: cut to the bound (a STATUSTEXT says so)
    gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 200, 1)
    t = recv_match(gcs, "STATUSTEXT", cond=lambda m: "cut to" in m.text)
    assert t is not None and f"{MAX_TELEMETRY_HZ:g} Hz" in t.text
    _drain(gcs)
    r = _rates(gcs, 2.0)
    MEASURED["ATTITUDE by ALL at 200 Hz (cut)"] = r.get("ATTITUDE", 0)
    assert 40 <= r.get("ATTITUDE", 0) <= 55, r
    assert 40 <= r.get("SYS_STATUS", 0) <= 55, r  # EXTENDED_STATUS is in ALL
    assert 1 <= r.get("HEARTBEAT", 0) <= 3, r  # HEARTBEAT is in no stream
    assert _get_interval(gcs, ATT) == 20_000
    gcs.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 4, 1)  # MAVProxy's default
    _drain(gcs)
    r = _rates(gcs, 2.0)
    MEASURED["ATTITUDE by ALL at 4 Hz"] = r.get("ATTITUDE", 0)
    assert 3 <= r.get("ATTITUDE", 0) <= 5, r
    print("measured [Hz]:", MEASURED)


def test_summary_rates(sil):
    gcs, p, out = sil
    gcs.close()
    assert p.wait(60) == 0, p.communicate()
    s = json.loads((out / "autopilot" / "summary.json").read_text())
    g = s["link"]["gcs"]
    assert g["telemetry_hz"]["ATTITUDE"] == 4.0 and g["telemetry_hz"]["HEARTBEAT"] == 2.0


def test_tlog_without_gcs(tmp_path):
    """No GCS, no --gcs-target: the telemetry is still in the tlog at its rates (lockstep,
    simulation time), sent nowhere."""
    out = tmp_path / "sil"
    procs = Procs()
    try:
        p = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=5", "--no-plots",
                         f"--out={out}"])
        assert p.wait(120) == 0, p.communicate()
    finally:
        procs.close()
    conn = mavutil.mavlink_connection(str(out / "autopilot" / "autopilot.tlog"))
    times: dict[str, list[float]] = {}
    while (m := conn.recv_match()) is not None:
        if m.get_srcComponent() == 1 and m.get_type() in ("HEARTBEAT", "SYS_STATUS", "ATTITUDE",
                                                       "LOCAL_POSITION_NED", "NAMED_VALUE_FLOAT",
                                                       "DEBUG_FLOAT_ARRAY"):
            times.setdefault(m.get_type(), []).append(m._timestamp)
    assert 5 <= len(times.get("HEARTBEAT", [])) <= 6, {k: len(v) for k, v in times.items()}
    assert 5 <= len(times.get("SYS_STATUS", [])) <= 6
    for k in ("ATTITUDE", "LOCAL_POSITION_NED", "DEBUG_FLOAT_ARRAY"):
        assert 49 <= len(times.get(k, [])) <= 51, (k, len(times.get(k, [])))
    assert 4 * 49 <= len(times.get("NAMED_VALUE_FLOAT", [])) <= 4 * 51
    # stamped on simulation time, 0.1 s apart
    att = times["ATTITUDE"]
    gaps = {round(b - a, 3) for a, b in zip(att, att[1:], strict=False)}
    assert gaps == {0.1}, gaps
    s = json.loads((out / "autopilot" / "summary.json").read_text())
    g = s["link"]["gcs"]
    assert g["sent"] == {} and g["tlog_only"]["ATTITUDE"] == len(att)
