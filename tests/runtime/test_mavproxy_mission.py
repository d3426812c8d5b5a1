"""A real MAVProxy flies the mission protocol against a real-time ``auv-sil`` (issue 25):
``wp load tests/data/survey.waypoints`` (MISSION_ACK ACCEPTED), ``wp list``, ``wp save OUT``
(OUT holds the items loaded: compared with :func:`autopilot.mission_files.read_wpl`), ``wp set
3`` (MAV_CMD_DO_SET_MISSION_CURRENT, ACCEPTED) and MISSION_CURRENT as MAVProxy reads it (seq
3 of 10, not started, not in mission mode). MAVProxy is driven as in
tests/runtime/test_mavproxy_session.py (its default modules, non-interactive on a pipe).
MAVProxy missing: a skip, a failure under AUV_CI_STRICT=1."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

from autopilot.mission_files import read_wpl
from tests.support.mavproxy import MAVPROXY, Session
from tests.support.require import needs_tool
from tests.support.sil_util import CASE_I, PY, Procs, wait_file

SURVEY = Path(__file__).resolve().parents[2] / "tests" / "data" / "survey.waypoints"


def test_mavproxy_wp_load_list_save(tmp_path):
    needs_tool(MAVPROXY, f"MAVProxy is not installed ({MAVPROXY}): pip install MAVProxy")
    t0 = time.monotonic()
    out = tmp_path / "sil"
    saved = tmp_path / "saved.waypoints"
    procs = Procs()
    mp = None
    try:
        sil = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=20",
                           "--speed=1", "--no-arm", "--no-plots", f"--out={out}"])
        port = wait_file(out / "ports.json", proc=sil)["gcs_port"]
        mp = Session([PY, MAVPROXY, f"--master=udpout:127.0.0.1:{port}",
                      f"--state-basedir={tmp_path / 'mavproxy'}", "--aircraft=auv",
                      "--source-system=255"])
        mp.expect(r"Detected vehicle 1:1")
        mp.expect(r"Received \d+ parameters")  # connected and settled
        i = mp.send(f"wp load {SURVEY}")
        mp.expect(r"Loaded 10 waypoints from", i)
        mp.expect(r"Sent all 10 waypoints", i)
        mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", i)
        i = mp.send("wp list")
        mp.expect(r"Requesting 10 waypoints", i)
        mp.expect(r"^21 3 59\.0008980000 10\.5030450000 0\.000000 .*cur=0 auto=1", i)
        i = mp.send(f"wp save {saved}")
        mp.expect(rf"Saved 10 waypoints to {re.escape(str(saved))}", i)
        assert read_wpl(saved.read_bytes()) == read_wpl(SURVEY.read_bytes())
        i = mp.send("wp set 3")
        mp.expect(r"DO_SET_MISSION_CURRENT: ACCEPTED", i)
        time.sleep(1.2)  # MISSION_CURRENT is streamed at 1 Hz (MAVProxy's 4 Hz stream rate)
        i = mp.send("status MISSION_CURRENT")
        mc = mp.expect(r"MISSION_CURRENT \{seq : (\d+), total : (\d+), mission_state : (\d+), "
                       r"mission_mode : (\d+)", i)
        assert tuple(int(g) for g in mc.groups()) == (3, 10, 2, 2), mc.group(0)
        assert not any("Got MISSION_ACK" in ln and "ACCEPTED" not in ln for ln in mp.lines)
        mp.close()
        assert sil.wait(60) == 0, sil.communicate()
    finally:
        if mp is not None:
            mp.close()
        procs.close()
    wall = time.monotonic() - t0
    assert wall < 60, f"{wall:.1f} s"
    s = json.loads((out / "autopilot" / "summary.json").read_text())
    m = s["link"]["gcs"]["mission"]
    assert (m["items"], m["current"], m["uploads_accepted"], m["internal_errors"]) == (
        10, 3, 1, 0), m
    assert s["link"]["gcs"]["bad_total"] == 0, s["link"]["gcs"]["bad"]
