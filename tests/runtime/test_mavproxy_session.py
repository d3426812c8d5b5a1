"""A real MAVProxy session against a real-time ``auv-sil`` on the network (issue 13): MAVProxy
(``.venv/bin/mavproxy.py``, non-interactive on a pipe, no map or console, with its default
module set: ftp, fence, wp, arm, ... as an operator gets it) connects through a non-loopback
address of this machine (``--gcs-bind``), loads every parameter (by MAVLink FTP, the
``@PARAM/param.pck`` file, in under 2 s from detecting the vehicle; issue 22), announces no
"fence breach" and no "Arming checks disabled", stops polling GET_HOME_POSITION once answered,
fetches every parameter again, arms, sets a
parameter, has a law change refused while armed, lists the (empty) mission, is refused
``mode ACRO`` (the law is CTRL_TYPE, not a mode), disarms and arms by COMMAND_INT (MAVProxy's
``command_int``) and shows the mode the autopilot flies (ALT_HOLD: the depth path). Asserted on
MAVProxy's output and on the autopilot's summary, events and tlog. MAVProxy missing: a skip,
a failure under AUV_CI_STRICT=1."""

from __future__ import annotations

import json
import re
import time

from pymavlink import mavutil

from autopilot.params import PARAM_TABLE
from tests.support.mavproxy import MAVPROXY, Session
from tests.support.net import host_address as _host_address
from tests.support.require import needs_tool
from tests.support.sil_util import CASE_I, PY, Procs, wait_file


def test_mavproxy_session(tmp_path):
    needs_tool(MAVPROXY, f"MAVProxy is not installed ({MAVPROXY}): pip install MAVProxy")
    host = _host_address()
    t_start = time.monotonic()
    out = tmp_path / "sil"
    procs = Procs()
    mp = None
    try:
        sil = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=22", "--speed=1",
                           "--no-arm", "--no-plots", f"--gcs-bind={host}", f"--out={out}"])
        port = wait_file(out / "ports.json", proc=sil)["gcs_port"]
        mp = Session([PY, MAVPROXY, f"--master=udpout:{host}:{port}",
                      f"--state-basedir={tmp_path / 'mavproxy'}", "--aircraft=auv",
                      "--source-system=255"])  # MAVProxy's default modules (ftp included)
        # connect: the vehicle and the mode it flies
        mp.expect(r"Detected vehicle 1:1")
        mp.expect(r"\bMode ALT_HOLD\b")
        # MAVProxy loads the parameters on connecting: by FTP (param.pck), at once
        n = int(mp.expect(r"Received (\d+) parameters \(ftp\)").group(1))
        assert n == len(PARAM_TABLE), (n, len(PARAM_TABLE))
        load_s = mp.when(r"Received \d+ parameters") - mp.when(r"Detected vehicle 1:1")
        assert load_s < 2.0, f"parameters loaded {load_s:.2f} s after detecting the vehicle"
        # param fetch: every parameter of the table
        i = mp.send("param fetch")
        n = int(mp.expect(r"Received (\d+) parameters", i).group(1))
        assert n == len(PARAM_TABLE), (n, len(PARAM_TABLE))
        # arm
        i = mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", i)
        mp.expect(r"^(.*> )?ARMED", i)
        # a parameter change, read back
        mp.send("param set GUID_K1 2.0")
        time.sleep(1.0)
        i = mp.send("param show GUID_K1")
        mp.expect(r"GUID_K1\s+2(\.0+)?\b", i)
        # the law is a parameter refused while armed (MAVProxy retries 3 times, then gives up)
        i = mp.send("param set CTRL_TYPE 1")
        mp.expect(r"AP: PARAM_SET refused: CTRL_TYPE .*disarm first", i)
        mp.expect(r"Failed to set CTRL_TYPE to 1", i, timeout=8.0)
        # missions: an empty list
        i = mp.send("wp list")
        mp.expect(r"Requesting 0 waypoints", i)
        # modes: ACRO is no law switch; ALT_HOLD (the mode it is in) is accepted
        i = mp.send("mode ACRO")
        mp.expect(r"DO_SET_MODE: UNSUPPORTED", i)
        mp.expect(r"AP: mode ACRO unsupported", i)
        i = mp.send("mode ALT_HOLD")
        mp.expect(r"DO_SET_MODE: ACCEPTED", i)
        # COMMAND_INT: disarm, arm (MAV_CMD_COMPONENT_ARM_DISARM = 400), each acknowledged
        i = mp.send("command_int 0 400 0 0 0 0 0 0 0 0 0")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", i)
        mp.expect(r"^(.*> )?DISARMED", i)
        i = mp.send("command_int 0 400 0 0 1 0 0 0 0 0 0")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", i)
        mp.expect(r"^(.*> )?ARMED", i)
        # the mode MAVProxy shows is what the autopilot does
        time.sleep(1.2)
        i = mp.send("status HEARTBEAT")
        hb = mp.expect(r"HEARTBEAT \{.*base_mode : (\d+), custom_mode : (\d+)", i)
        assert int(hb.group(2)) == 2 and int(hb.group(1)) & 128, hb.group(0)
        modes = re.findall(r"\bMode ([A-Z_]+|Mode\(\d+\))", "\n".join(mp.lines))
        assert modes and set(modes) == {"ALT_HOLD"}, modes
        assert not any("Mode ACRO" in ln for ln in mp.lines)
        # no false alarms (no fence: SYS_STATUS's geofence bit healthy; ARMING_CHECK = 1)
        assert not any(re.search(r"fence breach|Arming checks disabled|FTP: request timed out",
                                 ln) for ln in mp.lines), mp.lines
        mp.close()
        session_s = time.monotonic() - t_start
        assert sil.wait(60) == 0, sil.communicate()
    finally:
        if mp is not None:
            mp.close()
        procs.close()
    total_s = time.monotonic() - t_start
    print(f"MAVProxy session {session_s:.1f} s, test {total_s:.1f} s, parameters loaded "
          f"{load_s:.2f} s after detecting the vehicle")
    assert total_s < 90

    # the autopilot's side: summary, events, tlog
    s = json.loads((out / "autopilot" / "summary.json").read_text())
    assert s["runtime"]["armed_at_end"] is True
    texts = [e["text"] for e in s["events"]]
    assert any(t.startswith("mode ACRO unsupported") for t in texts), texts
    assert any("PARAM_SET refused: CTRL_TYPE" in t for t in texts), texts
    assert not any(t.startswith("controller ") for t in texts), texts  # the law never changed
    g = s["link"]["gcs"]
    assert g["bad_total"] == 0, g
    conn = mavutil.mavlink_connection(str(out / "autopilot" / "autopilot.tlog"))
    seen: dict[str, list] = {}
    while (m := conn.recv_match()) is not None:
        seen.setdefault(m.get_type(), []).append(m)
    assert {m.command for m in seen["COMMAND_INT"]} == {400}
    # GET_HOME_POSITION answered (HOME_POSITION): MAVProxy's wp module stops its 2 s polling
    homes = [m for m in seen["COMMAND_LONG"]
             if m.command == mavutil.mavlink.MAV_CMD_GET_HOME_POSITION]
    assert 1 <= len(homes) <= 2, len(homes)
    assert "HOME_POSITION" in seen
    # the parameters came by FTP: MAVProxy did not fall back to PARAM_REQUEST_LIST on connect
    assert "FILE_TRANSFER_PROTOCOL" in seen
    assert {m.param_value for m in seen["PARAM_VALUE"] if m.param_id == "CTRL_TYPE"} == {2.0}
    assert {m.custom_mode for m in seen["HEARTBEAT"] if m.get_srcComponent() == 1} == {2}
    assert any(m.param_id == "GUID_K1" and m.param_value == 2.0 for m in seen["PARAM_VALUE"])
    # MAVProxy's stream request (REQUEST_DATA_STREAM ALL at its --streamrate, 4) is applied
    if "REQUEST_DATA_STREAM" in seen:
        rate = seen["REQUEST_DATA_STREAM"][-1].req_message_rate
        assert g["telemetry_hz"]["ATTITUDE"] == rate, g["telemetry_hz"]
